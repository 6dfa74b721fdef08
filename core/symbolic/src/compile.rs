//! Compilation: the type and name checks of a lifted [`StripsDomain`] and
//! [`StripsProblem`] (types, predicates, operators, variables, arity, constants),
//! and their translation to the index form grounding works on
//! ([`Compiler`]). `validate_domain` / `validate_problem` run the checks
//! alone; [`crate::ground::ground`] runs them on its way.

use std::collections::HashMap;

use crate::error::{Section, Site, SymbolicError};
use crate::model::{Atom, StripsDomain, GroundAtom, Literal, StripsProblem, ROOT_TYPE, Arg};

pub(crate) struct Types {
    pub(crate) names: Vec<String>,
    pub(crate) index: HashMap<String, usize>,
    pub(crate) parent: Vec<Option<usize>>,
}

impl Types {
    pub(crate) fn compile(domain: &StripsDomain) -> Result<Self, SymbolicError> {
        let mut names = vec![ROOT_TYPE.to_owned()];
        let mut index = HashMap::from([(ROOT_TYPE.to_owned(), 0usize)]);
        for (i, t) in domain.types.iter().enumerate() {
            if t.name == ROOT_TYPE && t.parent.is_none() {
                continue; // re-declaring the root is harmless
            }
            if index.contains_key(&t.name) {
                return Err(SymbolicError::Duplicate {
                    name: t.name.clone(),
                    site: Box::new(Site {
                        operator: None,
                        section: Section::Types,
                        index: i,
                        item: t.name.clone(),
                    }),
                });
            }
            index.insert(t.name.clone(), names.len());
            names.push(t.name.clone());
        }
        let mut parent = vec![None; names.len()];
        for (i, t) in domain.types.iter().enumerate() {
            let me = index[&t.name];
            if me == 0 {
                if t.parent.is_some() {
                    return Err(SymbolicError::TypeCycle { ty: t.name.clone() });
                }
                continue;
            }
            let p = match &t.parent {
                None => 0,
                Some(p) => *index.get(p).ok_or_else(|| SymbolicError::UnknownType {
                    ty: p.clone(),
                    site: Box::new(Site {
                        operator: None,
                        section: Section::Types,
                        index: i,
                        item: t.name.clone(),
                    }),
                })?,
            };
            parent[me] = Some(p);
        }
        // A chain longer than the number of types must revisit one: a cycle.
        for start in 0..names.len() {
            let mut t = start;
            let mut steps = 0;
            while let Some(p) = parent[t] {
                t = p;
                steps += 1;
                if steps > names.len() {
                    return Err(SymbolicError::TypeCycle {
                        ty: names[start].clone(),
                    });
                }
            }
        }
        Ok(Self {
            names,
            index,
            parent,
        })
    }

    pub(crate) fn is_subtype(&self, mut t: usize, ancestor: usize) -> bool {
        loop {
            if t == ancestor {
                return true;
            }
            match self.parent[t] {
                Some(p) => t = p,
                None => return false,
            }
        }
    }

    pub(crate) fn lookup(&self, ty: &str, site: impl FnOnce() -> Site) -> Result<usize, SymbolicError> {
        self.index
            .get(ty)
            .copied()
            .ok_or_else(|| SymbolicError::UnknownType {
                ty: ty.to_owned(),
                site: Box::new(site()),
            })
    }
}

#[derive(Clone, Copy)]
pub(crate) enum CTerm {
    Param(usize),
    Obj(u32),
    /// The variable of the enclosing `forall`.
    Bound,
}

pub(crate) struct CAtom {
    pub(crate) pred: u32,
    pub(crate) args: Vec<CTerm>,
}

pub(crate) struct COp {
    pub(crate) params: Vec<usize>,
    pub(crate) pos: Vec<CAtom>,
    pub(crate) neg: Vec<CAtom>,
    pub(crate) forall_neg: Vec<(usize, CAtom)>,
    pub(crate) add: Vec<CAtom>,
    pub(crate) del: Vec<CAtom>,
    pub(crate) del_forall: Vec<(usize, CAtom)>,
}

pub(crate) struct Compiler<'a> {
    pub(crate) types: Types,
    pub(crate) pred_index: HashMap<&'a str, u32>,
    pub(crate) pred_params: Vec<Vec<usize>>,
    /// `None` when validating a domain without a problem: constants then stay unchecked.
    pub(crate) objects: Option<(HashMap<&'a str, u32>, Vec<usize>)>,
}

