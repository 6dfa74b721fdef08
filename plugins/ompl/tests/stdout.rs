//! OMPL prints INFO messages to stdout by default; the plugin must route them
//! through its log handler instead (stdout may carry a CLI's JSON output).
//! The test re-runs this test binary as a child that plans with several
//! variants, and checks the child's stdout holds nothing but libtest's own
//! lines. A control run, in which the child gives OMPL its console handler
//! back, shows the check does catch OMPL output.

mod common;

use std::process::Command;
use std::time::Duration;

use common::{BoxSpace, create, ompl_or_skip};
use metatamp_plugin_api::{PlanningProblem, Termination};

const CHILD_ENV: &str = "METATAMP_OMPL_STDOUT_CHILD";
const CONTROL_ENV: &str = "METATAMP_OMPL_STDOUT_CONTROL";

/// Plans with a few variants (only when run as the child).
#[test]
fn child_plans_with_several_variants() {
    if std::env::var_os(CHILD_ENV).is_none() {
        return; // only meaningful as the child of `ompl_writes_nothing_to_stdout`
    }
    if std::env::var_os(CONTROL_ENV).is_some() {
        metatamp_ompl::debug_use_ompl_console_handler();
    }
    for v in ["RRTConnect", "PRM", "KPIECE1", "RRTstar", "LazyPRM"] {
        for (space, term) in [
            (BoxSpace::walls_2d(), Termination::with_time(Duration::from_secs(10))),
            (BoxSpace::enclosed_goal_2d(), Termination::with_time(Duration::from_millis(50))),
        ] {
            let mut space = space;
            let (s, g) = (space.start.clone(), space.goal.clone());
            let mut p = create(v, "simplify=true", 1).unwrap();
            let _ = p.solve(&mut space, &PlanningProblem { start: &s, goal: &g }, &term);
        }
    }
    // A refused value makes OMPL warn.
    let _ = create("RRT", "goal_bias=lots", 1);
}

fn child_stdout(control: bool) -> String {
    let exe = std::env::current_exe().unwrap();
    let mut cmd = Command::new(exe);
    cmd.args(["--exact", "child_plans_with_several_variants", "--nocapture", "--test-threads=1"]).env(CHILD_ENV, "1");
    if control {
        cmd.env(CONTROL_ENV, "1");
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "child failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Stdout lines that are not libtest's own.
fn foreign_lines(stdout: &str) -> Vec<&str> {
    stdout
        .lines()
        .filter(|l| {
            let l = l.trim();
            !(l.is_empty() || l.starts_with("running ") || l.starts_with("test ") || l.starts_with("test result:"))
        })
        .collect()
}

#[test]
fn ompl_writes_nothing_to_stdout() {
    if !ompl_or_skip("ompl_writes_nothing_to_stdout") {
        return;
    }
    let stdout = child_stdout(false);
    assert!(stdout.contains("test child_plans_with_several_variants ... ok"), "child did not run: {stdout}");
    let foreign = foreign_lines(&stdout);
    assert!(foreign.is_empty(), "OMPL wrote to stdout:\n{}", foreign.join("\n"));

    // Control: with OMPL's own console handler the same run prints its INFO
    // lines ("RRTConnect: Starting planning ...") to stdout.
    let stdout = child_stdout(true);
    let foreign = foreign_lines(&stdout);
    assert!(
        foreign.iter().any(|l| l.contains("RRTConnect")),
        "the control run should show OMPL output on stdout; got:\n{stdout}"
    );
}
