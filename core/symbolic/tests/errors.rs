//! Malformed domains and problems get typed errors that name the operator, the
//! section and the atom.

use metatamp_symbolic::fixtures::{tabletop_domain, tabletop_problem};
use metatamp_symbolic::{
    Atom, GeneratorConfig, GroundAtom, Literal, PlanGenerator, Section, SymbolicError, Arg,
    TypeDef, ground, validate_domain,
};

fn pre_of(op: &str) -> (metatamp_symbolic::StripsDomain, usize) {
    let d = tabletop_domain();
    let i = d.operators.iter().position(|o| o.name == op).unwrap();
    (d, i)
}

#[test]
fn unknown_predicate_names_operator_and_atom() {
    let (mut d, i) = pre_of("grasp");
    d.operators[i]
        .pre
        .push(Literal::Pos(Atom::parse_args("Graspable", ["?o"])));
    let err = validate_domain(&d).unwrap_err();
    match &err {
        SymbolicError::UnknownPredicate { predicate, site } => {
            assert_eq!(predicate, "Graspable");
            assert_eq!(site.operator.as_deref(), Some("grasp"));
            assert_eq!(site.section, Section::Precondition);
            assert_eq!(site.index, 3);
            assert_eq!(site.item, "Graspable(?o)");
        }
        other => panic!("wrong error {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("operator `grasp`") && msg.contains("Graspable"),
        "{msg}"
    );
    // ground() reports the same error.
    assert_eq!(ground(&d, &tabletop_problem(2)).unwrap_err(), err);
}

#[test]
fn wrong_arity() {
    let (mut d, i) = pre_of("place");
    d.operators[i]
        .add
        .push(Atom::parse_args("Holding", ["?o", "?o"]));
    match validate_domain(&d).unwrap_err() {
        SymbolicError::ArityMismatch {
            predicate,
            expected: 1,
            found: 2,
            site,
        } => {
            assert_eq!(predicate, "Holding");
            assert_eq!(site.section, Section::AddEffect);
            assert_eq!(site.operator.as_deref(), Some("place"));
        }
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn unknown_variable() {
    let (mut d, i) = pre_of("moveToPlace");
    d.operators[i]
        .del
        .push(Atom::parse_args("AtGraspPose", ["?p"]));
    match validate_domain(&d).unwrap_err() {
        SymbolicError::UnknownVariable { var, site } => {
            assert_eq!(var, "?p");
            assert_eq!(site.section, Section::DeleteEffect);
        }
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn unknown_type_in_parameter_and_quantifier() {
    let (mut d, i) = pre_of("grasp");
    d.operators[i].params[1].1 = "desk".into();
    assert!(matches!(
        validate_domain(&d).unwrap_err(),
        SymbolicError::UnknownType { ty, site } if ty == "desk" && site.section == Section::OperatorParams
    ));
    let (mut d, i) = pre_of("moveToGrasp");
    d.operators[i].pre.push(Literal::ForallNeg {
        var: "?z".into(),
        ty: "thing".into(),
        atom: Atom::parse_args("Holding", ["?z"]),
    });
    assert!(
        matches!(validate_domain(&d).unwrap_err(), SymbolicError::UnknownType { ty, .. } if ty == "thing")
    );
}

#[test]
fn type_mismatch_between_parameter_and_predicate() {
    let (mut d, i) = pre_of("grasp");
    // ?t is a table, Holding expects an item.
    d.operators[i]
        .add
        .push(Atom::new("Holding", [Arg::var("?t")]));
    match validate_domain(&d).unwrap_err() {
        SymbolicError::TypeMismatch {
            predicate,
            position,
            expected,
            found,
            ..
        } => {
            assert_eq!((predicate.as_str(), position), ("Holding", 1));
            assert_eq!((expected.as_str(), found.as_str()), ("item", "table"));
        }
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn subtypes_are_accepted_where_supertypes_are_expected() {
    let mut d = tabletop_domain();
    d.types.push(TypeDef::new("mug", Some("item")));
    let mut p = tabletop_problem(2);
    p.objects.push(("cup".into(), "mug".into()));
    p.init.push(GroundAtom::new("OnTable", ["cup", "start"]));
    p.goal.push(GroundAtom::new("OnTable", ["cup", "goal"]));
    let mut g = PlanGenerator::new(d, p, GeneratorConfig::default()).unwrap();
    let plan = g.next_plan().unwrap();
    assert_eq!(plan.len(), 12);
    assert!(plan.to_string().contains("grasp(cup, start)"));
}

#[test]
fn problem_errors() {
    let d = tabletop_domain();
    let mut p = tabletop_problem(2);
    p.init.push(GroundAtom::new("OnTable", ["o9", "start"]));
    match ground(&d, &p).unwrap_err() {
        SymbolicError::UnknownObject { object, site } => {
            assert_eq!(object, "o9");
            assert_eq!(site.section, Section::Init);
            assert_eq!(site.operator, None);
        }
        other => panic!("wrong error {other:?}"),
    }
    let mut p = tabletop_problem(2);
    p.goal.push(GroundAtom::new("OnTable", ["start", "o1"]));
    assert!(matches!(
        ground(&d, &p).unwrap_err(),
        SymbolicError::TypeMismatch { site, .. } if site.section == Section::Goal
    ));
    let mut p = tabletop_problem(2);
    p.objects.push(("o1".into(), "item".into()));
    assert!(
        matches!(ground(&d, &p).unwrap_err(), SymbolicError::Duplicate { name, .. } if name == "o1")
    );
    let mut p = tabletop_problem(2);
    p.objects.push(("x".into(), "gizmo".into()));
    assert!(
        matches!(ground(&d, &p).unwrap_err(), SymbolicError::UnknownType { ty, .. } if ty == "gizmo")
    );
}

#[test]
fn unknown_constant_is_reported_at_grounding() {
    let (mut d, i) = pre_of("place");
    d.operators[i].add[0] = Atom::parse_args("OnTable", ["?o", "shelf"]);
    assert!(
        validate_domain(&d).is_ok(),
        "constants are checked against a problem"
    );
    match ground(&d, &tabletop_problem(2)).unwrap_err() {
        SymbolicError::UnknownObject { object, site } => {
            assert_eq!(object, "shelf");
            assert_eq!(site.operator.as_deref(), Some("place"));
        }
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn type_cycle_and_bad_init_fact_for_generator() {
    let mut d = tabletop_domain();
    d.types.push(TypeDef::new("a", Some("b")));
    d.types.push(TypeDef::new("b", Some("a")));
    assert!(matches!(
        validate_domain(&d).unwrap_err(),
        SymbolicError::TypeCycle { .. }
    ));

    let mut g = PlanGenerator::new(
        tabletop_domain(),
        tabletop_problem(2),
        GeneratorConfig::default(),
    )
    .unwrap();
    let err = g
        .add_init_facts(&[GroundAtom::new("obstructs", ["o1"])])
        .unwrap_err();
    assert!(matches!(err, SymbolicError::ArityMismatch { .. }), "{err}");
    // Nothing changed: the generator still plans for the original problem.
    assert_eq!(g.problem(), &tabletop_problem(2));
    assert_eq!(g.next_plan().unwrap().len(), 8);
}
