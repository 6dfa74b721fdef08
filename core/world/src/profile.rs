//! Where the time goes: exclusive wall time per [`Phase`], for benchmarks
//! (`metatamp bench learn`, or any command under `METATAMP_PROFILE=1`).
//!
//! Off by default: then [`enter`] costs one relaxed atomic load. When on, each
//! thread keeps a stack of open phases and a phase's time excludes the phases
//! opened inside it (collision checks inside motion planning count as
//! collision checks); [`Phase::Evaluation`] absorbs everything inside it, so
//! the other phases split the training time only. Totals are summed over
//! threads (CPU-seconds, not wall seconds, when work runs side by side).
//!
//! [`ALLOCATIONS`] counts heap allocations when the binary installs a
//! counting allocator (the `metatamp` binary does).

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// The phases the time is split into (the discriminant indexes the totals,
/// in [`Phase::ALL`] order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Task planning: plan skeletons from the symbolic planner.
    Symbolic,
    /// Domain script calls (rhai): apply, features, losses, samplers.
    Script,
    /// Inverse kinematics.
    Ik,
    /// Collision checks and distances.
    Collision,
    /// The motion planner's own work (without its collision checks).
    Motion,
    /// Specializer networks: forward, backward, optimiser steps.
    Network,
    /// Final-task evaluation during training (everything inside it).
    Evaluation,
}

impl Phase {
    pub const ALL: [Phase; 7] = [Phase::Symbolic, Phase::Script, Phase::Ik, Phase::Collision, Phase::Motion, Phase::Network, Phase::Evaluation];

    pub fn name(self) -> &'static str {
        match self {
            Phase::Symbolic => "symbolic planning",
            Phase::Script => "script calls",
            Phase::Ik => "IK",
            Phase::Collision => "collision checks",
            Phase::Motion => "motion planning",
            Phase::Network => "networks",
            Phase::Evaluation => "evaluation",
        }
    }
}

static ENABLED: AtomicBool = AtomicBool::new(false);
/// Open [`Phase::Evaluation`]s on any thread (evaluation runs on rayon's
/// threads, whose own stacks are empty).
static EVALUATING: AtomicU64 = AtomicU64::new(0);
static TOTAL_NS: [AtomicU64; 7] = [const { AtomicU64::new(0) }; 7];

/// Heap allocations since start (incremented by the binary's allocator).
pub static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
/// Of those, made inside [`Phase::Evaluation`] while timing was on.
static EVAL_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static EVAL_STARTED_AT: AtomicU64 = AtomicU64::new(0);

/// Allocations made inside [`Phase::Evaluation`] so far (timing on).
pub fn evaluation_allocations() -> u64 {
    EVAL_ALLOCATIONS.load(Ordering::Relaxed)
}

thread_local! {
    /// Open phases and when each last resumed.
    static STACK: RefCell<Vec<(Phase, Instant)>> = const { RefCell::new(Vec::new()) };
}

/// Turns timing on or off (on: from `METATAMP_PROFILE=1` or a benchmark).
pub fn set_enabled(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

pub fn enabled() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// Exclusive seconds per phase so far, in [`Phase::ALL`] order.
pub fn totals() -> [f64; 7] {
    std::array::from_fn(|i| TOTAL_NS[i].load(Ordering::Relaxed) as f64 * 1e-9)
}

pub fn reset() {
    for t in &TOTAL_NS {
        t.store(0, Ordering::Relaxed);
    }
}

fn add(phase: Phase, since: Instant, now: Instant) {
    TOTAL_NS[phase as usize].fetch_add(now.saturating_duration_since(since).as_nanos() as u64, Ordering::Relaxed);
}

/// Closes its phase when dropped.
#[must_use = "the phase ends when the guard is dropped"]
pub struct Guard(bool);

/// Opens `phase` until the guard drops.
#[inline]
pub fn enter(phase: Phase) -> Guard {
    if !ENABLED.load(Ordering::Relaxed) {
        return Guard(false);
    }
    if phase == Phase::Evaluation {
        if EVALUATING.fetch_add(1, Ordering::SeqCst) == 0 {
            EVAL_STARTED_AT.store(ALLOCATIONS.load(Ordering::Relaxed), Ordering::Relaxed);
        }
    } else if EVALUATING.load(Ordering::SeqCst) > 0 {
        return Guard(false);
    }
    STACK.with(|s| {
        let mut s = s.borrow_mut();
        let now = Instant::now();
        if let Some((top, since)) = s.last_mut() {
            add(*top, *since, now);
        }
        s.push((phase, now));
        Guard(true)
    })
}

impl Drop for Guard {
    fn drop(&mut self) {
        if !self.0 {
            return;
        }
        STACK.with(|s| {
            let mut s = s.borrow_mut();
            let now = Instant::now();
            if let Some((phase, since)) = s.pop() {
                add(phase, since, now);
                if phase == Phase::Evaluation && EVALUATING.fetch_sub(1, Ordering::SeqCst) == 1 {
                    let n = ALLOCATIONS.load(Ordering::Relaxed).saturating_sub(EVAL_STARTED_AT.load(Ordering::Relaxed));
                    EVAL_ALLOCATIONS.fetch_add(n, Ordering::Relaxed);
                }
            }
            if let Some((_, since)) = s.last_mut() {
                *since = now;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exclusive accounting: the outer phase loses the time of the inner one;
    /// evaluation absorbs everything inside it, on any thread. (Only phases
    /// no other unit test of this crate enters are asserted on.)
    #[test]
    fn phases_are_exclusive_and_evaluation_absorbs() {
        let ms = |m| std::thread::sleep(std::time::Duration::from_millis(m));
        assert!(Phase::ALL.iter().enumerate().all(|(i, p)| *p as usize == i), "ALL is in declaration order");
        set_enabled(true);
        let before = totals();
        {
            let _m = enter(Phase::Motion);
            ms(30);
            {
                let _s = enter(Phase::Symbolic);
                ms(40);
            }
            ms(30);
        }
        let after = totals();
        let d = |p: Phase| {
            let i = Phase::ALL.iter().position(|q| *q == p).unwrap();
            after[i] - before[i]
        };
        assert!((0.055..0.095).contains(&d(Phase::Motion)), "motion {}", d(Phase::Motion));
        assert!((0.038..0.075).contains(&d(Phase::Symbolic)), "symbolic {}", d(Phase::Symbolic));
        let before = totals();
        {
            let _e = enter(Phase::Evaluation);
            std::thread::spawn(|| {
                let _n = enter(Phase::Network);
                std::thread::sleep(std::time::Duration::from_millis(20));
            })
            .join()
            .unwrap();
            let _m = enter(Phase::Motion);
            ms(20);
        }
        let after = totals();
        let d = |p: Phase| {
            let i = Phase::ALL.iter().position(|q| *q == p).unwrap();
            after[i] - before[i]
        };
        assert_eq!((d(Phase::Motion), d(Phase::Network)), (0.0, 0.0));
        assert!(d(Phase::Evaluation) >= 0.038, "evaluation {}", d(Phase::Evaluation));
        set_enabled(false);
        let _m = enter(Phase::Motion);
        assert!(!_m.0, "off: nothing is recorded");
    }
}