impl<'a> Compiler<'a> {
    pub(crate) fn new(domain: &'a StripsDomain, problem: Option<&'a StripsProblem>) -> Result<Self, SymbolicError> {
        let types = Types::compile(domain)?;
        let mut pred_index = HashMap::new();
        let mut pred_params = Vec::new();
        for (i, p) in domain.predicates.iter().enumerate() {
            let site = || Site {
                operator: None,
                section: Section::Predicates,
                index: i,
                item: p.name.clone(),
            };
            if pred_index
                .insert(p.name.as_str(), pred_params.len() as u32)
                .is_some()
            {
                return Err(SymbolicError::Duplicate {
                    name: p.name.clone(),
                    site: Box::new(site()),
                });
            }
            let params = p
                .params
                .iter()
                .map(|t| types.lookup(t, site))
                .collect::<Result<Vec<_>, _>>()?;
            pred_params.push(params);
        }
        let objects = match problem {
            None => None,
            Some(problem) => {
                let mut idx = HashMap::new();
                let mut tys = Vec::new();
                for (i, (name, ty)) in problem.objects.iter().enumerate() {
                    let site = || Site {
                        operator: None,
                        section: Section::Objects,
                        index: i,
                        item: name.clone(),
                    };
                    let t = types.lookup(ty, site)?;
                    if idx.insert(name.as_str(), tys.len() as u32).is_some() {
                        return Err(SymbolicError::Duplicate {
                            name: name.clone(),
                            site: Box::new(site()),
                        });
                    }
                    tys.push(t);
                }
                Some((idx, tys))
            }
        };
        Ok(Self {
            types,
            pred_index,
            pred_params,
            objects,
        })
    }

    /// Checks predicate, arity, variables and types of a lifted atom.
    pub(crate) fn atom(
        &self,
        atom: &Atom,
        params: &[(String, usize)],
        bound: Option<(&str, usize)>,
        site: &dyn Fn() -> Site,
    ) -> Result<CAtom, SymbolicError> {
        let pred = *self
            .pred_index
            .get(atom.predicate.as_str())
            .ok_or_else(|| SymbolicError::UnknownPredicate {
                predicate: atom.predicate.clone(),
                site: Box::new(site()),
            })?;
        let expected = &self.pred_params[pred as usize];
        if expected.len() != atom.args.len() {
            return Err(SymbolicError::ArityMismatch {
                predicate: atom.predicate.clone(),
                expected: expected.len(),
                found: atom.args.len(),
                site: Box::new(site()),
            });
        }
        let mut args = Vec::with_capacity(atom.args.len());
        for (pos, (term, &want)) in atom.args.iter().zip(expected).enumerate() {
            let (cterm, have) = match term {
                Arg::Var(v) => {
                    if let Some((bv, bt)) = bound.filter(|(bv, _)| *bv == v) {
                        debug_assert_eq!(bv, v);
                        (CTerm::Bound, Some(bt))
                    } else if let Some(i) = params.iter().position(|(p, _)| p == v) {
                        (CTerm::Param(i), Some(params[i].1))
                    } else {
                        return Err(SymbolicError::UnknownVariable {
                            var: v.clone(),
                            site: Box::new(site()),
                        });
                    }
                }
                Arg::Const(c) => match &self.objects {
                    None => (CTerm::Obj(u32::MAX), None),
                    Some((idx, tys)) => {
                        let o =
                            *idx.get(c.as_str())
                                .ok_or_else(|| SymbolicError::UnknownObject {
                                    object: c.clone(),
                                    site: Box::new(site()),
                                })?;
                        (CTerm::Obj(o), Some(tys[o as usize]))
                    }
                },
            };
            if let Some(have) = have
                && !self.types.is_subtype(have, want)
            {
                return Err(SymbolicError::TypeMismatch {
                    predicate: atom.predicate.clone(),
                    position: pos + 1,
                    arg: term.to_string(),
                    expected: self.types.names[want].clone(),
                    found: self.types.names[have].clone(),
                    site: Box::new(site()),
                });
            }
            args.push(cterm);
        }
        Ok(CAtom { pred, args })
    }

