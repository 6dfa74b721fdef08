//! State-space search on a [`GroundTask`]: FF's enforced hill-climbing with helpful
//! actions, its complete greedy best-first fallback, and a best-first enumeration of
//! goal-reaching paths used by the plan generator.
//!
//! States are bitsets over fact ids, interned in a [`StateRegistry`] (one flat buffer,
//! open addressing) so that each distinct state is stored and evaluated once.
//! Negative preconditions are checked against the real state in every search; only
//! the heuristic ignores them.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::time::{Duration, Instant};

use crate::ground::{ActionId, GroundTask};
use crate::heuristic::FfHeuristic;

const NONE: u32 = u32::MAX;

/// Interned states: ids are dense, in insertion order.
#[derive(Debug, Clone)]
pub struct StateRegistry {
    words: usize,
    data: Vec<u64>,
    table: Vec<u32>,
    len: usize,
}

impl StateRegistry {
    pub fn new(words: usize) -> Self {
        Self {
            words,
            data: Vec::new(),
            table: vec![NONE; 1024],
            len: 0,
        }
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn get(&self, id: u32) -> &[u64] {
        let s = id as usize * self.words;
        &self.data[s..s + self.words]
    }

    fn hash(s: &[u64]) -> u64 {
        // Multiply-xorshift mix: states differ in few bits, so every word must spread.
        let mut h = 0x9E37_79B9_7F4A_7C15u64;
        for &w in s {
            h = (h ^ w).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            h ^= h >> 31;
        }
        h
    }

    /// Returns the id of `s` and whether it was new.
    pub fn insert(&mut self, s: &[u64]) -> (u32, bool) {
        debug_assert_eq!(s.len(), self.words);
        if (self.len + 1) * 2 > self.table.len() {
            self.grow();
        }
        let mask = self.table.len() - 1;
        let mut i = Self::hash(s) as usize & mask;
        loop {
            let id = self.table[i];
            if id == NONE {
                let new = self.len as u32;
                self.table[i] = new;
                self.data.extend_from_slice(s);
                self.len += 1;
                return (new, true);
            }
            if self.get(id) == s {
                return (id, false);
            }
            i = (i + 1) & mask;
        }
    }

    fn grow(&mut self) {
        let cap = self.table.len() * 2;
        let mut table = vec![NONE; cap];
        for id in 0..self.len as u32 {
            let mut i = Self::hash(self.get(id)) as usize & (cap - 1);
            while table[i] != NONE {
                i = (i + 1) & (cap - 1);
            }
            table[i] = id;
        }
        self.table = table;
    }
}

/// Effort of one search call.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FfStats {
    /// States whose successors were generated.
    pub expanded: u64,
    /// Heuristic evaluations.
    pub evaluated: u64,
    /// Successor states generated.
    pub generated: u64,
    /// Whether enforced hill-climbing failed and the complete search ran.
    pub fell_back_to_best_first: bool,
    pub elapsed: Duration,
}

impl FfStats {
    pub fn accumulate(&mut self, other: &FfStats) {
        self.expanded += other.expanded;
        self.evaluated += other.evaluated;
        self.generated += other.generated;
        self.fell_back_to_best_first |= other.fell_back_to_best_first;
        self.elapsed += other.elapsed;
    }
}

/// How a search ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FfOutcome {
    /// A plan: action ids of the task searched.
    Plan(Vec<ActionId>),
    /// The reachable state space holds no goal state (proved).
    Unsolvable,
    /// `max_expansions` was reached first.
    LimitReached,
}

/// Limits and options of [`ff_plan`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FfConfig {
    /// Run enforced hill-climbing first (FF's default); if false, only best-first.
    pub enforced_hill_climbing: bool,
    /// Total state expansions allowed (both phases together).
    pub max_expansions: u64,
}

