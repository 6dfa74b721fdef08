//! Native RRT-Connect (Kuffner & LaValle 2000) motion-planner plugin.
//!
//! Two trees, rooted at the start and at the goal, grow toward uniform samples
//! by one `range` step (EXTEND); after each successful step the other tree is
//! pulled straight toward the new node (CONNECT) until it reaches it or hits an
//! obstacle. The trees swap roles every iteration.
//!
//! Infeasibility is judged as in the paper's TAMP loop, crudely: an allotment
//! of random restarts (fresh trees each time), each of `max_iterations` tree
//! extensions. When it runs out the status is `Infeasible` and the path is the
//! straight line start→goal, never a solution.
//!
//! Every node passes `si.is_valid` and every edge — tree edges and shortcut
//! edges alike — passes `si.check_motion`, so an `Exact` path is valid at the
//! space's own checking resolution.
//!
//! Performance: nearest neighbour is a linear scan over one flat `Vec<f64>`.
//! Queries of interest (tabletop arm motions) end with trees of tens to a few
//! hundred nodes, where a scan beats any tree index. Tree storage and scratch
//! buffers are reused across iterations, restarts and solves, so the only
//! allocation during a solve is tree growth beyond earlier capacity.

use std::sync::OnceLock;

use metatamp_plugin_api::{
    MotionPlanner, Path, PlannerParams, PlannerPlugin, PlannerStatus, PlanningProblem, SolveOutcome,
    SpaceInformation, Termination, distance, export_planner, interpolate,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Plugin name, as given to `--planner`.
pub const PLUGIN_NAME: &str = "rrt-connect";
/// The one variant; also chosen for an empty variant.
pub const VARIANT: &str = "RRTConnect";

/// Parameters (name, doc) accepted by [`RrtConnect::from_params`].
pub const PARAMS: &[(&str, &str)] = &[
    ("range", "longest tree-extension step, in joint-space units (radians); default 0.4"),
    (
        "goal_bias",
        "probability of steering toward the other tree's root instead of a uniform sample; default 0.05",
    ),
    (
        "max_iterations",
        "tree extensions per restart when the termination gives no allotment; default 2000",
    ),
    (
        "max_restarts",
        "random restarts before the query is judged infeasible, used when the termination gives neither a restart allotment nor a time limit; default 4",
    ),
    (
        "direct",
        "try the straight motion start→goal before growing trees (one motion check); default true",
    ),
    ("shortcut", "shorten found paths by random vertex shortcuts, each new edge checked; default true"),
    ("shortcut_attempts", "random shortcut attempts per found path; default 64"),
];

pub const DEFAULT_RANGE: f64 = 0.4;
pub const DEFAULT_GOAL_BIAS: f64 = 0.05;
pub const DEFAULT_MAX_ITERATIONS: u64 = 2000;
pub const DEFAULT_MAX_RESTARTS: u64 = 4;
pub const DEFAULT_SHORTCUT_ATTEMPTS: u64 = 64;

/// The plugin type handed to [`export_planner!`].
pub struct RrtConnectPlugin;

impl PlannerPlugin for RrtConnectPlugin {
    fn describe() -> &'static str {
        static JSON: OnceLock<String> = OnceLock::new();
        JSON.get_or_init(|| {
            let params: Vec<String> = PARAMS
                .iter()
                .map(|(n, d)| format!("{{\"name\":\"{}\",\"doc\":\"{}\"}}", json_escape(n), json_escape(d)))
                .collect();
            format!(
                "{{\"plugin\":\"{PLUGIN_NAME}\",\"default_variant\":\"{VARIANT}\",\"variants\":[{{\"name\":\"{VARIANT}\",\"params\":[{}]}}]}}",
                params.join(",")
            )
        })
    }

    fn create(variant: &str, params: &PlannerParams, seed: u64) -> Result<Box<dyn MotionPlanner>, String> {
        match variant {
            "" | VARIANT => Ok(Box::new(RrtConnect::from_params(params, seed)?)),
            other => Err(format!(
                "planner plugin `{PLUGIN_NAME}` has no variant `{other}`; it offers: {VARIANT} (the default)"
            )),
        }
    }
}

