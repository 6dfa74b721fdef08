//! `PlanT(A, I, G, Σ(W), t, n_plans)`: the annealed approximation of `Plan`
//! that AD-Learn and MetaLearn optimise through.
//!
//! How plans over `A(Σ(W))` are drawn (the paper leaves it open): skeletons
//! come from the FF plan generator in the loop of Srivastava et al., as in
//! the search: when a plan's end configuration collides with another object
//! still on the start table, `Obstructs(blocker, target)` is added to the
//! initial state (unless it closes a cycle) and the generator's next skeleton
//! joins the pool. Plan `i` uses one of the `n_skeletons` most recent
//! skeletons (round robin, newest first) with, at every step, one of the
//! operator's *active* networks drawn uniformly with the seeded RNG (of the
//! step's route group when the operator has a `learned.route`). Each is
//! executed ([`execute_assignment`]: IK, end pose, one motion-planner call per
//! motion, with the cheaper allotment in `PlanTConfig::exec`); the
//! motion-feasible ones (every step executed) get `score = −L_τ`, and one is
//! sampled with probability `∝ exp(score / T(t))`, `T(t) = T0 / (1 + t/τ)`
//! (`t = None` is the paper's `t = ∞`: `T = 0`, the least loss).
//!
//! "If no scores were computed, randomly initialize more specializers;
//! repeat": up to `max_reinit_rounds` times, the network that most often sat
//! at the failing step is re-initialised — only if it has never taken an
//! optimiser step (trained networks are kept) — and the `n_plans` are drawn
//! again. If still none is feasible, the plan whose executed prefix is
//! longest (then least loss) is returned, marked incomplete: its prefix's
//! `L_τ` still carries gradient (e.g. an illegal grasp pose is penalised by
//! `AtGrasp`'s loss before the grasp itself fails). `PlanTConfig::partial_plans`
//! false returns nothing instead (the paper's PlanT returns only scored plans).
//!
//! Failure lessons (an extension; `PlanTConfig::failure_weight`, 0 = the
//! paper): the paper scores only motion-feasible plans, so when some drawn
//! plan is feasible, a network whose θ put the arm into a neighbour on
//! another plan is told nothing — and on a crowded table that is most of
//! what goes wrong. With `failure_weight = w > 0`, the failing step of every
//! infeasible plan drawn in the round that returned a feasible one adds
//! `w · ∂L/∂y` of its own effects' losses (evaluated, as for a partial plan,
//! in the state its `apply` produced, where e.g. `AtGrasp`'s clearance term
//! measures the collision) to the returned plan's gradient. The returned
//! plan and its score are unchanged; only the gradient grows.

use std::collections::BTreeMap;

use rand::RngExt;

use metatamp_plugin_api::MotionPlanner;
use metatamp_world::SeededRng;

use super::specializers::SpecializerSet;
use super::trajectory::{PlanTrace, StepGrad, TrajectoryLoss, execute_assignment, execute_drawn, execute_per_step, step_loss, trajectory_loss};
use super::LearnError;
use crate::domain::Domain;
use crate::problem::Problem;
use crate::search::SearchConfig;
use crate::skeleton::SkeletonGenerator;
use crate::step::{Obstructions, StepExecutor, StepMemo};

#[derive(Debug, Clone)]
pub struct PlanTConfig {
    pub n_plans: usize,
    /// Skeletons taken from the FF generator.
    pub n_skeletons: usize,
    /// Initial temperature T0 (loss units).
    pub t0: f64,
    /// Iterations for the temperature to halve (τ).
    pub tau: f64,
    pub max_reinit_rounds: usize,
    /// With no feasible plan, return the longest executed prefix (true, the
    /// default) or nothing (false, the paper). A departure: the paper-form
    /// networks start at random, and at 3 objects almost none of their
    /// 12-step plans is motion-feasible, so the paper's PlanT returns nothing
    /// to learn from (docs/results.md, "Measurements moved out of doc
    /// comments", and the `--partial-plans false` ablation). The prefix's
    /// failing step is kept with the state its `apply` produced, so its
    /// effects' losses (e.g. the arm's clearance at a colliding end pose)
    /// carry the gradient. `--partial-plans false` is the paper's PlanT
    /// (its ablation row in docs/results.md).
    pub partial_plans: bool,
    /// Weight of the failure lessons (module docs); 0 gives the paper's PlanT.
    pub failure_weight: f64,
    /// Choose each step's network by its own effects' loss
    /// ([`execute_per_step`]: every active network proposes, the proposals'
    /// losses decide by the same Boltzmann rule) instead of drawing a whole
    /// assignment uniformly (false, the default). One such plan per round
    /// and skeleton in the pool replaces the `n_plans` uniform draws.
    pub per_step: bool,
    /// Execution limits: `timeout` per plan, motion allotment, IK restarts.
    pub exec: SearchConfig,
}

