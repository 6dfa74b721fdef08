//! `Σ(W)`: the learned specializers of every operator.
//!
//! Operator `a` has `OperatorDecl::learned_networks` networks σ_a^i
//! (`learned.count`, times the route groups if it has `learned.route`). Each
//! maps the script's `features(state, args, step)` to `y`, and θ is
//! `clamp(base(state, args, step) + scale ⊙ y)` into the operator's bounds:
//! the script names a reference pose (`learned.base`; the middle of the
//! bounds if none) and the networks learn corrections around it. The clamp's
//! gradient is passed straight through (so a loss that wants θ back inside
//! the bounds still reaches the weights).
//!
//! The networks sit in one backend, operator-major (operator 0's networks
//! first); cloning the set deep-copies the backend (MetaLearn's `W_j`). The
//! `active` mask is subset selection's ρ_a: only active networks are offered
//! to the search.

use std::sync::{Arc, Mutex};

use rhai::{Array, Dynamic, INT};

use metatamp_plugin_api::specializer::{NetSpec, SpecializerBackend, optimizer_state_len};
use metatamp_script::ScriptError;

use super::{LearnError, mix_seed};
use crate::domain::Domain;
use crate::problem::Problem;
use crate::script_api::{ScriptState, StateView};
use crate::search::{Candidate, StepContext, ThetaSourceKind, ThetaStrategy};
use crate::step::Remembered;

/// The paper's hidden layers.
pub const PAPER_HIDDEN: [usize; 3] = [100, 50, 20];

/// The default of `learned.init_scale`: the output layer's initial weights are
/// the backend's times this, so that
/// untrained networks propose θ near the script's reference (`base`): with
/// full-size outputs (|y| ~ 1 on θ scales of centimetres and radians) almost
/// every first grasp pose puts a finger through the object, no step of any
/// plan executes, and `L_τ` has nothing to differentiate.
pub const OUTPUT_INIT_SCALE: f64 = 0.1;

/// Scales the output layer (the last `outputs · (h + 1)` values of the flat
/// layout) and draws its bias from `±spread` (the operator's
/// `learned.spread`, seeded by `seed`), so that sibling networks start at
/// different proposals.
fn init_output_layer(spec: &NetSpec, p: &mut [f64], init: &OutputInit, seed: u64) {
    let w = spec.widths();
    let last = w[w.len() - 2] * w[w.len() - 1] + w[w.len() - 1];
    let n = p.len();
    for v in &mut p[n - last..] {
        *v *= init.scale;
    }
    let bias = &mut p[n - spec.outputs..];
    let mut rng = <metatamp_world::SeededRng as rand::SeedableRng>::seed_from_u64(mix_seed(seed, 0xb1a5, 0));
    for (b, s) in bias.iter_mut().zip(&init.spread) {
        if *s > 0.0 {
            *b += rand::RngExt::random_range(&mut rng, -*s..=*s);
        }
    }
}

/// How a fresh network's output layer starts: an operator's
/// `learned.init_scale` and `learned.spread`.
#[derive(Debug, Clone)]
struct OutputInit {
    scale: f64,
    spread: Vec<f64>,
}

impl OutputInit {
    fn of(op: &crate::domain::OperatorDecl) -> Self {
        Self { scale: op.learned_init_scale, spread: op.learned_spread.clone() }
    }
}

