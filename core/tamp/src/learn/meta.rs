//! `MetaLearn(A, D_1, ..., D_m, Σ(W))`, first-order and MAML-like:
//!
//! ```text
//! while not done:
//!     j ← sample(1..m)
//!     W_j ← Learn(A, D_j^train, Σ(W))        AD: a few AD-Learn iterations on a copy
//!                                             SS: subset selection, weights unchanged
//!     W ← W − β ∇_{W_j} L_{τ, D_j^test}(Σ(W_j))
//! ```
//!
//! The outer gradient is the paper's estimator: the sum over `n_gradEst`
//! test problems of `∇_{W_j} L_τ(W_j; I, G, PlanT(.., Σ(W_j), ∞, ..))`, taken at
//! `W_j` (the Hessian term dropped) and applied to `W` with Adam (β = the outer
//! Adam's learning rate): the gradient is accumulated in `W_j`'s backend, the
//! touched networks' parameters and outer optimiser state are replaced by
//! `W`'s, the backend steps them, and they are copied back into `W`. Only the
//! networks the test plans used are stepped; with SS those are exactly the
//! chosen subset's. Each inner `Learn` continues `W`'s own Adam state, as deployment
//! does ([`KEEP_OPTIMIZER`]; `MetaConfig::inner_keep_optimizer` off gives fresh moments).
//! PlanT for the gradient never re-initialises networks (that would change
//! `W_j` under the estimate).
//!
//! `Learn` is a learner plugin ([`LearnRule`]: `plugins/learner-ad`,
//! `plugins/learner-ss`) running on [`CoreServices`] over `W_j`; MetaLearn
//! itself (the task draw, the copy, the outer step) stays here.
//!
//! Iteration `i`'s randomness comes from `mix_seed(seed, i, ·)`, so a run
//! resumed from a checkpoint at iteration `i` continues exactly as the
//! uninterrupted one.

use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use metatamp_plugin_api::MotionPlanner;
use metatamp_plugin_api::learner::{LearnRequest, LearnRule, LearnStats};
use metatamp_plugin_api::specializer::AdamConfig;
use metatamp_world::SeededRng;

use super::ad::{AdConfig, TaskData};
use super::plan_t::{PlanTConfig, plan_t};
use super::services::CoreServices;
use super::specializers::SpecializerSet;
use super::subset::SubsetConfig;
use super::trajectory::accumulate_gradient;
use super::{LearnError, mix_seed};
use crate::domain::{Domain, TaskRole};

/// The single-task learner `Learn`, by name: what `--learner` and checkpoints
/// record. The rule itself is a [`LearnRule`], the learner plugin of this
/// name (`ad` and `ss` ship with metatamp, `greedy_ss` is a third written only
/// against the plugin API; anyone may add another). The core never branches
/// on it: every rule gets the same services and the same [`LearnRequest`].
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Learner(String);

impl Learner {
    /// Alternating descent (`plugins/learner-ad`).
    pub fn ad() -> Self {
        Self("ad".into())
    }
    /// Subset selection (`plugins/learner-ss`).
    pub fn ss() -> Self {
        Self("ss".into())
    }
    pub fn name(&self) -> &str {
        &self.0
    }
    /// A learner plugin's name: lowercase ASCII letters, digits and `_`,
    /// starting with a letter (it becomes part of a library file name).
    pub fn parse(s: &str) -> Result<Self, String> {
        let b = s.as_bytes();
        let ok = b.first().is_some_and(u8::is_ascii_lowercase) && b.len() <= 64 && b.iter().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'_');
        if ok {
            Ok(Self(s.to_string()))
        } else {
            Err(format!("learner name `{s}`: expected lowercase letters, digits and `_`, starting with a letter (e.g. `ad`, `ss`: the name a learner plugin declares)"))
        }
    }
}

impl TryFrom<String> for Learner {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        Self::parse(&s)
    }
}

impl From<Learner> for String {
    fn from(l: Learner) -> String {
        l.0
    }
}

impl std::fmt::Display for Learner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// `rule` must be the learner `cfg` names (checkpoints record the name).
fn check_rule(expected: &Learner, rule: &dyn LearnRule) -> Result<(), LearnError> {
    if rule.name() == expected.name() {
        Ok(())
    } else {
        Err(LearnError::Setup(format!("the configuration asks for learner `{}` but was given learner `{}`; open the `{}` learner plugin", expected.name(), rule.name(), expected.name())))
    }
}

