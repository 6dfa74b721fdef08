//! Grounding: type-check a lifted [`StripsDomain`] + [`StripsProblem`] and instantiate only the
//! actions reachable from the initial state in the delete relaxation.
//!
//! Reachability is a fixpoint: each round enumerates, per operator, the bindings
//! whose positive preconditions all hold among the facts reached so far (a join over
//! the per-predicate fact lists, then typed enumeration of parameters that no positive
//! precondition binds), adds the new actions' add effects, and stops when a round
//! reaches no new fact. Negative preconditions are ignored here (the relaxation is an
//! over-approximation, so nothing reachable is pruned); afterwards a negative
//! precondition on a fact that is never reachable is always satisfied and is dropped,
//! and the same holds for deletes of unreachable facts.
//!
//! Facts are interned as dense [`FactId`]s and actions as dense [`ActionId`]s; ids are
//! only meaningful for the [`GroundTask`] that made them (a re-ground renumbers), so
//! every action also keeps its operator index and argument object indices.

use std::collections::{HashMap, HashSet};

use crate::compile::{CAtom, COp, CTerm, Compiler};
use crate::error::{Section, SymbolicError};
use crate::model::{StripsDomain, GroundAtom, StripsProblem};

/// Dense id of a ground fact within one [`GroundTask`].
pub type FactId = u32;
/// Dense id of a ground action within one [`GroundTask`].
pub type ActionId = u32;

/// Grounding stops with [`SymbolicError::TooManyActions`] past this many actions:
/// such a task would be too large to search anyway, and the error says why.
pub const MAX_GROUND_ACTIONS: usize = 2_000_000;

/// A ground action. All id lists are sorted and free of duplicates; `add` and `del`
/// are disjoint (applying is `s' = (s \ del) ∪ add`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroundAction {
    /// Index into `StripsDomain::operators`.
    pub operator: usize,
    /// Indices into `StripsProblem::objects`, one per operator parameter.
    pub args: Vec<u32>,
    pub pre_pos: Vec<FactId>,
    pub pre_neg: Vec<FactId>,
    pub add: Vec<FactId>,
    pub del: Vec<FactId>,
}

/// The grounded, reachability-pruned task the search works on.
#[derive(Debug, Clone)]
pub struct GroundTask {
    operator_names: Vec<String>,
    object_names: Vec<String>,
    facts: Vec<GroundAtom>,
    fact_ids: HashMap<GroundAtom, FactId>,
    actions: Vec<GroundAction>,
    init: Vec<FactId>,
    goal: Vec<FactId>,
    is_goal: Vec<bool>,
    unreachable_goals: Vec<GroundAtom>,
    /// CSR index: actions having fact `f` as positive precondition are
    /// `pre_of[pre_of_start[f]..pre_of_start[f + 1]]`.
    pre_of_start: Vec<u32>,
    pre_of: Vec<ActionId>,
    free_actions: Vec<ActionId>,
    /// CSR index keyed by each action's first (smallest) positive precondition: every
    /// applicable action is found from one fact of the state.
    first_pre_start: Vec<u32>,
    first_pre: Vec<ActionId>,
    words: usize,
}

impl GroundTask {
    pub fn num_facts(&self) -> usize {
        self.facts.len()
    }
    pub fn num_actions(&self) -> usize {
        self.actions.len()
    }
    pub fn fact(&self, id: FactId) -> &GroundAtom {
        &self.facts[id as usize]
    }
    pub fn fact_id(&self, atom: &GroundAtom) -> Option<FactId> {
        self.fact_ids.get(atom).copied()
    }
    pub fn action(&self, id: ActionId) -> &GroundAction {
        &self.actions[id as usize]
    }
    pub fn actions(&self) -> &[GroundAction] {
        &self.actions
    }
    /// Sorted initial facts (only reachable ones exist, so all of init).
    pub fn init(&self) -> &[FactId] {
        &self.init
    }
    /// Sorted goal facts that are reachable in the relaxation.
    pub fn goal(&self) -> &[FactId] {
        &self.goal
    }
    pub fn is_goal_fact(&self, f: FactId) -> bool {
        self.is_goal[f as usize]
    }
    /// Goal atoms that no sequence of operators can make true even ignoring deletes and
    /// negative preconditions, in goal order. Non-empty means the task is unsolvable.
    pub fn unreachable_goals(&self) -> &[GroundAtom] {
        &self.unreachable_goals
    }
    pub fn operator_name(&self, operator: usize) -> &str {
        &self.operator_names[operator]
    }
    pub fn object_name(&self, object: u32) -> &str {
        &self.object_names[object as usize]
    }
    /// `name(arg, ...)` of an action, for logs and messages.
    pub fn action_name(&self, id: ActionId) -> String {
        let a = &self.actions[id as usize];
        let args: Vec<&str> = a.args.iter().map(|&o| self.object_name(o)).collect();
        format!("{}({})", self.operator_name(a.operator), args.join(", "))
    }
    /// Actions with `f` among their positive preconditions.
    pub fn precondition_of(&self, f: FactId) -> &[ActionId] {
        let s = self.pre_of_start[f as usize] as usize;
        let e = self.pre_of_start[f as usize + 1] as usize;
        &self.pre_of[s..e]
    }
    /// Actions without positive preconditions.
    pub fn free_actions(&self) -> &[ActionId] {
        &self.free_actions
    }