/// The learned specializers `Σ(W)` of a domain at one object count.
pub struct SpecializerSet {
    backend: Box<dyn SpecializerBackend>,
    /// An empty backend of the same kind, to draw fresh initialisations from.
    factory: Box<dyn SpecializerBackend>,
    pub backend_name: String,
    /// `nets[a][i]`: backend index of σ_a^i.
    nets: Vec<Vec<usize>>,
    /// ρ_a: which of operator `a`'s networks the search may use.
    active: Vec<Vec<bool>>,
    /// Network shape per operator.
    specs: Vec<NetSpec>,
    /// Output-layer initialisation per operator (for re-initialisations).
    inits: Vec<OutputInit>,
    pub n_objects: usize,
    pub seed: u64,
    /// Networks re-initialised so far (each draws a fresh seed from it).
    pub reinits: u64,
    /// `trained[a][i]`: σ_a^i took an optimiser step since it was drawn,
    /// even if its Adam state was reset since (see [`Self::ever_trained`]).
    trained: Vec<Vec<bool>>,
    /// `groups[a][i]`: the route group σ_a^i serves (`learned.route`; `None`
    /// without one).
    groups: Vec<Vec<Option<usize>>>,
    /// Re-initialisations in this set's life, as (counter after it, a, i),
    /// so that a copy's draws can be replayed on the original
    /// ([`Self::replay_reinitializations`]).
    reinit_log: Vec<(u64, usize, usize)>,
    /// Bumped by every access that may change weights ([`Self::weights_generation`]).
    generation: u64,
}

impl std::fmt::Debug for SpecializerSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpecializerSet")
            .field("backend", &self.backend_name)
            .field("networks", &self.nets.iter().map(|n| n.len()).collect::<Vec<_>>())
            .field("n_objects", &self.n_objects)
            .field("seed", &self.seed)
            .finish()
    }
}

fn backend_err(name: &str, context: impl Into<String>) -> impl FnOnce(metatamp_plugin_api::specializer::BackendError) -> LearnError + '_ {
    let context = context.into();
    move |source| LearnError::Backend { backend: name.to_string(), context, source }
}

/// Script arguments for one step.
pub(crate) fn args_array(args: &[String]) -> Array {
    args.iter().map(|a| Dynamic::from(a.clone())).collect()
}

/// Calls the script's `features(state, args, step)`.
pub fn script_features(domain: &Domain, state: &StateView, args: &[String], step: usize) -> Result<Vec<f64>, ScriptError> {
    let v: Dynamic = domain.call("features", (ScriptState(Arc::new(state.clone())), args_array(args), step as INT))?;
    domain.numbers_returned("features", 3, v, None, "")
}

impl SpecializerSet {
    /// Builds `Σ(W)` for `domain` at `probe`'s object count: operator `a`
    /// gets `learned_networks()` networks with inputs = the length of the
    /// script's features on `probe`'s initial state, outputs = θ's dimension,
    /// the given hidden widths. Network `(a, i)` is initialised from
    /// `mix_seed(seed, a, i)`.
    pub fn new(domain: &Domain, probe: &Problem, backend: Box<dyn SpecializerBackend>, backend_name: &str, hidden: &[usize], seed: u64) -> Result<Self, LearnError> {
        let _scripts = metatamp_script::DeadlineGuard::setup();
        if backend.num_networks() != 0 {
            return Err(LearnError::Setup(format!("specializer backend `{backend_name}` must be empty to build a specializer set")));
        }
        let factory = backend.clone_backend().map_err(backend_err(backend_name, "cloning the empty backend"))?;
        let mut set = SpecializerSet {
            backend,
            factory,
            backend_name: backend_name.to_string(),
            nets: Vec::new(),
            active: Vec::new(),
            specs: Vec::new(),
            inits: domain.operators.iter().map(OutputInit::of).collect(),
            n_objects: probe.n_objects,
            seed,
            reinits: 0,
            trained: Vec::new(),
            groups: Vec::new(),
            reinit_log: Vec::new(),
            generation: 0,
        };
        let view = probe.view();
        let objects: Vec<String> = probe.scene.objects.iter().map(|o| o.name.clone()).collect();
        for (a, op) in domain.operators.iter().enumerate() {
            // Probe arguments: the first objects (tabletop operators take one object).
            let args: Vec<String> = (0..op.args.len()).map(|k| objects.get(k).cloned().unwrap_or_default()).collect();
            let inputs = script_features(domain, &view, &args, 0)?.len();
            let spec = NetSpec { inputs, outputs: op.params.dim(), hidden: hidden.to_vec() };
            let mut ids = Vec::with_capacity(op.learned_networks());
            for i in 0..op.learned_networks() {
                let net_seed = mix_seed(seed, a as u64, i as u64);
                let id = set
                    .backend
                    .add_network(&spec, net_seed)
                    .map_err(backend_err(backend_name, format!("creating network {i} of operator `{}`", op.name)))?;
                ids.push(id);
                let mut p = vec![0.0; spec.num_params()];
                set.backend.get_params(id, &mut p).map_err(backend_err(backend_name, "reading a fresh network"))?;
                init_output_layer(&spec, &mut p, &OutputInit::of(op), net_seed);
                set.backend.set_params(id, &p).map_err(backend_err(backend_name, "writing a fresh network"))?;
            }
            set.active.push(vec![true; ids.len()]);
            set.trained.push(vec![false; ids.len()]);
            set.groups.push((0..ids.len()).map(|i| op.learned_group_of(i)).collect());
            set.nets.push(ids);
            set.specs.push(spec);
        }
        Ok(set)
    }