/// AD-Learn iterations of each inner `Learn` by default.
pub const DEFAULT_INNER_ITERS: usize = 3;
/// Test problems per outer gradient estimate (`n_gradEst`) by default.
pub const DEFAULT_N_GRAD_EST: usize = 2;

#[derive(Debug, Clone)]
pub struct MetaConfig {
    pub learner: Learner,
    pub train_tasks: Vec<String>,
    pub n_objects: usize,
    pub seed: u64,
    /// AD-Learn iterations of the inner `Learn` (AD).
    pub inner_iters: usize,
    /// Training problems per SS evaluation batch (SS).
    pub ss_batch: usize,
    /// Test problems per outer gradient estimate (`n_gradEst`).
    pub n_grad_est: usize,
    pub ad: AdConfig,
    pub subset: SubsetConfig,
    /// The outer step (β).
    pub outer_adam: AdamConfig,
    /// The inner `Learn` continues `W`'s Adam state on `W_j` (true) instead
    /// of fresh moments (default [`KEEP_OPTIMIZER`], which says why).
    pub inner_keep_optimizer: bool,
}

impl MetaConfig {
    pub fn new(domain: &Domain, learner: Learner, n_objects: usize, seed: u64) -> Self {
        Self {
            learner,
            train_tasks: domain.tasks_of(TaskRole::Train).map(|t| t.name.clone()).collect(),
            n_objects,
            seed,
            inner_iters: DEFAULT_INNER_ITERS,
            ss_batch: super::ad::DEFAULT_SS_BATCH,
            n_grad_est: DEFAULT_N_GRAD_EST,
            ad: AdConfig::default(),
            subset: SubsetConfig::default(),
            outer_adam: AdamConfig::default(),
            inner_keep_optimizer: KEEP_OPTIMIZER,
        }
    }
}

/// The meta-learner's state: `W` and the iteration counter.
pub struct MetaState {
    pub set: SpecializerSet,
    pub iteration: u64,
}

/// What one MetaLearn iteration did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MetaIterStats {
    pub iteration: u64,
    pub task: String,
    /// Mean L_τ of the test plans at W_j.
    pub test_loss: f64,
    /// Test plans that were motion-feasible.
    pub test_feasible: usize,
    /// Test plans whose L_τ had a nonzero gradient (something to learn).
    pub test_with_gradient: usize,
    pub test_plans: usize,
    /// Networks the outer step moved.
    pub stepped: usize,
    /// SS: L_S of the chosen subset on the train batch.
    pub subset_loss: Option<f64>,
    /// SS: combinations tied at that least L_S (1: unique).
    pub subset_ties: Option<u64>,
    /// SS: combinations whose evaluation stopped early (branch and bound).
    pub subset_pruned: Option<u64>,
    /// AD: mean inner L_τ.
    pub inner_loss: Option<f64>,
    /// Networks the inner `Learn` re-initialised (replayed on `W`).
    pub reinitialized: usize,
}

