//! `learned.route`: a domain routes an operator's steps to groups of learned
//! networks (here tabletop's grasp and place networks, one group per object
//! kind, as in `docs/data/issue14/route/route.diff`). Each group gets the
//! operator's `count` networks; PlanT, deployment and the search offer a step
//! only its group's; bad declarations and bad route values are errors at the
//! script's position; a mask that empties a group is refused; checkpoints
//! and migrations keep the routing.

use std::path::PathBuf;
use std::time::Duration;

use rand::SeedableRng;

use metatamp_rrt_connect::RrtConnect;
use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::Learner;
use metatamp_tamp::learn::plan_t::{PlanTConfig, plan_t};
use metatamp_tamp::learn::specializers::SpecializerSet;
use metatamp_tamp::search::SearchConfig;
use metatamp_tamp::{Domain, generate};
use metatamp_world::SeededRng;

fn tabletop_source() -> (String, PathBuf) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    (std::fs::read_to_string(&p).unwrap(), p.parent().unwrap().to_path_buf())
}

/// Tabletop with moveToGrasp and moveToPlace routed by the object's kind,
/// `route` and `groups` spliced into their `learned` maps.
fn routed_source(route: &str) -> String {
    let (mut src, _) = tabletop_source();
    for base in ["base: \"frame_grasp\"", "base: \"frame_above_goal\""] {
        let at = src.find(base).unwrap_or_else(|| panic!("the test expects `{base}` in domains/tabletop.rhai"));
        let end = at + src[at..].find(" },").unwrap();
        src.insert_str(end, &format!(", {route}"));
    }
    let op = src.find("operator(\"moveToGrasp\"").unwrap();
    src.insert_str(op, "fn kind_route(state, args) { state.object_kind(args[0]) }\nfn bad_route(state, args) { \"plate\" }\nfn number_route(state, args) { 3 }\n");
    src
}

fn load(src: &str) -> Result<Domain, String> {
    let (_, dir) = tabletop_source();
    Domain::load_str(src, "tabletop_route.rhai", &dir).map_err(|e| e.to_string())
}

fn routed() -> Domain {
    load(&routed_source("route: \"kind_route\", groups: [\"cylinder\", \"bowl\", \"vase\"]")).unwrap_or_else(|e| panic!("{e}"))
}

fn op(d: &Domain, name: &str) -> usize {
    d.operators.iter().position(|o| o.name == name).unwrap()
}

fn set(d: &Domain, seed: u64) -> SpecializerSet {
    let probe = generate(d, "eval_mix_all", 3, 0).unwrap();
    SpecializerSet::new(d, &probe, Box::new(NativeBackend::new()), "native", &[16, 8], seed).unwrap_or_else(|e| panic!("{e}"))
}

/// The group of `object`'s kind, read from the scene (not from the script).
fn kind_group(p: &metatamp_tamp::Problem, object: &str) -> usize {
    use metatamp_world::scene::ObjectKind;
    match p.scene.objects.iter().find(|o| o.name == object).unwrap().kind {
        ObjectKind::Cylinder { .. } => 0,
        ObjectKind::Bowl { .. } => 1,
        ObjectKind::Vase { .. } => 2,
        ref k => panic!("tabletop has no {k:?}"),
    }
}

#[test]
fn a_routed_operator_gets_count_networks_per_group_and_a_step_sees_only_its_group() {
    let d = routed();
    let s = set(&d, 0);
    let (g, l, m, pl) = (op(&d, "moveToGrasp"), op(&d, "grasp"), op(&d, "moveToPlace"), op(&d, "place"));
    assert_eq!((s.count(g), s.count(l), s.count(m), s.count(pl)), (9, 3, 9, 1));
    assert!(s.routed());
    // Every object of a mixed problem: its kind's three networks, group-major.
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..6 {
        let p = generate(&d, "eval_mix_all", 3, seed).unwrap();
        let view = p.view();
        for o in &p.scene.objects {
            let k = kind_group(&p, &o.name);
            seen.insert(k);
            let args = vec![o.name.clone()];
            for a in [g, m] {
                assert_eq!(s.step_candidates(&d, a, &view, &args).unwrap(), vec![3 * k, 3 * k + 1, 3 * k + 2], "{} of {}", d.operators[a].name, o.name);
            }
            assert_eq!(s.step_candidates(&d, l, &view, &args).unwrap(), vec![0, 1, 2], "an unrouted operator offers all its networks");
        }
    }
    assert_eq!(seen.len(), 3, "the mixed task's problems hold every kind");
    // Without a route nothing changes: `count` networks, all offered.
    let (src, _) = tabletop_source();
    let plain = load(&src).unwrap();
    let s = set(&plain, 0);
    assert_eq!(s.count(op(&plain, "moveToGrasp")), 3);
    assert!(!s.routed());
}