export_planner!(
    RrtConnectPlugin,
    name = "rrt-connect",
    description = "Native bidirectional RRT-Connect (Kuffner & LaValle 2000) with random restarts and path shortcutting"
);

fn json_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

/// One search tree: states stored flat, `dim` values each, with parent links.
#[derive(Debug, Default)]
struct Tree {
    dim: usize,
    states: Vec<f64>,
    parent: Vec<u32>,
}

/// Parent of a root.
const NO_PARENT: u32 = u32::MAX;

impl Tree {
    fn reset(&mut self, dim: usize, root: &[f64]) {
        self.dim = dim;
        self.states.clear();
        self.parent.clear();
        self.push(root, NO_PARENT);
    }
    fn push(&mut self, q: &[f64], parent: u32) -> u32 {
        self.states.extend_from_slice(q);
        self.parent.push(parent);
        (self.parent.len() - 1) as u32
    }
    fn state(&self, i: u32) -> &[f64] {
        let i = i as usize;
        &self.states[i * self.dim..(i + 1) * self.dim]
    }
    /// Index of the node nearest `q` (squared Euclidean, linear scan).
    fn nearest(&self, q: &[f64]) -> u32 {
        let mut best = 0u32;
        let mut best_d = f64::INFINITY;
        for (i, s) in self.states.chunks_exact(self.dim).enumerate() {
            let mut d = 0.0;
            for (a, b) in s.iter().zip(q) {
                let t = a - b;
                d += t * t;
            }
            if d < best_d {
                best_d = d;
                best = i as u32;
            }
        }
        best
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Blocked: nothing added.
    Trapped,
    /// Added a node one `range` step toward the target.
    Advanced(u32),
    /// The node (new, or already there) is the target.
    Reached(u32),
}

/// Native RRT-Connect. Create with [`RrtConnect::from_params`] or [`RrtConnect::new`].
#[derive(Debug)]
pub struct RrtConnect {
    range: f64,
    goal_bias: f64,
    max_iterations: u64,
    max_restarts: u64,
    direct: bool,
    shortcut: bool,
    shortcut_attempts: u64,
    rng: ChaCha8Rng,
    /// `trees[0]` grows from the start, `trees[1]` from the goal.
    trees: [Tree; 2],
    sample: Vec<f64>,
    target: Vec<f64>,
    step: Vec<f64>,
    /// Shortcut pairs already found blocked (see [`shortcut`]).
    tried: Vec<bool>,
}

impl RrtConnect {
    /// A planner with default parameters.
    pub fn new(seed: u64) -> Self {
        Self {
            range: DEFAULT_RANGE,
            goal_bias: DEFAULT_GOAL_BIAS,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            max_restarts: DEFAULT_MAX_RESTARTS,
            direct: true,
            shortcut: true,
            shortcut_attempts: DEFAULT_SHORTCUT_ATTEMPTS,
            rng: ChaCha8Rng::seed_from_u64(seed),
            trees: [Tree::default(), Tree::default()],
            sample: Vec::new(),
            target: Vec::new(),
            step: Vec::new(),
            tried: Vec::new(),
        }
    }