    /// A deep copy (networks, gradients, optimiser state, masks).
    pub fn try_clone(&self) -> Result<Self, LearnError> {
        Ok(SpecializerSet {
            backend: self.backend.clone_backend().map_err(backend_err(&self.backend_name, "cloning the specializer set"))?,
            factory: self.factory.clone_backend().map_err(backend_err(&self.backend_name, "cloning the empty backend"))?,
            backend_name: self.backend_name.clone(),
            nets: self.nets.clone(),
            active: self.active.clone(),
            specs: self.specs.clone(),
            inits: self.inits.clone(),
            n_objects: self.n_objects,
            seed: self.seed,
            reinits: self.reinits,
            trained: self.trained.clone(),
            groups: self.groups.clone(),
            reinit_log: self.reinit_log.clone(),
            generation: self.generation,
        })
    }

    pub fn num_operators(&self) -> usize {
        self.nets.len()
    }
    /// Networks of operator `a`.
    pub fn count(&self, a: usize) -> usize {
        self.nets[a].len()
    }
    pub fn spec(&self, a: usize) -> &NetSpec {
        &self.specs[a]
    }
    /// Backend index of σ_a^i.
    pub fn net_id(&self, a: usize, i: usize) -> usize {
        self.nets[a][i]
    }
    /// Every network's (operator, index), operator-major.
    pub fn all_nets(&self) -> Vec<(usize, usize)> {
        self.nets.iter().enumerate().flat_map(|(a, v)| (0..v.len()).map(move |i| (a, i))).collect()
    }
    pub fn active(&self, a: usize) -> &[bool] {
        &self.active[a]
    }
    /// Indices of operator `a`'s active networks.
    pub fn active_indices(&self, a: usize) -> Vec<usize> {
        self.active[a].iter().enumerate().filter(|(_, b)| **b).map(|(i, _)| i).collect()
    }
    /// The networks a step of operator `a` at `state` may use: the active
    /// ones of the step's route group (`learned.route`), or every active one
    /// without a route.
    pub fn step_candidates(&self, domain: &Domain, a: usize, state: &StateView, args: &[String]) -> Result<Vec<usize>, ScriptError> {
        let group = domain.learned_group(a, state, args)?;
        Ok(self.active[a].iter().enumerate().filter(|(i, on)| **on && (group.is_none() || self.groups[a][*i] == group)).map(|(i, _)| i).collect())
    }
    /// Does any operator route its steps to groups of networks?
    pub fn routed(&self) -> bool {
        self.groups.iter().flatten().any(|g| g.is_some())
    }
    /// Activates every network.
    pub fn activate_all(&mut self) {
        for m in &mut self.active {
            m.iter_mut().for_each(|b| *b = true);
        }
    }
    /// Sets the mask `active[a] = mask` (at least one network stays active).
    pub fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnError> {
        if mask.len() != self.nets[a].len() || !mask.iter().any(|b| *b) {
            return Err(LearnError::Setup(format!("active mask {mask:?} for operator {a}: needs {} entries, at least one true", self.nets[a].len())));
        }
        let groups = &self.groups[a];
        let served = |g: usize| groups.iter().zip(mask).any(|(h, on)| *on && *h == Some(g));
        if let Some(g) = groups.iter().flatten().copied().find(|g| !served(*g)) {
            return Err(LearnError::Setup(format!(
                "active mask {mask:?} for operator {a} leaves route group {g} (`learned.groups`) without a network; a routed operator needs at least one active network per group (subset selection picks per operator, not per group: train routed domains with AD)"
            )));
        }
        self.active[a] = mask.to_vec();
        Ok(())
    }
    pub fn masks(&self) -> &[Vec<bool>] {
        &self.active
    }

