//! `metatamp plan`: solve one problem, print the plan, its validation and the
//! search statistics; `--explain` says what the search did and why it failed.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::json;

use std::collections::BTreeMap;

use metatamp_tamp::search::{FailureReason, SearchConfig, SearchOutcome, StopReason};
use metatamp_tamp::eval::{Solved, VALIDATION_REFINEMENT, solve_and_validate};
use metatamp_tamp::generate;

use super::Global;
use super::solve::SolveArgs;

#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Task to draw the problem from (see the domain script's `task(...)`).
    #[arg(long, default_value = "eval_mix_all")]
    pub task: String,
    /// Say what the search did and why it failed or took long: each plan
    /// skeleton's operator sequence (θ candidates per step, ✗ where it was
    /// given up, and why), where the time went (task planning, proposals,
    /// apply with IK, motion planner, collision checks, effect losses), the
    /// causes ranked, each unachieved effect's loss and the θ it asked for,
    /// and one or two suggestions. With --json, all of it under `explanation`.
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

/// Exclusive seconds per profiler phase (`metatamp_world::profile::totals`,
/// in `Phase::ALL` order) measured around one search.
pub type PhaseTotals = [f64; 7];

/// `--explain`: the lines printed and the same content for `--json`.
pub struct Explanation {
    pub lines: Vec<String>,
    pub suggestions: Vec<String>,
    /// Where the time went (`phase_times_s` in `--json`).
    pub times: serde_json::Value,
    /// Every effect failure: the fluent, its loss and the θ asked for.
    pub effect_failures: Vec<serde_json::Value>,
}

/// Skeletons `--explain` lists before "… N more skeletons".
const SHOWN_SKELETONS: usize = 10;
/// Effect fluents listed with their losses.
const SHOWN_EFFECTS: usize = 6;

/// A loss as read at a glance: 0.3767, 1.7e-5.
fn fmt_loss(x: f64) -> String {
    if (1e-3..1e4).contains(&x) { format!("{x:.4}") } else { format!("{x:.2e}") }
}

fn fmt_theta(th: &[f64]) -> String {
    let v: Vec<String> = th.iter().map(|x| format!("{x:.3}")).collect();
    format!("[{}]", v.join(", "))
}

/// The explanation of one search: `strategy` names the θ strategy (for the
/// suggestions), `profile` the profiler's exclusive time per phase during
/// the search when it was on.
pub fn explain(out: &SearchOutcome, strategy: &str, profile: Option<&PhaseTotals>) -> Explanation {
    let mut l = Vec::new();
    l.push(format!("search stopped: {}", stop_words(out.stop)));
    let st = &out.stats;
    let times = json!({
        "total": st.time_s, "task_planning": st.task_planning_time_s, "proposals": st.propose_time_s,
        "apply_script_ik": st.apply_time_s, "motion_planner": st.motion_time_s, "motion_checks": st.motion_checks_time_s(),
        "effect_losses": st.effect_time_s,
        "profiler_exclusive": profile.map(|p| {
            metatamp_world::profile::Phase::ALL.iter().zip(p).map(|(ph, t)| (ph.name().to_string(), json!(t))).collect::<serde_json::Map<_, _>>()
        }),
    });
    if let Some(g) = &out.unachievable_goal {
        l.push(format!("the goal is unreachable even optimistically: no operator can achieve {g}"));
        let suggestions = suggestions(out, strategy);
        push_suggestions(&mut l, &suggestions);
        return Explanation { lines: l, suggestions, times, effect_failures: Vec::new() };
    }
    l.push(format!(
        "tried {} skeleton(s), {} θ candidate(s), {} motion-planner call(s), {} replan(s) after infeasibility fluents",
        st.skeletons, st.candidates, st.motion_calls, st.replans
    ));
    // Where the time went: the search's own split, then the profiler's.
    let other = (st.time_s - st.task_planning_time_s - st.propose_time_s - st.step_time_s).max(0.0);
    l.push(format!(
        "time {:.3} s: task planning {:.3} s, proposals (θ strategy) {:.3} s, apply (script, IK) {:.3} s, motion planner {:.3} s, end-pose/leg checks and path re-checks {:.3} s, effect losses {:.3} s, other {:.3} s",
        st.time_s, st.task_planning_time_s, st.propose_time_s, st.apply_time_s, st.motion_time_s, st.motion_checks_time_s(), st.effect_time_s, other
    ));
    if let Some(p) = profile {
        use metatamp_world::profile::Phase;
        let parts: Vec<String> = [Phase::Ik, Phase::Collision, Phase::Motion, Phase::Script, Phase::Symbolic, Phase::Network]
            .iter()
            .map(|ph| format!("{} {:.3} s", ph.name(), p[*ph as usize]))
            .collect();
        l.push(format!("  by kind of work (profiler, exclusive): {}", parts.join(", ")));
    }
    if !out.infeasibility_fluents.is_empty() {
        l.push("infeasibility fluents added to the initial state:".into());
        for (f, why) in &out.infeasibility_fluents {
            l.push(format!("  {f}  ({why})"));
        }
    }
    l.extend(skeleton_lines(out));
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
    let (effect_lines, effect_failures) = effect_lines(out);
    l.extend(effect_lines);
    let suggestions = suggestions(out, strategy);
    push_suggestions(&mut l, &suggestions);
    Explanation { lines: l, suggestions, times, effect_failures }
}

