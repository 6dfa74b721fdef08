//! The planner conformance suite against every OMPL variant, with the plugin
//! loaded as the app loads it: the cdylib found on the search path and opened
//! with dlopen (this test does not link the plugin's rlib). It is the app's
//! test, so the OMPL crate itself depends on nothing above the plugin API.

use metatamp_conformance::{format_results, run_conformance};
use metatamp::plugin::find_planner_plugin;
use metatamp_plugin_api::PlannerParams;

#[test]
fn conformance_suite_passes_for_every_ompl_variant() {
    let plugin = find_planner_plugin("ompl", &[]).unwrap_or_else(|e| panic!("the ompl plugin must be found: {e}"));
    let describe: serde_json::Value =
        serde_json::from_str(plugin.meta.describe.as_deref().expect("a planner plugin describes itself")).unwrap();
    if describe["built_with_ompl"] != serde_json::Value::Bool(true) {
        let msg = format!(
            "conformance_suite_passes_for_every_ompl_variant: {} was built without OMPL ({})",
            plugin.path.display(),
            describe["build_note"]
        );
        if let Some(why) = metatamp_plugin_api::setup::required("ompl") {
            panic!("{msg}, and OMPL is required ({why})");
        }
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "SKIPPED {msg}");
        return;
    }
    let mut failures = Vec::new();
    let mut report = String::new();
    for v in describe["variants"].as_array().unwrap() {
        let name = v["name"].as_str().unwrap();
        let reproducible = v["reproducible"].as_bool().unwrap();
        let results = run_conformance(&|seed| {
            plugin
                .create_planner(name, &PlannerParams::default(), seed)
                .unwrap_or_else(|e| panic!("ompl:{name} must be creatable: {e}"))
        });
        report.push_str(&format!("ompl:{name}\n{}", format_results(&results)));
        for r in results.iter().filter(|r| !r.passed) {
            // Declared in describe(): these variants' paths depend on timing.
            if r.name == "same_seed_same_path" && !reproducible {
                continue;
            }
            // The suite's checker panics after 300 `is_valid` calls, but this
            // plugin validates edges through `check_motion`, so many variants
            // solve the query before the panic is reached and rightly report
            // exact. Mid-solve panics are covered, for every variant, by
            // tests/ompl.rs on a query that cannot finish first.
            if r.name == "panicking_checker_mid_solve" && r.status == Some(metatamp_plugin_api::PlannerStatus::Exact) {
                continue;
            }
            failures.push(format!("ompl:{name} {}: {}", r.name, r.detail));
        }
    }
    println!("{report}");
    assert!(failures.is_empty(), "conformance failures:\n{}\n\nfull report:\n{report}", failures.join("\n"));
}