impl Default for FfConfig {
    fn default() -> Self {
        Self {
            enforced_hill_climbing: true,
            max_expansions: 5_000_000,
        }
    }
}

/// FF: enforced hill-climbing restricted to helpful actions, then, if that fails,
/// greedy best-first search on h_FF over all actions. The fallback is complete: it
/// keeps every non-dead-end state it reaches (h_FF = ∞ only on proven dead ends), so
/// it reports [`FfOutcome::Unsolvable`] only when the reachable space is exhausted.
pub fn ff_plan(
    task: &GroundTask,
    heuristic: &mut FfHeuristic,
    config: &FfConfig,
) -> (FfOutcome, FfStats) {
    let start = Instant::now();
    let mut stats = FfStats::default();
    let init = task.initial_state();
    if task.is_goal_state(&init) {
        stats.elapsed = start.elapsed();
        return (FfOutcome::Plan(Vec::new()), stats);
    }
    let outcome = if config.enforced_hill_climbing {
        match enforced_hill_climbing(task, heuristic, &init, config, &mut stats) {
            Some(FfOutcome::Plan(mut plan)) => {
                // Each breadth-first step may pass through states an earlier step
                // visited; cut such loops out.
                remove_state_cycles(task, &mut plan);
                FfOutcome::Plan(plan)
            }
            Some(outcome) => outcome,
            None => {
                stats.fell_back_to_best_first = true;
                greedy_best_first(task, heuristic, &init, config, &mut stats)
            }
        }
    } else {
        greedy_best_first(task, heuristic, &init, config, &mut stats)
    };
    stats.elapsed = start.elapsed();
    (outcome, stats)
}

/// Shortens an applicable plan by cutting out every segment that returns to a state
/// visited before (the rest stays applicable: it starts from the same state).
pub fn remove_state_cycles(task: &GroundTask, plan: &mut Vec<ActionId>) {
    let mut reg = StateRegistry::new(task.words());
    // `path[i]` is the state after the first `i` kept steps; `position_of[id]` where a
    // state was last put on the path (stale once cut, hence the check against `path`).
    let mut path: Vec<u32> = Vec::with_capacity(plan.len() + 1);
    let mut position_of: Vec<usize> = Vec::with_capacity(plan.len() + 1);
    let mut state = task.initial_state();
    let mut next = state.clone();
    reg.insert(&state);
    position_of.push(0);
    path.push(0);
    let mut kept: Vec<ActionId> = Vec::with_capacity(plan.len());
    for &a in plan.iter() {
        task.apply_into(&state, a, &mut next);
        std::mem::swap(&mut state, &mut next);
        let (id, new) = reg.insert(&state);
        if new {
            position_of.push(0);
        }
        let p = position_of[id as usize];
        if !new && path.get(p) == Some(&id) {
            kept.truncate(p);
            path.truncate(p + 1);
        } else {
            kept.push(a);
            position_of[id as usize] = kept.len();
            path.push(id);
        }
    }
    *plan = kept;
}

struct EhcNode {
    state: u32,
    parent: u32,
    action: ActionId,
    helpful: (u32, u32),
}