    pub fn backend(&self) -> &dyn SpecializerBackend {
        self.backend.as_ref()
    }
    pub fn backend_mut(&mut self) -> &mut dyn SpecializerBackend {
        self.generation += 1;
        self.backend.as_mut()
    }
    /// Changes whenever the weights may have changed ([`Self::backend_mut`],
    /// [`Self::set_params`], re-initialisation); a copy starts at its
    /// original's. A θ kept for (state, network, generation) is the θ the
    /// network would propose again (`step::Remembered::Theta`).
    pub fn weights_generation(&self) -> u64 {
        self.generation
    }

    /// Flat parameters of σ_a^i (the backend's documented layout).
    pub fn params(&self, a: usize, i: usize) -> Result<Vec<f64>, LearnError> {
        let id = self.nets[a][i];
        let n = self.backend.num_params(id).map_err(backend_err(&self.backend_name, "reading the parameter count"))?;
        let mut p = vec![0.0; n];
        self.backend.get_params(id, &mut p).map_err(backend_err(&self.backend_name, format!("reading network {i} of operator {a}")))?;
        Ok(p)
    }
    pub fn set_params(&mut self, a: usize, i: usize, p: &[f64]) -> Result<(), LearnError> {
        self.generation += 1;
        let id = self.nets[a][i];
        self.backend.set_params(id, p).map_err(backend_err(&self.backend_name, format!("writing network {i} of operator {a}")))
    }
    pub fn optimizer_state(&self, a: usize, i: usize) -> Result<Vec<f64>, LearnError> {
        self.backend.get_optimizer_state(self.nets[a][i]).map_err(backend_err(&self.backend_name, "reading optimiser state"))
    }
    pub fn set_optimizer_state(&mut self, a: usize, i: usize, s: &[f64]) -> Result<(), LearnError> {
        let id = self.nets[a][i];
        self.backend.set_optimizer_state(id, s).map_err(backend_err(&self.backend_name, "writing optimiser state"))
    }
    /// Forgets every network's Adam state (a fresh single-task learner).
    /// Fresh Adam state for every network. A network that had stepped stays
    /// [`ever_trained`](Self::ever_trained): PlanT must not mistake it for a
    /// fresh draw and re-initialise it (MetaLearn's inner `Learn` and
    /// deployment both start from reset moments).
    pub fn reset_optimizer(&mut self) -> Result<(), LearnError> {
        for (a, i) in self.all_nets() {
            if self.steps_taken(a, i)? > 0 {
                self.trained[a][i] = true;
            }
            let n = self.backend.num_params(self.nets[a][i]).map_err(backend_err(&self.backend_name, "reading the parameter count"))?;
            self.set_optimizer_state(a, i, &vec![0.0; optimizer_state_len(n)])?;
        }
        Ok(())
    }
    /// Adam steps network (a, i) has taken since its optimiser state was
    /// last reset.
    pub fn steps_taken(&self, a: usize, i: usize) -> Result<u64, LearnError> {
        Ok(self.optimizer_state(a, i)?.first().copied().unwrap_or(0.0) as u64)
    }

    /// Has σ_a^i ever been trained (stepped) since it was drawn? Only a
    /// network that has not may be re-initialised by PlanT.
    pub fn ever_trained(&self, a: usize, i: usize) -> Result<bool, LearnError> {
        Ok(self.trained[a][i] || self.steps_taken(a, i)? > 0)
    }