    pub(crate) fn operator(&self, op: &crate::model::OperatorDef) -> Result<COp, SymbolicError> {
        let mk = |section: Section, index: usize, item: String| Site {
            operator: Some(op.name.clone()),
            section,
            index,
            item,
        };
        let mut params: Vec<(String, usize)> = Vec::with_capacity(op.params.len());
        for (i, (v, ty)) in op.params.iter().enumerate() {
            let site = || mk(Section::OperatorParams, i, format!("{v} - {ty}"));
            let t = self.types.lookup(ty, site)?;
            if params.iter().any(|(p, _)| p == v) {
                return Err(SymbolicError::Duplicate {
                    name: v.clone(),
                    site: Box::new(site()),
                });
            }
            params.push((v.clone(), t));
        }
        let mut c = COp {
            params: params.iter().map(|(_, t)| *t).collect(),
            pos: Vec::new(),
            neg: Vec::new(),
            forall_neg: Vec::new(),
            add: Vec::new(),
            del: Vec::new(),
            del_forall: Vec::new(),
        };
        let quantified =
            |var: &str, ty: &str, site: &dyn Fn() -> Site| -> Result<usize, SymbolicError> {
                let t = self.types.lookup(ty, site)?;
                if params.iter().any(|(p, _)| p == var) {
                    return Err(SymbolicError::Duplicate {
                        name: var.to_owned(),
                        site: Box::new(site()),
                    });
                }
                Ok(t)
            };
        for (i, lit) in op.pre.iter().enumerate() {
            let site = || mk(Section::Precondition, i, lit.to_string());
            match lit {
                Literal::Pos(a) => c.pos.push(self.atom(a, &params, None, &site)?),
                Literal::Neg(a) => c.neg.push(self.atom(a, &params, None, &site)?),
                Literal::ForallNeg { var, ty, atom } => {
                    let t = quantified(var, ty, &site)?;
                    c.forall_neg
                        .push((t, self.atom(atom, &params, Some((var, t)), &site)?));
                }
            }
        }
        for (i, a) in op.add.iter().enumerate() {
            c.add.push(self.atom(a, &params, None, &|| {
                mk(Section::AddEffect, i, a.to_string())
            })?);
        }
        for (i, a) in op.del.iter().enumerate() {
            c.del.push(self.atom(a, &params, None, &|| {
                mk(Section::DeleteEffect, i, a.to_string())
            })?);
        }
        for (i, q) in op.del_forall.iter().enumerate() {
            let site = || mk(Section::QuantifiedDelete, i, q.to_string());
            let t = quantified(&q.var, &q.ty, &site)?;
            c.del_forall
                .push((t, self.atom(&q.atom, &params, Some((&q.var, t)), &site)?));
        }
        Ok(c)
    }

    /// Checks a ground atom of the problem and returns its key `[pred, args...]`.
    pub(crate) fn ground_atom(
        &self,
        atom: &GroundAtom,
        section: Section,
        index: usize,
    ) -> Result<Vec<u32>, SymbolicError> {
        let lifted = Atom::new(atom.predicate.clone(), atom.args.iter().map(Arg::constant));
        let site = || Site {
            operator: None,
            section,
            index,
            item: atom.to_string(),
        };
        let c = self.atom(&lifted, &[], None, &site)?;
        let mut key = Vec::with_capacity(1 + c.args.len());
        key.push(c.pred);
        for t in c.args {
            match t {
                CTerm::Obj(o) => key.push(o),
                // Ground atoms only contain constants.
                CTerm::Param(_) | CTerm::Bound => {
                    unreachable!("ground atom compiled to a variable")
                }
            }
        }
        Ok(key)
    }
}

/// Checks a domain on its own (types, predicates, operators, variables, arity);
/// constants are checked only once a problem names the objects, by [`ground`].
pub fn validate_domain(domain: &StripsDomain) -> Result<(), SymbolicError> {
    let c = Compiler::new(domain, None)?;
    for op in &domain.operators {
        c.operator(op)?;
    }
    Ok(())
}

/// Checks a problem against a domain without grounding.
pub fn validate_problem(domain: &StripsDomain, problem: &StripsProblem) -> Result<(), SymbolicError> {
    let c = Compiler::new(domain, Some(problem))?;
    for (i, a) in problem.init.iter().enumerate() {
        c.ground_atom(a, Section::Init, i)?;
    }
    for (i, a) in problem.goal.iter().enumerate() {
        c.ground_atom(a, Section::Goal, i)?;
    }
    Ok(())
}