/// `None` when hill-climbing got stuck (the caller falls back); `Some` otherwise.
fn enforced_hill_climbing(
    task: &GroundTask,
    heuristic: &mut FfHeuristic,
    init: &[u64],
    config: &FfConfig,
    stats: &mut FfStats,
) -> Option<FfOutcome> {
    let mut reg = StateRegistry::new(task.words());
    let mut helpful = Vec::new();
    stats.evaluated += 1;
    let Some(mut cur_h) = heuristic.evaluate(task, init, Some(&mut helpful)) else {
        return Some(FfOutcome::Unsolvable); // relaxed dead end: proven unsolvable
    };
    let (mut cur, _) = reg.insert(init);
    let mut cur_helpful = helpful.clone();
    let mut path = Vec::new();
    let mut visited: Vec<u32> = Vec::new();
    let mut iteration = 0u32;
    let mut nodes: Vec<EhcNode> = Vec::new();
    let mut arena: Vec<ActionId> = Vec::new();
    let mut queue = VecDeque::new();
    let mut parent_state = vec![0u64; task.words()];
    let mut child = vec![0u64; task.words()];
    while cur_h > 0 {
        iteration += 1;
        nodes.clear();
        arena.clear();
        queue.clear();
        arena.extend_from_slice(&cur_helpful);
        nodes.push(EhcNode {
            state: cur,
            parent: NONE,
            action: NONE,
            helpful: (0, arena.len() as u32),
        });
        visited.resize(reg.len(), 0);
        visited[cur as usize] = iteration;
        queue.push_back(0u32);
        let mut found = None;
        'bfs: while let Some(n) = queue.pop_front() {
            if stats.expanded >= config.max_expansions {
                return Some(FfOutcome::LimitReached);
            }
            stats.expanded += 1;
            parent_state.copy_from_slice(reg.get(nodes[n as usize].state));
            let (hs, he) = nodes[n as usize].helpful;
            for i in hs..he {
                let a = arena[i as usize];
                task.apply_into(&parent_state, a, &mut child);
                stats.generated += 1;
                let (cid, _) = reg.insert(&child);
                visited.resize(reg.len(), 0);
                if visited[cid as usize] == iteration {
                    continue;
                }
                visited[cid as usize] = iteration;
                stats.evaluated += 1;
                let Some(h) = heuristic.evaluate(task, &child, Some(&mut helpful)) else {
                    continue;
                };
                let start = arena.len() as u32;
                arena.extend_from_slice(&helpful);
                nodes.push(EhcNode {
                    state: cid,
                    parent: n,
                    action: a,
                    helpful: (start, arena.len() as u32),
                });
                let id = (nodes.len() - 1) as u32;
                if h < cur_h {
                    found = Some((id, h));
                    break 'bfs;
                }
                queue.push_back(id);
            }
        }
        let (id, h) = found?;
        let mark = path.len();
        let mut n = id;
        while nodes[n as usize].parent != NONE {
            path.push(nodes[n as usize].action);
            n = nodes[n as usize].parent;
        }
        path[mark..].reverse();
        let node = &nodes[id as usize];
        cur = node.state;
        cur_h = h;
        cur_helpful.clear();
        cur_helpful.extend_from_slice(&arena[node.helpful.0 as usize..node.helpful.1 as usize]);
    }
    Some(FfOutcome::Plan(path))
}

fn greedy_best_first(
    task: &GroundTask,
    heuristic: &mut FfHeuristic,
    init: &[u64],
    config: &FfConfig,
    stats: &mut FfStats,
) -> FfOutcome {
    let mut reg = StateRegistry::new(task.words());
    let (root, _) = reg.insert(init);
    let mut parent: Vec<u32> = vec![NONE];
    let mut via: Vec<ActionId> = vec![NONE];
    let mut closed: Vec<bool> = vec![false];
    stats.evaluated += 1;
    let Some(h0) = heuristic.evaluate(task, init, None) else {
        return FfOutcome::Unsolvable;
    };
    let mut open = BinaryHeap::new();
    let mut seq = 0u64;
    open.push(Reverse((h0, seq, root)));
    let mut state = vec![0u64; task.words()];
    let mut child = vec![0u64; task.words()];
    let mut applicable = Vec::new();
    let reconstruct = |parent: &[u32], via: &[ActionId], mut s: u32| {
        let mut plan = Vec::new();
        while parent[s as usize] != NONE {
            plan.push(via[s as usize]);
            s = parent[s as usize];
        }
        plan.reverse();
        plan
    };
    while let Some(Reverse((_, _, sid))) = open.pop() {
        if closed[sid as usize] {
            continue;
        }
        closed[sid as usize] = true;
        if stats.expanded >= config.max_expansions {
            return FfOutcome::LimitReached;
        }
        stats.expanded += 1;
        state.copy_from_slice(reg.get(sid));
        task.applicable_actions(&state, &mut applicable);
        for &a in &applicable {
            task.apply_into(&state, a, &mut child);
            stats.generated += 1;
            let (cid, new) = reg.insert(&child);
            if !new {
                continue;
            }
            parent.push(sid);
            via.push(a);
            closed.push(false);
            if task.is_goal_state(&child) {
                return FfOutcome::Plan(reconstruct(&parent, &via, cid));
            }
            stats.evaluated += 1;
            if let Some(h) = heuristic.evaluate(task, &child, None) {
                seq += 1;
                open.push(Reverse((h, seq, cid)));
            }
        }
    }
    FfOutcome::Unsolvable
}