impl Default for PlanTConfig {
    fn default() -> Self {
        Self {
            n_plans: 4,
            n_skeletons: 2,
            t0: 1.0,
            tau: 100.0,
            max_reinit_rounds: 2,
            partial_plans: true,
            failure_weight: 0.0,
            per_step: false,
            exec: SearchConfig { timeout: std::time::Duration::from_secs(5), motion_restarts: 1, motion_iterations: 1000, ik: crate::search::IkOptionsConfig { max_restarts: 10, avoid_self_collision: true }, ..SearchConfig::default() },
        }
    }
}

/// `T(t) = T0 / (1 + t/τ)`; `None` (t = ∞) gives 0.
pub fn temperature(cfg: &PlanTConfig, t: Option<u64>) -> f64 {
    match t {
        Some(t) => cfg.t0 / (1.0 + t as f64 / cfg.tau.max(1e-9)),
        None => 0.0,
    }
}

/// The plan `PlanT` returned.
pub struct SampledPlan {
    pub trace: PlanTrace,
    pub loss: TrajectoryLoss,
    /// Every step executed (motion-feasible).
    pub complete: bool,
    /// Feasible plans that were scored.
    pub scored: usize,
    /// Networks re-initialised in this call.
    pub reinitialized: usize,
    /// Failing steps of infeasible plans whose gradient was added
    /// (`PlanTConfig::failure_weight`).
    pub lessons: usize,
}

/// Samples index `i` with probability `∝ exp(score_i / T)` (`T = 0`: argmax,
/// first on ties).
pub fn boltzmann(scores: &[f64], temperature: f64, rng: &mut SeededRng) -> usize {
    let best = scores.iter().enumerate().fold(0, |b, (i, s)| if *s > scores[b] { i } else { b });
    if temperature <= 0.0 || scores.len() < 2 {
        return best;
    }
    let w: Vec<f64> = scores.iter().map(|s| ((s - scores[best]) / temperature).exp()).collect();
    let total: f64 = w.iter().sum();
    let mut u = rng.random::<f64>() * total;
    for (i, wi) in w.iter().enumerate() {
        if u < *wi {
            return i;
        }
        u -= wi;
    }
    best
}