    /// Records whether σ_a^i was trained (a checkpoint's record).
    pub fn mark_trained(&mut self, a: usize, i: usize, trained: bool) {
        self.trained[a][i] = trained;
    }

    /// Repeats on `self` the re-initialisations `copy` (a
    /// [`try_clone`](Self::try_clone) of `self`, or of a state of it with the
    /// same counter) made after its counter passed `self.reinits`: the same
    /// seeds, so the same fresh networks. MetaLearn uses it so that a network
    /// the inner `Learn` re-drew on `W_j` is re-drawn on `W` too before the
    /// outer step (otherwise `W` would take a gradient computed at another
    /// network).
    pub fn replay_reinitializations(&mut self, copy: &SpecializerSet) -> Result<usize, LearnError> {
        let start = self.reinits;
        let todo: Vec<(usize, usize)> = copy.reinit_log.iter().filter(|(c, _, _)| *c > start).map(|&(_, a, i)| (a, i)).collect();
        for &(a, i) in &todo {
            self.reinitialize(a, i)?;
        }
        Ok(todo.len())
    }

    /// Replaces σ_a^i by a fresh random network (seeded from the set's seed
    /// and its re-initialisation counter) with fresh optimiser state: the
    /// paper's "randomly initialize more specializers".
    pub fn reinitialize(&mut self, a: usize, i: usize) -> Result<(), LearnError> {
        self.reinits += 1;
        let mut f = self.factory.clone_backend().map_err(backend_err(&self.backend_name, "cloning the empty backend"))?;
        let net_seed = mix_seed(self.seed ^ 0x5ee_d1e5, self.reinits, (a * 64 + i) as u64);
        let id = f.add_network(&self.specs[a], net_seed).map_err(backend_err(&self.backend_name, "drawing a fresh network"))?;
        let n = f.num_params(id).map_err(backend_err(&self.backend_name, "reading the parameter count"))?;
        let mut p = vec![0.0; n];
        f.get_params(id, &mut p).map_err(backend_err(&self.backend_name, "reading a fresh network"))?;
        init_output_layer(&self.specs[a], &mut p, &self.inits[a], net_seed);
        self.set_params(a, i, &p)?;
        self.trained[a][i] = false;
        self.reinit_log.push((self.reinits, a, i));
        self.set_optimizer_state(a, i, &vec![0.0; optimizer_state_len(n)])
    }

    /// The script's features for a step of operator `a`, checked against the
    /// networks' input width.
    pub fn features(&self, domain: &Domain, a: usize, state: &StateView, args: &[String], step: usize) -> Result<Vec<f64>, ScriptError> {
        let x = script_features(domain, state, args, step)?;
        if x.len() != self.specs[a].inputs {
            return Err(ScriptError::in_file(
                &domain.file,
                format!(
                    "`features` returned {} values for operator `{}`; the specializers were built for {} ({} objects) — use specializers trained at this object count",
                    x.len(),
                    domain.operators[a].name,
                    self.specs[a].inputs,
                    self.n_objects
                ),
            ));
        }
        Ok(x)
    }

    /// `base(state, args, step)` of network `i` of operator `a`: the script's
    /// reference θ (`learned.base`, entry i mod its length), or the middle of
    /// the bounds.
    pub fn base(&self, domain: &Domain, a: usize, i: usize, state: &StateView, args: &[String], step: usize) -> Result<Vec<f64>, ScriptError> {
        let op = &domain.operators[a];
        match op.learned_base.get(i % op.learned_base.len().max(1)) {
            Some(f) => domain.theta_fn(a, f, state, args, Dynamic::from(step as INT)),
            None => Ok(op.params.lower.iter().zip(&op.params.upper).map(|(l, u)| 0.5 * (l + u)).collect()),
        }
    }

