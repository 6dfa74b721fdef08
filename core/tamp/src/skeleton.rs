//! The bridge to the task planner: a domain script's lifted model becomes a
//! `metatamp_symbolic` domain; the FF plan generator yields plan skeletons
//! `π̂ = ⟨a_1(ō_1, Θ_1), ..., a_k(ō_k, Θ_k)⟩` for the TAMP search, and
//! [`SymbolicReplay`] re-checks a plan's discrete side for the validator.
//!
//! Choice (the paper is silent): the generator enumerates skeletons over `A`;
//! the specializer indices of `A(Σ(W))` are searched per step by the TAMP
//! search (exhaustive depth-first), which is the same set of plans in the
//! order "skeleton, then specializers", without multiplying the symbolic
//! search space by the specializer count.

use metatamp_script::ScriptError;
use metatamp_symbolic as sym;

use crate::atoms::{GroundAtom, LiftedLiteral, Term};
use crate::domain::Domain;
use crate::problem::Problem;

#[derive(Debug, Clone)]
pub struct SkeletonStep {
    /// Index into `Domain::operators`.
    pub operator: usize,
    pub args: Vec<String>,
    /// Positive effects (ground), whose predicate losses must be zero.
    pub add: Vec<GroundAtom>,
}

#[derive(Debug, Clone)]
pub struct Skeleton {
    pub steps: Vec<SkeletonStep>,
}

impl std::fmt::Display for Skeleton {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, s) in self.steps.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "#{}({})", s.operator, s.args.join(", "))?;
        }
        Ok(())
    }
}

fn term(t: &Term) -> sym::Arg {
    match t {
        Term::Var(v) => sym::Arg::Var(format!("?{v}")),
        Term::Const(c) => sym::Arg::Const(c.clone()),
    }
}

fn atom(a: &crate::atoms::LiftedAtom) -> sym::Atom {
    sym::Atom::new(a.predicate.clone(), a.args.iter().map(term))
}

/// The lifted model of a domain script, for the task planner.
pub fn symbolic_domain(d: &Domain) -> sym::StripsDomain {
    let types = d
        .types
        .iter()
        .filter(|(n, _)| n != sym::ROOT_TYPE)
        .map(|(n, p)| sym::TypeDef::new(n.clone(), p.as_deref()))
        .collect();
    let predicates = d.predicates.iter().map(|p| sym::PredicateDef::new(p.name.clone(), p.arg_types.clone())).collect();
    let operators = d
        .operators
        .iter()
        .map(|o| {
            let mut op = sym::OperatorDef::new(o.name.clone());
            for (v, t) in &o.args {
                op = op.param(&format!("?{v}"), t);
            }
            for l in &o.pre {
                op = op.pre(match l {
                    LiftedLiteral::Pos(a) => sym::Literal::Pos(atom(a)),
                    LiftedLiteral::Neg(a) => sym::Literal::Neg(atom(a)),
                    LiftedLiteral::Forall { var, ty, atom: a, .. } => {
                        sym::Literal::ForallNeg { var: format!("?{var}"), ty: ty.clone(), atom: atom(a) }
                    }
                });
            }
            for l in &o.add {
                if let LiftedLiteral::Pos(a) = l {
                    op = op.add_effect(atom(a));
                }
            }
            for l in &o.del {
                op = match l {
                    LiftedLiteral::Pos(a) => op.del_effect(atom(a)),
                    LiftedLiteral::Forall { var, ty, atom: a, .. } => op.del_forall(&format!("?{var}"), ty, atom(a)),
                    LiftedLiteral::Neg(_) => op,
                };
            }
            op
        })
        .collect();
    sym::StripsDomain { types, predicates, operators }
}

pub fn symbolic_problem(d: &Domain, p: &Problem) -> sym::StripsProblem {
    sym::StripsProblem { objects: p.symbolic_objects(d), init: p.init_facts.clone(), goal: p.goal.clone() }
}

fn sym_err(d: &Domain, e: sym::SymbolicError) -> ScriptError {
    ScriptError::in_file(&d.file, format!("task planner: {e}"))
}

/// Substitutes operator arguments into lifted terms.
pub fn substitute(terms: &[Term], vars: &[(String, String)], args: &[String]) -> Vec<String> {
    terms
        .iter()
        .map(|t| match t {
            Term::Const(c) => c.clone(),
            Term::Var(v) => vars.iter().position(|(n, _)| n == v).and_then(|i| args.get(i).cloned()).unwrap_or_else(|| format!("?{v}")),
        })
        .collect()
}

