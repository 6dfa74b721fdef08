//! `arm_clearance(θ, skip)`: the arm's signed clearance at the configuration
//! reaching θ, with its slope through IK (what lets a predicate loss see the
//! end configuration's collisions).

use std::path::PathBuf;

use metatamp_script::seed_duals;
use metatamp_tamp::script_api::{CLEARANCE_CUTOFF, arm_clearance};
use metatamp_tamp::{Domain, generate};

fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    Domain::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn clearance_is_negative_in_a_neighbour_capped_when_free_and_its_slope_points_out() {
    let d = domain();
    let mut checked = 0;
    for seed in 0..12 {
        let p = generate(&d, "eval_cyl_mid", 3, seed).unwrap();
        let view = p.view();
        let o = &p.scene.objects;
        let (a, b) = (view.object_pose(0).translation.vector, view.object_pose(1).translation.vector);
        // Approaching object 1 horizontally from the robot's side with its
        // axis 2.5 cm off centre across the fingers: a finger cuts into it
        // (on centre it would be a clean grasp: the fingers are 6 cm apart).
        let h = 0.5 * o[1].kind.height();
        let yaw = b.y.atan2(b.x);
        let inside = [b.x - 0.025 * -yaw.sin(), b.y - 0.025 * yaw.cos(), b.z + h, yaw, 0.0];
        let centred = [b.x, b.y, b.z + h, yaw, 0.0];
        let clean = arm_clearance(&view, &seed_duals(&centred).unwrap(), Some(0)).unwrap();
        let c = arm_clearance(&view, &seed_duals(&inside).unwrap(), Some(0)).unwrap();
        if c.v >= CLEARANCE_CUTOFF {
            continue; // unreachable from here: nothing to check on this arrangement
        }
        assert!(c.v < 0.0, "seed {seed}: a finger inside object 1 must penetrate, clearance {}", c.v);
        assert!(clean.v > c.v, "seed {seed}: the centred grasp must be clearer ({} vs {})", clean.v, c.v);
        // The slope is a real derivative: a small step along it raises the clearance.
        let g = c.grad().to_vec();
        let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            let step: Vec<f64> = inside.iter().zip(&g).map(|(t, gk)| t + 2e-3 * gk / norm).collect();
            let c2 = arm_clearance(&view, &seed_duals(&step).unwrap(), Some(0)).unwrap();
            assert!(c2.v > c.v, "seed {seed}: stepping along the gradient must raise the clearance ({} -> {})", c.v, c2.v);
        }
        // Far above the start table, nothing is near: the cutoff, with no slope.
        let high = [a.x, a.y, a.z + 0.45, a.y.atan2(a.x), 1.2];
        let free = arm_clearance(&view, &seed_duals(&high).unwrap(), None).unwrap();
        if free.v >= CLEARANCE_CUTOFF {
            assert!(free.grad().iter().all(|x| *x == 0.0));
        }
        // Deterministic.
        assert_eq!(arm_clearance(&view, &seed_duals(&inside).unwrap(), Some(0)).unwrap(), c);
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} arrangements had a reachable pose inside object 1");
}