    /// A planner configured from `key=value` parameters (see [`PARAMS`]); an
    /// unknown or malformed parameter is an error listing what is accepted.
    pub fn from_params(params: &PlannerParams, seed: u64) -> Result<Self, String> {
        params.check_known(PLUGIN_NAME, PARAMS)?;
        let mut p = Self::new(seed);
        p.range = params.parse_f64(PLUGIN_NAME, "range", DEFAULT_RANGE)?;
        if !(p.range.is_finite() && p.range > 0.0) {
            return Err(format!("parameter `range` of planner `{PLUGIN_NAME}` must be a positive number, got {}", p.range));
        }
        p.goal_bias = params.parse_f64(PLUGIN_NAME, "goal_bias", DEFAULT_GOAL_BIAS)?;
        if !(0.0..=1.0).contains(&p.goal_bias) {
            return Err(format!(
                "parameter `goal_bias` of planner `{PLUGIN_NAME}` must be between 0 and 1, got {}",
                p.goal_bias
            ));
        }
        p.max_iterations = parse_count(params, "max_iterations", DEFAULT_MAX_ITERATIONS, 1)?;
        p.max_restarts = parse_count(params, "max_restarts", DEFAULT_MAX_RESTARTS, 0)?;
        p.direct = params.parse_bool(PLUGIN_NAME, "direct", true)?;
        p.shortcut = params.parse_bool(PLUGIN_NAME, "shortcut", true)?;
        p.shortcut_attempts = parse_count(params, "shortcut_attempts", DEFAULT_SHORTCUT_ATTEMPTS, 0)?;
        Ok(p)
    }