    /// Clears `out` and fills it with the actions applicable in `state`, sorted by id.
    /// Only actions whose first precondition holds are tested, so the cost follows the
    /// state's facts rather than the number of actions.
    pub fn applicable_actions(&self, state: &[u64], out: &mut Vec<ActionId>) {
        out.clear();
        out.extend(
            self.free_actions
                .iter()
                .copied()
                .filter(|&a| self.is_applicable(state, a)),
        );
        for (w, &bits) in state.iter().enumerate() {
            let mut bits = bits;
            while bits != 0 {
                let f = w * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let (s, e) = (
                    self.first_pre_start[f] as usize,
                    self.first_pre_start[f + 1] as usize,
                );
                out.extend(
                    self.first_pre[s..e]
                        .iter()
                        .copied()
                        .filter(|&a| self.is_applicable(state, a)),
                );
            }
        }
        out.sort_unstable();
    }

    /// Number of `u64` words in a state bitset.
    pub fn words(&self) -> usize {
        self.words
    }
    /// The initial state as a bitset over fact ids.
    pub fn initial_state(&self) -> Vec<u64> {
        let mut s = vec![0u64; self.words];
        for &f in &self.init {
            set_bit(&mut s, f);
        }
        s
    }
    pub fn is_applicable(&self, state: &[u64], a: ActionId) -> bool {
        let a = &self.actions[a as usize];
        a.pre_pos.iter().all(|&f| has_bit(state, f))
            && !a.pre_neg.iter().any(|&f| has_bit(state, f))
    }
    /// Writes the successor of `state` under `a` into `out` (no applicability check).
    pub fn apply_into(&self, state: &[u64], a: ActionId, out: &mut [u64]) {
        out.copy_from_slice(state);
        let a = &self.actions[a as usize];
        for &f in &a.del {
            out[(f / 64) as usize] &= !(1u64 << (f % 64));
        }
        for &f in &a.add {
            set_bit(out, f);
        }
    }
    /// Replays `actions` from the initial state; returns the final state, or the index
    /// of the first action that is not applicable.
    pub fn simulate(&self, actions: &[ActionId]) -> Result<Vec<u64>, usize> {
        let mut s = self.initial_state();
        let mut next = s.clone();
        for (i, &a) in actions.iter().enumerate() {
            if a as usize >= self.actions.len() || !self.is_applicable(&s, a) {
                return Err(i);
            }
            self.apply_into(&s, a, &mut next);
            std::mem::swap(&mut s, &mut next);
        }
        Ok(s)
    }

    /// The facts true in `state`, in fact-id order.
    pub fn decode_state(&self, state: &[u64]) -> Vec<GroundAtom> {
        (0..self.facts.len() as FactId)
            .filter(|&f| has_bit(state, f))
            .map(|f| self.facts[f as usize].clone())
            .collect()
    }

    pub fn is_goal_state(&self, state: &[u64]) -> bool {
        self.unreachable_goals.is_empty() && self.goal.iter().all(|&f| has_bit(state, f))
    }

    /// Adds facts that are already interned to the initial state without re-grounding.
    /// Correct because the reachable set cannot grow when init gains a fact that is
    /// already reachable.
    pub(crate) fn add_interned_init(&mut self, facts: &[FactId]) {
        self.init.extend_from_slice(facts);
        self.init.sort_unstable();
        self.init.dedup();
    }
}

