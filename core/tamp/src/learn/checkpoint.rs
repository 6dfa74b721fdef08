//! Checkpoints: everything needed to use or resume a specializer set, as
//! versioned JSON (f64 values round-trip exactly through serde_json), written
//! atomically (a temporary file in the same directory, then a rename).
//!
//! Loading refuses, naming the file and the reason, a file that does not
//! parse, another format version, another domain (source hash), or networks
//! whose shapes do not match what the domain produces at that object count.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use metatamp_plugin_api::specializer::SpecializerBackend;

use super::meta::Learner;
use super::specializers::SpecializerSet;
use super::LearnError;
use crate::domain::Domain;
use crate::problem::generate;

pub const CHECKPOINT_VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {reason}")]
    Refused { path: PathBuf, reason: String },
    #[error("{path}: cannot write the checkpoint: {source}")]
    Write { path: PathBuf, source: std::io::Error },
}

/// One network's weights and optimiser state.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct NetCheckpoint {
    pub operator: String,
    pub index: usize,
    pub inputs: usize,
    pub outputs: usize,
    pub hidden: Vec<usize>,
    pub active: bool,
    /// Flat parameters (the backend layout).
    pub params: Vec<f64>,
    /// `[t, m.., v..]`.
    pub optimizer: Vec<f64>,
    /// Trained since drawn, even if `optimizer` was reset since (older
    /// checkpoints: false; a nonzero `t` also counts).
    #[serde(default)]
    pub trained: bool,
}

/// The largest weight magnitude a checkpoint may hold; anything beyond is a
/// damaged file (trained weights here stay within ±100).
pub const MAX_ABS_WEIGHT: f64 = 1e6;

/// A serialized specializer set plus the training counters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Checkpoint {
    pub version: u32,
    pub domain: String,
    pub domain_hash: u64,
    pub learner: Learner,
    pub backend: String,
    pub n_objects: usize,
    /// Seed of the set and of the meta-training run (its RNG streams are
    /// `mix_seed(seed, iteration, ·)`, so seed + iteration reproduce them).
    pub seed: u64,
    /// MetaLearn iterations done.
    pub iteration: u64,
    pub reinits: u64,
    pub networks: Vec<NetCheckpoint>,
    /// Free-form settings of the run (for `--resume` and for people).
    #[serde(default)]
    pub settings: serde_json::Value,
    /// FNV-1a (hex) of every network's parameters and optimiser state, in
    /// order ([`weights_checksum`]): a file whose numbers were changed after
    /// it was written is refused on load. Absent in files written before it
    /// existed (those load unchecked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_checksum: Option<String>,
}

/// The checksum [`Checkpoint::weights_checksum`] stores: FNV-1a over the
/// little-endian bits of each network's parameters, then its optimiser state.
pub fn weights_checksum(networks: &[NetCheckpoint]) -> String {
    let mut bytes = Vec::with_capacity(networks.iter().map(|n| 8 * (n.params.len() + n.optimizer.len())).sum());
    for n in networks {
        for v in n.params.iter().chain(&n.optimizer) {
            bytes.extend_from_slice(&v.to_bits().to_le_bytes());
        }
    }
    format!("{:016x}", crate::domain::fnv1a(&bytes))
}

impl Checkpoint {
    pub fn capture(domain: &Domain, set: &SpecializerSet, learner: Learner, iteration: u64, settings: serde_json::Value) -> Result<Self, LearnError> {
        let mut networks = Vec::new();
        for (a, i) in set.all_nets() {
            let spec = set.spec(a);
            networks.push(NetCheckpoint {
                operator: domain.operators[a].name.clone(),
                index: i,
                inputs: spec.inputs,
                outputs: spec.outputs,
                hidden: spec.hidden.clone(),
                active: set.active(a)[i],
                params: set.params(a, i)?,
                optimizer: set.optimizer_state(a, i)?,
                trained: set.ever_trained(a, i)?,
            });
        }
        Ok(Checkpoint {
            version: CHECKPOINT_VERSION,
            domain: domain.name.clone(),
            domain_hash: domain.source_hash,
            learner,
            backend: set.backend_name.clone(),
            n_objects: set.n_objects,
            seed: set.seed,
            iteration,
            reinits: set.reinits,
            weights_checksum: Some(weights_checksum(&networks)),
            networks,
            settings,
        })
    }

