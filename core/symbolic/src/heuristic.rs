//! The FF heuristic h_FF (Hoffmann & Nebel 2001): build the relaxed planning graph
//! from a state, extract a relaxed plan backwards, and return its length; the
//! applicable actions that achieve a level-1 subgoal of that relaxed plan are the
//! "helpful actions".
//!
//! The relaxation ignores delete effects and negative preconditions (both only ever
//! make fewer actions applicable), so h = ∞ proves a dead end and search may prune it.
//! Helpful actions, in contrast, are filtered against the real state, negative
//! preconditions included, because search applies them.
//!
//! All buffers live in [`FfHeuristic`] and are reused: one evaluation allocates
//! nothing once the buffers have reached the task's size.

use crate::ground::{ActionId, FactId, GroundTask, has_bit};

const INF: u32 = u32::MAX;

/// Reusable workspace for h_FF evaluations on one [`GroundTask`].
#[derive(Debug, Clone, Default)]
pub struct FfHeuristic {
    fact_level: Vec<u32>,
    achiever: Vec<ActionId>,
    counter: Vec<u32>,
    difficulty: Vec<u32>,
    layer_facts: Vec<FactId>,
    next_facts: Vec<FactId>,
    layer_actions: Vec<ActionId>,
    level0_actions: Vec<ActionId>,
    buckets: Vec<Vec<FactId>>,
    subgoal_mark: Vec<u32>,
    achieved_mark: Vec<u32>,
    selected_mark: Vec<u32>,
    epoch: u32,
    evaluations: u64,
}

impl FfHeuristic {
    pub fn new(task: &GroundTask) -> Self {
        let mut h = Self::default();
        h.resize(task);
        h
    }

    fn resize(&mut self, task: &GroundTask) {
        let (nf, na) = (task.num_facts(), task.num_actions());
        self.fact_level.resize(nf, INF);
        self.achiever.resize(nf, 0);
        self.subgoal_mark.resize(nf, 0);
        self.achieved_mark.resize(nf, 0);
        self.counter.resize(na, 0);
        self.difficulty.resize(na, 0);
        self.selected_mark.resize(na, 0);
    }

    /// Number of evaluations made with this workspace.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// h_FF of `state`, or `None` if the goal is unreachable even in the relaxation
    /// (a proven dead end). When `helpful` is given it is cleared and filled with the
    /// helpful actions of `state`, sorted by action id.
    pub fn evaluate(
        &mut self,
        task: &GroundTask,
        state: &[u64],
        helpful: Option<&mut Vec<ActionId>>,
    ) -> Option<u32> {
        self.evaluations += 1;
        if self.fact_level.len() != task.num_facts() || self.counter.len() != task.num_actions() {
            self.resize(task);
        }
        if !task.unreachable_goals().is_empty() {
            return None;
        }
        let mut helpful = helpful;
        if let Some(h) = helpful.as_deref_mut() {
            h.clear();
        }
        self.fact_level.fill(INF);
        for (c, a) in self.counter.iter_mut().zip(task.actions()) {
            *c = a.pre_pos.len() as u32;
        }
        self.layer_facts.clear();
        self.next_facts.clear();
        self.layer_actions.clear();
        self.level0_actions.clear();

        for (w, &bits) in state.iter().enumerate() {
            let mut bits = bits;
            while bits != 0 {
                let f = (w * 64) as u32 + bits.trailing_zeros();
                bits &= bits - 1;
                self.fact_level[f as usize] = 0;
                self.layer_facts.push(f);
            }
        }
        let mut goals_left = task
            .goal()
            .iter()
            .filter(|&&g| self.fact_level[g as usize] == INF)
            .count();
        if goals_left == 0 {
            return Some(0);
        }
        self.layer_actions.extend_from_slice(task.free_actions());

        // Forward: relaxed planning graph, layer by layer.
        let mut level = 0u32;
        loop {
            for &f in &self.layer_facts {
                for &a in task.precondition_of(f) {
                    let c = &mut self.counter[a as usize];
                    *c -= 1;
                    if *c == 0 {
                        self.layer_actions.push(a);
                    }
                }
            }
            if self.layer_actions.is_empty() {
                return None;
            }
            if level == 0 {
                self.level0_actions.extend_from_slice(&self.layer_actions);
            }
            for &a in &self.layer_actions {
                let act = task.action(a);
                let d: u32 = act
                    .pre_pos
                    .iter()
                    .map(|&p| self.fact_level[p as usize])
                    .sum();
                self.difficulty[a as usize] = d;
                for &f in &act.add {
                    let fl = &mut self.fact_level[f as usize];
                    if *fl == INF {
                        *fl = level + 1;
                        self.achiever[f as usize] = a;
                        self.next_facts.push(f);
                        if task.is_goal_fact(f) {
                            goals_left -= 1;
                        }
                    } else if *fl == level + 1
                        && d < self.difficulty[self.achiever[f as usize] as usize]
                    {
                        // FF's difficulty tie-break: prefer the achiever with easier preconditions.
                        self.achiever[f as usize] = a;
                    }
                }
            }
            self.layer_actions.clear();
            std::mem::swap(&mut self.layer_facts, &mut self.next_facts);
            self.next_facts.clear();
            level += 1;
            if goals_left == 0 {
                break;
            }
            if self.layer_facts.is_empty() {
                return None;
            }
        }

        // Backward: relaxed plan extraction, highest level first.
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            // Marks from 2^32 evaluations ago could alias: reset them once.
            self.subgoal_mark.fill(0);
            self.achieved_mark.fill(0);
            self.selected_mark.fill(0);
            self.epoch = 1;
        }
        let epoch = self.epoch;
        let top = level as usize;
        if self.buckets.len() <= top {
            self.buckets.resize_with(top + 1, Vec::new);
        }
        for b in &mut self.buckets[..=top] {
            b.clear();
        }
        for &g in task.goal() {
            let l = self.fact_level[g as usize];
            if l > 0 && self.subgoal_mark[g as usize] != epoch {
                self.subgoal_mark[g as usize] = epoch;
                self.buckets[l as usize].push(g);
            }
        }
        let mut h = 0u32;
        for i in (1..=top).rev() {
            let mut k = 0;
            while k < self.buckets[i].len() {
                let g = self.buckets[i][k];
                k += 1;
                if self.achieved_mark[g as usize] == epoch {
                    continue;
                }
                let a = self.achiever[g as usize];
                if self.selected_mark[a as usize] == epoch {
                    continue;
                }
                self.selected_mark[a as usize] = epoch;
                h += 1;
                let act = task.action(a);
                for &p in &act.pre_pos {
                    let l = self.fact_level[p as usize];
                    if l > 0 && self.subgoal_mark[p as usize] != epoch {
                        self.subgoal_mark[p as usize] = epoch;
                        // Preconditions of a level-(i-1) action sit below level i.
                        self.buckets[l as usize].push(p);
                    }
                }
                for &f in &act.add {
                    self.achieved_mark[f as usize] = epoch;
                }
            }
        }

