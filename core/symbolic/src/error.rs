//! Typed errors for malformed domains and problems. Each error carries a [`Site`]
//! (which operator, which section, which entry, the atom as text) so the domain
//! layer can map it back to a script position.

use std::fmt;

use thiserror::Error;

/// The part of a domain or problem an error was found in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Section {
    Types,
    Predicates,
    Objects,
    OperatorParams,
    Precondition,
    AddEffect,
    DeleteEffect,
    QuantifiedDelete,
    Init,
    Goal,
}

impl fmt::Display for Section {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Section::Types => "type declaration",
            Section::Predicates => "predicate declaration",
            Section::Objects => "object declaration",
            Section::OperatorParams => "parameter",
            Section::Precondition => "precondition",
            Section::AddEffect => "add effect",
            Section::DeleteEffect => "delete effect",
            Section::QuantifiedDelete => "quantified delete effect",
            Section::Init => "initial-state fact",
            Section::Goal => "goal fact",
        })
    }
}

/// Where an error is: `operator` is set for errors inside an operator; `index` is the
/// position within `section` (0-based); `item` is the offending entry as text.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Site {
    pub operator: Option<String>,
    pub section: Section,
    pub index: usize,
    pub item: String,
}

impl fmt::Display for Site {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(op) = &self.operator {
            write!(f, "operator `{op}`, ")?;
        }
        write!(f, "{} #{} `{}`", self.section, self.index + 1, self.item)
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SymbolicError {
    #[error("{site}: unknown type `{ty}`; declare it in the domain's types (or use `object`)")]
    UnknownType { ty: String, site: Box<Site> },
    #[error("{site}: unknown predicate `{predicate}`; declare it in the domain's predicates")]
    UnknownPredicate { predicate: String, site: Box<Site> },
    #[error("{site}: predicate `{predicate}` takes {expected} argument(s) but {found} were given")]
    ArityMismatch {
        predicate: String,
        expected: usize,
        found: usize,
        site: Box<Site>,
    },
    #[error(
        "{site}: variable `{var}` is not a parameter of the operator (nor bound by a `forall`)"
    )]
    UnknownVariable { var: String, site: Box<Site> },
    #[error("{site}: unknown object `{object}`; declare it in the problem's objects")]
    UnknownObject { object: String, site: Box<Site> },
    #[error(
        "{site}: argument {position} `{arg}` has type `{found}` but predicate `{predicate}` expects `{expected}` (or a subtype)"
    )]
    TypeMismatch {
        predicate: String,
        position: usize,
        arg: String,
        expected: String,
        found: String,
        site: Box<Site>,
    },
    #[error("{site}: `{name}` is declared more than once")]
    Duplicate { name: String, site: Box<Site> },
    #[error("type `{ty}` is its own ancestor (cycle in the type hierarchy); fix its parent")]
    TypeCycle { ty: String },
    #[error(
        "grounding `{operator}` would create more than {limit} actions; reduce the objects or add typed parameters"
    )]
    TooManyActions { operator: String, limit: usize },
}

impl SymbolicError {
    /// The site of the error, when it has one.
    pub fn site(&self) -> Option<&Site> {
        match self {
            SymbolicError::UnknownType { site, .. }
            | SymbolicError::UnknownPredicate { site, .. }
            | SymbolicError::ArityMismatch { site, .. }
            | SymbolicError::UnknownVariable { site, .. }
            | SymbolicError::UnknownObject { site, .. }
            | SymbolicError::TypeMismatch { site, .. }
            | SymbolicError::Duplicate { site, .. } => Some(site),
            SymbolicError::TypeCycle { .. } | SymbolicError::TooManyActions { .. } => None,
        }
    }
}
