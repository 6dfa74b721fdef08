//! docs/domains.md cannot drift from the engine: its "Script function
//! reference" lists exactly the native functions a domain script can call
//! ([`metatamp_tamp::domain::script_function_names`], read from the engine
//! that loads domains), and the tutorial's domain plans.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::validate::validator_check;
use metatamp_tamp::{Domain, Handcrafted, SearchConfig, Searcher, generate, validate_plan};

fn repo(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(path)
}

const REFERENCE: &str = "## Script function reference";

/// The function names of the reference's table rows: each row starts with
/// `` | `name `` (a call like `name(a, b)` or `state.name(...)`).
fn documented(md: &str) -> Vec<String> {
    let start = md.find(REFERENCE).unwrap_or_else(|| panic!("docs/domains.md has no `{REFERENCE}` section"));
    let section = &md[start + REFERENCE.len()..];
    let section = &section[..section.find("\n## ").unwrap_or(section.len())];
    let mut names = Vec::new();
    for line in section.lines() {
        let Some(rest) = line.strip_prefix("| `") else { continue };
        // `state.name(` / `world.name(` / `rng.name(`: the method's name
        let call = rest.split(['(', '`', ' ']).next().unwrap_or("");
        let name = call.rsplit('.').next().unwrap_or("");
        if !name.is_empty() && name != "name" && name != "call" {
            names.push(name.to_string());
        }
    }
    names
}

#[test]
fn domains_md_documents_every_registered_script_function() {
    let registered: BTreeSet<String> = metatamp_tamp::domain::script_function_names().into_iter().collect();
    assert!(registered.contains("move_to") && registered.contains("table") && registered.contains("hinge"), "{registered:?}");
    let md = std::fs::read_to_string(repo("docs/domains.md")).expect("docs/domains.md");
    let docs: BTreeSet<String> = documented(&md).into_iter().collect();
    let undocumented: Vec<&String> = registered.difference(&docs).collect();
    let unknown: Vec<&String> = docs.difference(&registered).collect();
    assert!(
        undocumented.is_empty() && unknown.is_empty(),
        "docs/domains.md `{REFERENCE}` and the engine disagree:\n  registered but not documented: {undocumented:?}\n  documented but not registered: {unknown:?}"
    );
}

#[test]
fn tutorial_domain_plans_a_valid_problem_with_its_handcrafted_rules() {
    let d = Domain::load(&repo("domains/tutorial/pick_place.rhai")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.name, "pick_place");
    let p = generate(&d, "eval_cyl", 2, 0).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = RrtConnect::new(0);
    let mut strategy = Handcrafted;
    let config = SearchConfig { timeout: Duration::from_secs(20), seed: 0, ..SearchConfig::default() };
    let mut s = Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    let plan = out.plan.expect("the tutorial's rules solve eval_cyl, 2 objects, seed 0 (docs/tutorial.md shows it)");
    assert_eq!(plan.steps.len(), 8);
    let report = validate_plan(&d, &p, &plan, validator_check(&config, config.motion_resolution / 8.0), 1e-9);
    assert!(report.valid, "{:?}", report.errors);
}

/// The tutorial's deliberate mistake: a misspelt predicate is refused at
/// load time with the operator's position.
#[test]
fn tutorial_typo_is_refused_with_its_position() {
    let path = repo("domains/tutorial/pick_place.rhai");
    let src = std::fs::read_to_string(&path).unwrap();
    let bad = src.replacen("add: [\"AtGrasp(?o)\"]", "add: [\"AtGrsp(?o)\"]", 1);
    assert_ne!(bad, src);
    let e = Domain::load_str(&bad, "pick_place.rhai", path.parent().unwrap()).err().expect("a typo is an error").to_string();
    let line = src.lines().position(|l| l.starts_with("operator(\"moveToGrasp\"")).unwrap() + 1;
    assert!(e.starts_with(&format!("pick_place.rhai:{line}:")) && e.contains("AtGrsp"), "{e}");
}

/// Every ```rhai excerpt of docs/tutorial.md is a piece of the tutorial's
/// domain, verbatim, and together they are the whole file after its header
/// comment: the tutorial shows exactly the code that ships.
#[test]
fn tutorial_excerpts_are_its_domain() {
    let md = std::fs::read_to_string(repo("docs/tutorial.md")).expect("docs/tutorial.md");
    let src = std::fs::read_to_string(repo("domains/tutorial/pick_place.rhai")).unwrap();
    let mut covered = vec![false; src.len()];
    for block in md.split("```rhai\n").skip(1) {
        let code = &block[..block.find("```").expect("an unterminated ```rhai block")];
        let at = src.find(code).unwrap_or_else(|| panic!("docs/tutorial.md shows code that domains/tutorial/pick_place.rhai does not contain:\n{code}"));
        covered[at..at + code.len()].iter_mut().for_each(|c| *c = true);
    }
    let body = src.find("domain(\"").expect("the domain() call");
    let mut at = 0;
    for (i, line) in src.split_inclusive('\n').enumerate() {
        if at >= body && !line.trim().is_empty() {
            assert!(covered[at..at + line.len() - 1].iter().all(|&c| c), "line {} of pick_place.rhai is in no excerpt of docs/tutorial.md: {line}", i + 1);
        }
        at += line.len();
    }
}
