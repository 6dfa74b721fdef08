//! The step memo of subset selection (`metatamp_tamp::step::StepMemo`): a
//! search whose steps are seeded from their keys returns the same plan,
//! attempts and counters whether or not the outcomes other searches of the
//! same problem found are reused, and reusing them is what makes SS's
//! combinations cheap (most of their steps are replayed).

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::learn::specializers::{LearnedStrategy, SpecializerSet};
use metatamp_tamp::learn::subset::zero_one_loss;
use metatamp_tamp::search::{SearchConfig, SearchOutcome, Searcher};
use metatamp_tamp::step::StepMemo;
use metatamp_tamp::{Domain, Problem, generate};
use metatamp_plugin_api::MotionPlanner;

fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    Domain::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn set(d: &Domain, n: usize, seed: u64) -> SpecializerSet {
    let probe = generate(d, "train_cyl_wide", n, 0).unwrap_or_else(|e| panic!("{e}"));
    SpecializerSet::new(d, &probe, Box::new(NativeBackend::new()), "native", &[16], seed).unwrap_or_else(|e| panic!("{e}"))
}

/// Activates combination `c` (mixed radix over the operators' networks, one
/// network each), as subset selection enumerates them.
fn activate(s: &mut SpecializerSet, mut c: usize) {
    for a in 0..s.num_operators() {
        let n = s.count(a);
        let mut mask = vec![false; n];
        mask[c % n] = true;
        c /= n;
        s.set_active(a, &mask).unwrap();
    }
}

fn combinations(s: &SpecializerSet) -> usize {
    (0..s.num_operators()).map(|a| s.count(a)).product()
}

/// What a search decided, times aside.
fn decided(o: &SearchOutcome) -> String {
    let st = &o.stats;
    format!(
        "stop {:?}\nfluents {:?}\nplan {}\nattempts {}\nskeletons {} candidates {} nodes {} motion calls {} checks {} ik failures {} replans {} progress {:?}",
        o.stop,
        o.infeasibility_fluents,
        serde_json::to_string(&o.plan).unwrap(),
        serde_json::to_string(&o.attempts).unwrap(),
        st.skeletons,
        st.candidates,
        st.nodes,
        st.motion_calls,
        st.validity_checks,
        st.ik_failures,
        st.replans,
        st.progress.to_bits(),
    )
}

fn search(d: &Domain, p: &Problem, s: &mut SpecializerSet, cfg: &SearchConfig, memo: &StepMemo) -> SearchOutcome {
    let mut planner = RrtConnect::new(0);
    planner.set_seed(p.seed ^ 0x5eed);
    let cfg = SearchConfig { seed: p.seed, ..cfg.clone() };
    let mut strategy = LearnedStrategy { set: s };
    Searcher { domain: d, problem: p, planner: &mut planner, strategy: &mut strategy, config: &cfg, stop: None }.run_with_memo(Some(memo)).unwrap()
}

/// Every combination of an untrained set on two problems, searched in SS's
/// order: with one caching memo per problem (shared by the combinations)
/// each search decides exactly what it decides with a memo that only seeds,
/// and most steps are replayed.
#[test]
fn a_caching_memo_changes_no_search_and_replays_most_steps() {
    let d = domain();
    let mut s = set(&d, 2, 3);
    // Generous time, small effort: the clock decides nothing here.
    let cfg = SearchConfig { timeout: Duration::from_secs(20), max_effort: Some(40), record_attempts: true, ..SearchConfig::default() };
    let problems: Vec<Problem> = (0..2).map(|k| generate(&d, "train_cyl_wide", 2, 60 + k).unwrap()).collect();
    let caching: Vec<StepMemo> = problems.iter().map(|_| StepMemo::caching()).collect();
    let mut differ = Vec::new();
    let mut replanned = 0;
    for c in 0..combinations(&s) {
        activate(&mut s, c);
        for (p, memo) in problems.iter().zip(&caching) {
            let out = search(&d, p, &mut s, &cfg, memo);
            // A skeleton asked for after a replan.
            replanned += usize::from(out.stats.replans > 0 && out.stats.skeletons > out.stats.replans);
            let cached = decided(&out);
            let seeded = decided(&search(&d, p, &mut s, &cfg, &StepMemo::seeding()));
            if cached != seeded {
                differ.push(format!("combination {c}, problem {}:\n{cached}\n--- seeding only:\n{seeded}", p.seed));
            }
        }
    }
    assert!(differ.is_empty(), "{} searches differ; the first:\n{}", differ.len(), differ[0]);
    // Searches that added infeasibility fluents and replanned: the skeleton
    // answers after a fact are reused too.
    assert!(replanned > 0, "no search replanned: the skeleton memo's facts are not exercised");
    let (hits, misses) = caching.iter().fold((0, 0), |(h, m), x| (h + x.hits(), m + x.misses()));
    assert!(misses > 0 && hits > misses, "{hits} steps replayed, {misses} executed: the memo should replay most of SS's steps");
}

