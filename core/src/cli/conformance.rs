//! `metatamp conformance`: the planner conformance suite against a plugin.

use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use metatamp_conformance::{format_results, run_conformance};
use metatamp::plugin::{find_planner_plugin, parse_planner_spec};
use metatamp_plugin_api::PlannerParams;

use super::Global;

#[derive(Debug, Args)]
pub struct ConformanceArgs {
    /// Planner to test: NAME or NAME:VARIANT (e.g. `rrt-connect`, `ompl:RRTConnect`).
    #[arg(long, default_value = "rrt-connect")]
    pub planner: String,
    /// Planner parameters, `key=value,key=value`.
    #[arg(long, default_value = "")]
    pub params: String,
}

pub fn run(global: &Global, args: ConformanceArgs) -> anyhow::Result<ExitCode> {
    let params = PlannerParams::parse(&args.params)
        .map_err(anyhow::Error::msg)
        .context("invalid --params")?;
    let (name, variant) = parse_planner_spec(&args.planner)?;
    let plugin = find_planner_plugin(name, &global.plugin_dirs)?;
    // Fail on bad parameters before the suite, with the plugin's own message.
    plugin.create_planner(variant, &params, 0)?;
    log::info!("testing `{}` from {}", args.planner, plugin.path.display());
    let make = |seed: u64| -> Box<dyn metatamp_plugin_api::MotionPlanner> {
        match plugin.create_planner(variant, &params, seed) {
            Ok(p) => p,
            // Creation just succeeded with the same spec and parameters; a
            // plugin that now refuses is broken beyond reporting per case.
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
    };
    let results = run_conformance(&make);
    print!("{}", format_results(&results));
    let failed = results.iter().filter(|r| !r.passed).count();
    println!("{} of {} cases passed for `{}`", results.len() - failed, results.len(), args.planner);
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