#[inline]
pub(crate) fn has_bit(s: &[u64], f: FactId) -> bool {
    s[(f / 64) as usize] & (1u64 << (f % 64)) != 0
}

#[inline]
pub(crate) fn set_bit(s: &mut [u64], f: FactId) {
    s[(f / 64) as usize] |= 1u64 << (f % 64);
}

// ---------------------------------------------------------------- grounding

struct FactTable {
    keys: Vec<Vec<u32>>,
    index: HashMap<Vec<u32>, FactId>,
    by_pred: Vec<Vec<FactId>>,
}

impl FactTable {
    fn intern(&mut self, key: &[u32]) -> (FactId, bool) {
        if let Some(&id) = self.index.get(key) {
            return (id, false);
        }
        let id = self.keys.len() as FactId;
        self.keys.push(key.to_vec());
        self.index.insert(key.to_vec(), id);
        self.by_pred[key[0] as usize].push(id);
        (id, true)
    }
}

fn instantiate(atom: &CAtom, binding: &[u32], bound: u32, out: &mut Vec<u32>) {
    out.clear();
    out.push(atom.pred);
    for t in &atom.args {
        out.push(match *t {
            CTerm::Param(i) => binding[i],
            CTerm::Obj(o) => o,
            CTerm::Bound => bound,
        });
    }
}

const UNBOUND: u32 = u32::MAX;

/// Enumerates bindings of `op` whose positive preconditions hold in `facts`,
/// appending each complete binding to `out` and counting them (a nullary operator
/// has empty bindings, so the count is what tells its successes apart).
struct Matcher<'a> {
    op: &'a COp,
    facts: &'a FactTable,
    obj_ok: &'a dyn Fn(u32, usize) -> bool,
    objects_of_type: &'a [Vec<u32>],
    trail: Vec<usize>,
    out: Vec<u32>,
    count: usize,
}

impl Matcher<'_> {
    fn run(&mut self, k: usize, binding: &mut [u32]) {
        let op = self.op;
        let facts = self.facts;
        if k == op.pos.len() {
            self.fill_unbound(0, binding);
            return;
        }
        let atom = &op.pos[k];
        for &f in &facts.by_pred[atom.pred as usize] {
            let key = &facts.keys[f as usize];
            let mark = self.trail.len();
            let mut ok = true;
            for (j, t) in atom.args.iter().enumerate() {
                let o = key[j + 1];
                ok = match *t {
                    CTerm::Obj(c) => c == o,
                    CTerm::Param(p) if binding[p] == UNBOUND => {
                        let fits = (self.obj_ok)(o, op.params[p]);
                        if fits {
                            binding[p] = o;
                            self.trail.push(p);
                        }
                        fits
                    }
                    CTerm::Param(p) => binding[p] == o,
                    // Positive preconditions are never quantified.
                    CTerm::Bound => false,
                };
                if !ok {
                    break;
                }
            }
            if ok {
                self.run(k + 1, binding);
            }
            for p in self.trail.drain(mark..) {
                binding[p] = UNBOUND;
            }
        }
    }

    fn fill_unbound(&mut self, p: usize, binding: &mut [u32]) {
        if p == binding.len() {
            self.out.extend_from_slice(binding);
            self.count += 1;
            return;
        }
        if binding[p] != UNBOUND {
            self.fill_unbound(p + 1, binding);
            return;
        }
        let objects_of_type = self.objects_of_type;
        for &o in &objects_of_type[self.op.params[p]] {
            binding[p] = o;
            self.fill_unbound(p + 1, binding);
        }
        binding[p] = UNBOUND;
    }
}

