//! `metatamp plan --view FILE [--view-attempts]` as a user runs it: the page
//! is written, its size and write time are printed, and `--view-attempts`
//! without `--view` is a usage error.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn plan_view_writes_the_page() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("plan.html");
    let o = Command::new(env!("CARGO_BIN_EXE_metatamp"))
        .current_dir(root())
        .args(["plan", "--objects", "3", "--seed", "1", "--view"])
        .arg(&page)
        .arg("--view-attempts")
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.code().is_some(), "killed by a signal: {err}");
    let line = out.lines().find(|l| l.starts_with("view: wrote")).unwrap_or_else(|| panic!("no `view:` line in\n{out}\n{err}"));
    assert!(line.contains("KiB") && line.contains(" s"), "{line}");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>") && html.contains(r#"id="data""#));
    assert!(line.contains(&format!("{:.1} KiB", html.len() as f64 / 1024.0)), "the printed size is not the file's: {line}");

    let o = Command::new(env!("CARGO_BIN_EXE_metatamp")).current_dir(root()).args(["plan", "--view-attempts"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "clap usage errors exit 2");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--view"));
}

/// `--explain` lists the 12 most frequent causes and says how many it left
/// out, with their failures, instead of stopping silently.
#[test]
fn explain_says_how_many_causes_it_left_out() {
    let o = Command::new(env!("CARGO_BIN_EXE_metatamp"))
        .current_dir(root())
        .args(["plan", "--strategy", "random", "--objects", "7", "--task", "eval_mix_all", "--seed", "3", "--max-effort", "300", "--explain"])
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let causes: Vec<&str> = out.lines().skip_while(|l| !l.contains("causes, most frequent first")).skip(1).collect();
    let shown = causes.iter().take_while(|l| !l.contains("more causes")).count();
    let more = causes.iter().find(|l| l.contains("more causes")).unwrap_or_else(|| panic!("no \"... and N more causes\" line in\n{out}"));
    assert_eq!(shown, 12, "{out}");
    assert!(more.trim_start().starts_with("... and ") && more.contains("failure(s))"), "{more}");
}
