//! Sampling a domain's predicate losses where plans go (issue 17 item 4):
//! `metatamp check DOMAIN`, `meta-train`'s start-up warning and
//! `tests/loss_gradients.rs` share this machinery.
//!
//! A loss must be ≥ 0, zero exactly when its fluent holds, and have a slope
//! in θ wherever it is positive (docs/domains.md, "Execution semantics"): a
//! positive loss that is flat in θ is a band no learner can descend. For
//! each task, [`check_losses`] draws problems, takes the first plan skeleton
//! and walks it with the operators' first hand-crafted specializer (else
//! their sampler, else a uniform θ). At each step's state it draws θ
//! uniformly in the operator's bounds, runs the operator's `apply` as the
//! search does, and scores each positive effect's loss in the resulting
//! state at that θ (and at the walk's own θ), with the script's
//! `training()` false and true; where the
//! loss is positive it takes central differences in θ. It counts, per
//! predicate, the samples, those with a positive loss, the positive ones
//! with neither a finite difference nor an exact (dual) slope (flat: a
//! warning), those whose finite differences move but whose exact gradient is
//! zero (the slope lost in the script, e.g. through `value()`: a warning),
//! and those with no finite difference but an exact slope (the native
//! IK-based queries' slopes are differences through IK that a difference of
//! the whole loss can miss: counted, not warned). A loss
//! that returns an integer, NaN, ∞ or a negative number is an error
//! (`metatamp_script::eval_loss`), as is any other script error.

use metatamp_script::{DeadlineGuard, ScriptError};
use metatamp_world::SeededRng;
use rand::{RngExt, SeedableRng};
use rhai::{Dynamic, INT};

use crate::domain::{Domain, OperatorDecl};
use crate::script_api::{ScriptRng, StateView, while_training};
use crate::skeleton::{SkeletonGenerator, SkeletonStep};
use crate::step::apply_only;

/// A loss at most this holds (the search's effect tolerance).
pub const HOLDS: f64 = 1e-9;
/// The step of the central differences (m or rad).
pub const FD_STEP: f64 = 1e-5;

/// A θ drawn uniformly in the operator's bounds.
pub fn uniform_theta(op: &OperatorDecl, rng: &mut SeededRng) -> Vec<f64> {
    let (lo, hi) = (&op.params.lower, &op.params.upper);
    (0..lo.len()).map(|k| if hi[k] > lo[k] { rng.random_range(lo[k]..hi[k]) } else { lo[k] }).collect()
}

/// The central difference `(f(θ + h eₖ) − f(θ − h eₖ)) / 2h`.
pub fn central_difference<E>(f: &mut dyn FnMut(&[f64]) -> Result<f64, E>, theta: &[f64], k: usize, h: f64) -> Result<f64, E> {
    let (mut a, mut b) = (theta.to_vec(), theta.to_vec());
    a[k] += h;
    b[k] -= h;
    Ok((f(&a)? - f(&b)?) / (2.0 * h))
}

/// What was seen of one predicate's loss.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PredicateTally {
    pub predicate: String,
    pub loss_fn: String,
    /// Loss evaluations (effects of applied steps, `training()` false and true).
    pub samples: usize,
    /// Of those, the loss was above [`HOLDS`].
    pub positive: usize,
    /// Of the positive ones, every central difference in θ was zero and so
    /// was the exact gradient: a flat band.
    pub flat: usize,
    /// Of the positive ones, the central differences were zero but the exact
    /// gradient was not (a native query's slope through IK; not a warning).
    pub fd_only: usize,
    /// Of the positive ones, finite differences move but the exact gradient is zero.
    pub slope_lost: usize,
    /// The first flat sample and the first slope-lost one: where, for the warnings.
    pub flat_example: Option<String>,
    pub lost_example: Option<String>,
}