fn push_suggestions(l: &mut Vec<String>, s: &[String]) {
    if !s.is_empty() {
        l.push("suggestions:".into());
        l.extend(s.iter().map(|x| format!("  - {x}")));
    }
}

/// Each skeleton's operator sequence with the θ candidates each step got,
/// ✗ at the step where it stopped, and that step's most frequent failures.
fn skeleton_lines(out: &SearchOutcome) -> Vec<String> {
    let mut l = Vec::new();
    if out.skeletons.is_empty() {
        return l;
    }
    l.push("skeletons tried (θ candidates per step, ✗ where the search gave the skeleton up):".into());
    for (k, t) in out.skeletons.iter().enumerate().take(SHOWN_SKELETONS) {
        let n = t.steps.len();
        let failures: usize = t.failures.iter().sum();
        // The steps up to the one where it stopped; the rest were never reached.
        let shown = if t.solved { n } else { (t.reached + 1).min(n) };
        let mut seq: Vec<String> = (0..shown)
            .map(|j| {
                let mark = if !t.solved && j == t.reached { " ✗" } else { "" };
                format!("{} ×{}{mark}", t.steps[j], t.candidates[j])
            })
            .collect();
        if shown < n {
            seq.push(format!("… {} more step(s)", n - shown));
        }
        let head = if t.solved {
            format!("solved, {failures} failure(s)")
        } else {
            format!("{failures} failure(s), stopped at step {} of {n}", (t.reached + 1).min(n))
        };
        l.push(format!("  skeleton {} ({head}): {}", k + 1, seq.join(" → ")));
        if !t.solved && t.reached < n {
            let mut why: BTreeMap<String, usize> = BTreeMap::new();
            for a in out.attempts.iter().filter(|a| a.skeleton == k && a.step == t.reached) {
                *why.entry(a.reason.summary()).or_default() += 1;
            }
            let mut why: Vec<(String, usize)> = why.into_iter().collect();
            why.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
            let text = if why.is_empty() {
                if t.candidates[t.reached] == 0 { "no θ candidate tried (the search's budget or time ran out first)".to_string() } else { "its candidates' later steps failed".to_string() }
            } else {
                let mut parts: Vec<String> = why.iter().take(2).map(|(w, c)| format!("{c}× {w}")).collect();
                if why.len() > 2 {
                    parts.push(format!("{} other cause(s)", why.len() - 2));
                }
                parts.join(", ")
            };
            l.push(format!("      at {}: {text}", t.steps[t.reached]));
        }
    }
    if out.skeletons.len() > SHOWN_SKELETONS {
        let rest = &out.skeletons[SHOWN_SKELETONS..];
        let f: usize = rest.iter().map(|t| t.failures.iter().sum::<usize>()).sum();
        l.push(format!("  … {} more skeletons ({f} failure(s))", rest.len()));
    }
    l
}