/// Options of [`PlanEnumerator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnumerationConfig {
    /// Nodes are ordered by `g + weight * h_FF` (ties: lower h, then first generated).
    pub weight: u32,
    /// Drop a path when a strictly shorter path to one of its states is known. Every
    /// prefix of a returned plan is then a shortest known path to its state, so the
    /// plans are the shortest routes to each goal state, all equally short
    /// alternatives included (other object orders, other grippers). Plans with detours
    /// are never produced; without pruning they are, after the shorter ones, and
    /// paths are only kept simple (no state twice). Pruning also bounds the work:
    /// without it the number of paths grows with every transposition.
    pub prune_dominated: bool,
    /// Search nodes allowed before giving up (memory bound).
    pub max_nodes: usize,
    /// Expansions allowed per [`PlanEnumerator::next_plan`] call (time bound). When
    /// they run out the call ends with [`EnumerationEnd::CallBudget`] and the next call
    /// resumes where this one stopped.
    pub max_expansions_per_call: u64,
    /// Spread successive plans over different first steps: the search keeps one
    /// frontier per first action and, among frontiers whose best `f` is the global
    /// minimum, takes turns (round-robin). Plans still come out shortest first, but
    /// equally short ones alternate their first step (in pick-and-place: which object
    /// is moved first) instead of differing only near the end.
    pub diversify_first_step: bool,
}

impl Default for EnumerationConfig {
    fn default() -> Self {
        Self {
            weight: 1,
            prune_dominated: true,
            max_nodes: 4_000_000,
            max_expansions_per_call: 100_000,
            diversify_first_step: false,
        }
    }
}

/// Why [`PlanEnumerator::next_plan`] stopped producing plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnumerationEnd {
    /// Every path allowed by the configuration has been examined.
    Exhausted,
    /// `max_nodes` was reached.
    NodeLimit,
    /// `max_expansions_per_call` was reached; calling again continues the search.
    CallBudget,
}

#[derive(Debug, Clone, Copy)]
struct PathNode {
    parent: u32,
    action: ActionId,
    state: u32,
    g: u32,
    /// Which frontier the node lives in (see `diversify_first_step`).
    branch: u32,
}

/// Open list entries are `(f, h, insertion order, node)`, smallest first.
type Frontier = BinaryHeap<Reverse<(u64, u32, u64, u32)>>;

const H_UNKNOWN: u32 = u32::MAX;
const H_DEAD: u32 = u32::MAX - 1;

/// Best-first search over *paths* (not states): each node is a distinct action
/// sequence from the initial state, so every goal node popped is a new plan. Plans
/// come out in order of `g + weight * h`; with `h_FF` exact on the path (as in
/// pick-and-place) that is order of length. The heuristic is cached per distinct state.
#[derive(Debug, Clone)]
pub struct PlanEnumerator {
    config: EnumerationConfig,
    reg: StateRegistry,
    state_h: Vec<u32>,
    best_g: Vec<u32>,
    nodes: Vec<PathNode>,
    /// One frontier per branch; a single one unless `diversify_first_step`.
    open: Vec<Frontier>,
    /// Branch being searched, and where the round-robin goes next.
    current: Option<usize>,
    next_branch: usize,
    seq: u64,
    started: bool,
    state: Vec<u64>,
    child: Vec<u64>,
    applicable: Vec<ActionId>,
}