/// `L_S` over every combination is the same with caching memos (kept
/// across the combinations, as the services keep them) as with seeding
/// ones, graded and 0-1, and at 1 and 2 threads.
#[test]
fn the_subset_loss_is_the_same_with_and_without_reuse() {
    let d = domain();
    let mut s = set(&d, 2, 4);
    let cfg = SearchConfig { timeout: Duration::from_secs(20), max_effort: Some(10), record_attempts: false, ..SearchConfig::default() };
    let problems: Vec<Problem> = (0..3).map(|k| generate(&d, "train_mix_cb", 2, 70 + k).unwrap()).collect();
    let losses = |s: &mut SpecializerSet, cache: bool, threads: usize| -> Vec<u64> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let memos: Vec<StepMemo> = problems.iter().map(|_| if cache { StepMemo::caching() } else { StepMemo::seeding() }).collect();
        let refs: Vec<&StepMemo> = memos.iter().collect();
        let mut out = Vec::new();
        for c in 0..combinations(s) {
            activate(s, c);
            let mut planner = RrtConnect::new(0);
            let l = pool.install(|| zero_one_loss(&d, &problems, s, &cfg, true, &mut planner, None, Some(&refs))).unwrap();
            out.push(l.to_bits());
        }
        out
    };
    let seeded = losses(&mut s, false, 1);
    assert_eq!(losses(&mut s, true, 1), seeded);
    assert_eq!(losses(&mut s, true, 2), seeded);
}

/// The skeleton memo answers a `next_skeleton` by every call before it:
/// three searches of one problem, with and without an infeasibility fluent
/// before their second skeleton, each get what a generator of their own
/// gives for the same calls, whichever asked first.
#[test]
fn skeleton_answers_are_keyed_by_every_call_before_them() {
    use metatamp_tamp::atoms::GroundAtom;
    use metatamp_tamp::skeleton::{SkeletonGenerator, SkeletonMemo, Skeletons};
    let d = domain();
    let p = generate(&d, "train_cyl_wide", 3, 5).unwrap();
    let name = |i: usize| p.scene.objects[i].name.clone();
    let fact = GroundAtom { predicate: d.infeasibility.clone().expect("tabletop names its infeasibility fluent"), args: vec![name(1), name(0)] };
    // `None`: next_skeleton; `Some(facts)`: add_init_facts.
    let with_fact: Vec<Option<Vec<GroundAtom>>> = vec![None, Some(vec![fact.clone()]), None, None];
    let without: Vec<Option<Vec<GroundAtom>>> = vec![None, None, None];
    let fresh = |calls: &[Option<Vec<GroundAtom>>]| -> Vec<String> {
        let mut g = SkeletonGenerator::new(&d, &p).unwrap();
        calls.iter().filter_map(|c| match c { None => Some(format!("{:?}", g.next_skeleton().unwrap().map(|s| s.to_string()))), Some(f) => { g.add_init_facts(f).unwrap(); None } }).collect()
    };
    let memo = std::sync::Mutex::new(SkeletonMemo::default());
    let through_memo = |calls: &[Option<Vec<GroundAtom>>]| -> Vec<String> {
        let mut g = Skeletons::new(&d, &p, Some(&memo)).unwrap();
        calls.iter().filter_map(|c| match c { None => Some(format!("{:?}", g.next_skeleton().unwrap().map(|s| s.to_string()))), Some(f) => { g.add_init_facts(f).unwrap(); None } }).collect()
    };
    let (a, b) = (fresh(&with_fact), fresh(&without));
    assert_ne!(a[1], b[1], "the fluent should change the second skeleton, else this test shows nothing");
    assert_eq!(through_memo(&with_fact), a);
    assert_eq!(through_memo(&without), b);
    assert_eq!(through_memo(&with_fact), a);
    assert_eq!(through_memo(&without[..2]), b[..2]);
}

/// The memo keeps each network's θ per state and weights generation: a memo
/// kept across a change of weights (as a learner that steps between two
/// `L_S` calls would keep it) gives the new weights' search, not the old θ.
#[test]
fn a_memo_kept_across_a_weight_change_searches_with_the_new_weights() {
    let d = domain();
    let mut s = set(&d, 2, 5);
    activate(&mut s, 0);
    let cfg = SearchConfig { timeout: Duration::from_secs(20), max_effort: Some(20), record_attempts: true, ..SearchConfig::default() };
    let p = generate(&d, "train_cyl_wide", 2, 64).unwrap();
    let memo = StepMemo::caching();
    let before = decided(&search(&d, &p, &mut s, &cfg, &memo));
    for (a, i) in s.all_nets() {
        let w: Vec<f64> = s.params(a, i).unwrap().iter().map(|w| w + 0.05).collect();
        s.set_params(a, i, &w).unwrap();
    }
    let kept = decided(&search(&d, &p, &mut s, &cfg, &memo));
    let fresh = decided(&search(&d, &p, &mut s, &cfg, &StepMemo::seeding()));
    assert_ne!(before, fresh, "the new weights should search differently");
    assert_eq!(kept, fresh, "a memo kept across the change replayed the old weights' θ");
}
