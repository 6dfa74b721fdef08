//! Small reference domains (gripper, 4-operator blocksworld, tabletop pick-and-place)
//! for tests, benchmarks and examples. They are built in code so that the crate's
//! tests need no files.

use crate::model::{
    Atom, StripsDomain, GroundAtom, Literal, OperatorDef, PredicateDef, StripsProblem, TypeDef,
};

fn a(pred: &str, args: &[&str]) -> Atom {
    Atom::parse_args(pred, args.iter().copied())
}
fn pos(pred: &str, args: &[&str]) -> Literal {
    Literal::Pos(a(pred, args))
}
fn neg(pred: &str, args: &[&str]) -> Literal {
    Literal::Neg(a(pred, args))
}
fn forall_neg(var: &str, ty: &str, pred: &str, args: &[&str]) -> Literal {
    Literal::ForallNeg {
        var: var.to_owned(),
        ty: ty.to_owned(),
        atom: a(pred, args),
    }
}
fn g(pred: &str, args: &[&str]) -> GroundAtom {
    GroundAtom::new(pred, args.iter().copied())
}

/// Gripper (IPC 1998): two rooms, a robot with two grippers, `balls` balls from
/// room `rooma` to room `roomb`. Optimal plan length: `3·balls - 1` for even
/// ball counts (11 for 4 balls).
pub fn gripper(balls: usize) -> (StripsDomain, StripsProblem) {
    let domain = StripsDomain {
        types: vec![
            TypeDef::new("room", None),
            TypeDef::new("ball", None),
            TypeDef::new("gripper", None),
        ],
        predicates: vec![
            PredicateDef::new("at-robby", ["room"]),
            PredicateDef::new("at", ["ball", "room"]),
            PredicateDef::new("free", ["gripper"]),
            PredicateDef::new("carry", ["ball", "gripper"]),
        ],
        operators: vec![
            OperatorDef::new("move")
                .param("?from", "room")
                .param("?to", "room")
                .pre(pos("at-robby", &["?from"]))
                .add_effect(a("at-robby", &["?to"]))
                .del_effect(a("at-robby", &["?from"])),
            OperatorDef::new("pick")
                .param("?b", "ball")
                .param("?r", "room")
                .param("?g", "gripper")
                .pre(pos("at", &["?b", "?r"]))
                .pre(pos("at-robby", &["?r"]))
                .pre(pos("free", &["?g"]))
                .add_effect(a("carry", &["?b", "?g"]))
                .del_effect(a("at", &["?b", "?r"]))
                .del_effect(a("free", &["?g"])),
            OperatorDef::new("drop")
                .param("?b", "ball")
                .param("?r", "room")
                .param("?g", "gripper")
                .pre(pos("carry", &["?b", "?g"]))
                .pre(pos("at-robby", &["?r"]))
                .add_effect(a("at", &["?b", "?r"]))
                .add_effect(a("free", &["?g"]))
                .del_effect(a("carry", &["?b", "?g"])),
        ],
    };
    let mut objects = vec![
        ("rooma".to_owned(), "room".to_owned()),
        ("roomb".to_owned(), "room".to_owned()),
        ("left".to_owned(), "gripper".to_owned()),
        ("right".to_owned(), "gripper".to_owned()),
    ];
    let mut init = vec![
        g("at-robby", &["rooma"]),
        g("free", &["left"]),
        g("free", &["right"]),
    ];
    let mut goal = Vec::new();
    for i in 1..=balls {
        let b = format!("ball{i}");
        objects.push((b.clone(), "ball".to_owned()));
        init.push(g("at", &[&b, "rooma"]));
        goal.push(g("at", &[&b, "roomb"]));
    }
    (
        domain,
        StripsProblem {
            objects,
            init,
            goal,
        },
    )
}

/// The 4-operator blocksworld.
pub fn blocksworld_domain() -> StripsDomain {
    StripsDomain {
        types: vec![TypeDef::new("block", None)],
        predicates: vec![
            PredicateDef::new("on", ["block", "block"]),
            PredicateDef::new("ontable", ["block"]),
            PredicateDef::new("clear", ["block"]),
            PredicateDef::new("handempty", Vec::<String>::new()),
            PredicateDef::new("holding", ["block"]),
        ],
        operators: vec![
            OperatorDef::new("pick-up")
                .param("?x", "block")
                .pre(pos("clear", &["?x"]))
                .pre(pos("ontable", &["?x"]))
                .pre(pos("handempty", &[]))
                .add_effect(a("holding", &["?x"]))
                .del_effect(a("ontable", &["?x"]))
                .del_effect(a("clear", &["?x"]))
                .del_effect(a("handempty", &[])),
            OperatorDef::new("put-down")
                .param("?x", "block")
                .pre(pos("holding", &["?x"]))
                .add_effect(a("clear", &["?x"]))
                .add_effect(a("handempty", &[]))
                .add_effect(a("ontable", &["?x"]))
                .del_effect(a("holding", &["?x"])),
            OperatorDef::new("stack")
                .param("?x", "block")
                .param("?y", "block")
                .pre(pos("holding", &["?x"]))
                .pre(pos("clear", &["?y"]))
                .add_effect(a("clear", &["?x"]))
                .add_effect(a("handempty", &[]))
                .add_effect(a("on", &["?x", "?y"]))
                .del_effect(a("holding", &["?x"]))
                .del_effect(a("clear", &["?y"])),
            OperatorDef::new("unstack")
                .param("?x", "block")
                .param("?y", "block")
                .pre(pos("on", &["?x", "?y"]))
                .pre(pos("clear", &["?x"]))
                .pre(pos("handempty", &[]))
                .add_effect(a("holding", &["?x"]))
                .add_effect(a("clear", &["?y"]))
                .del_effect(a("clear", &["?x"]))
                .del_effect(a("handempty", &[]))
                .del_effect(a("on", &["?x", "?y"])),
        ],
    }
}