impl PlanEnumerator {
    pub fn new(task: &GroundTask, config: EnumerationConfig) -> Self {
        Self {
            config,
            reg: StateRegistry::new(task.words()),
            state_h: Vec::new(),
            best_g: Vec::new(),
            nodes: Vec::new(),
            open: vec![BinaryHeap::new()],
            current: None,
            next_branch: 0,
            seq: 0,
            started: false,
            state: vec![0; task.words()],
            child: vec![0; task.words()],
            applicable: Vec::new(),
        }
    }

    /// Search nodes created so far.
    pub fn nodes(&self) -> usize {
        self.nodes.len()
    }

    fn push(&mut self, node: PathNode, h: u32) {
        let f = node.g as u64 + self.config.weight as u64 * h as u64;
        self.nodes.push(node);
        self.seq += 1;
        let branch = node.branch as usize;
        if branch == self.open.len() {
            self.open.push(BinaryHeap::new());
        }
        self.open[branch].push(Reverse((f, h, self.seq, (self.nodes.len() - 1) as u32)));
    }

    /// The frontier to pop from: the current one while it holds a node of minimal
    /// `f`, else the next such frontier in round-robin order.
    fn select_branch(&mut self) -> Option<usize> {
        let top = |h: &Frontier| h.peek().map(|r| r.0.0);
        let min = self.open.iter().filter_map(top).min()?;
        if let Some(c) = self.current
            && top(&self.open[c]) == Some(min)
        {
            return Some(c);
        }
        let k = self.open.len();
        let b = (0..k)
            .map(|i| (self.next_branch + i) % k)
            .find(|&b| top(&self.open[b]) == Some(min))?;
        self.current = Some(b);
        Some(b)
    }

    fn on_path(&self, mut n: u32, state: u32) -> bool {
        while n != NONE {
            let node = &self.nodes[n as usize];
            if node.state == state {
                return true;
            }
            n = node.parent;
        }
        false
    }