/// One iteration of MetaLearn with `learner` (the rule `cfg.learner` names)
/// as `Learn`.
pub fn meta_learn_iteration(domain: &Domain, cfg: &MetaConfig, state: &mut MetaState, learner: &mut dyn LearnRule, planner: &mut dyn MotionPlanner) -> Result<MetaIterStats, LearnError> {
    if cfg.train_tasks.is_empty() {
        return Err(LearnError::Setup(format!("domain `{}` declares no training tasks", domain.name)));
    }
    check_rule(&cfg.learner, learner)?;
    let it = state.iteration;
    let mut rng = SeededRng::seed_from_u64(mix_seed(cfg.seed, it, 1));
    let task = cfg.train_tasks[rng.random_range(0..cfg.train_tasks.len())].clone();
    let mut wj = state.set.try_clone()?;
    wj.activate_all();
    if !cfg.inner_keep_optimizer {
        wj.reset_optimizer()?;
    }
    let mut stats = MetaIterStats { iteration: it, task: task.clone(), ..MetaIterStats::default() };
    let request = LearnRequest { iterations: cfg.inner_iters as u64, clock: it * cfg.inner_iters as u64, problems: cfg.ss_batch.max(1) as u64, subset_size: cfg.subset.k.max(1) as u64 };
    let inner = CoreServices::new(domain, std::slice::from_ref(&task), &mut wj, &cfg.ad, &cfg.subset, planner, &mut rng).run(learner, &request)?;
    stats.inner_loss = (inner.iterations > 0).then_some(inner.mean_loss);
    stats.subset_loss = (inner.combinations > 0).then_some(inner.subset_loss);
    stats.subset_ties = (inner.combinations > 0).then_some(inner.ties);
    stats.subset_pruned = (inner.combinations > 0).then_some(inner.pruned);
    // Networks the inner PlanT re-drew on W_j are re-drawn on W (same seeds).
    stats.reinitialized = state.set.replay_reinitializations(&wj)?;
    // ∇_{W_j} L_{τ, D_j^test}(Σ(W_j)) by n_gradEst PlanT(.., ∞, ..) plans.
    let test = TaskData::test(&task, cfg.n_objects);
    let pt = PlanTConfig { max_reinit_rounds: 0, ..cfg.ad.plan_t.clone() };
    wj.backend_mut().zero_grad();
    let mut touched: Vec<(usize, usize)> = Vec::new();
    let mut total = 0.0;
    for _ in 0..cfg.n_grad_est.max(1) {
        let problem = test.sample(domain, &mut rng)?;
        let mut prng = SeededRng::seed_from_u64(rng.random::<u64>());
        let Some(pi) = plan_t(domain, &problem, &mut wj, None, &pt, planner, &mut prng)? else { continue };
        stats.test_plans += 1;
        stats.test_feasible += usize::from(pi.complete);
        stats.test_with_gradient += usize::from(pi.loss.grads.iter().any(|g| g.grad_y.iter().any(|v| *v != 0.0)));
        total += pi.loss.value;
        for n in accumulate_gradient(&mut wj, &pi.loss.grads, 1.0 / cfg.n_grad_est.max(1) as f64)? {
            if !touched.contains(&n) {
                touched.push(n);
            }
        }
    }
    stats.test_loss = if stats.test_plans > 0 { total / stats.test_plans as f64 } else { f64::NAN };
    touched.sort();
    if !touched.is_empty() {
        let mut ids = Vec::with_capacity(touched.len());
        for &(a, i) in &touched {
            wj.set_params(a, i, &state.set.params(a, i)?)?;
            wj.set_optimizer_state(a, i, &state.set.optimizer_state(a, i)?)?;
            ids.push(wj.net_id(a, i));
        }
        let name = wj.backend_name.clone();
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Network);
        wj.backend_mut().step(&ids, &cfg.outer_adam).map_err(|source| LearnError::Backend { backend: name, context: "outer (meta) Adam step".into(), source })?;
        for &(a, i) in &touched {
            let p = wj.params(a, i)?;
            // A NaN or an overflow would spread through every later step and
            // checkpoint: stop here, naming where it appeared.
            // Checkpoints refuse weights beyond `MAX_ABS_WEIGHT`, so training
            // never writes them.
            if let Some(k) = p.iter().position(|w| !(w.abs() <= super::checkpoint::MAX_ABS_WEIGHT)) {
                return Err(LearnError::Setup(format!(
                    "MetaLearn iteration {it}: the outer Adam step left parameter {k} of network {}[{i}] at {:e} (task {task}), beyond ±{:e}: training diverged; lower the learning rate (--lr) or check the domain's losses for NaN",
                    domain.operators[a].name,
                    p[k],
                    super::checkpoint::MAX_ABS_WEIGHT
                )));
            }
            state.set.set_params(a, i, &p)?;
            state.set.set_optimizer_state(a, i, &wj.optimizer_state(a, i)?)?;
        }
    }
    stats.stepped = touched.len();
    state.iteration += 1;
    Ok(stats)
}

/// The step samples per network in one "batch of training data" at
/// deployment: the paper's batch size (32). The paper deploys AD on 10 such
/// batches; with this project's Adam batch of 1 sample
/// (`ad::DEFAULT_BATCH`) that is 320 Adam steps per network, the same data
/// (docs/results.md, "Deployment").
pub const BATCH_SAMPLES: usize = 32;

