//! The core's half of `AD-Learn(A, D, Σ(W), n_iters, n_plans)` (alternating
//! descent): the task data `D`, the settings, and the per-network gradient
//! buffers. The rule itself
//!
//! ```text
//! for t = 1..n_iters:
//!     (I, G) ~ D;  π ← PlanT(A, I, G, Σ(W), t, n_plans);  W ← W − α ∇_W L_τ(W; I, G, π)
//! ```
//!
//! is the learner plugin `plugins/learner-ad` (`ad_learn`), which reaches these
//! through [`super::services::CoreServices`].
//!
//! Batches (the paper: 32): every step of the sampled plan gives one sample
//! `(features, ∂L_τ/∂y)` for the network that chose it; each network has its
//! own buffer and takes one Adam step on the mean gradient when 32 samples
//! have accumulated. A network's weights change only when its buffer is
//! stepped, so every sample in a buffer was computed at the current weights
//! and the step is an exact minibatch gradient. The buffers are flushed (a
//! last, smaller step) at the end of each `ad_learn` call, so a short inner
//! loop of MetaLearn still moves the weights.

use std::collections::BTreeMap;

use rand::RngExt;

use metatamp_plugin_api::specializer::AdamConfig;
use metatamp_world::SeededRng;

use super::plan_t::PlanTConfig;
use super::specializers::SpecializerSet;
use super::trajectory::{StepGrad, accumulate_gradient};
use super::LearnError;
use crate::domain::Domain;
use crate::problem::{Problem, generate};

/// The default Adam learning rate: 1e-3, decaying 10 % every 1000 steps
/// (the paper: 1e-2, which drove the paper-form networks off the reachable
/// set here). Chosen by the learning-rate sweep in docs/results.md,
/// "Single-task AD from scratch (`learn_diag`)".
pub const DEFAULT_LR: f64 = 1e-3;
/// The default per-network batch: 1 step sample per Adam step (the paper:
/// 32). A network gets about len / (operators · networks) samples per plan,
/// so a 32-sample buffer steps each network rarely; with 1, every sample is
/// a step (the same sweep in docs/results.md).
pub const DEFAULT_BATCH: usize = 1;
/// The default SS batch: L_S over 16 problems (the paper's batches), so that
/// L_S takes 17 values and ties are rare.
pub const DEFAULT_SS_BATCH: usize = 16;

#[derive(Debug, Clone)]
pub struct AdConfig {
    pub plan_t: PlanTConfig,
    /// Default [`DEFAULT_LR`], decaying by 10% every 1000 steps (the paper: 1e-2).
    pub adam: AdamConfig,
    /// Samples per network per Adam step (default [`DEFAULT_BATCH`]; the paper: 32).
    pub batch: usize,
}

impl Default for AdConfig {
    fn default() -> Self {
        Self { plan_t: PlanTConfig::default(), adam: AdamConfig { lr: DEFAULT_LR, ..AdamConfig::default() }, batch: DEFAULT_BATCH }
    }
}

/// A task's problem distribution `D`, split into train and test problems by
/// the seed's top bit (evaluation problems use small seeds, so neither split
/// meets them in practice).
#[derive(Debug, Clone)]
pub struct TaskData {
    pub tasks: Vec<String>,
    pub n_objects: usize,
    pub test: bool,
}

impl TaskData {
    pub fn train(task: &str, n_objects: usize) -> Self {
        Self { tasks: vec![task.to_string()], n_objects, test: false }
    }
    pub fn test(task: &str, n_objects: usize) -> Self {
        Self { tasks: vec![task.to_string()], n_objects, test: true }
    }
    /// Draws `(I, G)`.
    pub fn sample(&self, domain: &Domain, rng: &mut SeededRng) -> Result<Problem, LearnError> {
        let task = &self.tasks[rng.random_range(0..self.tasks.len())];
        let seed = (rng.random::<u64>() >> 1) | if self.test { 1 << 63 } else { 0 };
        Ok(generate(domain, task, self.n_objects, seed)?)
    }
}

/// Per-network buffers of step samples (see the module docs).
#[derive(Debug, Default)]
pub struct GradBuffer {
    buffers: BTreeMap<(usize, usize), Vec<StepGrad>>,
    /// Adam steps taken through this buffer.
    pub steps: usize,
}

impl GradBuffer {
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds samples; steps every network whose buffer reached `batch`.
    pub fn push(&mut self, set: &mut SpecializerSet, grads: Vec<StepGrad>, batch: usize, adam: &AdamConfig) -> Result<(), LearnError> {
        let mut full = Vec::new();
        for g in grads {
            let key = (g.operator, g.net);
            let b = self.buffers.entry(key).or_default();
            b.push(g);
            if b.len() >= batch.max(1) && !full.contains(&key) {
                full.push(key);
            }
        }
        for key in full {
            self.step_one(set, key, adam)?;
        }
        Ok(())
    }
    /// Steps every non-empty buffer.
    pub fn flush(&mut self, set: &mut SpecializerSet, adam: &AdamConfig) -> Result<(), LearnError> {
        let keys: Vec<_> = self.buffers.iter().filter(|(_, v)| !v.is_empty()).map(|(k, _)| *k).collect();
        for key in keys {
            self.step_one(set, key, adam)?;
        }
        Ok(())
    }
    fn step_one(&mut self, set: &mut SpecializerSet, key: (usize, usize), adam: &AdamConfig) -> Result<(), LearnError> {
        let Some(samples) = self.buffers.remove(&key) else { return Ok(()) };
        if samples.is_empty() {
            return Ok(());
        }
        let name = set.backend_name.clone();
        set.backend_mut().zero_grad();
        accumulate_gradient(set, &samples, 1.0 / samples.len() as f64)?;
        let id = set.net_id(key.0, key.1);
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Network);
        set.backend_mut()
            .step(&[id], adam)
            .map_err(|source| LearnError::Backend { backend: name, context: format!("Adam step of network {} of operator {}", key.1, key.0), source })?;
        self.steps += 1;
        Ok(())
    }
}
