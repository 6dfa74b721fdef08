//! The lifted model: typed STRIPS with negative preconditions, "for all x: not p"
//! preconditions (the shape infeasibility fluents take in Srivastava-style TAMP) and
//! "for all x: delete p" effects (so that moving an obstruction removes the fluents
//! it caused).
//!
//! These are plain data types: the domain layer builds them from scripts and
//! [`crate::ground()`] checks them. Nothing here is validated on construction, so
//! every mistake is reported once, with context, by the grounder.

use std::fmt;

use serde::{Deserialize, Serialize};

/// The implicit root type. Every declared type without a parent derives from it,
/// and it need not be declared.
pub const ROOT_TYPE: &str = "object";

/// A type in the type hierarchy; `parent: None` means "derives from [`ROOT_TYPE`]".
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct TypeDef {
    pub name: String,
    pub parent: Option<String>,
}

impl TypeDef {
    pub fn new(name: impl Into<String>, parent: Option<&str>) -> Self {
        Self {
            name: name.into(),
            parent: parent.map(str::to_owned),
        }
    }
}

/// A predicate with the types of its arguments.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PredicateDef {
    pub name: String,
    pub params: Vec<String>,
}

impl PredicateDef {
    pub fn new<S: Into<String>>(
        name: impl Into<String>,
        params: impl IntoIterator<Item = S>,
    ) -> Self {
        Self {
            name: name.into(),
            params: params.into_iter().map(Into::into).collect(),
        }
    }
}

/// An argument of a lifted atom: an operator (or quantifier) variable, or an object
/// named in the problem.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Arg {
    Var(String),
    Const(String),
}

impl Arg {
    pub fn var(name: impl Into<String>) -> Self {
        Arg::Var(name.into())
    }
    pub fn constant(name: impl Into<String>) -> Self {
        Arg::Const(name.into())
    }
}

impl fmt::Display for Arg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Arg::Var(v) | Arg::Const(v) => f.write_str(v),
        }
    }
}

/// A lifted atom `predicate(args...)`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Atom {
    pub predicate: String,
    pub args: Vec<Arg>,
}

impl Atom {
    pub fn new(predicate: impl Into<String>, args: impl IntoIterator<Item = Arg>) -> Self {
        Self {
            predicate: predicate.into(),
            args: args.into_iter().collect(),
        }
    }

    /// Shorthand: arguments starting with `?` are variables, the others constants.
    pub fn parse_args<'a>(
        predicate: impl Into<String>,
        args: impl IntoIterator<Item = &'a str>,
    ) -> Self {
        Self::new(
            predicate,
            args.into_iter().map(|a| {
                if a.starts_with('?') {
                    Arg::var(a)
                } else {
                    Arg::constant(a)
                }
            }),
        )
    }
}

impl fmt::Display for Atom {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}(", self.predicate)?;
        for (i, a) in self.args.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{a}")?;
        }
        f.write_str(")")
    }
}

/// A precondition literal.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Literal {
    Pos(Atom),
    Neg(Atom),
    /// For every object `var` of type `ty`: not `atom`. Used for infeasibility
    /// fluents, e.g. `forall ?b - object: not obstructs(?b, ?o)` on `moveToGrasp(?o)`.
    ForallNeg {
        var: String,
        ty: String,
        atom: Atom,
    },
}

impl Literal {
    pub fn atom(&self) -> &Atom {
        match self {
            Literal::Pos(a) | Literal::Neg(a) | Literal::ForallNeg { atom: a, .. } => a,
        }
    }
}

impl fmt::Display for Literal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Literal::Pos(a) => write!(f, "{a}"),
            Literal::Neg(a) => write!(f, "not {a}"),
            Literal::ForallNeg { var, ty, atom } => write!(f, "forall {var} - {ty}: not {atom}"),
        }
    }
}

/// A universally quantified delete effect: for every object `var` of type `ty`,
/// delete `atom`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ForallAtom {
    pub var: String,
    pub ty: String,
    pub atom: Atom,
}

impl fmt::Display for ForallAtom {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "forall {} - {}: {}", self.var, self.ty, self.atom)
    }
}

/// A lifted operator. Semantics of applying it: `s' = (s \ del) ∪ add` (adds win).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub struct OperatorDef {
    pub name: String,
    /// `(variable, type)`, e.g. `("?o", "item")`.
    pub params: Vec<(String, String)>,
    pub pre: Vec<Literal>,
    pub add: Vec<Atom>,
    pub del: Vec<Atom>,
    /// Quantified deletes, e.g. `forall ?x - item: obstructs(?o, ?x)` on `grasp(?o)`.
    #[serde(default)]
    pub del_forall: Vec<ForallAtom>,
}

impl OperatorDef {
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            ..Self::default()
        }
    }
    pub fn param(mut self, var: &str, ty: &str) -> Self {
        self.params.push((var.to_owned(), ty.to_owned()));
        self
    }
    pub fn pre(mut self, lit: Literal) -> Self {
        self.pre.push(lit);
        self
    }
    pub fn add_effect(mut self, atom: Atom) -> Self {
        self.add.push(atom);
        self
    }
    pub fn del_effect(mut self, atom: Atom) -> Self {
        self.del.push(atom);
        self
    }
    pub fn del_forall(mut self, var: &str, ty: &str, atom: Atom) -> Self {
        self.del_forall.push(ForallAtom {
            var: var.to_owned(),
            ty: ty.to_owned(),
            atom,
        });
        self
    }
}

/// A planning domain.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StripsDomain {
    pub types: Vec<TypeDef>,
    pub predicates: Vec<PredicateDef>,
    pub operators: Vec<OperatorDef>,
}

/// A ground atom (fluent) `predicate(objects...)`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct GroundAtom {
    pub predicate: String,
    pub args: Vec<String>,
}

impl GroundAtom {
    pub fn new<S: Into<String>>(
        predicate: impl Into<String>,
        args: impl IntoIterator<Item = S>,
    ) -> Self {
        Self {
            predicate: predicate.into(),
            args: args.into_iter().map(Into::into).collect(),
        }
    }
}

impl fmt::Display for GroundAtom {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}({})", self.predicate, self.args.join(", "))
    }
}

/// A problem over a [`StripsDomain`]: typed objects, the initial planning state (closed
/// world: what is not listed is false) and a conjunctive goal.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StripsProblem {
    /// `(name, type)`.
    pub objects: Vec<(String, String)>,
    pub init: Vec<GroundAtom>,
    pub goal: Vec<GroundAtom>,
}