/// A release remembers the object's grasp offset and grasp θ (so the place
/// loss can still write the object's pose as a function of θ); the next move
/// or grasp forgets it.
#[test]
fn release_records_what_the_place_loss_needs_until_the_next_move() {
    use std::sync::{Arc, Mutex};

    use rand::SeedableRng;
    use rhai::{Array, Dynamic};

    use metatamp_tamp::script_api::{ApplyRecord, MoveMode, ScriptWorld, WorldEdit};
    use metatamp_world::SeededRng;
    use metatamp_world::robot::IkOptions;

    let d = domain();
    let p = generate(&d, "eval_cyl_mid", 1, 3).unwrap();
    let o = p.scene.objects[0].name.clone();
    let c = p.view().object_pose(0).translation.vector;
    let h = p.scene.objects[0].kind.height();
    let yaw = c.y.atan2(c.x);
    let world = ScriptWorld(Arc::new(Mutex::new(WorldEdit {
        view: p.view(),
        mode: MoveMode::Solve { ik: IkOptions::default(), rng: Arc::new(Mutex::new(SeededRng::seed_from_u64(1))), self_check: None },
        record: ApplyRecord::default(),
    })));
    let th = |v: [f64; 5]| -> Array { v.iter().map(|x| Dynamic::from_float(*x)).collect() };
    let args: Array = vec![Dynamic::from(o.clone())];
    let grasp = [c.x, c.y, c.z + 0.5 * h, yaw, 0.0];
    assert!(d.call::<bool>("apply_move", (world.clone(), args.clone(), th(grasp))).unwrap());
    let lift = [c.x, c.y, c.z + 0.5 * h + 0.005, yaw, 0.0];
    assert!(d.call::<bool>("apply_grasp", (world.clone(), args.clone(), th(lift))).unwrap(), "the side grasp should be legal and reachable");
    let offset = world.0.lock().unwrap().view.held_offset().unwrap();
    assert!(world.0.lock().unwrap().view.released.is_none());
    // Put it back down where it was (5 mm up is within the settling band).
    assert!(d.call::<bool>("apply_place", (world.clone(), args.clone(), th(lift))).unwrap());
    let r = world.0.lock().unwrap().view.released.expect("a release is recorded");
    assert_eq!(r.object, 0);
    assert_eq!(r.offset, offset);
    assert!((r.grasp_theta[2] - grasp[2]).abs() < 1e-3 && (r.grasp_theta[3] - yaw).abs() < 1e-3, "{:?}", r.grasp_theta);
    // The next move forgets it.
    let up = [c.x, c.y, c.z + 0.5 * h + 0.1, yaw, 0.0];
    assert!(d.call::<bool>("apply_move", (world.clone(), args, th(up))).unwrap());
    assert!(world.0.lock().unwrap().view.released.is_none());
}

/// `reach_error`: 0 where IK reaches θ; out of reach, positive with a slope
/// that leads back towards the workspace.
#[test]
fn reach_error_is_zero_in_reach_and_descends_towards_it() {
    use metatamp_tamp::script_api::reach_error;
    let d = domain();
    let p = generate(&d, "eval_cyl_mid", 1, 0).unwrap();
    let view = p.view();
    let c = view.object_pose(0).translation.vector;
    let yaw = c.y.atan2(c.x);
    let near = [c.x, c.y, c.z + 0.1, yaw, 0.0];
    assert_eq!(reach_error(&view, &seed_duals(&near).unwrap()).v, 0.0);
    let mut far = [2.0 * c.x, 2.0 * c.y, c.z + 0.1, yaw, 0.0];
    let e = reach_error(&view, &seed_duals(&far).unwrap());
    assert!(e.v > 0.1, "a pose 1.3 m out must be out of reach: {}", e.v);
    let g = e.grad().to_vec();
    for (t, gk) in far.iter_mut().zip(&g) {
        *t -= 0.05 * gk;
    }
    let e2 = reach_error(&view, &seed_duals(&far).unwrap());
    assert!(e2.v < e.v, "a step against the slope must get closer ({} -> {})", e.v, e2.v);
    assert_eq!(reach_error(&view, &seed_duals(&far).unwrap()), e2, "deterministic");
}

/// `training()` is true only while a learner scores `L_τ`: the tabletop's
/// penalties then tighten every constraint by its TRAINING_MARGIN.
#[test]
fn training_margin_applies_only_while_scoring_the_trajectory_loss() {
    use metatamp_tamp::script_api::{is_training, while_training};
    let d = domain();
    let pen = |v: f64| d.call::<f64>("pen", (v,)).unwrap_or_else(|e| panic!("{e}"));
    assert!(!is_training());
    assert_eq!(pen(-0.001), 0.0, "1 mm inside a constraint: no penalty for the search");
    let inside = while_training(|| pen(-0.001));
    assert!((inside - 0.1).abs() < 1e-9, "1 mm inside but within the 2 mm margin: penalised while training, 1 mm of violation = 0.1 ({inside})");
    assert_eq!(while_training(|| pen(-0.003)), 0.0, "3 mm inside: no penalty either way");
    assert!(!is_training(), "the flag is restored");
    let nested = while_training(|| while_training(|| 1) + usize::from(is_training()));
    assert_eq!(nested, 2);
    assert!(!is_training());
}