/// Type-checks `domain` and `problem`, then grounds the actions reachable from the
/// initial state in the delete relaxation (see the module documentation).
pub fn ground(domain: &StripsDomain, problem: &StripsProblem) -> Result<GroundTask, SymbolicError> {
    let comp = Compiler::new(domain, Some(problem))?;
    let ops = domain
        .operators
        .iter()
        .map(|op| comp.operator(op))
        .collect::<Result<Vec<_>, _>>()?;
    let (_, obj_types) = comp
        .objects
        .as_ref()
        .expect("compiler built with a problem");
    let n_types = comp.types.names.len();
    let mut objects_of_type = vec![Vec::new(); n_types];
    let mut obj_type_ok = vec![false; n_types * obj_types.len()];
    for (o, &ot) in obj_types.iter().enumerate() {
        for (t, list) in objects_of_type.iter_mut().enumerate() {
            if comp.types.is_subtype(ot, t) {
                list.push(o as u32);
                obj_type_ok[t * obj_types.len() + o] = true;
            }
        }
    }
    let n_obj = obj_types.len();
    let obj_ok = |o: u32, t: usize| obj_type_ok[t * n_obj + o as usize];

    let mut facts = FactTable {
        keys: Vec::new(),
        index: HashMap::new(),
        by_pred: vec![Vec::new(); comp.pred_params.len()],
    };
    let mut init = Vec::with_capacity(problem.init.len());
    for (i, a) in problem.init.iter().enumerate() {
        let key = comp.ground_atom(a, Section::Init, i)?;
        init.push(facts.intern(&key).0);
    }
    let mut goal_keys = Vec::with_capacity(problem.goal.len());
    for (i, a) in problem.goal.iter().enumerate() {
        goal_keys.push(comp.ground_atom(a, Section::Goal, i)?);
    }

    // Relaxed reachability fixpoint.
    struct Pending {
        op: usize,
        args: Vec<u32>,
        pre_pos: Vec<FactId>,
        add: Vec<FactId>,
    }
    let mut pending: Vec<Pending> = Vec::new();
    let mut seen: HashSet<Vec<u32>> = HashSet::new();
    let mut scratch = Vec::new();
    let mut key = Vec::new();
    loop {
        let facts_before = facts.keys.len();
        for (oi, op) in ops.iter().enumerate() {
            let mut m = Matcher {
                op,
                facts: &facts,
                obj_ok: &obj_ok,
                objects_of_type: &objects_of_type,
                trail: Vec::new(),
                out: std::mem::take(&mut scratch),
                count: 0,
            };
            m.out.clear();
            let mut binding = vec![UNBOUND; op.params.len()];
            m.run(0, &mut binding);
            let count = m.count;
            let bindings = m.out;
            let stride = op.params.len();
            for b in 0..count {
                let args = &bindings[b * stride..(b + 1) * stride];
                key.clear();
                key.push(oi as u32);
                key.extend_from_slice(args);
                if !seen.insert(key.clone()) {
                    continue;
                }
                if pending.len() >= MAX_GROUND_ACTIONS {
                    return Err(SymbolicError::TooManyActions {
                        operator: domain.operators[oi].name.clone(),
                        limit: MAX_GROUND_ACTIONS,
                    });
                }
                let mut pre_pos = Vec::with_capacity(op.pos.len());
                for a in &op.pos {
                    instantiate(a, args, UNBOUND, &mut key);
                    // Matched against existing facts, so the key is interned already.
                    pre_pos.push(facts.intern(&key).0);
                }
                let mut add = Vec::with_capacity(op.add.len());
                for a in &op.add {
                    instantiate(a, args, UNBOUND, &mut key);
                    add.push(facts.intern(&key).0);
                }
                pending.push(Pending {
                    op: oi,
                    args: args.to_vec(),
                    pre_pos,
                    add,
                });
            }
            scratch = bindings;
        }
        if facts.keys.len() == facts_before {
            break;
        }
    }

    // Finalise: negative preconditions and deletes on reachable facts only.
    pending.sort_by(|a, b| (a.op, &a.args).cmp(&(b.op, &b.args)));
    let lookup = |key: &[u32]| facts.index.get(key).copied();
    let mut actions = Vec::with_capacity(pending.len());
    for p in pending {
        let op = &ops[p.op];
        let mut pre_neg = Vec::new();
        for a in &op.neg {
            instantiate(a, &p.args, UNBOUND, &mut key);
            pre_neg.extend(lookup(&key));
        }
        for (ty, a) in &op.forall_neg {
            for &o in &objects_of_type[*ty] {
                instantiate(a, &p.args, o, &mut key);
                pre_neg.extend(lookup(&key));
            }
        }
        let mut del = Vec::new();
        for a in &op.del {
            instantiate(a, &p.args, UNBOUND, &mut key);
            del.extend(lookup(&key));
        }
        for (ty, a) in &op.del_forall {
            for &o in &objects_of_type[*ty] {
                instantiate(a, &p.args, o, &mut key);
                del.extend(lookup(&key));
            }
        }
        let mut pre_pos = p.pre_pos;
        let mut add = p.add;
        for v in [&mut pre_pos, &mut pre_neg, &mut add, &mut del] {
            v.sort_unstable();
            v.dedup();
        }
        if pre_neg.iter().any(|f| pre_pos.binary_search(f).is_ok()) {
            continue; // requires a fact both true and false: never applicable
        }
        del.retain(|f| add.binary_search(f).is_err());
        actions.push(GroundAction {
            operator: p.op,
            args: p.args,
            pre_pos,
            pre_neg,
            add,
            del,
        });
    }

    let n_facts = facts.keys.len();
    let mut goal = Vec::new();
    let mut unreachable_goals = Vec::new();
    for (k, atom) in goal_keys.iter().zip(&problem.goal) {
        match lookup(k) {
            Some(f) => goal.push(f),
            None => unreachable_goals.push(atom.clone()),
        }
    }
    goal.sort_unstable();
    goal.dedup();
    let mut is_goal = vec![false; n_facts];
    for &g in &goal {
        is_goal[g as usize] = true;
    }
    init.sort_unstable();
    init.dedup();

    let mut pre_of_start = vec![0u32; n_facts + 1];
    let mut free_actions = Vec::new();
    for (i, a) in actions.iter().enumerate() {
        if a.pre_pos.is_empty() {
            free_actions.push(i as ActionId);
        }
        for &f in &a.pre_pos {
            pre_of_start[f as usize + 1] += 1;
        }
    }
    for f in 0..n_facts {
        pre_of_start[f + 1] += pre_of_start[f];
    }
    let mut fill = pre_of_start.clone();
    let mut pre_of = vec![0; pre_of_start[n_facts] as usize];
    for (i, a) in actions.iter().enumerate() {
        for &f in &a.pre_pos {
            pre_of[fill[f as usize] as usize] = i as ActionId;
            fill[f as usize] += 1;
        }
    }

    let mut first_pre_start = vec![0u32; n_facts + 1];
    for a in &actions {
        if let Some(&f) = a.pre_pos.first() {
            first_pre_start[f as usize + 1] += 1;
        }
    }
    for f in 0..n_facts {
        first_pre_start[f + 1] += first_pre_start[f];
    }
    let mut fill = first_pre_start.clone();
    let mut first_pre = vec![0; first_pre_start[n_facts] as usize];
    for (i, a) in actions.iter().enumerate() {
        if let Some(&f) = a.pre_pos.first() {
            first_pre[fill[f as usize] as usize] = i as ActionId;
            fill[f as usize] += 1;
        }
    }

    let object_names: Vec<String> = problem.objects.iter().map(|(n, _)| n.clone()).collect();
    let fact_atoms: Vec<GroundAtom> = facts
        .keys
        .iter()
        .map(|k| GroundAtom {
            predicate: domain.predicates[k[0] as usize].name.clone(),
            args: k[1..]
                .iter()
                .map(|&o| object_names[o as usize].clone())
                .collect(),
        })
        .collect();
    let fact_ids = fact_atoms
        .iter()
        .enumerate()
        .map(|(i, a)| (a.clone(), i as FactId))
        .collect();
    log::debug!("grounded {} facts, {} actions", n_facts, actions.len());
    Ok(GroundTask {
        operator_names: domain.operators.iter().map(|o| o.name.clone()).collect(),
        object_names,
        facts: fact_atoms,
        fact_ids,
        actions,
        init,
        goal,
        is_goal,
        unreachable_goals,
        pre_of_start,
        pre_of,
        free_actions,
        first_pre_start,
        first_pre,
        words: n_facts.div_ceil(64).max(1),
    })
}