/// The result of [`check_losses`].
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LossReport {
    /// One row per predicate with a loss, in declaration order.
    pub predicates: Vec<PredicateTally>,
    pub problems: usize,
    /// Sampled θ whose `apply` ran, and those IK refused.
    pub applied: usize,
    pub refused: usize,
    /// Tasks with no plan skeleton at this object count (nothing sampled).
    pub no_skeleton: Vec<String>,
}

impl LossReport {
    /// One line per predicate whose loss was positive with no slope.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let at = |e: &Option<String>| e.as_deref().map_or(String::new(), |e| format!("; first at {e}"));
        for t in &self.predicates {
            if t.flat > 0 {
                let at = at(&t.flat_example);
                out.push(format!(
                    "predicate `{}`: its loss `{}` is positive with a zero gradient in θ on {} of {} positive samples{at} (a flat band: learners get no slope there; add a term with a slope, see docs/domains.md)",
                    t.predicate, t.loss_fn, t.flat, t.positive
                ));
            }
            if t.slope_lost > 0 {
                let at = at(&t.lost_example);
                out.push(format!(
                    "predicate `{}`: its loss `{}` changes with θ but returns a zero gradient on {} of {} positive samples{at} (the slope is lost in the script: `value()` or plain numbers where θ's duals should flow)",
                    t.predicate, t.loss_fn, t.slope_lost, t.positive
                ));
            }
        }
        out
    }

    /// The report as a text table.
    pub fn table(&self) -> String {
        let pct = |a: usize, b: usize| if b == 0 { "-".to_string() } else { format!("{:.0} %", 100.0 * a as f64 / b as f64) };
        let w = self.predicates.iter().map(|t| t.predicate.len()).max().unwrap_or(9).max(9);
        let mut s = format!("{:<w$}  {:<20}  {:>7}  {:>7}  {:>10}  {:>10}  {:>10}\n", "predicate", "loss", "samples", "loss>0", "flat", "∇ lost", "fd 0 only");
        for t in &self.predicates {
            s.push_str(&format!(
                "{:<w$}  {:<20}  {:>7}  {:>7}  {:>10}  {:>10}  {:>10}\n",
                t.predicate,
                t.loss_fn,
                t.samples,
                pct(t.positive, t.samples),
                pct(t.flat, t.positive),
                pct(t.slope_lost, t.positive),
                pct(t.fd_only, t.positive)
            ));
        }
        s.push_str("(loss>0: of the samples; flat: of those, no finite difference and no exact slope in θ; ∇ lost: finite differences move, exact gradient zero; fd 0 only: no finite difference, exact slope nonzero, e.g. a native query's slope through IK)\n");
        s
    }
}

/// What to sample.
#[derive(Debug, Clone)]
pub struct LossCheckConfig {
    /// Objects per problem.
    pub objects: usize,
    /// Uniform θ drawn at each step of each problem's walk.
    pub samples: usize,
    /// Problems per task.
    pub problems: usize,
    pub seed: u64,
    /// The tasks to draw problems of (empty: every task of the domain).
    pub tasks: Vec<String>,
}

impl Default for LossCheckConfig {
    fn default() -> Self {
        Self { objects: 2, samples: 16, problems: 1, seed: 0, tasks: Vec::new() }
    }
}

