//! What `tools/setup.sh` installed, as the tests and build scripts that need
//! an optional system package read it. The script records each package it
//! found or installed in `.metatamp/setup.env` at the workspace root
//! (`name=value` lines, `#` comments); a recorded package is *required*: its
//! build script and tests fail instead of falling back or skipping, as they
//! do under `METATAMP_REQUIRE_<NAME>=1`. So the README's test command runs
//! the OMPL and browser tests wherever the set-up installed OMPL and
//! chromium, and a machine without the set-up still builds and skips.
//!
//! The file is also compiled into `plugins/ompl/build.rs` (by path), so it
//! needs nothing but `std`.

use std::path::{Path, PathBuf};

/// The record `tools/setup.sh` writes, under the workspace root `root`.
pub fn record_path(root: &Path) -> PathBuf {
    root.join(".metatamp").join("setup.env")
}

/// The value recorded for `name` (e.g. `ompl` → its version), if any.
pub fn recorded_in(root: &Path, name: &str) -> Option<String> {
    let text = std::fs::read_to_string(record_path(root)).ok()?;
    text.lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .find(|(k, v)| k.trim() == name && !v.trim().is_empty())
        .map(|(_, v)| v.trim().to_string())
}

/// Why `name` is required, or `None`: `METATAMP_REQUIRE_<NAME>=1`, or the
/// set-up record under `root` lists it.
pub fn required_in(root: &Path, name: &str) -> Option<String> {
    let var = format!("METATAMP_REQUIRE_{}", name.to_ascii_uppercase());
    if std::env::var(&var).is_ok_and(|v| v == "1") {
        return Some(format!("{var}=1"));
    }
    required_by_record(root, name)
}

/// The set-up record's part of [`required_in`], whatever the environment says.
pub fn required_by_record(root: &Path, name: &str) -> Option<String> {
    recorded_in(root, name).map(|v| format!("tools/setup.sh recorded {name} = {v} in {}", record_path(root).display()))
}

/// [`required_in`] at this workspace's root (where this crate was built).
pub fn required(name: &str) -> Option<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    required_in(&root.canonicalize().unwrap_or(root), name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorded_package_is_required_and_an_unrecorded_one_is_not() {
        let root = std::env::temp_dir().join(format!("metatamp-setup-test-{}", std::process::id()));
        assert_eq!(recorded_in(&root, "ompl"), None, "no record: nothing is required");
        std::fs::create_dir_all(root.join(".metatamp")).unwrap();
        std::fs::write(record_path(&root), "# a comment\nompl=1.5.2\n browser = /usr/bin/chromium \nslurm=\n").unwrap();
        assert_eq!(recorded_in(&root, "ompl").as_deref(), Some("1.5.2"));
        assert_eq!(recorded_in(&root, "browser").as_deref(), Some("/usr/bin/chromium"));
        assert_eq!(recorded_in(&root, "slurm"), None, "an empty value records nothing");
        assert_eq!(recorded_in(&root, "tch"), None);
        // The record alone (CI also sets METATAMP_REQUIRE_OMPL=1, which
        // `required_in` reports first).
        let why = required_by_record(&root, "ompl").unwrap();
        assert!(why.contains("tools/setup.sh recorded ompl = 1.5.2"), "{why}");
        assert_eq!(required_by_record(&root, "tch"), None);
        assert!(required_in(&root, "ompl").is_some(), "a recorded package is required whatever the environment");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