    fn sample_uniform(&mut self, si: &dyn SpaceInformation) {
        let rng = &mut self.rng;
        si.bounds().sample(|| rng.random::<f64>(), &mut self.sample);
    }
}

fn parse_count(params: &PlannerParams, key: &str, default: u64, min: u64) -> Result<u64, String> {
    match params.get(key) {
        None => Ok(default),
        Some(v) => match v.parse::<u64>() {
            Ok(n) if n >= min => Ok(n),
            _ => Err(format!(
                "parameter `{key}` of planner `{PLUGIN_NAME}` must be a whole number of at least {min}, got `{v}`"
            )),
        },
    }
}

/// EXTEND: one step from node `from` of `tree` toward `target`.
fn extend(si: &mut dyn SpaceInformation, tree: &mut Tree, from: u32, target: &[f64], range: f64, q_new: &mut [f64]) -> Step {
    let a = tree.state(from);
    let d = distance(a, target);
    if d == 0.0 {
        return Step::Reached(from);
    }
    let reached = d <= range;
    if reached {
        q_new.copy_from_slice(target);
    } else {
        interpolate(a, target, range / d, q_new);
    }
    // The state first: it is one check and rejects most blocked steps cheaply.
    if !si.is_valid(q_new) || !si.check_motion(a, q_new) {
        return Step::Trapped;
    }
    let i = tree.push(q_new, from);
    if reached { Step::Reached(i) } else { Step::Advanced(i) }
}

/// CONNECT: repeated EXTEND toward `target` until reached or trapped.
///
/// Each step continues from the node just added: it lies on the segment from
/// the nearest node to the target, so it is at least as close as any other.
fn connect(si: &mut dyn SpaceInformation, tree: &mut Tree, target: &[f64], range: f64, q_new: &mut [f64]) -> Option<u32> {
    let mut from = tree.nearest(target);
    // Ends: every step is checked by `si`, and a space whose callback has
    // failed refuses every motion (trapped at once).
    loop {
        match extend(si, tree, from, target, range, q_new) {
            Step::Trapped => return None,
            Step::Advanced(i) => from = i,
            Step::Reached(i) => return Some(i),
        }
    }
}

/// Start-root … `a` then `b` … goal-root; `b`'s node equals `a`'s (the join),
/// so it is skipped.
fn extract_path(start_tree: &Tree, a: u32, goal_tree: &Tree, b: u32, out: &mut Path) {
    let first = out.data.len();
    let mut i = a;
    while i != NO_PARENT {
        out.push(start_tree.state(i));
        i = start_tree.parent[i as usize];
    }
    // Reverse the start chain state by state.
    let dim = out.dim;
    let n = (out.data.len() - first) / dim;
    for k in 0..n / 2 {
        for j in 0..dim {
            out.data.swap(first + k * dim + j, first + (n - 1 - k) * dim + j);
        }
    }
    let mut i = goal_tree.parent[b as usize];
    if goal_tree.state(b) != start_tree.state(a) {
        i = b;
    }
    while i != NO_PARENT {
        out.push(goal_tree.state(i));
        i = goal_tree.parent[i as usize];
    }
}

/// Random vertex shortcutting: replace the stretch between two random path
/// vertices by a straight edge when `check_motion` accepts it.
///
/// A pair that failed is not checked again until the path changes (`tried`,
/// an `n × n` scratch reused across solves); once every pair has failed the
/// path cannot be shortened this way and the loop ends early.
fn shortcut(si: &mut dyn SpaceInformation, rng: &mut ChaCha8Rng, path: &mut Path, attempts: u64, tried: &mut Vec<bool>) {
    let dim = path.dim;
    let mut n = path.len();
    let reset = |tried: &mut Vec<bool>, n: usize| {
        tried.clear();
        tried.resize(n * n, false);
    };
    reset(tried, n);
    let mut untried = n.saturating_sub(1) * n.saturating_sub(2) / 2;
    for _ in 0..attempts {
        if n < 3 || untried == 0 {
            return;
        }
        let i = rng.random_range(0..n - 2);
        let j = rng.random_range(i + 2..n);
        if tried[i * n + j] {
            continue;
        }
        if si.check_motion(path.state(i), path.state(j)) {
            path.data.drain((i + 1) * dim..j * dim);
            n = path.len();
            reset(tried, n);
            untried = n.saturating_sub(1) * n.saturating_sub(2) / 2;
        } else {
            tried[i * n + j] = true;
            untried -= 1;
        }
    }
}

impl MotionPlanner for RrtConnect {
    /// Ends are valid and of the space's dimension ([`check_query`](metatamp_plugin_api::check_query)
    /// ran before); a failed callback stops the solve through the clock and
    /// is a crash whatever is returned (the exporter folds it in).
    fn plan(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome {
        let dim = si.dimension();
        let mut out = SolveOutcome::failed(PlannerStatus::Crash, dim);
        // Many arm motions between nearby tabletop poses are straight; one
        // motion check settles them without a tree (and returns the shortest path).
        if self.direct && si.check_motion(problem.start, problem.goal) {
            out.status = PlannerStatus::Exact;
            out.path.push(problem.start);
            out.path.push(problem.goal);
            return out;
        }
        self.sample.resize(dim, 0.0);
        self.target.resize(dim, 0.0);
        self.step.resize(dim, 0.0);

        let clock = term.start();
        let max_iterations = term.max_iterations.unwrap_or(self.max_iterations).max(1);
        // With neither a restart allotment nor a clock the solve must still end.
        let max_restarts = term.max_restarts.or(term.time_limit.is_none().then_some(self.max_restarts));

        let mut restarts = 0u64;
        loop {
            self.trees[0].reset(dim, problem.start);
            self.trees[1].reset(dim, problem.goal);
            // Index of the tree that extends this iteration; the other connects.
            let mut active = 0usize;
            for it in 0..max_iterations {
                if let Some(status) = clock.check(si, it, restarts) {
                    out.status = status;
                    return out;
                }
                out.iterations += 1;
                let passive = 1 - active;
                if self.rng.random::<f64>() < self.goal_bias {
                    let root = self.trees[passive].state(0);
                    self.sample.copy_from_slice(root);
                } else {
                    self.sample_uniform(si);
                }
                let near = self.trees[active].nearest(&self.sample);
                let step = extend(si, &mut self.trees[active], near, &self.sample, self.range, &mut self.step);
                let new = match step {
                    Step::Trapped => {
                        active = passive;
                        continue;
                    }
                    Step::Advanced(i) | Step::Reached(i) => i,
                };
                self.target.copy_from_slice(self.trees[active].state(new));
                if let Some(joined) = connect(si, &mut self.trees[passive], &self.target, self.range, &mut self.step) {
                    let (start_node, goal_node) = if active == 0 { (new, joined) } else { (joined, new) };
                    out.path.data.clear();
                    extract_path(&self.trees[0], start_node, &self.trees[1], goal_node, &mut out.path);
                    if self.shortcut {
                        shortcut(si, &mut self.rng, &mut out.path, self.shortcut_attempts, &mut self.tried);
                    }
                    out.status = PlannerStatus::Exact;
                    out.restarts = restarts;
                    return out;
                }
                active = passive;
            }
            // `restarts` counts fresh starts after the first attempt, as the
            // termination's allotment does.
            if max_restarts.is_some_and(|m| restarts >= m) {
                out.restarts = restarts;
                out.status = PlannerStatus::Infeasible;
                out.path.data.clear();
                out.path.push(problem.start);
                out.path.push(problem.goal);
                return out;
            }
            restarts += 1;
        }
    }

    fn clear(&mut self) {
        for t in &mut self.trees {
            t.states.clear();
            t.parent.clear();
        }
    }

    fn set_seed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// The same parameters, empty trees; the caller seeds it.
    fn duplicate(&self) -> Option<Box<dyn MotionPlanner>> {
        Some(Box::new(RrtConnect {
            range: self.range,
            goal_bias: self.goal_bias,
            max_iterations: self.max_iterations,
            max_restarts: self.max_restarts,
            direct: self.direct,
            shortcut: self.shortcut,
            shortcut_attempts: self.shortcut_attempts,
            ..RrtConnect::new(0)
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use metatamp_plugin_api::SimpleSpace;

    /// The unit square with a vertical wall at x ∈ [0.45, 0.55] except for a
    /// gap at y ∈ [0.85, 0.95]; edges checked by sampling at `res`.
    fn wall(res: f64) -> SimpleSpace<fn(&[f64]) -> bool> {
        fn free(q: &[f64]) -> bool {
            !((0.45..=0.55).contains(&q[0]) && !(0.85..=0.95).contains(&q[1]))
        }
        SimpleSpace::new(&[0.0, 0.0], &[1.0, 1.0], res, free)
    }

    fn solve(seed: u64, params: &str) -> SolveOutcome {
        let mut p = RrtConnect::from_params(&PlannerParams::parse(params).unwrap(), seed).unwrap();
        let mut si = wall(0.01);
        let term = Termination { max_restarts: Some(3), ..Default::default() };
        p.solve(&mut si, &PlanningProblem { start: &[0.1, 0.1], goal: &[0.9, 0.1] }, &term)
    }

    #[test]
    fn finds_a_valid_path_through_the_gap() {
        for shortcut in ["shortcut=true", "shortcut=false"] {
            let out = solve(7, &format!("range=0.1,{shortcut}"));
            assert_eq!(out.status, PlannerStatus::Exact, "{shortcut}");
            let p = &out.path;
            assert_eq!(p.state(0), &[0.1, 0.1]);
            assert_eq!(p.state(p.len() - 1), &[0.9, 0.1]);
            assert!(p.len() >= 3, "the straight line is blocked");
            let mut si = wall(0.001);
            for i in 1..p.len() {
                assert!(si.check_motion(p.state(i - 1), p.state(i)), "edge {i} collides");
            }
        }
    }

    #[test]
    fn same_seed_same_path_and_other_seed_differs() {
        let a = solve(3, "range=0.1");
        let b = solve(3, "range=0.1");
        let c = solve(4, "range=0.1");
        assert_eq!(a.path, b.path);
        assert_ne!(a.path, c.path);
    }

    #[test]
    fn unknown_parameter_lists_known_ones() {
        let e = RrtConnect::from_params(&PlannerParams::parse("rang=0.1").unwrap(), 0).unwrap_err();
        assert!(e.contains("rang") && e.contains("range") && e.contains("shortcut"), "{e}");
        let e = RrtConnect::from_params(&PlannerParams::parse("range=-1").unwrap(), 0).unwrap_err();
        assert!(e.contains("positive"), "{e}");
    }

    #[test]
    fn describe_is_json_listing_params() {
        let d = RrtConnectPlugin::describe();
        assert!(d.starts_with('{') && d.contains("\"RRTConnect\"") && d.contains("\"goal_bias\""), "{d}");
        assert!(RrtConnectPlugin::create("RRTStar", &PlannerParams::default(), 0).is_err());
    }
}