/// `PlanT`; `None` when the problem has no skeleton or no step of any drawn
/// plan could be executed.
pub fn plan_t(
    domain: &Domain,
    problem: &Problem,
    set: &mut SpecializerSet,
    t: Option<u64>,
    cfg: &PlanTConfig,
    planner: &mut dyn MotionPlanner,
    rng: &mut SeededRng,
) -> Result<Option<SampledPlan>, LearnError> {
    let mut generator = SkeletonGenerator::new(domain, problem)?;
    if generator.unachievable_goal().is_some() {
        return Ok(None);
    }
    let mut skeletons = Vec::new();
    match generator.next_skeleton()? {
        Some(s) => skeletons.push(s),
        None => return Ok(None),
    }
    let mut obstructions = Obstructions::default();
    planner.set_seed(rng.random::<u64>());
    let ik_seed = rng.random::<u64>();
    // The draws start from the same state and often share their first
    // steps: each state's features are computed once (`StepMemo::remember`;
    // in `Score` mode the memo keeps no step outcomes and seeds nothing).
    let memo = StepMemo::caching();
    let mut exec = StepExecutor::new(domain, problem, &cfg.exec, ik_seed, std::time::Instant::now())?;
    exec.memo = Some(&memo);
    let mut reinitialized = 0;
    let mut partial: Vec<PlanTrace> = Vec::new();
    for round in 0..=cfg.max_reinit_rounds {
        let mut feasible: Vec<(PlanTrace, TrajectoryLoss)> = Vec::new();
        let mut lessons: Vec<StepGrad> = Vec::new();
        let mut blame: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        let draws = if cfg.per_step { skeletons.len().min(cfg.n_skeletons.max(1)) } else { cfg.n_plans.max(1) };
        for i in 0..draws {
            let pool = skeletons.len().min(cfg.n_skeletons.max(1));
            let sk = skeletons[skeletons.len() - 1 - i % pool].clone();
            let sk = &sk;
            let trace = if cfg.per_step {
                execute_per_step(&mut exec, set, sk, temperature(cfg, t), rng, planner)?
            } else if set.routed() {
                execute_drawn(&mut exec, set, sk, rng, planner)?
            } else {
                let assignment: Vec<usize> = sk
                    .steps
                    .iter()
                    .map(|st| {
                        let act = set.active_indices(st.operator);
                        act[rng.random_range(0..act.len())]
                    })
                    .collect();
                execute_assignment(&mut exec, set, sk, &assignment, planner)?
            };
            let assignment: Vec<usize> = trace.steps.iter().map(|s| s.net).collect();
            if trace.complete() {
                let loss = trajectory_loss(domain, set, &trace)?;
                feasible.push((trace, loss));
            } else {
                if let Some((j, _)) = &trace.failure {
                    *blame.entry((sk.steps[*j].operator, assignment[*j])).or_default() += 1;
                    if let Some(last) = trace.steps.last().filter(|l| cfg.failure_weight > 0.0 && l.step == *j) {
                        let (_, mut g) = step_loss(domain, set, last)?;
                        if g.grad_y.iter().any(|v| *v != 0.0) {
                            g.grad_y.iter_mut().for_each(|v| *v *= cfg.failure_weight);
                            lessons.push(g);
                        }
                    }
                }
                if let Some((b, target)) = trace.obstruction.as_ref()
                    && let Some(atom) = obstructions.add(domain, &problem.scene.objects[*b].name, target)
                {
                    generator.add_init_facts(&[atom])?;
                    if let Some(s) = generator.next_skeleton()? {
                        skeletons.push(s);
                    }
                }
                partial.push(trace);
            }
        }
        if !feasible.is_empty() {
            let scores: Vec<f64> = feasible.iter().map(|(_, l)| -l.value).collect();
            let k = boltzmann(&scores, temperature(cfg, t), rng);
            let scored = feasible.len();
            let (trace, mut loss) = feasible.swap_remove(k);
            let lessons_added = lessons.len();
            loss.grads.append(&mut lessons);
            return Ok(Some(SampledPlan { trace, loss, complete: true, scored, reinitialized, lessons: lessons_added }));
        }
        if round == cfg.max_reinit_rounds {
            break;
        }
        // Re-initialise the most-blamed network that has never been trained.
        let mut ranked: Vec<((usize, usize), usize)> = blame.into_iter().collect();
        ranked.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut done = false;
        for ((a, i), _) in ranked {
            if !set.ever_trained(a, i)? {
                set.reinitialize(a, i)?;
                reinitialized += 1;
                done = true;
                break;
            }
        }
        if !done {
            break;
        }
        // Earlier prefixes were executed with the old network.
        partial.clear();
    }
    // No feasible plan: the longest executed prefix, then the least loss.
    if !cfg.partial_plans {
        return Ok(None);
    }
    // Losses only for the longest prefixes: a shorter one is never chosen.
    let longest = partial.iter().map(|t| t.steps.len()).max().unwrap_or(0);
    let mut best: Option<(PlanTrace, TrajectoryLoss)> = None;
    for trace in partial {
        if trace.steps.is_empty() || trace.steps.len() < longest {
            continue;
        }
        let loss = trajectory_loss(domain, set, &trace)?;
        if best.as_ref().is_none_or(|(_, bl)| loss.value < bl.value) {
            best = Some((trace, loss));
        }
    }
    Ok(best.map(|(trace, loss)| SampledPlan { trace, loss, complete: false, scored: 0, reinitialized, lessons: 0 }))
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    /// The stated schedule: T(t) = T0 / (1 + t/τ), halving at t = τ, and
    /// T = 0 (argmax) at the paper's t = ∞.
    #[test]
    fn temperature_follows_the_stated_schedule() {
        let cfg = PlanTConfig { t0: 2.0, tau: 100.0, ..PlanTConfig::default() };
        assert_eq!(temperature(&cfg, Some(0)), 2.0);
        assert_eq!(temperature(&cfg, Some(100)), 1.0);
        assert_eq!(temperature(&cfg, Some(300)), 0.5);
        assert_eq!(temperature(&cfg, None), 0.0);
        let mut last = f64::INFINITY;
        for t in (0..5000).step_by(250) {
            let v = temperature(&cfg, Some(t));
            assert!(v < last && v > 0.0);
            last = v;
        }
    }

    /// At T = 0 the least loss is drawn; at a high temperature every plan is
    /// drawn about equally often; at T ≈ the score gap, in between.
    #[test]
    fn boltzmann_sampling_matches_the_temperature() {
        let scores = [-3.0, -1.0, -2.0];
        let mut rng = SeededRng::seed_from_u64(7);
        assert!((0..50).all(|_| boltzmann(&scores, 0.0, &mut rng) == 1));
        let count = |t: f64, rng: &mut SeededRng| {
            let mut c = [0usize; 3];
            for _ in 0..6000 {
                c[boltzmann(&scores, t, rng)] += 1;
            }
            c
        };
        let hot = count(1e6, &mut rng);
        assert!(hot.iter().all(|&n| (1700..2300).contains(&n)), "{hot:?}");
        let warm = count(1.0, &mut rng);
        // p ∝ e^-2, e^0, e^-1 = 0.090, 0.665, 0.245
        let expect = [0.090, 0.665, 0.245];
        for (n, p) in warm.iter().zip(expect) {
            assert!((*n as f64 / 6000.0 - p).abs() < 0.03, "{warm:?}");
        }
    }
}