    /// Writes atomically: `path.tmp` in the same directory, then rename.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let werr = |source| CheckpointError::Write { path: path.to_path_buf(), source };
        let json = serde_json::to_vec(self).map_err(|e| werr(std::io::Error::other(e)))?;
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        std::fs::write(&tmp, &json).map_err(werr)?;
        std::fs::rename(&tmp, path).map_err(werr)
    }

    /// Reads and parses (no domain checks yet: see [`Checkpoint::restore`]).
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let refuse = |reason: String| CheckpointError::Refused { path: path.to_path_buf(), reason };
        let bytes = std::fs::read(path).map_err(|e| refuse(format!("cannot read: {e}")))?;
        let v: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| refuse(format!("not a specializer checkpoint (corrupt or truncated JSON: {e})")))?;
        match v.get("version").and_then(|x| x.as_u64()) {
            Some(x) if x == CHECKPOINT_VERSION as u64 => {}
            Some(x) => return Err(refuse(format!("checkpoint format version {x}; this build reads version {CHECKPOINT_VERSION} (re-run meta-train with this build)"))),
            None => return Err(refuse("not a specializer checkpoint (no `version` field)".into())),
        }
        let ck: Self = serde_json::from_value(v).map_err(|e| refuse(format!("malformed checkpoint: {e}")))?;
        if let Some(stored) = &ck.weights_checksum {
            let now = weights_checksum(&ck.networks);
            if &now != stored {
                return Err(refuse(format!("the weights do not match their checksum (stored {stored}, the values give {now}): the file was changed or damaged after it was written")));
            }
        }
        Ok(ck)
    }

    /// Rebuilds the specializer set in `backend` (the backend the checkpoint
    /// names) for `domain`, refusing a checkpoint of another domain or with
    /// other shapes.
    pub fn restore(&self, path: &Path, domain: &Domain, backend: Box<dyn SpecializerBackend>) -> Result<SpecializerSet, LearnError> {
        let name = self.backend.clone();
        self.restore_as(path, domain, backend, &name)
    }

    /// [`restore`](Self::restore) into a backend of another kind (weights move
    /// between backends through the documented layout); the set, and any
    /// checkpoint written from it, is named after `backend_name`.
    pub fn restore_as(&self, path: &Path, domain: &Domain, backend: Box<dyn SpecializerBackend>, backend_name: &str) -> Result<SpecializerSet, LearnError> {
        self.rebuild(path, domain, backend, backend_name, self.n_objects, self.seed, Rebuild::Exact)
    }

    /// A new run's starting set from this checkpoint's weights (a warm start,
    /// e.g. a curriculum over object counts): the set for `n_objects` with
    /// `seed`, each network's weights copied, its optimiser moments fresh and
    /// its active mask kept. Where the domain's features at `n_objects` are
    /// wider than the checkpoint's networks, the new inputs are inserted at
    /// `inputs_at` (an index into the checkpoint's inputs: where the features
    /// grew, e.g. after the last object's block) with zero weights, so each
    /// network computes at first exactly what it computed before, ignoring
    /// the new inputs. Narrower features, or wider ones without `inputs_at`,
    /// are refused.
    #[allow(clippy::too_many_arguments)]
    pub fn warm_start(&self, path: &Path, domain: &Domain, backend: Box<dyn SpecializerBackend>, backend_name: &str, n_objects: usize, seed: u64, inputs_at: Option<usize>) -> Result<SpecializerSet, LearnError> {
        self.rebuild(path, domain, backend, backend_name, n_objects, seed, Rebuild::WarmStart { inputs_at })
    }

    #[allow(clippy::too_many_arguments)]
    fn rebuild(&self, path: &Path, domain: &Domain, backend: Box<dyn SpecializerBackend>, backend_name: &str, n_objects: usize, seed: u64, how: Rebuild) -> Result<SpecializerSet, LearnError> {
        let refuse = |reason: String| LearnError::Checkpoint(CheckpointError::Refused { path: path.to_path_buf(), reason });
        if self.domain_hash != domain.source_hash {
            return Err(refuse(format!(
                "written for domain `{}` with source hash {:016x}; `{}` has hash {:016x} (the domain script changed: retrain, or use the script it was trained with)",
                self.domain, self.domain_hash, domain.file, domain.source_hash
            )));
        }
        let hidden = self.networks.first().map(|n| n.hidden.clone()).ok_or_else(|| refuse("holds no networks".into()))?;
        let task = domain.tasks.first().ok_or_else(|| refuse("the domain declares no tasks".into()))?;
        let probe = generate(domain, &task.name, n_objects, 0)?;
        let mut set = SpecializerSet::new(domain, &probe, backend, backend_name, &hidden, seed)?;
        let expected = set.all_nets();
        if expected.len() != self.networks.len() {
            return Err(refuse(format!("holds {} networks; the domain has {} learned specializers", self.networks.len(), expected.len())));
        }
        let mut masks: Vec<Vec<bool>> = (0..set.num_operators()).map(|a| vec![false; set.count(a)]).collect();
        for ((a, i), n) in expected.into_iter().zip(&self.networks) {
            let spec = set.spec(a).clone();
            let opname = &domain.operators[a].name;
            if &n.operator != opname || n.index != i {
                return Err(refuse(format!("network order differs: found {}[{}] where the domain has {opname}[{i}]", n.operator, n.index)));
            }
            let shape_error = || {
                refuse(format!(
                    "network {opname}[{i}] has shape {}→{:?}→{}; the domain at {n_objects} objects needs {}→{:?}→{}",
                    n.inputs, n.hidden, n.outputs, spec.inputs, spec.hidden, spec.outputs
                ))
            };
            if n.outputs != spec.outputs || n.hidden != spec.hidden {
                return Err(shape_error());
            }
            // Valid JSON can still hold weights no training produces (NaN is
            // written as null and refused by the parser; huge values are not).
            if let Some((k, w)) = n.params.iter().enumerate().find(|(_, w)| !(w.abs() <= MAX_ABS_WEIGHT)) {
                return Err(refuse(format!("network {opname}[{i}] parameter {k} is {w:e}: beyond ±{MAX_ABS_WEIGHT:e}, no training writes that (a damaged or edited checkpoint)")));
            }
            if let Some((k, w)) = n.optimizer.iter().enumerate().find(|(_, w)| !w.is_finite()) {
                return Err(refuse(format!("network {opname}[{i}] optimiser state value {k} is {w}")));
            }
            match how {
                Rebuild::Exact => {
                    if n.inputs != spec.inputs {
                        return Err(shape_error());
                    }
                    set.set_params(a, i, &n.params).map_err(|e| refuse(format!("network {opname}[{i}]: {e}")))?;
                    set.set_optimizer_state(a, i, &n.optimizer).map_err(|e| refuse(format!("network {opname}[{i}] optimiser state: {e}")))?;
                }
                Rebuild::WarmStart { inputs_at: at } => {
                    let params = if n.inputs == spec.inputs {
                        n.params.clone()
                    } else if n.inputs > spec.inputs {
                        return Err(refuse(format!(
                            "network {opname}[{i}] has {} inputs; the domain's features at {n_objects} objects are narrower ({}): a warm start only adds inputs",
                            n.inputs, spec.inputs
                        )));
                    } else {
                        let first = spec.hidden.first().copied().unwrap_or(spec.outputs);
                        let at = at.ok_or_else(|| {
                            refuse(format!(
                                "network {opname}[{i}] has {} inputs; the domain's features at {n_objects} objects have {}: say where the {} new inputs go (--warm-start-inputs-at, an index ≤ {})",
                                n.inputs,
                                spec.inputs,
                                spec.inputs - n.inputs,
                                n.inputs
                            ))
                        })?;
                        grow_inputs(&n.params, n.inputs, spec.inputs, first, at).map_err(|e| refuse(format!("network {opname}[{i}]: {e}")))?
                    };
                    set.set_params(a, i, &params).map_err(|e| refuse(format!("network {opname}[{i}]: {e}")))?;
                }
            }
            set.mark_trained(a, i, n.trained);
            masks[a][i] = n.active;
        }
        for (a, m) in masks.iter().enumerate() {
            set.set_active(a, m).map_err(|e| refuse(e.to_string()))?;
        }
        if how == Rebuild::Exact {
            set.reinits = self.reinits;
        }
        Ok(set)
    }
}

