//! Test support: a plan checker on the *lifted* model, written independently of the
//! grounder, so a grounding bug cannot hide a wrong plan.
#![allow(dead_code)]

use std::collections::{HashMap, HashSet};

use metatamp_symbolic::{Atom, StripsDomain, GroundAtom, Literal, Plan, StripsProblem, Arg};

fn is_subtype<'a>(domain: &'a StripsDomain, mut t: &'a str, ancestor: &str) -> bool {
    loop {
        if t == ancestor || ancestor == "object" {
            return true;
        }
        match domain
            .types
            .iter()
            .find(|d| d.name == t)
            .and_then(|d| d.parent.as_deref())
        {
            Some(p) => t = p,
            None => return false,
        }
    }
}

fn inst(atom: &Atom, b: &HashMap<String, String>) -> GroundAtom {
    GroundAtom {
        predicate: atom.predicate.clone(),
        args: atom
            .args
            .iter()
            .map(|t| match t {
                Arg::Var(v) => b.get(v).unwrap_or_else(|| panic!("unbound {v}")).clone(),
                Arg::Const(c) => c.clone(),
            })
            .collect(),
    }
}

/// Replays `steps` (operator name, argument names) from `problem.init`; returns the
/// final state, or a message naming the first violated precondition.
pub fn replay(
    domain: &StripsDomain,
    problem: &StripsProblem,
    steps: &[(String, Vec<String>)],
) -> Result<HashSet<GroundAtom>, String> {
    let mut state: HashSet<GroundAtom> = problem.init.iter().cloned().collect();
    let obj_ty: HashMap<&str, &str> = problem
        .objects
        .iter()
        .map(|(n, t)| (n.as_str(), t.as_str()))
        .collect();
    for (i, (name, args)) in steps.iter().enumerate() {
        let op = domain
            .operators
            .iter()
            .find(|o| &o.name == name)
            .ok_or(format!("step {i}: no operator {name}"))?;
        if op.params.len() != args.len() {
            return Err(format!("step {i}: arity"));
        }
        let mut b = HashMap::new();
        for ((v, ty), a) in op.params.iter().zip(args) {
            let ot = obj_ty
                .get(a.as_str())
                .ok_or(format!("step {i}: unknown object {a}"))?;
            if !is_subtype(domain, ot, ty) {
                return Err(format!("step {i}: {a} is not a {ty}"));
            }
            b.insert(v.clone(), a.clone());
        }
        for lit in &op.pre {
            match lit {
                Literal::Pos(a) => {
                    let g = inst(a, &b);
                    if !state.contains(&g) {
                        return Err(format!("step {i} {name}{args:?}: {g} does not hold"));
                    }
                }
                Literal::Neg(a) => {
                    let g = inst(a, &b);
                    if state.contains(&g) {
                        return Err(format!("step {i} {name}{args:?}: {g} holds but must not"));
                    }
                }
                Literal::ForallNeg { var, ty, atom } => {
                    for (o, ot) in &problem.objects {
                        if is_subtype(domain, ot, ty) {
                            let mut b2 = b.clone();
                            b2.insert(var.clone(), o.clone());
                            let g = inst(atom, &b2);
                            if state.contains(&g) {
                                return Err(format!(
                                    "step {i} {name}{args:?}: {g} holds but must not"
                                ));
                            }
                        }
                    }
                }
            }
        }
        for a in &op.del {
            state.remove(&inst(a, &b));
        }
        for q in &op.del_forall {
            for (o, ot) in &problem.objects {
                if is_subtype(domain, ot, &q.ty) {
                    let mut b2 = b.clone();
                    b2.insert(q.var.clone(), o.clone());
                    state.remove(&inst(&q.atom, &b2));
                }
            }
        }
        for a in &op.add {
            state.insert(inst(a, &b));
        }
    }
    Ok(state)
}

pub fn steps_of(plan: &Plan) -> Vec<(String, Vec<String>)> {
    plan.steps
        .iter()
        .map(|s| (s.operator_name.clone(), s.arg_names.clone()))
        .collect()
}

/// Asserts that `plan` is executable from `problem.init` and reaches the goal.
pub fn assert_valid(domain: &StripsDomain, problem: &StripsProblem, plan: &Plan) {
    let state = replay(domain, problem, &steps_of(plan))
        .unwrap_or_else(|e| panic!("invalid plan {plan}: {e}"));
    for g in &problem.goal {
        assert!(state.contains(g), "plan {plan} does not achieve goal {g}");
    }
}

/// The items in the order the plan grasps them.
pub fn grasp_order(plan: &Plan) -> Vec<String> {
    plan.steps
        .iter()
        .filter(|s| s.operator_name == "grasp")
        .map(|s| s.arg_names[0].clone())
        .collect()
}
