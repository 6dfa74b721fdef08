//! Issue 14, item 2: every predicate loss of `domains/tabletop.rhai` is defined
//! in every state a plan can reach under the paper's execution semantics
//! (nothing held, the wrong object held, an object fallen or elsewhere, an
//! object just released or not), is ≥ 0, and has a nonzero gradient in θ
//! wherever it is positive; and the hand-crafted plan of a clear one-object
//! problem has every effect loss exactly 0, with `training()` false and true.
//!
//! States are produced the way the search produces them: the operator's
//! `apply` runs on a `ScriptWorld` (IK seeded per call), and the losses are
//! scored in the resulting state at the θ that was applied.

use std::path::PathBuf;
use std::sync::Arc;

use metatamp_tamp::atoms::LiftedLiteral;
use metatamp_tamp::domain::args_array as arr;
use metatamp_tamp::loss_check::{central_difference, uniform_theta};
use metatamp_tamp::problem::theta_from_dynamic;
use metatamp_tamp::script_api::{ScriptState, StateView, while_training};
use metatamp_tamp::step::apply_only;
use metatamp_tamp::{Domain, Problem, generate};
use metatamp_world::SeededRng;
use rand::{RngExt, SeedableRng};
use rhai::{Dynamic, INT};

fn path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")
}

/// The shipped domain, native queries included.
fn real_domain() -> Domain {
    Domain::load(&path()).unwrap_or_else(|e| panic!("{e}"))
}

/// Replaces every call `name(...)` (balanced parentheses) in `src` by `with`.
fn replace_calls(src: &str, name: &str, with: &str) -> (String, usize) {
    let mut out = String::with_capacity(src.len());
    let mut rest = src;
    let mut n = 0;
    while let Some(i) = rest.find(name) {
        out.push_str(&rest[..i]);
        let after = &rest[i + name.len()..];
        let mut depth = 1;
        let mut end = None;
        for (k, c) in after.char_indices() {
            match c {
                '(' => depth += 1,
                ')' => {
                    depth -= 1;
                    if depth == 0 {
                        end = Some(k + 1);
                        break;
                    }
                }
                _ => {}
            }
        }
        let end = end.expect("unbalanced call in the domain script");
        out.push_str(with);
        rest = &after[end..];
        n += 1;
    }
    out.push_str(rest);
    (out, n)
}