/// What [`Checkpoint::migrate`] compared between the two scripts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Migration {
    pub tasks: usize,
    pub problems: usize,
    /// `features(state, args, 0)` calls compared (on each script).
    pub feature_calls: usize,
    /// `learned.base` calls compared.
    pub base_calls: usize,
}

/// Argument tuples of operator `a` over the problem's objects (each of a
/// type the argument accepts), at most `cap`.
fn argument_tuples(domain: &Domain, a: usize, objects: &[(String, String)], cap: usize) -> Vec<Vec<String>> {
    let mut tuples: Vec<Vec<String>> = vec![Vec::new()];
    for (_, ty) in &domain.operators[a].args {
        let fits: Vec<&String> = objects.iter().filter(|(_, t)| domain.is_subtype(t, ty)).map(|(n, _)| n).collect();
        tuples = tuples.iter().flat_map(|t| fits.iter().map(move |n| t.iter().cloned().chain([(*n).clone()]).collect())).take(cap).collect();
    }
    tuples
}

impl Checkpoint {
    /// The checkpoint re-addressed to `to`, an edited copy of `from` (the
    /// script it was trained on), after checking that the edit changes
    /// nothing its networks see or mean: the same domain name, the same
    /// operators in order with the same arguments, parameters and bounds,
    /// learned-specializer counts, bases, scales, `bound` and `turn`; the
    /// same tasks; and, on `problems` problems of each task at the
    /// checkpoint's object count, the same initial states and, bit for bit,
    /// the same `features(state, args, 0)` and `learned.base` outputs for
    /// every operator and argument tuple (64 at most per operator and
    /// problem). Weights, counters and settings are kept; the settings
    /// record the migration. What a check on initial states cannot see (a
    /// feature that differs only in later states) is the caller's to rule
    /// out; losses, samplers and hand-crafted rules may change freely.
    pub fn migrate(&self, path: &Path, from: &Domain, to: &Domain, problems: u64) -> Result<(Checkpoint, Migration), LearnError> {
        let refuse = |reason: String| LearnError::Checkpoint(CheckpointError::Refused { path: path.to_path_buf(), reason });
        if from.source_hash != self.domain_hash {
            return Err(refuse(format!(
                "was trained on a script with source hash {:016x}; `{}` has hash {:016x}: give the script it was trained with as the old one (e.g. from `git show REV:{}`)",
                self.domain_hash, from.file, from.source_hash, to.file
            )));
        }
        if to.source_hash == self.domain_hash {
            return Err(refuse(format!("is already written for `{}` (source hash {:016x}): nothing to migrate", to.file, to.source_hash)));
        }
        if from.name != to.name {
            return Err(refuse(format!("`{}` declares domain `{}`, the checkpoint's is `{}`", to.file, to.name, from.name)));
        }
        if problems == 0 {
            return Err(refuse("the migration check needs at least one problem per task".into()));
        }
        let names = |d: &Domain| d.operators.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
        if names(from) != names(to) {
            return Err(refuse(format!("the operators differ: {:?} in `{}`, {:?} in `{}`", names(from), from.file, names(to), to.file)));
        }
        for (a, (o, n)) in from.operators.iter().zip(&to.operators).enumerate() {
            let fields: [(&str, String, String); 9] = [
                ("args", format!("{:?}", o.args), format!("{:?}", n.args)),
                ("params", format!("{:?}", (&o.params.names, &o.params.lower, &o.params.upper)), format!("{:?}", (&n.params.names, &n.params.lower, &n.params.upper))),
                ("learned.count", o.learned_specializers.to_string(), n.learned_specializers.to_string()),
                ("learned.base", format!("{:?}", o.learned_base), format!("{:?}", n.learned_base)),
                ("learned.scale", format!("{:?}", o.learned_scale), format!("{:?}", n.learned_scale)),
                ("learned.bound", o.learned_bound.to_string(), n.learned_bound.to_string()),
                ("learned.turn", format!("{:?}", o.learned_turn), format!("{:?}", n.learned_turn)),
                ("learned.route", format!("{:?}", o.learned_route), format!("{:?}", n.learned_route)),
                ("motion", o.motion.to_string(), n.motion.to_string()),
            ];
            for (field, x, y) in fields {
                if x != y {
                    return Err(refuse(format!("operator `{}` (#{a}): `{field}` changed from {x} to {y}", o.name)));
                }
            }
        }
        let same = |x: &[f64], y: &[f64]| x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits());
        let mut m = Migration::default();
        for task in &from.tasks {
            match to.tasks.iter().find(|t| t.name == task.name) {
                Some(t) if t.split == task.split => {}
                _ => return Err(refuse(format!("task `{}` is not in `{}` with the same split", task.name, to.file))),
            }
            m.tasks += 1;
            for seed in 0..problems {
                let pf = generate(from, &task.name, self.n_objects, seed)?;
                let pt = generate(to, &task.name, self.n_objects, seed)?;
                let what = format!("task `{}`, problem seed {seed}, {} objects", task.name, self.n_objects);
                if pf.init != pt.init || pf.scene.objects != pt.scene.objects || pf.init_facts != pt.init_facts {
                    return Err(refuse(format!("{what}: the two scripts generate different problems")));
                }
                m.problems += 1;
                let (vf, vt) = (pf.view(), pt.view());
                let objects = pf.symbolic_objects(from);
                for a in 0..from.operators.len() {
                    let op = &from.operators[a];
                    if op.learned_specializers == 0 {
                        continue;
                    }
                    for args in argument_tuples(from, a, &objects, 64) {
                        let fx = super::specializers::script_features(from, &vf, &args, 0)?;
                        let fy = super::specializers::script_features(to, &vt, &args, 0)?;
                        if !same(&fx, &fy) {
                            let k = fx.iter().zip(&fy).position(|(p, q)| p.to_bits() != q.to_bits()).unwrap_or(fx.len().min(fy.len()));
                            return Err(refuse(format!("{what}: `features` of {}({}) differ (length {} and {}, first at input {k}): the networks would see other inputs", op.name, args.join(", "), fx.len(), fy.len())));
                        }
                        m.feature_calls += 1;
                        let (gx, gy) = (from.learned_group(a, &vf, &args)?, to.learned_group(a, &vt, &args)?);
                        if gx != gy {
                            return Err(refuse(format!("{what}: learned.route of {}({}) gives group {gx:?} and {gy:?}: the step would go to other networks", op.name, args.join(", "))));
                        }
                        for f in &op.learned_base {
                            let bx = from.theta_fn(a, f, &vf, &args, rhai::Dynamic::from(0 as rhai::INT))?;
                            let by = to.theta_fn(a, f, &vt, &args, rhai::Dynamic::from(0 as rhai::INT))?;
                            if !same(&bx, &by) {
                                return Err(refuse(format!("{what}: learned.base `{f}` of {}({}) gives {bx:?} and {by:?}", op.name, args.join(", "))));
                            }
                            m.base_calls += 1;
                        }
                    }
                }
            }
        }
        let mut out = self.clone();
        out.domain_hash = to.source_hash;
        let record = serde_json::json!({
            "from_hash": format!("{:016x}", from.source_hash),
            "from_file": from.file,
            "to_hash": format!("{:016x}", to.source_hash),
            "to_file": to.file,
            "checked": format!("{} tasks × {} problems at {} objects: {} feature and {} base calls equal", m.tasks, problems, self.n_objects, m.feature_calls, m.base_calls),
        });
        match out.settings.as_object_mut() {
            Some(map) => match map.get_mut("migrated").and_then(|v| v.as_array_mut()) {
                Some(list) => list.push(record),
                None => {
                    map.insert("migrated".into(), serde_json::Value::Array(vec![record]));
                }
            },
            None => out.settings = serde_json::json!({ "before_migration": out.settings.clone(), "migrated": [record] }),
        }
        Ok((out, m))
    }
}