/// Successive distinct skeletons from the FF plan generator.
/// The positive effects of operator `op` applied to `args`, ground.
pub fn positive_effects(op: &crate::domain::OperatorDecl, args: &[String]) -> Vec<GroundAtom> {
    op.add
        .iter()
        .filter_map(|l| match l {
            LiftedLiteral::Pos(a) => Some(GroundAtom { predicate: a.predicate.clone(), args: substitute(&a.args, &op.args, args) }),
            _ => None,
        })
        .collect()
}

pub struct SkeletonGenerator<'d> {
    domain: &'d Domain,
    inner: sym::PlanGenerator,
}

impl<'d> SkeletonGenerator<'d> {
    pub fn new(domain: &'d Domain, problem: &Problem) -> Result<Self, ScriptError> {
        let inner = sym::PlanGenerator::new(symbolic_domain(domain), symbolic_problem(domain, problem), sym::GeneratorConfig::default())
            .map_err(|e| sym_err(domain, e))?;
        Ok(Self { domain, inner })
    }

    /// The first goal fluent no operator can achieve, if the goal is
    /// unreachable even optimistically.
    pub fn unachievable_goal(&self) -> Option<String> {
        self.inner.first_unachievable_goal()
    }

    pub fn next_skeleton(&mut self) -> Result<Option<Skeleton>, ScriptError> {
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Symbolic);
        let Some(plan) = self.inner.next_plan() else { return Ok(None) };
        let steps = plan
            .steps
            .iter()
            .map(|s| {
                let add = positive_effects(&self.domain.operators[s.operator], &s.arg_names);
                SkeletonStep { operator: s.operator, args: s.arg_names.clone(), add }
            })
            .collect();
        Ok(Some(Skeleton { steps }))
    }

    /// Adds infeasibility fluents to the initial state (the generator replans).
    pub fn add_init_facts(&mut self, facts: &[GroundAtom]) -> Result<(), ScriptError> {
        self.inner.add_init_facts(facts).map_err(|e| sym_err(self.domain, e))
    }
}

/// Replays a plan's discrete side on the grounded task, from the problem's
/// original initial state.
pub struct SymbolicReplay {
    task: sym::GroundTask,
    state: Vec<u64>,
}

fn has(state: &[u64], f: u32) -> bool {
    state[(f / 64) as usize] >> (f % 64) & 1 == 1
}

impl SymbolicReplay {
    pub fn new(domain: &Domain, problem: &Problem) -> Result<Self, String> {
        let task = sym::ground(&symbolic_domain(domain), &symbolic_problem(domain, problem)).map_err(|e| e.to_string())?;
        let state = task.initial_state();
        Ok(Self { task, state })
    }

    pub fn apply(&mut self, operator: &str, args: &[String]) -> Result<(), String> {
        let t = &self.task;
        let found = (0..t.num_actions() as u32).find(|&a| {
            let ga = t.action(a);
            t.operator_name(ga.operator) == operator
                && ga.args.len() == args.len()
                && ga.args.iter().zip(args).all(|(&o, n)| t.object_name(o) == n)
        });
        let Some(a) = found else {
            return Err("no such ground action is reachable from the initial state".into());
        };
        if !t.is_applicable(&self.state, a) {
            let ga = t.action(a);
            let mut unmet: Vec<String> = ga.pre_pos.iter().filter(|&&f| !has(&self.state, f)).map(|&f| t.fact(f).to_string()).collect();
            unmet.extend(ga.pre_neg.iter().filter(|&&f| has(&self.state, f)).map(|&f| format!("not {}", t.fact(f))));
            return Err(format!("not applicable: precondition(s) {} do not hold", unmet.join(", ")));
        }
        let mut next = vec![0u64; self.state.len()];
        t.apply_into(&self.state, a, &mut next);
        self.state = next;
        Ok(())
    }

    pub fn unmet_goals(&self) -> Vec<String> {
        let t = &self.task;
        let mut v: Vec<String> = t.goal().iter().filter(|&&f| !has(&self.state, f)).map(|&f| t.fact(f).to_string()).collect();
        v.extend(t.unreachable_goals().iter().map(|g| g.to_string()));
        v
    }
}
