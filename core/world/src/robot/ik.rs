//! Inverse kinematics for the full 6-D tool pose: damped least squares
//! (Levenberg–Marquardt style, `dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`), joint positions
//! clamped to their limits after every step, and random restarts drawn from
//! the caller's seeded RNG when an attempt stalls.
//!
//! Why DLS and not a closed form: the chain comes from an arbitrary URDF. Why
//! restarts: with limits clamped, a local method can get stuck against a
//! limit; a fresh start elsewhere is cheaper than cleverness. The 6×6 system
//! is solved on the stack; the Jacobian and joint vectors live in an
//! [`IkSolver`] so the inner loop does not allocate.

use nalgebra::{Matrix6, Matrix6xX, Vector6};
use rand::RngExt;

use super::Robot;
use crate::SeededRng;
use crate::geometry::Iso3;

/// Settings for [`Robot::ik`] / [`IkSolver::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Attempts after the first (each from a uniformly random configuration).
    pub max_restarts: usize,
    /// Newton steps per attempt.
    pub max_iterations: usize,
    /// Tool position error accepted, metres.
    pub position_tolerance: f64,
    /// Tool orientation error accepted (rotation angle), radians.
    pub orientation_tolerance: f64,
    /// λ in `J Jᵀ + λ² I`: larger is steadier near singularities but slows
    /// convergence everywhere (on the iiwa, 0.001–0.01 all reach ≥ 99.97% on
    /// FK-generated targets; 0.05 fails 2%).
    pub damping: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            max_restarts: 20,
            max_iterations: 100,
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            damping: 0.003,
        }
    }
}

/// Largest joint change per step (rad or m): keeps a step from jumping across
/// the workspace when the linearisation is poor.
/// Tuned on the iiwa (1000 FK-generated targets): 0.2–1.5 all reach 100%,
/// 1.0 needs the fewest iterations.
const MAX_STEP: f64 = 1.0;
/// An attempt is abandoned when the error has not shrunk by this factor over
/// [`STALL_WINDOW`] iterations: a stalled descent (pinned at a limit, or in a
/// local minimum) is cheaper to restart than to wait out. Tuned as above.
const STALL_FACTOR: f64 = 0.9;
const STALL_WINDOW: usize = 4;

/// Reusable IK workspace (Jacobian, joint vectors) for one robot's dof.
#[derive(Debug, Clone)]
pub struct IkSolver {
    jacobian: Matrix6xX<f64>,
    q: Vec<f64>,
    dq: Vec<f64>,
    stats: IkStats,
    /// The first converged solution `accept` rejected (see
    /// [`IkSolver::solve_preferring`]); empty when there is none.
    fallback: Vec<f64>,
}

/// What the last [`IkSolver::solve`] call did (for benchmarks and tuning).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IkStats {
    /// Descents started (1 = the first attempt succeeded).
    pub attempts: usize,
    /// Damped-least-squares steps over all attempts.
    pub iterations: usize,
}

impl IkSolver {
    pub fn new(robot: &Robot) -> IkSolver {
        IkSolver {
            jacobian: Matrix6xX::zeros(robot.dof()),
            q: vec![0.0; robot.dof()],
            dq: vec![0.0; robot.dof()],
            stats: IkStats::default(),
            fallback: Vec::with_capacity(robot.dof()),
        }
    }

    /// Counters of the last [`IkSolver::solve`] call.
    pub fn stats(&self) -> IkStats {
        self.stats
    }

    /// Solves for a configuration whose tool pose matches `target` within the
    /// tolerances and which lies within the joint limits. The first attempt
    /// starts from `seed` (clamped into the limits) if given (a seed of the
    /// wrong length is ignored), otherwise from a
    /// random configuration; the rest start at random configurations drawn
    /// from `rng`. Same rng state and inputs give the same answer.
    ///
    /// Returns the solution (borrowed from the workspace) or `None`.
    pub fn solve(
        &mut self,
        robot: &Robot,
        target: &Iso3,
        opts: &IkOptions,
        seed: Option<&[f64]>,
        rng: &mut SeededRng,
    ) -> Option<&[f64]> {
        self.solve_preferring(robot, target, opts, seed, rng, &mut |_| true)
    }

