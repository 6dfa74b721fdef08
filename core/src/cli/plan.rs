//! `metatamp plan`: solve one problem, print the plan, its validation and the
//! search statistics; `--explain` says what the search did and why it failed.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::json;

use metatamp_tamp::search::{SearchConfig, SearchOutcome, Searcher, StopReason};
use metatamp_tamp::{generate, validate_plan};

use super::Global;
use super::solve::SolveArgs;

#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Task to draw the problem from (see the domain script's `task(...)`).
    #[arg(long, default_value = "eval_mix_all")]
    pub task: String,
    /// Say what the search did and why it failed or took long.
    #[arg(long)]
    pub explain: bool,
    /// Write the plan, validation and statistics as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write the plan as a self-contained HTML page with a 3-D animation.
    #[arg(long, value_name = "FILE")]
    pub view: Option<PathBuf>,
    /// With --view: also show the search's failed attempts of every kind
    /// (end-pose collision, IK unreachable, motion planner, effect not
    /// achieved, apply refused) on a timeline; at most 60 of each kind, the
    /// page says how many of how many.
    #[arg(long, requires = "view")]
    pub view_attempts: bool,
}

pub fn explanation_lines(out: &SearchOutcome) -> Vec<String> {
    let mut l = Vec::new();
    l.push(format!("search stopped: {}", stop_words(out.stop)));
    if let Some(g) = &out.unachievable_goal {
        l.push(format!("the goal is unreachable even optimistically: no operator can achieve {g}"));
        return l;
    }
    l.push(format!(
        "tried {} skeleton(s), {} θ candidate(s), {} motion-planner call(s), {} replan(s) after infeasibility fluents",
        out.stats.skeletons, out.stats.candidates, out.stats.motion_calls, out.stats.replans
    ));
    if !out.infeasibility_fluents.is_empty() {
        l.push("infeasibility fluents added to the initial state:".into());
        for (f, why) in &out.infeasibility_fluents {
            l.push(format!("  {f}  ({why})"));
        }
    }
    let mut by_skeleton: std::collections::BTreeMap<usize, (usize, usize, String)> = Default::default();
    for a in &out.attempts {
        let e = by_skeleton.entry(a.skeleton).or_insert((0, 0, String::new()));
        e.0 += 1;
        if a.step + 1 >= e.1 {
            e.1 = a.step + 1;
            e.2 = format!("{}({}) with {}: {}", a.operator, a.args.join(", "), a.candidate, a.reason.summary());
        }
    }
    if !by_skeleton.is_empty() {
        l.push("skeletons (failed candidates; deepest failure):".into());
        for (k, (n, depth, what)) in by_skeleton.iter().take(20) {
            l.push(format!("  skeleton {}: {n} failure(s), deepest at step {depth}: {what}", k + 1));
        }
        if by_skeleton.len() > 20 {
            l.push(format!("  ... and {} more skeletons", by_skeleton.len() - 20));
        }
    }
    let causes = out.ranked_causes();
    if !causes.is_empty() {
        l.push("causes, most frequent first:".into());
        for (c, n) in causes.iter().take(SHOWN_CAUSES) {
            l.push(format!("  {n:5}  {c}"));
        }
        if causes.len() > SHOWN_CAUSES {
            let rest: usize = causes[SHOWN_CAUSES..].iter().map(|(_, n)| *n).sum();
            l.push(format!("  ... and {} more causes ({rest} failure(s))", causes.len() - SHOWN_CAUSES));
        }
    }
    l
}

/// Ranked causes `--explain` lists before "... and N more".
const SHOWN_CAUSES: usize = 12;

fn stop_words(s: StopReason) -> &'static str {
    match s {
        StopReason::Solved => "solved",
        StopReason::Timeout => "timeout",
        StopReason::MotionBudget => "motion-planner call budget used up",
        StopReason::EffortBudget => "search-effort budget used up",
        StopReason::NoMoreSkeletons => "the task planner has no more plan skeletons",
        StopReason::SkeletonLimit => "skeleton limit reached",
        StopReason::SymbolicallyUnsolvable => "the goal is unreachable symbolically",
    }
}