#[test]
fn plan_t_draws_every_routed_step_from_its_objects_group_and_repeats_with_the_seed() {
    let d = routed();
    let g = op(&d, "moveToGrasp");
    let m = op(&d, "moveToPlace");
    let cfg = PlanTConfig {
        n_plans: 3,
        n_skeletons: 1,
        exec: SearchConfig { timeout: Duration::from_secs(3), motion_restarts: 1, motion_iterations: 600, ..PlanTConfig::default().exec },
        ..PlanTConfig::default()
    };
    let mut routed_steps = 0;
    let mut groups_used = std::collections::BTreeSet::new();
    for seed in 0..4 {
        let p = generate(&d, "eval_mix_all", 3, seed).unwrap();
        let run = |rng_seed: u64| {
            let mut s = set(&d, 1);
            let mut rng = SeededRng::seed_from_u64(rng_seed);
            let pi = plan_t(&d, &p, &mut s, Some(0), &cfg, &mut RrtConnect::new(3), &mut rng).unwrap().expect("a plan or a prefix");
            pi.trace.steps.iter().map(|st| (st.operator, st.net, st.args.clone(), st.theta.iter().map(|v| v.to_bits()).collect::<Vec<_>>())).collect::<Vec<_>>()
        };
        let steps = run(seed);
        assert_eq!(steps, run(seed), "problem {seed}: the same seed gives the same draws and θ");
        for (a, net, args, _) in &steps {
            if *a == g || *a == m {
                let k = kind_group(&p, &args[0]);
                assert_eq!(net / 3, k, "problem {seed}: {}({}) drew network {net}, outside its kind's group {k}", d.operators[*a].name, args[0]);
                routed_steps += 1;
                groups_used.insert(k);
            }
        }
    }
    assert!(routed_steps >= 4, "only {routed_steps} routed steps executed");
    assert!(groups_used.len() >= 2, "the draws used groups {groups_used:?}");
}

#[test]
fn a_bad_route_declaration_or_value_is_an_error_at_the_script() {
    let half = load(&routed_source("route: \"kind_route\"")).unwrap_err();
    assert!(half.contains("tabletop_route.rhai:") && half.contains("`learned.route` needs `learned.groups`"), "{half}");
    let other = load(&routed_source("groups: [\"cylinder\"]")).unwrap_err();
    assert!(other.contains("`learned.groups` needs `learned.route`"), "{other}");
    let numbers = load(&routed_source("route: \"kind_route\", groups: [1, 2]")).unwrap_err();
    assert!(numbers.contains("`learned.groups` must be an array of distinct, non-empty strings"), "{numbers}");
    let twice = load(&routed_source("route: \"kind_route\", groups: [\"bowl\", \"bowl\"]")).unwrap_err();
    assert!(twice.contains("distinct"), "{twice}");
    let missing = load(&routed_source("route: \"no_such_route\", groups: [\"bowl\"]")).unwrap_err();
    assert!(missing.contains("learned.route") && missing.contains("no_such_route"), "{missing}");
    // A value outside the groups: at the route function, naming what it returned.
    let d = load(&routed_source("route: \"bad_route\", groups: [\"cylinder\", \"bowl\", \"vase\"]")).unwrap();
    let s = set(&d, 0);
    let p = generate(&d, "eval_mix_all", 3, 0).unwrap();
    let e = s.step_candidates(&d, op(&d, "moveToGrasp"), &p.view(), &[p.scene.objects[0].name.clone()]).unwrap_err().to_string();
    assert!(e.contains("tabletop_route.rhai:") && e.contains("`bad_route` returned \"plate\"") && e.contains("learned.groups"), "{e}");
    let d = load(&routed_source("route: \"number_route\", groups: [\"cylinder\", \"bowl\", \"vase\"]")).unwrap();
    let s = set(&d, 0);
    let e = s.step_candidates(&d, op(&d, "moveToGrasp"), &p.view(), &[p.scene.objects[0].name.clone()]).unwrap_err().to_string();
    assert!(e.contains("tabletop_route.rhai:") && e.contains("`number_route` must return a string") && e.contains("got a i64"), "{e}");
}

#[test]
fn a_mask_that_leaves_a_group_without_a_network_is_refused() {
    let d = routed();
    let mut s = set(&d, 0);
    let g = op(&d, "moveToGrasp");
    // One network of each group: fine (a per-group subset).
    let mut mask = vec![false; 9];
    for k in 0..3 {
        mask[3 * k + 1] = true;
    }
    s.set_active(g, &mask).unwrap();
    // The bowl group (1) emptied: refused, and the mask is unchanged.
    let mut bad = mask.clone();
    bad[4] = false;
    let e = s.set_active(g, &bad).unwrap_err().to_string();
    assert!(e.contains("route group 1") && e.contains("at least one active network per group"), "{e}");
    assert_eq!(s.active(g), &mask[..]);
}

#[test]
fn a_routed_checkpoint_round_trips_and_a_migration_may_not_change_the_routing() {
    let d = routed();
    let s = set(&d, 2);
    let dir = std::env::temp_dir().join(format!("metatamp-route-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("routed.json");
    Checkpoint::capture(&d, &s, Learner::ad(), 0, serde_json::json!({})).unwrap().save(&path).unwrap();
    let ck = Checkpoint::load(&path).unwrap();
    let back = ck.restore(&path, &d, Box::new(NativeBackend::new())).unwrap_or_else(|e| panic!("{e}"));
    let g = op(&d, "moveToGrasp");
    assert_eq!(back.count(g), 9);
    for i in 0..9 {
        assert_eq!(back.params(g, i).unwrap(), s.params(g, i).unwrap());
    }
    // The same script without the route: its networks would serve other steps.
    let (plain, _) = tabletop_source();
    let unrouted = load(&plain).unwrap();
    let e = match ck.migrate(&path, &d, &unrouted, 1) {
        Ok(_) => panic!("a migration that drops the routing was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("learned.route") || e.contains("learned.count"), "{e}");
    // A route function with another rule (here: every object a bowl) is caught
    // by comparing its values, though its declaration is the same.
    let all_bowls = routed_source("route: \"kind_route\", groups: [\"cylinder\", \"bowl\", \"vase\"]").replace("fn kind_route(state, args) { state.object_kind(args[0]) }", "fn kind_route(state, args) { \"bowl\" }");
    let other = load(&all_bowls).unwrap();
    let e = match ck.migrate(&path, &d, &other, 2) {
        Ok(_) => panic!("a migration that re-routes steps was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("learned.route of moveToGrasp"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