/// If some goal fluent cannot be reached even in the relaxation (no operator can
/// achieve it from the initial state), names the first one, e.g. `OnTable(o1, side)`.
pub fn first_unachievable_goal(task: &GroundTask) -> Option<String> {
    task.unreachable_goals.first().map(|a| a.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{tabletop_domain, tabletop_problem};
    use crate::model::Literal;

    #[test]
    fn reachability_prunes_unreachable_actions_and_facts() {
        let task = ground(&tabletop_domain(), &tabletop_problem(3)).unwrap();
        // moveToGrasp, moveToPlace, place: one per item; grasp from `start` and from
        // `goal` (reachable via place) but never from `side`.
        assert_eq!(task.num_actions(), 3 + 3 + 3 + 2 * 3);
        for a in 0..task.num_actions() as ActionId {
            assert!(
                !task.action_name(a).contains("side"),
                "{}",
                task.action_name(a)
            );
        }
        assert!(
            task.fact_id(&GroundAtom::new("OnTable", ["o1", "side"]))
                .is_none()
        );
        assert!(
            task.fact_id(&GroundAtom::new("obstructs", ["o1", "o2"]))
                .is_none()
        );
        assert!(task.unreachable_goals().is_empty());
    }

    #[test]
    fn negative_preconditions_on_unreachable_facts_are_dropped() {
        let mut problem = tabletop_problem(2);
        problem
            .init
            .push(GroundAtom::new("obstructs", ["o2", "o1"]));
        let task = ground(&tabletop_domain(), &problem).unwrap();
        let obs = task
            .fact_id(&GroundAtom::new("obstructs", ["o2", "o1"]))
            .unwrap();
        let name = |a: &GroundAction| {
            format!(
                "{}({})",
                task.operator_name(a.operator),
                task.object_name(a.args[0])
            )
        };
        let m1 = task
            .actions()
            .iter()
            .find(|a| name(a) == "moveToGrasp(o1)")
            .unwrap();
        let m2 = task
            .actions()
            .iter()
            .find(|a| name(a) == "moveToGrasp(o2)")
            .unwrap();
        assert!(m1.pre_neg.contains(&obs));
        // forall ?x: not AtGraspPose(?x) (2 facts) + not OnTable(o, goal) (+ obstruction for o1).
        assert_eq!(m1.pre_neg.len(), 4);
        assert_eq!(m2.pre_neg.len(), 3);
        // grasp(o2, _) deletes the obstruction it caused (quantified delete).
        let g2 = task
            .actions()
            .iter()
            .find(|a| name(a) == "grasp(o2)")
            .unwrap();
        assert!(g2.del.contains(&obs));
        for a in task.actions() {
            assert!(a.pre_pos.windows(2).all(|w| w[0] < w[1]));
            assert!(a.del.iter().all(|f| !a.add.contains(f)));
        }
    }

    #[test]
    fn nullary_operators_ground_once() {
        use crate::model::{Atom, StripsDomain, OperatorDef, PredicateDef, StripsProblem};
        let domain = StripsDomain {
            types: vec![],
            predicates: vec![
                PredicateDef::new("p", Vec::<String>::new()),
                PredicateDef::new("q", Vec::<String>::new()),
            ],
            operators: vec![
                OperatorDef::new("go")
                    .pre(Literal::Pos(Atom::new("p", [])))
                    .add_effect(Atom::new("q", [])),
            ],
        };
        let problem = StripsProblem {
            objects: vec![],
            init: vec![GroundAtom::new("p", Vec::<String>::new())],
            goal: vec![GroundAtom::new("q", Vec::<String>::new())],
        };
        let task = ground(&domain, &problem).unwrap();
        assert_eq!(task.num_actions(), 1);
        let problem = StripsProblem {
            init: vec![],
            ..problem
        };
        let task = ground(&domain, &problem).unwrap();
        assert_eq!(task.num_actions(), 0);
        assert_eq!(first_unachievable_goal(&task).as_deref(), Some("q()"));
    }

    #[test]
    fn applicable_actions_match_a_linear_scan() {
        let (d, p) = crate::fixtures::gripper(3);
        for task in [
            ground(&d, &p).unwrap(),
            ground(&tabletop_domain(), &tabletop_problem(4)).unwrap(),
        ] {
            let mut s = task.initial_state();
            let mut next = s.clone();
            let mut fast = Vec::new();
            // A deterministic walk: take the (k mod n)-th applicable action.
            for k in 0..40usize {
                task.applicable_actions(&s, &mut fast);
                let slow: Vec<ActionId> = (0..task.num_actions() as ActionId)
                    .filter(|&a| task.is_applicable(&s, a))
                    .collect();
                assert_eq!(fast, slow);
                if slow.is_empty() {
                    break;
                }
                task.apply_into(&s, slow[(k * 7) % slow.len()], &mut next);
                s.copy_from_slice(&next);
            }
        }
    }
}