pub fn run(global: &Global, a: PlanArgs) -> anyhow::Result<ExitCode> {
    let outputs: Vec<(&str, &std::path::Path)> = a.json.iter().map(|p| ("--json", p.as_path())).chain(a.view.iter().map(|p| ("--view", p.as_path()))).collect();
    super::check_outputs(&outputs, &a.solve.inputs())?;
    let domain = a.solve.load_domain()?;
    let strategy = a.solve.strategy(global)?;
    let config = SearchConfig { record_attempt_states: a.view_attempts, ..a.solve.search_config()? };
    let mut planner = a.solve.open_planner(global)?;
    let problem = generate(&domain, &a.task, a.solve.objects, a.solve.seed).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut strat = strategy.build(a.solve.seed ^ 0xabcd);
    let mut s = Searcher { domain: &domain, problem: &problem, planner: planner.as_mut(), strategy: strat.as_mut(), config: &config, stop: None };
    let out = s.run().map_err(|e| anyhow::anyhow!("{e}"))?;
    let report = out.plan.as_ref().map(|p| validate_plan(&domain, &problem, p, metatamp_tamp::validate::validator_check(&config, config.motion_resolution / (2.0 * config.recheck_refinement)), config.effect_tolerance));

    println!(
        "problem: domain {} task {} objects {} seed {} | strategy {} | planner {}",
        domain.name, a.task, a.solve.objects, a.solve.seed, strategy.label(), a.solve.planner
    );
    match &out.plan {
        Some(plan) => {
            println!("plan ({} steps):", plan.steps.len());
            println!("  {:>3}  {:<12} {:<12} {:<18} θ = [x, y, z, yaw, pitch]", "#", "operator", "object", "specializer");
            for (i, st) in plan.steps.iter().enumerate() {
                let th: Vec<String> = st.theta.iter().map(|v| format!("{v:.3}")).collect();
                println!("  {:>3}  {:<12} {:<12} {:<18} [{}]", i + 1, st.operator, st.args.join(","), st.label, th.join(", "));
            }
        }
        None => println!("no plan: {}", stop_words(out.stop)),
    }
    if let Some(r) = &report {
        if r.valid {
            println!(
                "validation: VALID ({} motions re-checked {}, {} effects' losses zero, goal met)",
                r.motions_checked, r.check, r.effects_checked
            );
        } else {
            println!("validation: INVALID");
            for e in &r.errors {
                println!("  {e}");
            }
        }
    }
    println!(
        "stats: time {:.3} s, search effort {} ({} skeletons + {} candidates), motion-planner calls {} ({:.3} s), validity checks {}",
        out.stats.time_s,
        out.stats.search_effort(),
        out.stats.skeletons,
        out.stats.candidates,
        out.stats.motion_calls,
        out.stats.motion_time_s,
        out.stats.validity_checks
    );
    if a.explain || (out.plan.is_none() && out.unachievable_goal.is_some()) {
        println!("explanation:");
        for l in explanation_lines(&out) {
            println!("  {l}");
        }
    }
    if let Some(path) = &a.json {
        let v = json!({
            "domain": domain.name, "task": a.task, "objects": a.solve.objects, "seed": a.solve.seed,
            "strategy": strategy.label(), "planner": a.solve.planner,
            "solved": out.solved(), "stop": out.stop, "plan": out.plan, "validation": report,
            "stats": out.stats, "search_effort": out.stats.search_effort(),
            "explanation": {
                "lines": explanation_lines(&out), "attempts": out.attempts,
                "infeasibility_fluents": out.infeasibility_fluents, "unachievable_goal": out.unachievable_goal,
                "ranked_causes": out.ranked_causes(),
            },
        });
        super::write_output(path, serde_json::to_string_pretty(&v)?.as_bytes())?;
    }
    if let Some(path) = &a.view {
        let title = format!("{} {} ({} objects, seed {}): {}", domain.name, a.task, a.solve.objects, a.solve.seed, stop_words(out.stop));
        let attempts = a.view_attempts.then_some(out.attempts.as_slice());
        let st = metatamp_tamp::view::write_plan_html(path, &problem, out.plan.as_ref(), attempts, &title)?;
        println!(
            "view: wrote {} ({:.1} KiB, {} frames over {:.1} s of plan time, {} triangles, {} of {} failed attempts shown) in {:.3} s",
            path.display(), st.bytes as f64 / 1024.0, st.frames, st.duration_s, st.triangles, st.failures_shown, st.failures_total, st.elapsed.as_secs_f64()
        );
    }
    let ok = report.as_ref().is_some_and(|r| r.valid);
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(2) })
}
