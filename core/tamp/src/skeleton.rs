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

/// A plan skeleton. Its steps are shared: a clone (the step memo's answers,
/// PlanT's pool) copies a pointer, not the steps.
#[derive(Debug, Clone)]
pub struct Skeleton {
    pub steps: std::sync::Arc<[SkeletonStep]>,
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
        let steps: Vec<SkeletonStep> = plan
            .steps
            .iter()
            .map(|s| {
                let add = positive_effects(&self.domain.operators[s.operator], &s.arg_names);
                SkeletonStep { operator: s.operator, args: s.arg_names.clone(), add }
            })
            .collect();
        Ok(Some(Skeleton { steps: steps.into() }))
    }

    /// Adds infeasibility fluents to the initial state (the generator replans).
    pub fn add_init_facts(&mut self, facts: &[GroundAtom]) -> Result<(), ScriptError> {
        self.inner.add_init_facts(facts).map_err(|e| sym_err(self.domain, e))
    }
}

/// One call a search made of its skeleton generator: the generator's output
/// is a function of the calls before it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum SkeletonCall {
    Next,
    Facts(Vec<GroundAtom>),
}

/// What the searches of one problem learnt from its skeleton generator
/// (kept in a [`crate::step::StepMemo`]): every `next_skeleton`'s answer by
/// the calls before it, and whether the goal is unachievable.
#[derive(Default)]
pub struct SkeletonMemo {
    answers: crate::step::MemoMap<Vec<SkeletonCall>, Option<Skeleton>>,
    unachievable: Option<Option<String>>,
}

/// The skeletons of one search: the FF generator itself, or (with a memo)
/// the answers other searches of the same problem already got for the same
/// calls, the generator being built — and the calls replayed into it — only
/// when the search asks something no search asked before. Either way the
/// search sees the same skeletons.
pub struct Skeletons<'d> {
    domain: &'d Domain,
    problem: &'d Problem,
    live: Option<SkeletonGenerator<'d>>,
    memo: Option<&'d std::sync::Mutex<SkeletonMemo>>,
    calls: Vec<SkeletonCall>,
}

impl<'d> Skeletons<'d> {
    pub fn new(domain: &'d Domain, problem: &'d Problem, memo: Option<&'d std::sync::Mutex<SkeletonMemo>>) -> Result<Self, ScriptError> {
        let mut s = Self { domain, problem, live: None, memo, calls: Vec::new() };
        s.restart(&[])?;
        Ok(s)
    }

    fn lock(m: &std::sync::Mutex<SkeletonMemo>) -> std::sync::MutexGuard<'_, SkeletonMemo> {
        m.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The generator, built and brought to this search's calls if need be.
    fn live(&mut self) -> Result<&mut SkeletonGenerator<'d>, ScriptError> {
        if self.live.is_none() {
            let mut g = SkeletonGenerator::new(self.domain, self.problem)?;
            for c in &self.calls {
                match c {
                    SkeletonCall::Next => {
                        g.next_skeleton()?;
                    }
                    SkeletonCall::Facts(f) => g.add_init_facts(f)?,
                }
            }
            self.live = Some(g);
        }
        Ok(self.live.as_mut().expect("built above"))
    }

    /// [`SkeletonGenerator::unachievable_goal`].
    pub fn unachievable_goal(&mut self) -> Result<Option<String>, ScriptError> {
        if let Some(m) = self.memo
            && let Some(known) = Self::lock(m).unachievable.clone()
        {
            return Ok(known);
        }
        let g = self.live()?.unachievable_goal();
        if let Some(m) = self.memo {
            Self::lock(m).unachievable = Some(g.clone());
        }
        Ok(g)
    }

    /// [`SkeletonGenerator::next_skeleton`]. Until the generator is built
    /// the memo answers; once it is (a call no search made before), it
    /// answers itself, in step with the calls.
    pub fn next_skeleton(&mut self) -> Result<Option<Skeleton>, ScriptError> {
        let Some(m) = self.memo else {
            return self.live()?.next_skeleton();
        };
        if self.live.is_none() {
            self.calls.push(SkeletonCall::Next);
            if let Some(known) = Self::lock(m).answers.get(&self.calls).cloned() {
                return Ok(known);
            }
            self.calls.pop();
        }
        let sk = self.live()?.next_skeleton()?;
        self.calls.push(SkeletonCall::Next);
        Self::lock(m).answers.insert(self.calls.clone(), sk.clone());
        Ok(sk)
    }

    /// [`SkeletonGenerator::add_init_facts`].
    pub fn add_init_facts(&mut self, facts: &[GroundAtom]) -> Result<(), ScriptError> {
        if let Some(g) = self.live.as_mut() {
            g.add_init_facts(facts)?;
        }
        if self.memo.is_some() {
            self.calls.push(SkeletonCall::Facts(facts.to_vec()));
        }
        Ok(())
    }

    /// Starts the skeletons over with `facts` in the initial state (a
    /// stochastic strategy's next pass).
    pub fn restart(&mut self, facts: &[GroundAtom]) -> Result<(), ScriptError> {
        self.calls.clear();
        self.live = None;
        if self.memo.is_none() {
            self.live = Some(SkeletonGenerator::new(self.domain, self.problem)?);
        }
        if !facts.is_empty() {
            self.add_init_facts(facts)?;
        }
        Ok(())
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
