//! Synthetic configuration spaces and helpers shared by the tests and the
//! `bench_7d` example: axis-aligned box obstacles in a box-bounded space,
//! checked at a stated resolution like the core's motion space.

#![allow(dead_code)]

use std::io::Write;
use std::sync::Arc;

use metatamp_plugin_api::{
    MotionPlanner, Path, PlannerParams, PlannerVTable, PluginKind, PluginPlanner, SpaceInformation,
    PLANNER_API_VERSION, ABI_VERSION,
};

/// Box obstacles `[lo, hi]` in the box `[lower, upper]`.
#[derive(Clone)]
pub struct BoxSpace {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub resolution: f64,
    pub boxes: Vec<(Vec<f64>, Vec<f64>)>,
    pub start: Vec<f64>,
    pub goal: Vec<f64>,
    /// Validity calls so far (is_valid + check_motion).
    pub calls: u64,
    /// Panic on this call (a broken validity checker).
    pub panic_at_call: Option<u64>,
}

impl BoxSpace {
    /// 2-D: a wall across x in [0.45, 0.55] with a gap at y in [0.7, 0.8];
    /// start and goal on either side, low down.
    pub fn walls_2d() -> Self {
        Self {
            lower: vec![0.0, 0.0],
            upper: vec![1.0, 1.0],
            resolution: 0.01,
            boxes: vec![(vec![0.45, 0.0], vec![0.55, 0.7]), (vec![0.45, 0.8], vec![0.55, 1.0])],
            start: vec![0.1, 0.2],
            goal: vec![0.9, 0.2],
            calls: 0,
            panic_at_call: None,
        }
    }

    /// 2-D: the goal sits in a pocket walled in on all sides.
    pub fn enclosed_goal_2d() -> Self {
        let t = 0.04;
        Self {
            lower: vec![0.0, 0.0],
            upper: vec![1.0, 1.0],
            resolution: 0.01,
            boxes: vec![
                (vec![0.6, 0.6], vec![0.9, 0.6 + t]),
                (vec![0.6, 0.9 - t], vec![0.9, 0.9]),
                (vec![0.6, 0.6], vec![0.6 + t, 0.9]),
                (vec![0.9 - t, 0.6], vec![0.9, 0.9]),
            ],
            start: vec![0.1, 0.1],
            goal: vec![0.75, 0.75],
            calls: 0,
            panic_at_call: None,
        }
    }

    /// 7-D (an arm's joint space, scaled to [-1, 1]): a central box blocks the
    /// straight line between opposite corners; eight more boxes, placed by a
    /// fixed LCG, clutter the rest without covering start or goal.
    pub fn boxes_7d() -> Self {
        let n = 7;
        let mut boxes = vec![(vec![-0.45; n], vec![0.45; n])];
        let start = vec![-0.8; n];
        let goal = vec![0.8; n];
        let mut state: u64 = 0x5eed_0007;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64) / ((1u64 << 53) as f64)
        };
        while boxes.len() < 9 {
            let c: Vec<f64> = (0..n).map(|_| -0.9 + 1.8 * next()).collect();
            let h = 0.15 + 0.15 * next();
            let lo: Vec<f64> = c.iter().map(|x| x - h).collect();
            let hi: Vec<f64> = c.iter().map(|x| x + h).collect();
            let covers = |q: &[f64]| q.iter().zip(&lo).zip(&hi).all(|((x, l), h)| x >= l && x <= h);
            if !covers(&start) && !covers(&goal) {
                boxes.push((lo, hi));
            }
        }
        Self { lower: vec![-1.0; n], upper: vec![1.0; n], resolution: 0.05, boxes, start, goal, calls: 0, panic_at_call: None }
    }

    pub fn point_valid(&self, q: &[f64]) -> bool {
        self.point_clear(q, 0.0)
    }

    /// In bounds and at least `margin` (per axis) away from every box.
    pub fn point_clear(&self, q: &[f64], margin: f64) -> bool {
        let inside_bounds = q.iter().zip(&self.lower).zip(&self.upper).all(|((x, l), u)| x >= l && x <= u);
        inside_bounds
            && !self
                .boxes
                .iter()
                .any(|(lo, hi)| q.iter().zip(lo).zip(hi).all(|((x, l), h)| *x >= l - margin && *x <= h + margin))
    }

    /// Every state `a + k/n (b - a)`, k = 0..n, with steps at most `res`, is
    /// valid.
    pub fn segment_valid(&self, a: &[f64], b: &[f64], res: f64) -> bool {
        self.segment_clear(a, b, res, 0.0)
    }

    /// As `segment_valid`, against boxes grown by `margin`, both ends
    /// included: a point of the first step may lie within `res/2` of `a`
    /// alone, so a valid `a` closer than `margin` to a box could start an
    /// edge that clips it (seen once: PRMstar, a roadmap milestone near a
    /// wall corner).
    pub fn segment_clear(&self, a: &[f64], b: &[f64], res: f64, margin: f64) -> bool {
        let d = metatamp_plugin_api::distance(a, b);
        let n = (d / res).ceil().max(1.0) as usize;
        let mut q = vec![0.0; a.len()];
        (0..=n).all(|k| {
            metatamp_plugin_api::interpolate(a, b, k as f64 / n as f64, &mut q);
            self.point_clear(&q, margin)
        })
    }

    /// Re-checks a path at a tenth of the planner's resolution.
    pub fn path_valid_fine(&self, path: &Path) -> Result<(), String> {
        if path.len() < 2 {
            return Err(format!("path has {} states", path.len()));
        }
        if !self.point_valid(path.state(0)) {
            return Err("first state invalid".into());
        }
        for i in 1..path.len() {
            if !self.segment_valid(path.state(i - 1), path.state(i), self.resolution / 10.0) {
                return Err(format!("edge {i} collides at 10x finer resolution"));
            }
        }
        Ok(())
    }

    fn count(&mut self) {
        self.calls += 1;
        if self.panic_at_call == Some(self.calls) {
            panic!("synthetic validity checker failure at call {}", self.calls);
        }
    }
}

