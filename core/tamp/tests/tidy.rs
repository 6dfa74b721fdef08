//! Tidy checks in the rust-analyzer manner: invariants of ARCHITECTURE.md
//! that a grep can hold. The operator step ("apply → end pose → legs →
//! motion plan → fine re-check → effect losses") is written once, in
//! `src/step.rs`, and the infeasibility policy lives there too.

use std::path::{Path, PathBuf};

fn sources() -> Vec<(PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<(PathBuf, String)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                out.push((p, text));
            }
        }
    }
    let mut v = Vec::new();
    walk(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src"), &mut v);
    assert!(v.len() > 10, "found only {} source files", v.len());
    v
}

/// Lines of code (comments stripped) of `file` that contain `needle`.
fn uses(text: &str, needle: &str) -> usize {
    text.lines().filter(|l| !l.trim_start().starts_with("//") && l.contains(needle)).count()
}

fn only_in(needle: &str, allowed: &[&str]) {
    for (path, text) in sources() {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if uses(&text, needle) > 0 {
            assert!(allowed.contains(&name.as_str()), "`{needle}` is used in {} — the operator step and its infeasibility policy live in src/step.rs only", path.display());
        }
    }
}

#[test]
fn the_operator_step_is_written_once() {
    // Running an operator's `apply` script, choosing how `move_to` solves,
    // checking paths and naming the infeasibility fluent.
    only_in("domain.apply(", &["step.rs"]);
    only_in("MoveMode::Solve {", &["step.rs", "script_api.rs"]);
    only_in("MoveMode::Replay {", &["step.rs", "script_api.rs"]);
    only_in("validate_path(", &["step.rs"]);
    only_in("\"Obstructs\"", &["step.rs"]);
    only_in("first_collision(", &["step.rs"]);
}

#[test]
fn the_three_modes_have_their_callers() {
    let all = sources();
    let find = |file: &str| all.iter().find(|(p, _)| p.ends_with(file)).map(|(_, t)| t.clone()).unwrap_or_else(|| panic!("no {file}"));
    assert!(uses(&find("search.rs"), "StepMode::Search") > 0, "the search executes its steps through StepExecutor");
    assert!(uses(&find("learn/trajectory.rs"), "StepMode::Score") > 0, "PlanT executes its steps through StepExecutor");
    assert!(uses(&find("validate.rs"), "StepMode::Replay") > 0, "the validator replays through StepExecutor");
}