/// The Sussman anomaly: C on A, A and B on the table; goal A on B on C. Optimal: 6.
pub fn sussman() -> (StripsDomain, StripsProblem) {
    let objects = ["a", "b", "c"]
        .iter()
        .map(|b| (b.to_string(), "block".to_owned()))
        .collect();
    let init = vec![
        g("on", &["c", "a"]),
        g("ontable", &["a"]),
        g("ontable", &["b"]),
        g("clear", &["c"]),
        g("clear", &["b"]),
        g("handempty", &[]),
    ];
    let goal = vec![g("on", &["a", "b"]), g("on", &["b", "c"])];
    (
        blocksworld_domain(),
        StripsProblem {
            objects,
            init,
            goal,
        },
    )
}

/// The tabletop pick-and-place domain of the paper's experiments, symbolic part.
///
/// Types `item`, `table`. The robot moves to a grasp pose of an item (only when its
/// hand is empty, it is at no other grasp pose, the item is not yet on the goal table
/// and nothing obstructs it: `forall ?b - item: not obstructs(?b, ?o)`), grasps it
/// from its table (which removes the obstructions it caused), moves to a place pose
/// and places it on the goal table `goal`.
pub fn tabletop_domain() -> StripsDomain {
    StripsDomain {
        types: vec![TypeDef::new("item", None), TypeDef::new("table", None)],
        predicates: vec![
            PredicateDef::new("OnTable", ["item", "table"]),
            PredicateDef::new("Holding", ["item"]),
            PredicateDef::new("HandEmpty", Vec::<String>::new()),
            PredicateDef::new("AtGraspPose", ["item"]),
            PredicateDef::new("AtPlacePose", ["item"]),
            PredicateDef::new("obstructs", ["item", "item"]),
        ],
        operators: vec![
            OperatorDef::new("moveToGrasp")
                .param("?o", "item")
                .pre(pos("HandEmpty", &[]))
                .pre(forall_neg("?x", "item", "AtGraspPose", &["?x"]))
                .pre(forall_neg("?b", "item", "obstructs", &["?b", "?o"]))
                .pre(neg("OnTable", &["?o", "goal"]))
                .add_effect(a("AtGraspPose", &["?o"])),
            OperatorDef::new("grasp")
                .param("?o", "item")
                .param("?t", "table")
                .pre(pos("AtGraspPose", &["?o"]))
                .pre(pos("HandEmpty", &[]))
                .pre(pos("OnTable", &["?o", "?t"]))
                .add_effect(a("Holding", &["?o"]))
                .del_effect(a("HandEmpty", &[]))
                .del_effect(a("AtGraspPose", &["?o"]))
                .del_effect(a("OnTable", &["?o", "?t"]))
                .del_forall("?x", "item", a("obstructs", &["?o", "?x"])),
            OperatorDef::new("moveToPlace")
                .param("?o", "item")
                .pre(pos("Holding", &["?o"]))
                .pre(neg("AtPlacePose", &["?o"]))
                .add_effect(a("AtPlacePose", &["?o"])),
            OperatorDef::new("place")
                .param("?o", "item")
                .pre(pos("Holding", &["?o"]))
                .pre(pos("AtPlacePose", &["?o"]))
                .add_effect(a("OnTable", &["?o", "goal"]))
                .add_effect(a("HandEmpty", &[]))
                .del_effect(a("Holding", &["?o"]))
                .del_effect(a("AtPlacePose", &["?o"])),
        ],
    }
}

/// `n` items `o1..on` on table `start`; goal: all on table `goal`. A third table
/// `side` exists but no operator places onto it. Optimal plan length: `4n`.
pub fn tabletop_problem(n: usize) -> StripsProblem {
    let mut objects: Vec<(String, String)> = ["start", "goal", "side"]
        .iter()
        .map(|t| (t.to_string(), "table".to_owned()))
        .collect();
    let mut init = vec![g("HandEmpty", &[])];
    let mut goal = Vec::new();
    for i in 1..=n {
        let o = format!("o{i}");
        objects.push((o.clone(), "item".to_owned()));
        init.push(g("OnTable", &[&o, "start"]));
        goal.push(g("OnTable", &[&o, "goal"]));
    }
    StripsProblem {
        objects,
        init,
        goal,
    }
}