/// How [`Checkpoint::rebuild`] fills the new set.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rebuild {
    /// Shapes must match; optimiser state and re-initialisation count kept.
    Exact,
    /// [`Checkpoint::warm_start`]: weights only, new inputs at `inputs_at`.
    WarmStart { inputs_at: Option<usize> },
}

/// The flat parameters (the documented layout: the first layer's weights
/// `[out][in]` row-major, then its bias, then the other layers) of a network
/// with `old_in` inputs and a first layer of `first` units, grown to `new_in`
/// inputs by inserting `new_in - old_in` zero-weight inputs before input `at`.
pub fn grow_inputs(params: &[f64], old_in: usize, new_in: usize, first: usize, at: usize) -> Result<Vec<f64>, String> {
    if at > old_in {
        return Err(format!("the new inputs' place {at} is beyond the {old_in} inputs"));
    }
    if new_in < old_in {
        return Err(format!("cannot shrink {old_in} inputs to {new_in}"));
    }
    if params.len() < old_in * first {
        return Err(format!("{} parameters cannot hold a first layer of {first} × {old_in}", params.len()));
    }
    let extra = new_in - old_in;
    let mut out = Vec::with_capacity(params.len() + first * extra);
    for row in params[..old_in * first].chunks_exact(old_in) {
        out.extend_from_slice(&row[..at]);
        out.extend(std::iter::repeat_n(0.0, extra));
        out.extend_from_slice(&row[at..]);
    }
    out.extend_from_slice(&params[old_in * first..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::grow_inputs;

    #[test]
    fn grow_inputs_inserts_zero_columns_in_every_first_layer_row() {
        // 2 units × 3 inputs, bias 2, then a 1 × 2 layer and its bias.
        let p = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.5, 0.6, 7.0, 8.0, 0.9];
        let g = grow_inputs(&p, 3, 5, 2, 2).unwrap();
        assert_eq!(g, vec![1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 5.0, 0.0, 0.0, 6.0, 0.5, 0.6, 7.0, 8.0, 0.9]);
        assert_eq!(grow_inputs(&p, 3, 4, 2, 3).unwrap()[..8], [1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0, 0.0]);
        assert_eq!(grow_inputs(&p, 3, 3, 2, 1).unwrap(), p.to_vec());
        assert!(grow_inputs(&p, 3, 5, 2, 4).unwrap_err().contains("beyond"));
        assert!(grow_inputs(&p, 3, 2, 2, 1).unwrap_err().contains("shrink"));
    }
}