    /// The next goal-reaching path, as action ids of `task` (which must be the task
    /// this enumerator was made for).
    pub fn next_plan(
        &mut self,
        task: &GroundTask,
        heuristic: &mut FfHeuristic,
        stats: &mut FfStats,
    ) -> Result<Vec<ActionId>, EnumerationEnd> {
        if !self.started {
            self.started = true;
            let init = task.initial_state();
            let (sid, _) = self.reg.insert(&init);
            stats.evaluated += 1;
            let h = heuristic.evaluate(task, &init, None).unwrap_or(H_DEAD);
            self.state_h.push(h);
            self.best_g.push(0);
            if h == H_DEAD {
                return Err(EnumerationEnd::Exhausted);
            }
            self.push(
                PathNode {
                    parent: NONE,
                    action: NONE,
                    state: sid,
                    g: 0,
                    branch: 0,
                },
                h,
            );
        }
        let mut expansions = 0u64;
        loop {
            if expansions >= self.config.max_expansions_per_call {
                return Err(EnumerationEnd::CallBudget);
            }
            let Some(branch) = self.select_branch() else {
                break;
            };
            let Some(Reverse((_, _, _, n))) = self.open[branch].pop() else {
                break; // select_branch only returns non-empty frontiers
            };
            let node = self.nodes[n as usize];
            if self.config.prune_dominated && node.g > self.best_g[node.state as usize] {
                continue;
            }
            self.state.copy_from_slice(self.reg.get(node.state));
            if task.is_goal_state(&self.state) {
                // Goal nodes are not expanded: a longer plan through a goal state only
                // appends steps to this one.
                let mut plan = Vec::with_capacity(node.g as usize);
                let mut m = n;
                while self.nodes[m as usize].parent != NONE {
                    plan.push(self.nodes[m as usize].action);
                    m = self.nodes[m as usize].parent;
                }
                plan.reverse();
                self.current = None;
                self.next_branch = branch + 1;
                return Ok(plan);
            }
            stats.expanded += 1;
            expansions += 1;
            let mut applicable = std::mem::take(&mut self.applicable);
            task.applicable_actions(&self.state, &mut applicable);
            for &a in &applicable {
                task.apply_into(&self.state, a, &mut self.child);
                stats.generated += 1;
                let (cid, new) = self.reg.insert(&self.child);
                if new {
                    self.state_h.push(H_UNKNOWN);
                    self.best_g.push(u32::MAX);
                }
                let g = node.g + 1;
                let c = cid as usize;
                if self.config.prune_dominated {
                    if g > self.best_g[c] {
                        continue;
                    }
                    self.best_g[c] = g;
                } else if self.on_path(n, cid) {
                    continue; // keep paths simple, so the enumeration is finite
                }
                if self.state_h[c] == H_UNKNOWN {
                    stats.evaluated += 1;
                    self.state_h[c] = heuristic
                        .evaluate(task, &self.child, None)
                        .unwrap_or(H_DEAD);
                }
                let h = self.state_h[c];
                if h == H_DEAD {
                    continue;
                }
                if self.nodes.len() >= self.config.max_nodes {
                    return Err(EnumerationEnd::NodeLimit);
                }
                let branch = if node.parent == NONE && self.config.diversify_first_step {
                    self.open.len() as u32 // a new frontier per first step
                } else {
                    node.branch
                };
                self.push(
                    PathNode {
                        parent: n,
                        action: a,
                        state: cid,
                        g,
                        branch,
                    },
                    h,
                );
            }
            // Hand the buffer back so the next expansion reuses its capacity.
            self.applicable = applicable;
        }
        Err(EnumerationEnd::Exhausted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_cycles_are_cut_out() {
        let (d, p) = crate::fixtures::gripper(1);
        let task = crate::ground::ground(&d, &p).unwrap();
        let id = |name: &str| {
            (0..task.num_actions() as ActionId)
                .find(|&a| task.action_name(a) == name)
                .unwrap()
        };
        let (ab, ba) = (id("move(rooma, roomb)"), id("move(roomb, rooma)"));
        let (pick, drop) = (
            id("pick(ball1, rooma, left)"),
            id("drop(ball1, roomb, left)"),
        );
        // Walk over and back before doing the job: a loop through the initial state.
        let mut plan = vec![ab, ba, pick, ab, drop];
        assert!(task.simulate(&plan).is_ok());
        remove_state_cycles(&task, &mut plan);
        assert_eq!(plan, vec![pick, ab, drop]);
        let mut plan = vec![pick, ab, ba, ab, drop];
        remove_state_cycles(&task, &mut plan);
        assert_eq!(plan, vec![pick, ab, drop]);
        // A state on a cut-out loop that is reached again later must not be cut to.
        let mut plan = vec![ab, ba, pick, ab, ba, ab, drop];
        remove_state_cycles(&task, &mut plan);
        assert_eq!(plan, vec![pick, ab, drop]);
        assert!(task.simulate(&plan).is_ok_and(|s| task.is_goal_state(&s)));
    }

    #[test]
    fn registry_interns_states_across_growth() {
        let mut reg = StateRegistry::new(2);
        for i in 0..5000u64 {
            assert_eq!(reg.insert(&[i, i * 7]), (i as u32, true));
        }
        for i in 0..5000u64 {
            assert_eq!(reg.insert(&[i, i * 7]), (i as u32, false));
            assert_eq!(reg.get(i as u32), &[i, i * 7]);
        }
        assert_eq!(reg.len(), 5000);
    }
}