    /// `y = σ_a^i(x)` (one row).
    pub fn forward(&mut self, a: usize, i: usize, x: &[f64]) -> Result<Vec<f64>, LearnError> {
        let mut y = vec![0.0; self.specs[a].outputs];
        let id = self.nets[a][i];
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Network);
        self.backend.forward(id, x, 1, &mut y).map_err(backend_err(&self.backend_name, format!("forward pass of network {i} of operator {a}")))?;
        Ok(y)
    }

    /// θ = clamp(base + scale ⊙ y) for σ_a^i at a step (with `learned.bound`,
    /// clamp(base + scale ⊙ tanh y)).
    pub fn theta_from(&mut self, domain: &Domain, a: usize, i: usize, x: &[f64], base: &[f64]) -> Result<Vec<f64>, LearnError> {
        self.theta_into(domain, a, i, x, base, None)
    }

    /// θ as in [`Self::theta_from`] and its Jacobian ∂θ/∂y (row-major,
    /// `∂θ_r/∂y_c` at `r · k + c`; the clamp passed straight through).
    pub fn theta_and_jacobian(&mut self, domain: &Domain, a: usize, i: usize, x: &[f64], base: &[f64]) -> Result<(Vec<f64>, Vec<f64>), LearnError> {
        let mut jac = Vec::new();
        let th = self.theta_into(domain, a, i, x, base, Some(&mut jac))?;
        Ok((th, jac))
    }

    fn theta_into(&mut self, domain: &Domain, a: usize, i: usize, x: &[f64], base: &[f64], jac: Option<&mut Vec<f64>>) -> Result<Vec<f64>, LearnError> {
        let y = self.forward(a, i, x)?;
        let op = &domain.operators[a];
        let k = y.len();
        // u = scale ⊙ y (or ⊙ tanh y): the offset from the frame, du its slope
        let mut u = Vec::with_capacity(k);
        let mut du = Vec::with_capacity(k);
        for (c, &yc) in y.iter().enumerate() {
            let (t, dt) = if op.learned_bound { let t = yc.tanh(); (t, 1.0 - t * t) } else { (yc, 1.0) };
            u.push(op.learned_scale[c] * t);
            du.push(op.learned_scale[c] * dt);
        }
        let mut th: Vec<f64> = base.iter().zip(&u).map(|(b, o)| b + o).collect();
        let mut j = jac.map(|j| {
            j.clear();
            j.resize(k * k, 0.0);
            for c in 0..k {
                j[c * k + c] = du[c];
            }
            j
        });
        if let Some([ix, iy, iw]) = op.learned_turn {
            // (x, y) offsets in the frame turned by the final angle θ_w
            let (s, c) = th[iw].sin_cos();
            let (ox, oy) = (u[ix], u[iy]);
            th[ix] = base[ix] + c * ox - s * oy;
            th[iy] = base[iy] + s * ox + c * oy;
            if let Some(j) = j.as_deref_mut() {
                j[ix * k + ix] = c * du[ix];
                j[ix * k + iy] = -s * du[iy];
                j[iy * k + ix] = s * du[ix];
                j[iy * k + iy] = c * du[iy];
                j[ix * k + iw] = (-s * ox - c * oy) * du[iw];
                j[iy * k + iw] = (c * ox - s * oy) * du[iw];
            }
        }
        for (c, v) in th.iter_mut().enumerate() {
            if !v.is_finite() {
                return Err(LearnError::Setup(format!("network {i} of operator `{}` produced a non-finite θ[{c}] (diverged weights?)", op.name)));
            }
            *v = v.clamp(op.params.lower[c], op.params.upper[c]);
        }
        Ok(th)
    }
}

fn to_script(domain: &Domain, e: LearnError) -> ScriptError {
    match e {
        LearnError::Script(s) => s,
        other => ScriptError::in_file(&domain.file, other.to_string()),
    }
}

/// The search strategy of learned specializers: each active network's θ, in
/// network order (`ThetaSourceKind::Learned(i)`, label `net i`).
pub struct LearnedStrategy<'a> {
    pub set: &'a mut SpecializerSet,
}

