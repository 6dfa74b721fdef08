//! metatamp-symbolic: the task planner behind `SymbolicPlan` in the paper's `Plan` and
//! `PlanT` (Chitnis et al. 2019), a Fast-Forward planner (Hoffmann & Nebel 2001)
//! used as a generator of successive plan skeletons by a Srivastava-style TAMP search.
//!
//! Pipeline: a lifted typed STRIPS [`Domain`] + [`Problem`] ([`model`]) is type-checked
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

pub mod error;
pub mod fixtures;
pub mod generator;
pub mod ground;
pub mod heuristic;
pub mod model;
pub mod search;

pub use error::{Section, Site, SymbolicError};
pub use generator::{GeneratorConfig, GeneratorStatus, Plan, PlanGenerator, PlanStep};
pub use ground::{
    ActionId, FactId, GroundAction, GroundTask, first_unachievable_goal, ground, validate_domain,
    validate_problem,
};
pub use heuristic::FfHeuristic;
pub use model::{
    Atom, Domain, ForallAtom, GroundAtom, Literal, OperatorDef, PredicateDef, Problem, ROOT_TYPE,
    Term, TypeDef,
};
pub use search::{
    EnumerationConfig, EnumerationEnd, FfConfig, PlanEnumerator, SearchOutcome, SearchStats,
    StateRegistry, ff_plan,
};