/// The domain with its native, IK-based queries (`arm_clearance`,
/// `reach_error`) replaced by constants that hold (clearance 1 m, reach error
/// 0): what is left is the script's own geometry on dual numbers, whose
/// gradient must match central finite differences to a tight tolerance. (The
/// native queries' slopes are finite differences through IK, and IK re-solved
/// at θ ± h starts from restarts seeded by θ's bits, so a finite difference of
/// the full loss jumps between IK branches; `tests/arm_clearance.rs` tests
/// those slopes. On the full domain this test checks L ≥ 0 and ∇L ≠ 0.)
fn script_geometry_domain() -> Domain {
    let src = std::fs::read_to_string(path()).unwrap();
    let (src, a) = replace_calls(&src, "s.arm_clearance(", "dual(1.0)");
    let (src, r) = replace_calls(&src, "s.reach_error(", "dual(0.0)");
    assert!(a > 0 && r > 0, "the test expects the losses to call s.arm_clearance and s.reach_error");
    Domain::load_str(&src, "tabletop_script_geometry.rhai", path().parent().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs operator `op`'s `apply` from `view` at θ, as the search does
/// (`step::apply_only`, what the loss check runs). None when `apply`
/// returns false (IK unreachable: the only refusal).
fn apply(d: &Domain, view: &StateView, op: &str, args: &[String], theta: &[f64], restarts: usize, seed: u64) -> Option<StateView> {
    let (a, o) = d.operator(op).unwrap();
    match apply_only(d, a, view, args, theta, restarts, seed).unwrap_or_else(|e| panic!("{op} apply: {e}")) {
        Ok(post) => Some(post),
        Err(why) => {
            assert!(why.starts_with("IK"), "{op}: `{}` returned false at θ {theta:?} without an IK failure (`{why}`): only IK may refuse a step", o.apply_fn);
            None
        }
    }
}

/// θ of a specializer-like function `f(state, args, step)` (hand-crafted rule or learned frame).
fn call_theta(d: &Domain, f: &str, view: &StateView, args: &[String], step: usize) -> Vec<f64> {
    let v: Dynamic = d.call(f, (ScriptState(Arc::new(view.clone())), arr(args), step as INT)).unwrap_or_else(|e| panic!("{f}: {e}"));
    theta_from_dynamic(d, f, v, 5).unwrap_or_else(|e| panic!("{f}: {e}"))
}

fn handcrafted(d: &Domain, op: &str, i: usize, view: &StateView, args: &[String], step: usize) -> Vec<f64> {
    let (_, o) = d.operator(op).unwrap();
    call_theta(d, &o.specializers[i], view, args, step)
}

fn loss(d: &Domain, loss_fn: &str, view: &StateView, args: &[String], theta: &[f64]) -> (f64, Vec<f64>) {
    metatamp_script::eval_loss(&d.engine, &d.ast, loss_fn, (ScriptState(Arc::new(view.clone())), arr(args)), theta)
        .unwrap_or_else(|e| panic!("{loss_fn}({}) at θ {theta:?}: {e}", args.join(", ")))
}

/// The operator's positive effects with a loss: (loss function, ground args).
fn effects(d: &Domain, op: &str, args: &[String]) -> Vec<(String, Vec<String>)> {
    let (_, o) = d.operator(op).unwrap();
    o.add
        .iter()
        .filter_map(|lit| {
            let LiftedLiteral::Pos(atom) = lit else { return None };
            let l = d.predicate(&atom.predicate)?.loss_fn.clone()?;
            Some((l, metatamp_tamp::skeleton::substitute(&atom.args, &o.args, args)))
        })
        .collect()
}

/// Every loss predicate of the domain for every object of the problem (and
/// both tables for OnTable): "defined in every state".
fn all_literals(d: &Domain, p: &Problem) -> Vec<(String, Vec<String>)> {
    let mut v = Vec::new();
    for pred in &d.predicates {
        let Some(l) = &pred.loss_fn else { continue };
        for o in &p.scene.objects {
            match pred.arg_types.len() {
                1 => v.push((l.clone(), vec![o.name.clone()])),
                2 => {
                    for t in ["goal", "start"] {
                        v.push((l.clone(), vec![o.name.clone(), t.to_string()]));
                    }
                }
                n => panic!("unexpected arity {n} of {}", pred.name),
            }
        }
    }
    v
}

/// A random θ in the box a learned specializer of `op` can propose (its
/// frame ± scale, clamped to the operator's bounds) or, one time in four,
/// anywhere in the operator's bounds.
fn random_theta(d: &Domain, op: &str, view: &StateView, args: &[String], rng: &mut SeededRng) -> Vec<f64> {
    let (_, o) = d.operator(op).unwrap();
    let (lo, hi) = (&o.params.lower, &o.params.upper);
    if rng.random_range(0..4) == 0 {
        return uniform_theta(o, rng);
    }
    let frame = call_theta(d, &o.learned_base[0], view, args, 0);
    (0..lo.len()).map(|k| (frame[k] + o.learned_scale[k] * rng.random_range(-1.0..1.0)).clamp(lo[k], hi[k])).collect()
}

#[derive(Default, Debug)]
struct Tally {
    applied: usize,
    refused: usize,
    positive: usize,
    fd_checked: usize,
    kinks: usize,
}

/// Draws θ for `op` from `pre`, applies it and checks every loss in the result.
#[allow(clippy::too_many_arguments)]
fn check_step(real: &Domain, geo: &Domain, p: &Problem, label: &str, pre: &StateView, op: &str, args: &[String], n: usize, rng: &mut SeededRng, tally: &mut Tally) {
    let own = effects(real, op, args);
    let every = all_literals(real, p);
    for draw in 0..n {
        let th = random_theta(real, op, pre, args, rng);
        let Some(post) = apply(real, pre, op, args, &th, 2, 1000 + draw as u64) else {
            tally.refused += 1;
            continue;
        };
        tally.applied += 1;
        for training in [false, true] {
            let run = |f: &mut dyn FnMut()| if training { while_training(f) } else { f() };
            // The full domain (native IK-based terms included): the effects L_τ scores.
            run(&mut || {
                for (l, a) in &own {
                    let (v, g) = loss(real, l, &post, a, &th);
                    assert!(v.is_finite() && v >= 0.0, "{label}: {l}({}) = {v} at θ {th:?} (training {training})", a.join(", "));
                    if v > 1e-9 {
                        tally.positive += 1;
                        let norm: f64 = g.iter().map(|x| x * x).sum::<f64>().sqrt();
                        assert!(
                            norm > 0.0,
                            "{label}: {l}({}) = {v} > 0 with a zero gradient at θ {th:?} (training {training}): a constant band",
                            a.join(", ")
                        );
                    }
                }
            });
            // The script geometry: every loss predicate, every object; exact gradients.
            run(&mut || {
                for (l, a) in &every {
                    let (v, g) = loss(geo, l, &post, a, &th);
                    assert!(v.is_finite() && v >= 0.0, "{label}: {l}({}) = {v} (script geometry, training {training})", a.join(", "));
                    if v <= 1e-9 {
                        continue;
                    }
                    let norm: f64 = g.iter().map(|x| x * x).sum::<f64>().sqrt();
                    assert!(norm > 0.0, "{label}: {l}({}) = {v} > 0 with a zero gradient at θ {th:?} (script geometry, training {training})", a.join(", "));
                    for k in 0..th.len() {
                        let fd = |h: f64| central_difference::<()>(&mut |t| Ok(loss(geo, l, &post, a, t).0), &th, k, h).unwrap_or_default();
                        let (f1, f2) = (fd(1e-6), fd(1e-7));
                        let tol = |x: f64| 1e-5 + 1e-4 * x.abs();
                        if (f1 - f2).abs() > tol(f1) {
                            // a hinge or |·| kink within 1e-6 of θ: finite differences say nothing there
                            tally.kinks += 1;
                            continue;
                        }
                        assert!(
                            (g[k] - f1).abs() <= tol(f1),
                            "{label}: {l}({}) at θ {th:?} (training {training}): ∂L/∂θ{k} = {} but central differences give {f1} (L = {v})",
                            a.join(", "),
                            g[k]
                        );
                        tally.fd_checked += 1;
                    }
                }
            });
        }
    }
}

/// θ that is IK-reachable but not a legal grasp: the hand-crafted grasp raised by 8 cm.
fn wrong_grasp(d: &Domain, view: &StateView, args: &[String]) -> Vec<f64> {
    let mut th = handcrafted(d, "moveToGrasp", 0, view, args, 0);
    th[2] += 0.08;
    th
}

/// Runs a sequence of (operator, θ function) steps with generous IK, panicking if one is refused.
fn run_steps(d: &Domain, mut view: StateView, steps: &[(&str, &dyn Fn(&StateView) -> Vec<f64>)], args: &[String]) -> Vec<(StateView, Vec<f64>, StateView)> {
    let mut out = Vec::new();
    for (j, (op, f)) in steps.iter().enumerate() {
        let th = f(&view);
        let post = apply(d, &view, op, args, &th, 20, 7 + j as u64).unwrap_or_else(|| panic!("step {j} {op} at θ {th:?}: IK unreachable"));
        out.push((view, th, post.clone()));
        view = post;
    }
    out
}

#[test]
fn every_loss_is_nonnegative_with_a_slope_wherever_positive() {
    let real = real_domain();
    let geo = script_geometry_domain();
    let mut rng = SeededRng::seed_from_u64(14);
    let mut tally = Tally::default();
    for (task, seed) in [("train_cyl_thin", 3u64), ("train_bowl_small", 4), ("train_vase_tall", 5)] {
        let p = generate(&real, task, 2, seed).unwrap_or_else(|e| panic!("{e}"));
        let args = vec![p.scene.objects[0].name.clone()];
        let a = &args;
        let realr = &real;
        let init = p.view();
        let hc = |op: &'static str| move |v: &StateView| handcrafted(realr, op, 0, v, a, 0);
        let (g0, lift, place_at, lower) = (hc("moveToGrasp"), hc("grasp"), hc("moveToPlace"), hc("place"));
        let wrong = |v: &StateView| wrong_grasp(&real, v, a);
        // The hand-crafted spot turned 0.5 rad about the robot's base toward
        // the start table: between the tables, over the floor.
        let off_table = |v: &StateView| {
            let mut th = handcrafted(realr, "moveToPlace", 0, v, a, 0);
            let (c, s) = (0.5f64.cos(), (-0.5f64).sin());
            let (x, y) = (th[0], th[1]);
            th[0] = c * x - s * y;
            th[1] = s * x + c * y;
            th[3] -= 0.5;
            th
        };
        let up = |v: &StateView| {
            let mut th = v.clone_ee_theta();
            th[2] += 0.06;
            th
        };
        let good = run_steps(&real, init.clone(), &[("moveToGrasp", &g0), ("grasp", &lift), ("moveToPlace", &place_at)], a);
        let empty = run_steps(&real, init.clone(), &[("moveToGrasp", &wrong), ("grasp", &lift), ("moveToPlace", &place_at)], a);
        let dropped = run_steps(&real, good[1].2.clone(), &[("moveToPlace", &off_table), ("place", &lower), ("moveToPlace", &up)], a);
        assert_ne!(empty[1].2.ws.held.map(|h| h.object), Some(0), "{task}: the wrong grasp should close on nothing");
        let n = 10;
        let cases: Vec<(&str, &StateView, &str)> = vec![
            ("initial state", &init, "moveToGrasp"),
            ("after a hand-crafted moveToGrasp", &good[0].2, "grasp"),
            ("after a wrong moveToGrasp", &empty[0].2, "grasp"),
            ("after a hand-crafted grasp", &good[1].2, "moveToPlace"),
            ("after an empty-hand grasp", &empty[1].2, "moveToPlace"),
            ("after a hand-crafted moveToPlace", &good[2].2, "place"),
            ("after an empty-hand moveToPlace", &empty[2].2, "place"),
            ("after a drop over no table and a move away", &dropped[2].2, "moveToGrasp"),
        ];
        for (label, pre, op) in cases {
            let before = tally.applied;
            check_step(&real, &geo, &p, &format!("{task} {label}, {op}"), pre, op, a, n, &mut rng, &mut tally);
            eprintln!("{task} {label}, {op}: {} of {n} applied", tally.applied - before);
        }
    }
    eprintln!("{tally:?}");
    let drawn = tally.applied + tally.refused;
    assert!(tally.applied * 2 >= drawn, "only {} of {drawn} random θ were IK-reachable: {tally:?}", tally.applied);
    assert!(tally.positive >= drawn / 2, "too few positive losses to say anything: {tally:?}");
    assert!(tally.fd_checked >= 10 * tally.kinks.max(1), "finite differences mostly at kinks: {tally:?}");
}

/// Every effect loss of `op`'s step in `post` at θ, with `training()` false and true.
fn effect_losses(d: &Domain, op: &str, args: &[String], post: &StateView, th: &[f64]) -> Vec<(String, bool, f64)> {
    let mut out = Vec::new();
    for training in [false, true] {
        for (l, a) in effects(d, op, args) {
            let v = if training { while_training(|| loss(d, &l, post, &a, th).0) } else { loss(d, &l, post, &a, th).0 };
            out.push((format!("{l}({})", a.join(", ")), training, v));
        }
    }
    out
}

#[test]
fn the_handcrafted_plan_has_zero_effect_losses() {
    // Each step: the first hand-crafted rule, executed with `apply`. The
    // script's geometry must give exactly 0 at the first IK solution; the
    // full loss adds the arm's clearance at the configuration IK reached,
    // which depends on the IK branch (the same θ reached from another seed
    // can put the elbow 5 mm closer to the table), so the full loss must be
    // exactly 0 for one of the first few IK seeds — as in the search, where a
    // candidate whose IK branch fails the effect check is retried.
    let d = real_domain();
    let geo = script_geometry_domain();
    for task in ["train_cyl_thin", "train_cyl_wide", "train_bowl_small", "train_vase_tall", "eval_cyl_mid", "eval_bowl_large"] {
        let mut done = false;
        'seeds: for seed in 0..4u64 {
            let p = generate(&d, task, 1, seed).unwrap_or_else(|e| panic!("{e}"));
            let args = vec![p.scene.objects[0].name.clone()];
            let mut view = p.view();
            for (j, op) in ["moveToGrasp", "grasp", "moveToPlace", "place"].iter().enumerate() {
                let th = handcrafted(&d, op, 0, &view, &args, j);
                let mut next = None;
                for ik in 0..6u64 {
                    let Some(post) = apply(&d, &view, op, &args, &th, 20, 31 + 10 * ik + j as u64) else { continue };
                    if ik == 0 || next.is_none() {
                        for (what, training, v) in effect_losses(&geo, op, &args, &post, &th) {
                            assert_eq!(v, 0.0, "{task} seed {seed}: the hand-crafted {op} leaves {what} = {v} in the script's geometry (training {training}) at θ {th:?}");
                        }
                    }
                    let full = effect_losses(&d, op, &args, &post, &th);
                    if full.iter().all(|(_, _, v)| *v == 0.0) {
                        next = Some(post);
                        break;
                    }
                    eprintln!("{task} seed {seed}: {op}, IK seed {ik}: {full:?}");
                }
                let Some(post) = next else {
                    eprintln!("{task} seed {seed}: no IK solution of the hand-crafted {op} with zero effect losses, next seed");
                    continue 'seeds;
                };
                view = post;
            }
            // The goal check, as the validator does it: at the final hand pose.
            let here = view.clone_ee_theta();
            for training in [false, true] {
                let g = || loss(&d, "loss_on_table", &view, &[args[0].clone(), "goal".into()], &here).0;
                let v = if training { while_training(g) } else { g() };
                assert_eq!(v, 0.0, "{task} seed {seed}: the goal check gives {v} (training {training})");
            }
            done = true;
            break;
        }
        assert!(done, "{task}: no seed of 4 had a hand-crafted plan with zero effect losses");
    }
}

#[test]
fn learned_specializers_have_one_frame_and_a_box_that_holds_every_legal_theta() {
    let d = real_domain();
    for (op, count) in [("moveToGrasp", 3), ("grasp", 3), ("moveToPlace", 3), ("place", 1)] {
        let (_, o) = d.operator(op).unwrap();
        assert_eq!(o.learned_specializers, count, "{op}");
        assert_eq!(o.learned_base.len(), 1, "{op}: one kind-blind frame shared by all its networks, got {:?}", o.learned_base);
        assert_eq!(o.learned_init_scale, 1.0, "{op}: random initialisation");
        assert!(o.learned_bound, "{op}: θ = frame + scale ⊙ tanh(y)");
    }
    // The hand-crafted rules' θ and the random conditional sampler's θ (legal-
    // looking poses) lie inside frame ± scale, for every object kind.
    let rng = metatamp_tamp::script_api::ScriptRng::new(3);
    let mut worst = std::collections::BTreeMap::<(usize, usize), f64>::new();
    for (task, seed) in [("train_cyl_thin", 1u64), ("train_cyl_wide", 2), ("train_bowl_small", 3), ("train_vase_tall", 4), ("eval_bowl_large", 5), ("train_mix_bv", 6)] {
        let p = generate(&d, task, 2, seed).unwrap_or_else(|e| panic!("{e}"));
        for obj in &p.scene.objects {
            let args = vec![obj.name.clone()];
            let mut view = p.view();
            for (j, op) in ["moveToGrasp", "grasp", "moveToPlace", "place"].iter().enumerate() {
                let (_, o) = d.operator(op).unwrap();
                let frame = call_theta(&d, &o.learned_base[0], &view, &args, j);
                let mut inside = |th: &[f64], what: &str| {
                    for k in 0..5 {
                        let gap = if k == 3 { (th[k] - frame[k] + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI } else { th[k] - frame[k] };
                        let r = worst.entry((j, k)).or_insert(0.0f64);
                        *r = r.max(gap.abs() / o.learned_scale[k]);
                        assert!(gap.abs() <= o.learned_scale[k] + 1e-9, "{task} {}: {op} {what} θ[{k}] = {} is outside frame {} ± {}", obj.name, th[k], frame[k], o.learned_scale[k]);
                    }
                };
                for i in 0..o.specializers.len() {
                    inside(&handcrafted(&d, op, i, &view, &args, j), &o.specializers[i]);
                }
                // (only the legal ones: IK-reachable with every effect loss 0;
                // e.g. moveToPlace's sampler draws any yaw, most of which the
                // arm cannot hold over the table)
                for k in 0..20u64 {
                    let v: Dynamic = d.call(o.sampler.as_ref().unwrap(), (ScriptState(Arc::new(view.clone())), arr(&args), rng.clone())).unwrap();
                    let th = theta_from_dynamic(&d, "sampler", v, 5).unwrap();
                    if let Some(post) = apply(&d, &view, op, &args, &th, 3, 90 + k)
                        && effect_losses(&d, op, &args, &post, &th).iter().all(|(_, t, v)| *t || *v == 0.0) {
                        inside(&th, "sampled legal");
                    }
                }
                let th = handcrafted(&d, op, 0, &view, &args, j);
                match apply(&d, &view, op, &args, &th, 20, 50 + j as u64) {
                    Some(v) => view = v,
                    None => break,
                }
            }
        }
    }
    eprintln!("largest |θ - frame| / scale seen, per (operator, parameter): {worst:?}");
}

trait EeTheta {
    fn clone_ee_theta(&self) -> Vec<f64>;
}

impl EeTheta for StateView {
    fn clone_ee_theta(&self) -> Vec<f64> {
        metatamp_tamp::script_api::theta_from_pose(&self.ee).to_vec()
    }
}

/// A probe, not a check (`cargo test --release -p metatamp-tamp --test
/// loss_gradients -- --ignored --nocapture`): plain Adam (lr 0.05, β 0.9 /
/// 0.999) on one moveToGrasp θ = frame + scale ⊙ tanh(y) against its
/// AtGrasp loss, 300 steps from a random y, 20 problems; how many reach loss
/// 0, with the shipped linear penalty and with the squared term
/// (`PENALTY_SQUARE = 1.0`). PROBE_TASK and PROBE_OBJECTS choose the problems.
#[test]
#[ignore]
fn probe_direct_descent_on_one_grasp() {
    let task = std::env::var("PROBE_TASK").unwrap_or_else(|_| "eval_bowl_large".into());
    let n: usize = std::env::var("PROBE_OBJECTS").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let src = std::fs::read_to_string(path()).unwrap();
    let squared = src.replace("const PENALTY_SQUARE = 0.0;", "const PENALTY_SQUARE = 1.0;");
    assert_ne!(src, squared, "the probe expects `const PENALTY_SQUARE = 0.0;` in the domain");
    for (label, text) in [("linear (shipped)", src), ("with the squared term", squared)] {
        let d = Domain::load_str(&text, "tabletop_probe.rhai", path().parent().unwrap()).unwrap_or_else(|e| panic!("{e}"));
        let (_, o) = d.operator("moveToGrasp").unwrap();
        let (lo, hi, sc) = (&o.params.lower, &o.params.upper, &o.learned_scale);
        let mut rng = SeededRng::seed_from_u64(1);
        let mut zero = 0;
        for seed in 0..20u64 {
            let p = generate(&d, &task, n, seed).unwrap();
            let args = vec![p.scene.objects[0].name.clone()];
            let init = p.view();
            let frame = call_theta(&d, &o.learned_base[0], &init, &args, 0);
            let mut y: Vec<f64> = (0..5).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut m, mut v) = ([0.0; 5], [0.0; 5]);
            for t in 1..=300 {
                let th: Vec<f64> = (0..5).map(|k| (frame[k] + sc[k] * y[k].tanh()).clamp(lo[k], hi[k])).collect();
                let Some(post) = apply(&d, &init, "moveToGrasp", &args, &th, 10, t) else {
                    for yk in &mut y {
                        *yk += 0.05 * rng.random_range(-1.0..1.0);
                    }
                    continue;
                };
                let (l, g) = while_training(|| loss(&d, "loss_at_grasp", &post, &args, &th));
                if l == 0.0 {
                    zero += 1;
                    break;
                }
                for k in 0..5 {
                    let gy = g[k] * sc[k] * (1.0 - y[k].tanh().powi(2));
                    m[k] = 0.9 * m[k] + 0.1 * gy;
                    v[k] = 0.999 * v[k] + 0.001 * gy * gy;
                    let (mh, vh) = (m[k] / (1.0 - 0.9f64.powi(t as i32)), v[k] / (1.0 - 0.999f64.powi(t as i32)));
                    y[k] -= 0.05 * mh / (vh.sqrt() + 1e-8);
                }
            }
        }
        eprintln!("{task}, {n} object(s), penalty {label}: {zero} of 20 reach AtGrasp loss 0");
    }
}
