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