/// "Effect X not achieved" failures per fluent: how many, the loss's range
/// and the closest θ asked for; and every one for `--json`.
fn effect_lines(out: &SearchOutcome) -> (Vec<String>, Vec<serde_json::Value>) {
    let mut by: BTreeMap<&str, Vec<(f64, &[f64], &str)>> = BTreeMap::new();
    let mut all = Vec::new();
    for a in &out.attempts {
        if let FailureReason::EffectLoss { fluent, loss } = &a.reason {
            by.entry(fluent.as_str()).or_default().push((*loss, &a.theta, a.candidate.as_str()));
            all.push(json!({ "skeleton": a.skeleton + 1, "step": a.step + 1, "operator": a.operator, "args": a.args, "candidate": a.candidate, "fluent": fluent, "loss": loss, "theta": a.theta }));
        }
    }
    let mut l = Vec::new();
    if by.is_empty() {
        return (l, all);
    }
    l.push("effects not achieved (predicate loss > 0; θ asked for, in the operator's parameter order):".into());
    let mut rows: Vec<(&str, Vec<(f64, &[f64], &str)>)> = by.into_iter().collect();
    rows.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(b.0)));
    for (fluent, mut v) in rows.iter().take(SHOWN_EFFECTS).cloned() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (best, median, worst) = (v[0], v[v.len() / 2].0, v[v.len() - 1].0);
        let th = if best.1.is_empty() { String::new() } else { format!(", θ = {}", fmt_theta(best.1)) };
        l.push(format!(
            "  {fluent}: {} failure(s), loss min {} median {} max {}; closest: {}{th} (loss {})",
            v.len(),
            fmt_loss(best.0),
            fmt_loss(median),
            fmt_loss(worst),
            best.2,
            fmt_loss(best.0)
        ));
    }
    if rows.len() > SHOWN_EFFECTS {
        l.push(format!("  … {} more fluents", rows.len() - SHOWN_EFFECTS));
    }
    (l, all)
}

/// What a failure is, for [`suggestions`]: the operator, the kind and what it names.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    /// The end pose collides with this body (`object vase_0`, `table start`, `the arm itself`).
    EndPose(String),
    Ik,
    /// The planner used up its restart/iteration allotment ("infeasible").
    MotionAllotment,
    /// The planner stopped at the time limit.
    MotionTimeout,
    MotionOther,
    Effect(String),
    Apply(String),
    Script,
}

fn kind(r: &FailureReason) -> Kind {
    match r {
        FailureReason::EndPoseCollision { body_a, body_b, .. } => {
            let obstacle = [body_b, body_a].into_iter().find(|b| b.starts_with("object ") || b.starts_with("table "));
            Kind::EndPose(obstacle.cloned().unwrap_or_else(|| "the arm itself".into()))
        }
        FailureReason::Apply { .. } if r.summary().starts_with("IK") => Kind::Ik,
        FailureReason::Apply { .. } => Kind::Apply(r.summary()),
        FailureReason::Motion { status, .. } if status == "infeasible" => Kind::MotionAllotment,
        FailureReason::Motion { status, .. } if status == "timeout" => Kind::MotionTimeout,
        FailureReason::Motion { .. } => Kind::MotionOther,
        FailureReason::EffectLoss { fluent, .. } => Kind::Effect(fluent.split('(').next().unwrap_or(fluent).to_string()),
        FailureReason::Script { .. } => Kind::Script,
    }
}