        if let Some(out) = helpful {
            // Level-1 subgoals are exactly the facts in bucket 1 (subgoal_mark set).
            for &a in &self.level0_actions {
                let act = task.action(a);
                if act.pre_neg.iter().any(|&f| has_bit(state, f)) {
                    continue;
                }
                if act.add.iter().any(|&f| {
                    self.fact_level[f as usize] == 1 && self.subgoal_mark[f as usize] == epoch
                }) {
                    out.push(a);
                }
            }
            out.sort_unstable();
        }
        Some(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{tabletop_domain, tabletop_problem};
    use crate::ground::ground;

    #[test]
    fn exact_on_pick_and_place_with_helpful_moves() {
        for n in [1, 3, 7] {
            let task = ground(&tabletop_domain(), &tabletop_problem(n)).unwrap();
            let mut h = FfHeuristic::new(&task);
            let mut helpful = Vec::new();
            let s = task.initial_state();
            assert_eq!(
                h.evaluate(&task, &s, Some(&mut helpful)),
                Some(4 * n as u32)
            );
            // Every applicable action (moveToGrasp of each item) is helpful.
            assert_eq!(helpful.len(), n);
            assert!(
                helpful
                    .iter()
                    .all(|&a| task.action_name(a).starts_with("moveToGrasp"))
            );
            assert!(helpful.iter().all(|&a| task.is_applicable(&s, a)));
            // Evaluating twice gives the same answer (buffers are reset correctly).
            assert_eq!(h.evaluate(&task, &s, None), Some(4 * n as u32));
        }
    }

    #[test]
    fn helpful_actions_respect_negative_preconditions() {
        let mut problem = tabletop_problem(2);
        problem
            .init
            .push(crate::model::GroundAtom::new("obstructs", ["o2", "o1"]));
        let task = ground(&tabletop_domain(), &problem).unwrap();
        let mut h = FfHeuristic::new(&task);
        let mut helpful = Vec::new();
        let s = task.initial_state();
        // The relaxation ignores the obstruction, so h is unchanged...
        assert_eq!(h.evaluate(&task, &s, Some(&mut helpful)), Some(8));
        // ...but moveToGrasp(o1) is not applicable and so not helpful.
        let names: Vec<String> = helpful.iter().map(|&a| task.action_name(a)).collect();
        assert_eq!(names, ["moveToGrasp(o2)"]);
    }

    #[test]
    fn goal_state_has_zero_and_dead_end_none() {
        let task = ground(&tabletop_domain(), &tabletop_problem(2)).unwrap();
        let mut h = FfHeuristic::new(&task);
        let mut s = vec![0u64; task.words()];
        for &g in task.goal() {
            crate::ground::set_bit(&mut s, g);
        }
        assert_eq!(h.evaluate(&task, &s, None), Some(0));
        // Empty state: no HandEmpty, nothing on a table, no way to start.
        let empty = vec![0u64; task.words()];
        assert_eq!(h.evaluate(&task, &empty, None), None);
    }
}
