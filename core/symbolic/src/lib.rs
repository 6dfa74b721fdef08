//! metatamp-symbolic: the task planner behind `SymbolicPlan` in the paper's `Plan` and
//! `PlanT` (Chitnis et al. 2019), a Fast-Forward planner (Hoffmann & Nebel 2001)
//! used as a generator of successive plan skeletons by a Srivastava-style TAMP search.
//!
//! Pipeline: a lifted typed STRIPS [`StripsDomain`] + [`StripsProblem`] ([`model`]) is type-checked
//! and grounded with relaxed-reachability pruning into a [`GroundTask`] ([`ground()`]);
//! [`FfHeuristic`] computes h_FF and helpful actions without allocating;
//! [`ff_plan`] runs enforced hill-climbing with a complete best-first fallback; and
//! [`PlanGenerator`] yields distinct plans, shortest first, and replans when the
//! TAMP layer adds infeasibility fluents to the initial state.
//!
//! Architecture invariant: this crate knows nothing of geometry or scripts. Errors name
//! the operator, section and atom ([`Site`]) so the domain layer can attach script
//! positions; action and fact ids are dense per [`GroundTask`] and every action keeps
//! its operator index and argument objects so callers can map back.
//!
//! ```
//! use metatamp_symbolic::fixtures::{tabletop_domain, tabletop_problem};
//! use metatamp_symbolic::{GeneratorConfig, GroundAtom, PlanGenerator};
//!
//! let mut plans = PlanGenerator::new(tabletop_domain(), tabletop_problem(3), GeneratorConfig::default())?;
//! let first = plans.next_plan().expect("solvable");
//! assert_eq!(first.len(), 12);
//! assert_eq!(first.steps[0].to_string(), "moveToGrasp(o1)");
//! // Motion planning found o3 in the way of o1: tell the task planner and replan.
//! plans.add_init_facts(&[GroundAtom::new("obstructs", ["o3", "o1"])])?;
//! let next = plans.next_plan().expect("still solvable");
//! assert_eq!(next.steps[0].to_string(), "moveToGrasp(o2)");
//! # Ok::<(), metatamp_symbolic::SymbolicError>(())
//! ```

pub mod error;
pub mod fixtures;
pub mod generator;
pub mod compile;
pub mod ground;
pub mod heuristic;
pub mod model;
pub mod search;

pub use error::{Section, Site, SymbolicError};
pub use generator::{GeneratorConfig, GeneratorStatus, Plan, PlanGenerator, GroundStep};
pub use compile::{validate_domain, validate_problem};
pub use ground::{
    ActionId, FactId, GroundAction, GroundTask, first_unachievable_goal, ground,
};
pub use heuristic::FfHeuristic;
pub use model::{
    Atom, StripsDomain, ForallAtom, GroundAtom, Literal, OperatorDef, PredicateDef, StripsProblem, ROOT_TYPE,
    Arg, TypeDef,
};
pub use search::{
    EnumerationConfig, EnumerationEnd, FfConfig, PlanEnumerator, FfOutcome, FfStats,
    StateRegistry, ff_plan, remove_state_cycles,
};