impl ThetaStrategy for LearnedStrategy<'_> {
    fn name(&self) -> String {
        "learned".into()
    }
    fn candidates(&mut self, ctx: &StepContext<'_>) -> Result<Vec<Candidate>, ScriptError> {
        learned_candidates(self.set, ctx)
    }
}

fn learned_candidates(set: &mut SpecializerSet, ctx: &StepContext<'_>) -> Result<Vec<Candidate>, ScriptError> {
    let a = ctx.operator;
    // Features and bases are functions of the state, θ of the state and the
    // weights: a search with a memo computes each once (`StepMemo::remember`).
    let remember = |what: Remembered, f: &mut dyn FnMut() -> Result<Vec<f64>, ScriptError>| match ctx.memo {
        Some(m) => m.remember(what, ctx.args, ctx.step, ctx.state, f),
        None => f(),
    };
    let x = remember(Remembered::Features, &mut || set.features(ctx.domain, a, ctx.state, ctx.args, ctx.step))?;
    // Each base at most once (network i uses entry i mod their number), and
    // only for active networks (SS keeps one per operator).
    let n_bases = ctx.domain.operators[a].learned_base.len().max(1);
    let mut bases: Vec<Option<Vec<f64>>> = vec![None; n_bases];
    let mut out = Vec::new();
    for i in set.step_candidates(ctx.domain, a, ctx.state, ctx.args)? {
        let k = i % n_bases;
        if bases[k].is_none() {
            bases[k] = Some(remember(Remembered::Base { operator: a, index: k }, &mut || set.base(ctx.domain, a, k, ctx.state, ctx.args, ctx.step))?);
        }
        let base = bases[k].as_deref().expect("filled above");
        // θ is a function of the state and the weights: once per state and
        // weights generation.
        let generation = set.weights_generation();
        let theta = remember(Remembered::Theta { operator: a, net: i, generation }, &mut || set.theta_from(ctx.domain, a, i, &x, base).map_err(|e| to_script(ctx.domain, e)))?;
        let label = match (&ctx.domain.operators[a].learned_route, set.groups[a][i]) {
            (Some(r), Some(g)) => format!("net {i} ({})", r.groups[g]),
            _ => format!("net {i}"),
        };
        out.push(Candidate { source: ThetaSourceKind::Learned(i), label, theta });
    }
    Ok(out)
}

/// A specializer set shared by parallel evaluations: each problem gets its
/// own deep copy (networks keep per-call activations, so they are not shared).
#[derive(Clone)]
pub struct SharedSpecializers(pub Arc<Mutex<SpecializerSet>>);

impl std::fmt::Debug for SharedSpecializers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.lock() {
            Ok(s) => s.fmt(f),
            Err(_) => f.write_str("SpecializerSet(<poisoned>)"),
        }
    }
}

impl SharedSpecializers {
    pub fn new(set: SpecializerSet) -> Self {
        Self(Arc::new(Mutex::new(set)))
    }
    /// An owned strategy over a copy of the set.
    pub fn strategy(&self) -> Box<dyn ThetaStrategy> {
        let copy = match self.0.lock() {
            Ok(s) => s.try_clone().map_err(|e| e.to_string()),
            Err(_) => Err("the specializer set's lock is poisoned (a thread panicked)".to_string()),
        };
        Box::new(OwnedLearned { set: copy })
    }
}

/// [`LearnedStrategy`] over an owned copy; a copy that could not be made
/// reports its error at the first step.
struct OwnedLearned {
    set: Result<SpecializerSet, String>,
}

impl ThetaStrategy for OwnedLearned {
    fn name(&self) -> String {
        "learned".into()
    }
    fn candidates(&mut self, ctx: &StepContext<'_>) -> Result<Vec<Candidate>, ScriptError> {
        match &mut self.set {
            Ok(s) => learned_candidates(s, ctx),
            Err(e) => Err(ScriptError::in_file(&ctx.domain.file, format!("learned specializers unavailable: {e}"))),
        }
    }
}