impl SpaceInformation for BoxSpace {
    fn bounds(&self) -> metatamp_plugin_api::Bounds<'_> {
        metatamp_plugin_api::Bounds::new(&self.lower, &self.upper)
    }
    fn resolution(&self) -> f64 {
        self.resolution
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.count();
        self.point_valid(q)
    }
    /// Sound at its resolution: every point of a step of length <= r lies
    /// within r/2 of a checked state (both ends included), so checking
    /// against boxes grown by r/2 proves the whole segment free. A path that
    /// passes this also passes the tests' 10x finer re-check; one checked
    /// only at sampled states (as OMPL's own DiscreteMotionValidator would)
    /// can clip box corners.
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        self.count();
        self.segment_clear(a, b, self.resolution, self.resolution / 2.0)
    }
}

/// The plugin's vtable, read from its exported declaration as the loader does.
pub fn vtable() -> &'static PlannerVTable {
    // SAFETY: the declaration is a static of this crate.
    let decl = unsafe { &*metatamp_ompl::metatamp_plugin_declaration() };
    assert_eq!(decl.abi_version, ABI_VERSION);
    assert_eq!(decl.kind, PluginKind::MotionPlanner as u32);
    assert_eq!(decl.api_version, PLANNER_API_VERSION);
    // SAFETY: a motion-planner declaration points at a `PlannerVTable`.
    unsafe { &*(decl.vtable as *const PlannerVTable) }
}

/// Creates `ompl:<variant>` through the C vtable (as the core does).
pub fn create(variant: &str, params: &str, seed: u64) -> Result<Box<dyn MotionPlanner>, String> {
    let params = PlannerParams::parse(params)?;
    // SAFETY: the vtable is this crate's; `()` keeps nothing alive because the
    // code is linked into the test binary.
    let p = unsafe { PluginPlanner::create(vtable(), Arc::new(()), variant, &params, seed) }?;
    Ok(Box::new(p))
}

/// `true` when the real OMPL plugin was built; otherwise prints a notice that
/// cannot be captured away and returns `false` (the test is skipped), or
/// panics under `METATAMP_REQUIRE_OMPL=1`.
pub fn ompl_or_skip(test: &str) -> bool {
    if metatamp_ompl::BUILT_WITH_OMPL {
        return true;
    }
    if let Some(why) = metatamp_plugin_api::setup::required("ompl") {
        panic!("{test}: OMPL is required ({why}) but metatamp-ompl was built without OMPL ({})", metatamp_ompl::BUILD_NOTE);
    }
    // Straight to the stderr handle: libtest captures `eprintln!`.
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: metatamp-ompl was built without OMPL ({}); install libompl-dev (`bash tools/setup.sh`, \
         which also makes this a failure from then on), or set METATAMP_REQUIRE_OMPL=1",
        metatamp_ompl::BUILD_NOTE
    );
    false
}
