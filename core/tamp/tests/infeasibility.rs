//! The infeasibility fluent is the domain's (issue 17 item 3): a domain
//! names it with `infeasibility("P")`, the engine knows no predicate by name,
//! and a bad declaration is an error at its position.

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::{Domain, Handcrafted, SearchConfig, Searcher, generate};

const DECL: &str = "infeasibility(\"Obstructs\");";

fn tabletop_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")
}

fn tabletop_src() -> String {
    let src = std::fs::read_to_string(tabletop_path()).expect("tabletop.rhai");
    assert!(src.contains(DECL), "the test expects `{DECL}` in domains/tabletop.rhai");
    src
}

fn load(src: &str) -> Result<Domain, String> {
    Domain::load_str(src, "bad.rhai", tabletop_path().parent().unwrap()).map_err(|e| e.to_string())
}

/// The fluents the hand-crafted search adds on one problem.
fn fluents(d: &Domain, n: usize, seed: u64) -> Vec<(String, String)> {
    let p = generate(d, "eval_mix_all", n, seed).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = RrtConnect::new(seed);
    let mut strategy = Handcrafted;
    let config = SearchConfig { timeout: Duration::from_secs(60), seed, ..SearchConfig::default() };
    let mut s = Searcher { domain: d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    s.run().unwrap_or_else(|e| panic!("{e}")).infeasibility_fluents
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines().position(|l| l.contains(needle)).map(|i| i + 1).unwrap_or_else(|| panic!("`{needle}` not in script"))
}

#[test]
fn the_search_adds_the_fluent_the_domain_names_and_none_without_one() {
    let src = tabletop_src();
    let shipped = load(&src).unwrap();
    assert_eq!(shipped.infeasibility.as_deref(), Some("Obstructs"));
    // Seeds whose hand-crafted search blames an object in the way (tens of ms each).
    for seed in [1, 9] {
        let found = fluents(&shipped, 3, seed);
        assert!(!found.is_empty() && found.iter().all(|(f, _)| f.starts_with("Obstructs(")), "seed {seed}: {found:?}");
        // The same domain with the predicate renamed: the engine follows the name.
        let renamed = load(&src.replace("Obstructs", "Blocks")).unwrap();
        let blocks = fluents(&renamed, 3, seed);
        let as_obstructs: Vec<(String, String)> = blocks.iter().map(|(f, why)| (f.replace("Blocks(", "Obstructs("), why.clone())).collect();
        assert_eq!(as_obstructs, found, "seed {seed}: renamed, the same facts under the new name");
        // Without the declaration the predicate is an ordinary one: no facts.
        let undeclared = load(&src.replace(DECL, "")).unwrap();
        assert_eq!(undeclared.infeasibility, None);
        assert!(fluents(&undeclared, 3, seed).is_empty(), "seed {seed}: no fluent without `infeasibility(...)`");
    }
}

#[test]
fn bad_infeasibility_declarations_get_positioned_errors() {
    let src = tabletop_src();
    let line = line_of(&src, DECL);
    let cases = [
        ("infeasibility(\"Blocked\");", "infeasibility: unknown predicate `Blocked` (declared: OnTable, HandEmpty, Holding, AtGrasp, AtPlace, Obstructs)"),
        ("infeasibility(\"Holding\");", "infeasibility: predicate `Holding` takes 1 arguments; the infeasibility fluent takes two, (blocker, target)"),
        ("infeasibility(\"OnTable\");", "infeasibility: predicate `OnTable` has a loss"),
    ];
    for (to, want) in cases {
        let e = load(&src.replace(DECL, to)).unwrap_err();
        assert!(e.starts_with(&format!("bad.rhai:{line}:")), "{want}: {e}");
        assert!(e.contains(want), "wanted `{want}`, got {e}");
    }
    let twice = src.replace(DECL, &format!("{DECL}\ninfeasibility(\"Obstructs\");"));
    let e = load(&twice).unwrap_err();
    assert!(e.starts_with(&format!("bad.rhai:{}:", line + 1)), "{e}");
    assert!(e.contains("the infeasibility fluent is declared twice"), "{e}");
}