/// Whether deployment (AD) and MetaLearn's inner `Learn` continue `W`'s own
/// Adam state, the outer optimizer's moments and step count, instead of
/// fresh moments: one treatment in both. The outer moments are estimates of
/// the scale of L_τ's gradients at `W` (first-order MetaLearn steps `W` by
/// the test-loss gradient at `W_j`), so deployment's steps are scaled by what
/// meta-training saw. Fresh moments make Adam's first steps about `lr` per
/// weight whatever the gradient's size, and 320 such steps per network (10
/// batches of [`BATCH_SAMPLES`]) undid much of what meta-training learned:
/// chosen on tuning problems (seed 100), docs/results.md, "Deployment".
/// The inner loop followed, on the same tuning problems (seeds 0 and 1:
/// 52.7 → 78.7 % and 38.7 → 78.0 %). `adapt --reset-optimizer` and
/// `meta-train --inner-keep-optimizer false` are the ablations.
pub const KEEP_OPTIMIZER: bool = true;

/// Deployment: how the final task's specializers are learned from `W`.
#[derive(Debug, Clone)]
pub struct AdaptConfig {
    pub learner: Learner,
    /// AD: batches of the final task's training data (the paper: 10): enough
    /// AD-Learn iterations that every network sees about `batches ·
    /// batch_samples` step samples (with Adam batches of `ad.batch`, that is
    /// `batches · batch_samples / ad.batch` Adam steps).
    pub batches: usize,
    /// Step samples per network in one batch of training data (default
    /// [`BATCH_SAMPLES`], the paper's batch size).
    pub batch_samples: usize,
    /// SS: problems in the one batch (the paper: one batch).
    pub ss_batch: usize,
    pub ad: AdConfig,
    pub subset: SubsetConfig,
    pub seed: u64,
    /// AD: continue from the Adam moments meta-training left (`W`'s outer
    /// Adam) instead of fresh ones (default [`KEEP_OPTIMIZER`]).
    pub keep_optimizer: bool,
}

/// What `adapt` did.
#[derive(Debug, Clone)]
pub struct AdaptReport {
    pub learner: Learner,
    pub stats: LearnStats,
    /// The active networks afterwards (SS: the chosen subset).
    pub masks: Vec<Vec<bool>>,
}

/// `Learn(A, D_final^train, Σ(W))` in place on `set`, with `learner` (the
/// rule `cfg.learner` names).
pub fn adapt(domain: &Domain, task: &str, set: &mut SpecializerSet, cfg: &AdaptConfig, learner: &mut dyn LearnRule, planner: &mut dyn MotionPlanner) -> Result<AdaptReport, LearnError> {
    check_rule(&cfg.learner, learner)?;
    let mut rng = SeededRng::seed_from_u64(mix_seed(cfg.seed, 0xada9, 0));
    set.activate_all();
    if !cfg.keep_optimizer {
        set.reset_optimizer()?;
    }
    // Every rule gets the same request: gradient iterations for the data
    // (used by AD), a batch of problems and a subset size (used by SS).
    let iterations = {
        // `batches · batch_samples` samples for every network: a plan of
        // `len` steps gives each of an operator's networks about len /
        // (operators · networks) samples, so ⌈batches · batch_samples ·
        // networks / len⌉ AD-Learn iterations (drawn from a copy of the RNG
        // so the learner sees the same stream).
        let probe = TaskData::train(task, set.n_objects).sample(domain, &mut rng.clone())?;
        let len = crate::skeleton::SkeletonGenerator::new(domain, &probe)?.next_skeleton()?.map_or(1, |s| s.steps.len().max(1));
        let nets = set.all_nets().len();
        (cfg.batches * cfg.batch_samples.max(1) * nets).div_ceil(len)
    };
    let request = LearnRequest { iterations: iterations as u64, clock: 1, problems: cfg.ss_batch.max(1) as u64, subset_size: cfg.subset.k.max(1) as u64 };
    let tasks = [task.to_string()];
    let stats = CoreServices::new(domain, &tasks, set, &cfg.ad, &cfg.subset, planner, &mut rng).run(learner, &request)?;
    Ok(AdaptReport { learner: cfg.learner.clone(), stats, masks: set.masks().to_vec() })
}
