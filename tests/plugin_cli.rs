//! The `metatamp` binary's plugin subcommands, run as a user would: help,
//! listing, the conformance subcommand, and errors as one paragraph with a
//! non-zero exit (never a panic).

use std::process::{Command, Output};

fn metatamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_metatamp")).args(args).env_remove("RUST_LOG").output().unwrap()
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn help_for_the_binary_and_every_subcommand() {
    for args in [&["--help"][..], &["plugins", "--help"], &["conformance", "--help"], &["help", "plugins"]] {
        let o = metatamp(args);
        let (out, err) = text(&o);
        assert!(o.status.success(), "{args:?}: {err}");
        assert!(out.contains("Usage: metatamp") && out.contains("--plugin-dir"), "{args:?}: {out}");
    }
}

#[test]
fn plugins_lists_rrt_connect_with_versions_variants_and_params() {
    let o = metatamp(&["plugins"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    for n in ["motion-planner rrt-connect", "ABI 1", "rustc ", "libmetatamp_rrt_connect", "variant rrt-connect:RRTConnect (default)", "range:", "shortcut:"] {
        assert!(out.contains(n), "`{n}` missing:\n{out}");
    }
    let o = metatamp(&["plugins", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert!(v["plugins"].as_array().unwrap().iter().any(|p| p["name"] == "rrt-connect"));
}

#[test]
fn plugins_lists_broken_files_from_plugin_dir() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join(format!("junk{}", std::env::consts::DLL_SUFFIX));
    std::fs::write(&f, "not a library").unwrap();
    let o = metatamp(&["--plugin-dir", dir.path().to_str().unwrap(), "plugins", "--brief"]);
    let (out, _) = text(&o);
    assert!(o.status.success());
    assert!(out.contains("Files that failed checks") && out.contains(&f.display().to_string()), "{out}");
    assert!(out.contains("(--plugin-dir)"), "{out}");
}

#[test]
fn conformance_subcommand_passes_for_rrt_connect() {
    let o = metatamp(&["conformance", "--planner", "rrt-connect"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("12 of 12 cases passed"), "{out}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn errors_are_one_paragraph_with_nonzero_exit() {
    for (args, needle) in [
        (&["conformance", "--planner", "no-such"][..], "no motion-planner plugin named `no-such`"),
        (&["conformance", "--params", "rang=2"], "unknown parameter `rang`"),
        (&["conformance", "--params", "range"], "not of the form name=value"),
    ] {
        let o = metatamp(args);
        let (_, err) = text(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        // Other plugins may log while being inspected; the error is one line of its own.
        let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
        assert_eq!(errors.len(), 1, "{args:?}: {err}");
        assert!(errors[0].contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