/// Scores the positive effects of step `st` at θ in `post` (the state its
/// `apply` produced) into `report`, with `training()` false and true.
fn score_effects(domain: &Domain, report: &mut LossReport, st: &SkeletonStep, post: &StateView, th: &[f64], here: &dyn Fn(&[f64]) -> String) -> Result<(), ScriptError> {
    for fluent in &st.add {
        let Some(r) = report.predicates.iter().position(|t| t.predicate == fluent.predicate) else { continue };
        for training in [false, true] {
            let run = |f: &mut dyn FnMut() -> Result<Option<(f64, Vec<f64>)>, ScriptError>| if training { while_training(f) } else { f() };
            let at = |t: &[f64]| run(&mut || domain.effect_loss_grad(&fluent.predicate, &fluent.args, post, t));
            let Some((v, g)) = at(th)? else { continue };
            let tally = &mut report.predicates[r];
            tally.samples += 1;
            if v <= HOLDS {
                continue;
            }
            tally.positive += 1;
            let mut value = |t: &[f64]| at(t).map(|x| x.map_or(0.0, |(v, _)| v));
            let mut moves = false;
            for k in 0..th.len() {
                if central_difference(&mut value, th, k, FD_STEP)?.abs() > 1e-12 * v.max(1.0) {
                    moves = true;
                    break;
                }
            }
            let exact_zero = g.iter().all(|x| *x == 0.0);
            let tally = &mut report.predicates[r];
            let mut unquoted = None;
            let (count, example) = match (moves, exact_zero) {
                (false, true) => (&mut tally.flat, &mut tally.flat_example),
                (true, true) => (&mut tally.slope_lost, &mut tally.lost_example),
                // The native IK-based terms' slopes are differences through
                // IK, which a difference of the whole loss can miss: the
                // learners still get the exact slope. Counted, not warned.
                (false, false) => (&mut tally.fd_only, &mut unquoted),
                (true, false) => continue,
            };
            *count += 1;
            example.get_or_insert_with(|| format!("{}, loss {v:.4} (training() {training})", here(th)));
        }
    }
    Ok(())
}

/// Samples the domain's predicate losses (module docs).
pub fn check_losses(domain: &Domain, cfg: &LossCheckConfig) -> Result<LossReport, ScriptError> {
    let mut report = LossReport::default();
    report.predicates = domain
        .predicates
        .iter()
        .filter_map(|p| Some(PredicateTally { predicate: p.name.clone(), loss_fn: p.loss_fn.clone()?, ..PredicateTally::default() }))
        .collect();
    let tasks: Vec<String> = if cfg.tasks.is_empty() { domain.tasks.iter().map(|t| t.name.clone()).collect() } else { cfg.tasks.clone() };
    let mut rng = SeededRng::seed_from_u64(cfg.seed ^ 0xc4ec_1055);
    for task in &tasks {
        for i in 0..cfg.problems {
            let seed = cfg.seed.wrapping_mul(1_000_003).wrapping_add(i as u64);
            let _setup = DeadlineGuard::setup();
            let p = crate::problem::generate(domain, task, cfg.objects, seed)?;
            let Some(sk) = SkeletonGenerator::new(domain, &p)?.next_skeleton()? else {
                report.no_skeleton.push(task.clone());
                continue;
            };
            report.problems += 1;
            let script_rng = ScriptRng::new(seed);
            let mut view = p.view();
            for (j, st) in sk.steps.iter().enumerate() {
                let op = &domain.operators[st.operator];
                let here = |th: &[f64]| format!("task {task} (seed {seed}), step {} {}({}), θ = {th:.3?}", j + 1, op.name, st.args.join(", "));
                for _ in 0..cfg.samples {
                    let th = uniform_theta(op, &mut rng);
                    let _guard = DeadlineGuard::setup();
                    let Ok(post) = apply_only(domain, st.operator, &view, &st.args, &th, 2, rng.random())? else {
                        report.refused += 1;
                        continue;
                    };
                    report.applied += 1;
                    score_effects(domain, &mut report, st, &post, &th, &here)?;
                }
                // Walk on (scored too): the first hand-crafted specializer,
                // else the sampler, else a uniform θ.
                let _guard = DeadlineGuard::setup();
                let th = if let Some(f) = op.specializers.first() {
                    domain.theta_fn(st.operator, f, &view, &st.args, Dynamic::from(j as INT))?
                } else if let Some(f) = &op.sampler {
                    domain.theta_fn(st.operator, f, &view, &st.args, Dynamic::from(script_rng.clone()))?
                } else {
                    uniform_theta(op, &mut rng)
                };
                let Ok(post) = apply_only(domain, st.operator, &view, &st.args, &th, 20, rng.random())? else { break };
                score_effects(domain, &mut report, st, &post, &th, &here)?;
                view = post;
            }
        }
    }
    Ok(report)
}