    /// [`solve`](Self::solve), but a converged attempt that `accept` rejects
    /// (e.g. one whose links collide with each other: the same tool pose has
    /// other arm configurations) does not end the search: the remaining
    /// restarts look for one it accepts. If none is accepted, the first
    /// converged solution is returned, so a filter never turns a reachable
    /// pose into an unreachable one; the caller's own checks then report why
    /// it is unusable. With `accept` always true this is `solve`, bit for bit.
    pub fn solve_preferring(
        &mut self,
        robot: &Robot,
        target: &Iso3,
        opts: &IkOptions,
        seed: Option<&[f64]>,
        rng: &mut SeededRng,
        accept: &mut dyn FnMut(&[f64]) -> bool,
    ) -> Option<&[f64]> {
        let _phase = crate::profile::enter(crate::profile::Phase::Ik);
        let n = robot.dof();
        if self.q.len() != n {
            *self = IkSolver::new(robot);
        }
        self.stats = IkStats::default();
        self.fallback.clear();
        let finite = target
            .translation
            .vector
            .iter()
            .chain(target.rotation.coords.iter())
            .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        for attempt in 0..=opts.max_restarts {
            self.stats.attempts += 1;
            match (attempt, seed) {
                (0, Some(s)) if s.len() == n => {
                    self.q.copy_from_slice(s);
                    robot.clamp_to_limits(&mut self.q);
                }
                _ => {
                    for (v, (&lo, &hi)) in self
                        .q
                        .iter_mut()
                        .zip(robot.lower_limits().iter().zip(robot.upper_limits()))
                    {
                        *v = if hi > lo {
                            rng.random_range(lo..=hi)
                        } else {
                            lo
                        };
                    }
                }
            }
            if self.descend(robot, target, opts) {
                if accept(&self.q) {
                    return Some(&self.q);
                }
                if self.fallback.is_empty() {
                    self.fallback.extend_from_slice(&self.q);
                }
            }
        }
        if self.fallback.is_empty() {
            return None;
        }
        self.q.copy_from_slice(&self.fallback);
        Some(&self.q)
    }

    /// The configuration the last [`solve`](Self::solve) ended at: the
    /// solution after a success, the last attempt's stall point after a
    /// failure (with no restarts and a seed, the nearest the descent from the
    /// seed could get: what a reachability loss measures).
    pub fn configuration(&self) -> &[f64] {
        &self.q
    }

    /// One damped-least-squares descent from `self.q`; true on convergence.
    fn descend(&mut self, robot: &Robot, target: &Iso3, opts: &IkOptions) -> bool {
        let lambda2 = opts.damping * opts.damping;
        let mut window_start_error = f64::INFINITY;
        for iteration in 0..opts.max_iterations {
            self.stats.iterations += 1;
            let pose = robot.jacobian_and_pose(&self.q, &mut self.jacobian);
            let ep = target.translation.vector - pose.translation.vector;
            let eo = (target.rotation * pose.rotation.inverse()).scaled_axis();
            let (pn, on) = (ep.norm(), eo.norm());
            if pn <= opts.position_tolerance && on <= opts.orientation_tolerance {
                return true;
            }
            let error = pn + on;
            if iteration % STALL_WINDOW == 0 {
                if error > STALL_FACTOR * window_start_error {
                    return false;
                }
                window_start_error = error;
            }
            let e = Vector6::new(ep.x, ep.y, ep.z, eo.x, eo.y, eo.z);
            let Some(mut largest) = self.step(lambda2, &e) else {
                return false; // only with damping 0 at a singularity
            };
            // Active set: a joint resting on a limit and pushed further out
            // cannot help; solve again without it so the others take over.
            let (lower, upper) = (robot.lower_limits(), robot.upper_limits());
            let mut locked = false;
            for k in 0..self.q.len() {
                let d = self.dq[k];
                if (d < 0.0 && self.q[k] <= lower[k]) || (d > 0.0 && self.q[k] >= upper[k]) {
                    self.jacobian.column_mut(k).fill(0.0);
                    locked = true;
                }
            }
            if locked {
                match self.step(lambda2, &e) {
                    Some(l) => largest = l,
                    None => return false,
                }
            }
            let scale = if largest > MAX_STEP {
                MAX_STEP / largest
            } else {
                1.0
            };
            for (v, d) in self.q.iter_mut().zip(&self.dq) {
                *v += scale * d;
            }
            robot.clamp_to_limits(&mut self.q);
            if !self.q.iter().all(|v| v.is_finite()) {
                return false;
            }
        }
        false
    }
}

impl IkSolver {
    /// `dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` into `self.dq`; returns `max |dq|`.
    #[inline]
    fn step(&mut self, lambda2: f64, e: &Vector6<f64>) -> Option<f64> {
        let mut a = Matrix6::<f64>::identity() * lambda2;
        for col in self.jacobian.column_iter() {
            a.ger(1.0, &col, &col, 1.0);
        }
        let y = a.cholesky()?.solve(e);
        let mut largest = 0.0f64;
        for (d, col) in self.dq.iter_mut().zip(self.jacobian.column_iter()) {
            *d = col.dot(&y);
            largest = largest.max(d.abs());
        }
        Some(largest)
    }
}

impl Robot {
    /// Inverse kinematics for the full tool pose (see [`IkSolver::solve`]);
    /// allocates a workspace per call. For many calls keep an [`IkSolver`].
    pub fn ik(
        &self,
        target: &Iso3,
        opts: &IkOptions,
        seed: Option<&[f64]>,
        rng: &mut SeededRng,
    ) -> Option<Vec<f64>> {
        IkSolver::new(self)
            .solve(self, target, opts, seed, rng)
            .map(<[f64]>::to_vec)
    }
}
