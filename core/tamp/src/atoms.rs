//! Parsing of the fluent strings domain scripts write: `OnTable(?o, start)`,
//! `HandEmpty()`, `not Holding(?o)`, `forall ?b: object. not Obstructs(?b, ?o)`.
//!
//! Kept tiny and hand-written: the grammar has four forms and the error must say
//! which part of the string is wrong.

use serde::{Deserialize, Serialize};

/// An argument of a lifted atom: an operator variable (`?o`) or a constant.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Term {
    Var(String),
    Const(String),
}

impl std::fmt::Display for Term {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Term::Var(v) => write!(f, "?{v}"),
            Term::Const(c) => f.write_str(c),
        }
    }
}

/// `Predicate(args...)`, possibly with variables.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct LiftedAtom {
    pub predicate: String,
    pub args: Vec<Term>,
}

impl std::fmt::Display for LiftedAtom {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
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

/// A precondition or effect as written in a script.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum LiftedLiteral {
    Pos(LiftedAtom),
    Neg(LiftedAtom),
    /// `forall ?var: type. [not] atom`
    Forall { var: String, ty: String, negated: bool, atom: LiftedAtom },
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
}

fn parse_term(t: &str) -> Result<Term, String> {
    let t = t.trim();
    if let Some(v) = t.strip_prefix('?') {
        if is_ident(v) {
            return Ok(Term::Var(v.to_string()));
        }
        return Err(format!("`{t}` is not a variable name (`?` then letters, digits, `_`)"));
    }
    if is_ident(t) {
        Ok(Term::Const(t.to_string()))
    } else {
        Err(format!("`{t}` is neither a variable (`?name`) nor an object name"))
    }
}

/// Parses `Pred(a, ?b)`, `Pred()` or `Pred`.
pub fn parse_atom(s: &str) -> Result<LiftedAtom, String> {
    let s = s.trim();
    let (name, args) = match s.find('(') {
        None => (s, ""),
        Some(i) => {
            let rest = &s[i + 1..];
            let Some(inner) = rest.strip_suffix(')') else {
                return Err(format!("`{s}`: missing `)` at the end"));
            };
            (&s[..i], inner)
        }
    };
    let name = name.trim();
    if !is_ident(name) {
        return Err(format!("`{s}`: `{name}` is not a predicate name"));
    }
    let args = if args.trim().is_empty() {
        Vec::new()
    } else {
        args.split(',').map(parse_term).collect::<Result<Vec<_>, _>>().map_err(|e| format!("`{s}`: {e}"))?
    };
    Ok(LiftedAtom { predicate: name.to_string(), args })
}

/// Parses a literal: an atom, `not atom`, or `forall ?v: type. [not] atom`.
pub fn parse_literal(s: &str) -> Result<LiftedLiteral, String> {
    let t = s.trim();
    if let Some(rest) = t.strip_prefix("forall ") {
        let Some((binder, body)) = rest.split_once('.') else {
            return Err(format!("`{t}`: expected `forall ?var: type. atom`"));
        };
        let Some((var, ty)) = binder.split_once(':') else {
            return Err(format!("`{t}`: expected `forall ?var: type. atom` (missing `: type`)"));
        };
        let var = var.trim();
        let Some(var) = var.strip_prefix('?').filter(|v| is_ident(v)) else {
            return Err(format!("`{t}`: `{var}` is not a variable (`?name`)"));
        };
        let ty = ty.trim();
        if !is_ident(ty) {
            return Err(format!("`{t}`: `{ty}` is not a type name"));
        }
        let body = body.trim();
        let (negated, atom) = match body.strip_prefix("not ") {
            Some(a) => (true, parse_atom(a)?),
            None => (false, parse_atom(body)?),
        };
        return Ok(LiftedLiteral::Forall { var: var.to_string(), ty: ty.to_string(), negated, atom });
    }
    match t.strip_prefix("not ") {
        Some(a) => Ok(LiftedLiteral::Neg(parse_atom(a)?)),
        None => Ok(LiftedLiteral::Pos(parse_atom(t)?)),
    }
}

pub use metatamp_symbolic::GroundAtom;

/// Parses a ground atom such as `OnTable(cylinder_0, goal)`.
pub fn parse_ground(s: &str) -> Result<GroundAtom, String> {
    let a = parse_atom(s)?;
    let mut args = Vec::with_capacity(a.args.len());
    for t in a.args {
        match t {
            Term::Const(c) => args.push(c),
            Term::Var(v) => return Err(format!("`{s}`: a ground fact cannot contain the variable `?{v}`")),
        }
    }
    Ok(GroundAtom { predicate: a.predicate, args })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_all_forms() {
        assert_eq!(parse_atom("HandEmpty()").unwrap().args.len(), 0);
        assert_eq!(parse_atom("HandEmpty").unwrap().predicate, "HandEmpty");
        let a = parse_atom("OnTable(?o, start)").unwrap();
        assert_eq!(a.args, vec![Term::Var("o".into()), Term::Const("start".into())]);
        assert!(matches!(parse_literal("not Holding(?o)").unwrap(), LiftedLiteral::Neg(_)));
        match parse_literal("forall ?b: object. not Obstructs(?b, ?o)").unwrap() {
            LiftedLiteral::Forall { var, ty, negated, atom } => {
                assert_eq!((var.as_str(), ty.as_str(), negated), ("b", "object", true));
                assert_eq!(atom.to_string(), "Obstructs(?b, ?o)");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn errors_say_what_is_wrong() {
        assert!(parse_atom("OnTable(?o, start").unwrap_err().contains("missing `)`"));
        assert!(parse_atom("On Table(?o)").unwrap_err().contains("not a predicate name"));
        assert!(parse_atom("P(?1x)").unwrap_err().contains("not a variable"));
        assert!(parse_literal("forall ?b object. P(?b)").unwrap_err().contains("missing `: type`"));
        assert!(parse_ground("P(?x)").unwrap_err().contains("variable"));
    }
}