/// One or two concrete suggestions from how the search stopped and its
/// ranked failures (the rules, one per arm; each has a unit test): first
/// what the stop asks for, then what the most frequent kind of failure asks for.
pub fn suggestions(out: &SearchOutcome, strategy: &str) -> Vec<String> {
    let mut v = Vec::new();
    let st = &out.stats;
    // Rules on how the search stopped.
    match out.stop {
        StopReason::Solved => {}
        StopReason::SymbolicallyUnsolvable => {
            v.push("the goal is unreachable symbolically: check the task's goal and the operators' effects in the domain script".to_string());
        }
        StopReason::NoMoreSkeletons => v.push(match strategy {
            "learned" => "the task planner has no more skeletons: the learned set's proposals are exhausted on every one; adapt the set to this task (metatamp adapt) or meta-train longer".to_string(),
            "handcrafted" => "the task planner has no more skeletons: the hand-crafted specializers' proposals are exhausted on every one; try --strategy random (fresh samples on every pass) or learned specializers".to_string(),
            _ => "the task planner has no more skeletons: every one failed with the proposals offered; offer more per step (--samples-per-step)".to_string(),
        }),
        StopReason::SkeletonLimit => v.push(format!("the search stopped at its limit of {} skeletons: most of them failed the same way (below)", st.skeletons)),
        StopReason::Timeout => {
            let motion = st.motion_time_s + st.motion_checks_time_s();
            let most = if motion >= 0.5 * st.time_s { " (most of it in motion planning and its checks)" } else { "" };
            v.push(format!("the time limit passed after {:.1} s{most}: raise --timeout", st.time_s));
        }
        StopReason::EffortBudget => v.push(format!("the search-effort budget ran out ({} skeletons + {} candidates): raise --max-effort", st.skeletons, st.candidates)),
        StopReason::MotionBudget => v.push(format!("the motion-planner call budget ran out ({} calls): raise --max-motion-calls", st.motion_calls)),
    }
    // Rules on the most frequent kind of failure.
    let total = out.attempts.len();
    let mut groups: BTreeMap<(String, Kind), usize> = BTreeMap::new();
    for a in &out.attempts {
        *groups.entry((a.operator.clone(), kind(&a.reason))).or_default() += 1;
    }
    let mut groups: Vec<((String, Kind), usize)> = groups.into_iter().collect();
    groups.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    // A solved search with a handful of failures needs no advice.
    let worth = !out.solved() || total >= 5;
    if let Some(((op, k), n)) = groups.first().filter(|_| worth) {
        let share = if 2 * n > total { format!("most failures ({n} of {total})") } else { format!("{n} of {total} failures, the most frequent kind,") };
        let more = match strategy {
            // Solved: nothing to raise; the failures are the time it took.
            _ if out.solved() => "specializers trained for this task would try fewer (metatamp meta-train / adapt)",
            "random" => "raise samples per step (--samples-per-step) and --max-effort",
            "handcrafted" => "the hand-crafted specializers offer the same few θ every time: use learned specializers (metatamp meta-train, adapt) or --strategy random",
            _ => "train the specializers longer or adapt them to this task (metatamp meta-train / adapt), or raise --max-effort",
        };
        let s = match k {
            Kind::EndPose(body) => format!("{share} are {op} end poses colliding with {body}: its proposals put the arm or the held object too close to it; {more}"),
            Kind::Ik => format!("{share} are {op} poses the arm cannot reach (IK unreachable): its proposals ask for hand poses out of reach; {more}"),
            Kind::MotionAllotment => {
                let all_allot = out.attempts.iter().filter(|a| kind(&a.reason) == Kind::MotionAllotment).count();
                format!("the motion planner ran out of its allotment in {all_allot} of {} motions ({share} is {op}'s): raise --motion-restarts / --motion-iterations", st.motion_calls)
            }
            Kind::MotionTimeout => format!("{share} are {op} motions stopped by the time limit: raise --timeout"),
            Kind::MotionOther => format!("{share} are {op} motions the planner could not find: try --motion-restarts / --motion-iterations, or another --planner"),
            Kind::Effect(p) => format!("{share} are {op} steps whose effect {p} was not achieved (losses above): its proposals land outside what {p} asks for; {more}"),
            Kind::Apply(what) => format!("{share} are {op} refused by the script ({what}): its proposals break the operator's conditions; {more}"),
            Kind::Script => format!("{share} are script errors in {op}: fix the domain script (the causes above quote it)"),
        };
        v.push(s);
    }
    v.truncate(2);
    v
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

/// θ as `name value` pairs in the operator's own parameter names (`x 0.512,
/// y -0.100, …`); a value without a name (none declared) is shown bare.
fn named_theta(names: &[String], theta: &[f64]) -> String {
    let parts: Vec<String> = theta.iter().enumerate().map(|(i, v)| match names.get(i) {
        Some(n) => format!("{n} {v:.3}"),
        None => format!("{v:.3}"),
    }).collect();
    parts.join(", ")
}

pub fn run(global: &Global, a: PlanArgs) -> anyhow::Result<ExitCode> {
    let outputs: Vec<(&str, &std::path::Path)> = a.json.iter().map(|p| ("--json", p.as_path())).chain(a.view.iter().map(|p| ("--view", p.as_path()))).collect();
    super::check_outputs(&outputs, &a.solve.inputs())?;
    let domain = a.solve.load_domain()?;
    let strategy = a.solve.strategy(global)?;
    let config = SearchConfig { record_attempt_states: a.view_attempts, ..a.solve.search_config()? };
    let mut planner = a.solve.open_planner(global)?;
    let problem = generate(&domain, &a.task, a.solve.objects, a.solve.seed).map_err(|e| anyhow::anyhow!("{e}"))?;
    // --explain: the profiler splits the search's time by kind of work
    // (IK, collision checks, ...); it is off otherwise (it costs a little).
    use metatamp_world::profile;
    let profiling = a.explain && !profile::enabled();
    if profiling {
        profile::reset();
        profile::set_enabled(true);
    }
    // The one search-then-validate path (as `eval` and the experiment pages).
    let solved = solve_and_validate(&domain, &problem, &strategy, planner.as_mut(), &config, VALIDATION_REFINEMENT, None);
    let phases = profiling.then(profile::totals);
    if profiling {
        profile::set_enabled(false);
    }
    let Solved { outcome: out, report } = solved.map_err(|e| anyhow::anyhow!("{e}"))?;
    let explanation = explain(&out, strategy.label(), phases.as_ref());

    println!(
        "problem: domain {} task {} objects {} seed {} | strategy {} | planner {}",
        domain.name, a.task, a.solve.objects, a.solve.seed, strategy.label(), a.solve.planner
    );
    match &out.plan {
        Some(plan) => {
            println!("plan ({} steps):", plan.steps.len());
            println!("  {:>3}  {:<12} {:<12} {:<18} θ (by the operator's parameter names)", "#", "operator", "object", "specializer");
            for (i, st) in plan.steps.iter().enumerate() {
                println!("  {:>3}  {:<12} {:<12} {:<18} {}", i + 1, st.operator, st.args.join(","), st.label, named_theta(domain.param_names(&st.operator), &st.theta));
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
        for l in &explanation.lines {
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
                "lines": explanation.lines, "attempts": out.attempts,
                "infeasibility_fluents": out.infeasibility_fluents, "unachievable_goal": out.unachievable_goal,
                "ranked_causes": out.ranked_causes(),
                "skeletons": out.skeletons, "phase_times_s": explanation.times,
                "effect_failures": explanation.effect_failures, "suggestions": explanation.suggestions,
            },
        });
        super::write_output(path, serde_json::to_string_pretty(&v)?.as_bytes())?;
    }
    if let Some(path) = &a.view {
        let title = format!("{} {} ({} objects, seed {}): {}", domain.name, a.task, a.solve.objects, a.solve.seed, stop_words(out.stop));
        let attempts = a.view_attempts.then_some(out.attempts.as_slice());
        let st = metatamp::view::write_plan_html(path, &domain, &problem, out.plan.as_ref(), attempts, &title)?;
        println!(
            "view: wrote {} ({:.1} KiB, {} frames over {:.1} s of plan time, {} triangles, {} of {} failed attempts shown) in {:.3} s",
            path.display(), st.bytes as f64 / 1024.0, st.frames, st.duration_s, st.triangles, st.failures_shown, st.failures_total, st.elapsed.as_secs_f64()
        );
    }
    let ok = report.as_ref().is_some_and(|r| r.valid);
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use metatamp_tamp::search::{Attempt, SearchStats, SkeletonTrial};
    use metatamp_world::collision::BodyId;

    fn attempt(skeleton: usize, step: usize, op: &str, reason: FailureReason) -> Attempt {
        Attempt { skeleton, step, operator: op.into(), args: vec!["cyl_0".into()], candidate: "sample 0".into(), reason, theta: vec![0.5, 0.1, 0.2, 0.0, 1.571], before: None, after: None }
    }
    fn outcome(stop: StopReason, attempts: Vec<Attempt>) -> SearchOutcome {
        let stats = SearchStats { skeletons: 2, candidates: 9, motion_calls: 4, time_s: 2.0, motion_time_s: 1.5, step_time_s: 1.8, ..SearchStats::default() };
        SearchOutcome { stop, plan: None, stats, attempts, infeasibility_fluents: Vec::new(), unachievable_goal: None, skeletons: Vec::new() }
    }
    fn collision(body: &str) -> FailureReason {
        FailureReason::EndPoseCollision { body_a: "held object cyl_0".into(), body_b: body.into(), q: vec![0.0; 7], bodies: [BodyId::Held(0), BodyId::Object(1)], world: None }
    }
    fn motion(status: &str) -> FailureReason {
        FailureReason::Motion { status: status.into(), blamed: Vec::new() }
    }
    fn many(n: usize, op: &str, r: FailureReason) -> Vec<Attempt> {
        (0..n).map(|i| attempt(0, i % 3, op, r.clone())).collect()
    }
    /// The suggestion of the most frequent failure (the stop's comes first).
    fn cause_rule(attempts: Vec<Attempt>, strategy: &str) -> String {
        let s = suggestions(&outcome(StopReason::EffortBudget, attempts), strategy);
        assert_eq!(s.len(), 2, "{s:?}");
        assert!(s[0].contains("--max-effort"), "the stop's suggestion comes first: {s:?}");
        s[1].clone()
    }

    #[test]
    fn rule_no_more_skeletons_names_the_exhausted_proposals() {
        let s = suggestions(&outcome(StopReason::NoMoreSkeletons, Vec::new()), "learned");
        assert_eq!(s.len(), 1);
        assert!(s[0].contains("no more skeletons") && s[0].contains("learned set's proposals are exhausted"), "{s:?}");
        let s = suggestions(&outcome(StopReason::NoMoreSkeletons, Vec::new()), "handcrafted");
        assert!(s[0].contains("hand-crafted specializers") && s[0].contains("--strategy random"), "{s:?}");
        let s = suggestions(&outcome(StopReason::NoMoreSkeletons, Vec::new()), "random");
        assert!(s[0].contains("--samples-per-step"), "{s:?}");
    }

    #[test]
    fn rule_budgets_and_time_name_their_flags() {
        let s = suggestions(&outcome(StopReason::Timeout, Vec::new()), "random");
        assert!(s[0].contains("--timeout") && s[0].contains("2.0 s") && s[0].contains("motion planning"), "{s:?}");
        assert!(suggestions(&outcome(StopReason::EffortBudget, Vec::new()), "random")[0].contains("raise --max-effort"));
        assert!(suggestions(&outcome(StopReason::MotionBudget, Vec::new()), "random")[0].contains("raise --max-motion-calls"));
        assert!(suggestions(&outcome(StopReason::SkeletonLimit, Vec::new()), "random")[0].contains("limit of 2 skeletons"));
        assert!(suggestions(&outcome(StopReason::SymbolicallyUnsolvable, Vec::new()), "random")[0].contains("unreachable symbolically"));
    }

    #[test]
    fn rule_end_pose_collisions_name_the_body() {
        let mut a = many(6, "moveToPlace", collision("object vase_0"));
        a.extend(many(2, "moveToGrasp", FailureReason::Apply { detail: "IK unreachable".into() }));
        let s = cause_rule(a, "handcrafted");
        assert!(s.starts_with("most failures (6 of 8) are moveToPlace end poses colliding with object vase_0"), "{s}");
        assert!(s.contains("use learned specializers (metatamp meta-train, adapt) or --strategy random"), "{s}");
        // The arm against itself names no body.
        assert!(cause_rule(many(3, "grasp", FailureReason::EndPoseCollision { body_a: "link a".into(), body_b: "link b".into(), q: Vec::new(), bodies: [BodyId::Link(0), BodyId::Link(3)], world: None }), "random").contains("the arm itself"));
    }

    #[test]
    fn rule_ik_unreachable() {
        let s = cause_rule(many(4, "moveToGrasp", FailureReason::Apply { detail: "IK unreachable: no solution [x]".into() }), "random");
        assert!(s.contains("moveToGrasp poses the arm cannot reach") && s.contains("--samples-per-step"), "{s}");
    }

    #[test]
    fn rule_motion_allotment_counts_the_motions() {
        let mut a = many(3, "moveToPlace", motion("infeasible"));
        a.push(attempt(1, 0, "moveToGrasp", motion("infeasible")));
        let s = cause_rule(a, "random");
        assert!(s.contains("ran out of its allotment in 4 of 4 motions") && s.contains("--motion-restarts / --motion-iterations"), "{s}");
    }

    #[test]
    fn rule_motion_timeout_and_other_statuses() {
        assert!(cause_rule(many(2, "moveToPlace", motion("timeout")), "random").contains("stopped by the time limit: raise --timeout"));
        assert!(cause_rule(many(2, "moveToPlace", motion("invalid goal")), "random").contains("another --planner"));
    }

    #[test]
    fn rule_effect_not_achieved() {
        let s = cause_rule(many(5, "moveToPlace", FailureReason::EffectLoss { fluent: "AtPlace(cyl_0, goal)".into(), loss: 0.3 }), "learned");
        assert!(s.contains("moveToPlace steps whose effect AtPlace was not achieved") && s.contains("meta-train"), "{s}");
    }

    #[test]
    fn rule_apply_refused_and_script_errors() {
        assert!(cause_rule(many(2, "place", FailureReason::Apply { detail: "not holding anything".into() }), "random").contains("refused by the script (not holding anything)"));
        assert!(cause_rule(many(2, "place", FailureReason::Script { message: "boom".into() }), "random").contains("fix the domain script"));
    }

    #[test]
    fn rule_a_quick_solve_needs_no_advice_and_shares_are_worded_honestly() {
        assert!(suggestions(&outcome(StopReason::Solved, many(2, "place", collision("object vase_0"))), "random").is_empty());
        let mut a = many(3, "place", collision("object vase_0"));
        a.extend(many(3, "moveToGrasp", motion("timeout")));
        let s = suggestions(&outcome(StopReason::Solved, a), "random");
        assert_eq!(s.len(), 1, "{s:?}");
        assert!(s[0].starts_with("3 of 6 failures, the most frequent kind, are moveToGrasp motions stopped by the time limit"), "{s:?}");
        let s = suggestions(&outcome(StopReason::Solved, many(5, "place", collision("object vase_0"))), "random");
        assert!(s[0].contains("would try fewer") && !s[0].contains("raise"), "solved: nothing to raise: {s:?}");
    }

    /// The lines: skeletons with their sequence, candidates, ✗ and why; the
    /// time split; effect losses with the θ asked for; the cap on skeletons.
    #[test]
    fn explanation_lines_show_skeletons_times_losses_and_suggestions() {
        let mut out = outcome(StopReason::NoMoreSkeletons, vec![attempt(0, 1, "moveToPlace", FailureReason::EffectLoss { fluent: "AtPlace(cyl_0, goal)".into(), loss: 0.0123 })]);
        let trial = |solved| SkeletonTrial { steps: vec!["moveToGrasp(cyl_0)".into(), "moveToPlace(cyl_0, goal)".into(), "place(cyl_0)".into()], candidates: vec![2, 3, 0], failures: vec![1, 3, 0], reached: 1, solved };
        out.skeletons = (0..SHOWN_SKELETONS + 3).map(|_| trial(false)).collect();
        let profile = [0.1, 0.2, 0.3, 0.4, 0.5, 0.0, 0.0];
        let e = explain(&out, "learned", Some(&profile));
        let text = e.lines.join("\n");
        assert!(text.contains("skeleton 1 (4 failure(s), stopped at step 2 of 3): moveToGrasp(cyl_0) ×2 → moveToPlace(cyl_0, goal) ×3 ✗ → … 1 more step(s)"), "{text}");
        assert!(text.contains("at moveToPlace(cyl_0, goal): 1× effect AtPlace not achieved"), "{text}");
        assert!(text.contains("… 3 more skeletons (12 failure(s))"), "{text}");
        assert!(text.contains("time 2.000 s: task planning 0.000 s") && text.contains("motion planner 1.500 s"), "{text}");
        assert!(text.contains("by kind of work (profiler, exclusive): IK 0.300 s, collision checks 0.400 s"), "{text}");
        assert!(text.contains("AtPlace(cyl_0, goal): 1 failure(s), loss min 0.0123") && text.contains("θ = [0.500, 0.100, 0.200, 0.000, 1.571]"), "{text}");
        assert!(text.contains("suggestions:\n  - the task planner has no more skeletons"), "{text}");
        assert_eq!(e.effect_failures[0]["loss"], 0.0123);
        assert_eq!(e.times["motion_planner"], 1.5);
        // A solved skeleton shows all its steps and no ✗.
        out.skeletons = vec![SkeletonTrial { reached: 3, ..trial(true) }];
        let text = explain(&out, "learned", None).lines.join("\n");
        assert!(text.contains("skeleton 1 (solved, 4 failure(s)): moveToGrasp(cyl_0) ×2 → moveToPlace(cyl_0, goal) ×3 → place(cyl_0) ×0"), "{text}");
        assert!(text.lines().filter(|l| l.starts_with("  skeleton ")).all(|l| !l.contains('✗')), "{text}");
        assert!(!text.contains("by kind of work"), "no profiler line without the profiler: {text}");
    }
}
