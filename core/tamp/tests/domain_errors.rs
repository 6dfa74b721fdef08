//! A broken domain script gets a clear error with its position, never a panic.

use std::path::PathBuf;

use metatamp_tamp::{Domain, generate};

fn tabletop_src() -> String {
    std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")).expect("tabletop.rhai")
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines().position(|l| l.contains(needle)).map(|i| i + 1).unwrap_or_else(|| panic!("`{needle}` not in script"))
}

fn load(src: &str) -> Result<Domain, String> {
    Domain::load_str(src, "bad.rhai", std::path::Path::new(".")).map_err(|e| e.to_string())
}

#[test]
fn syntax_error_names_file_line_and_column() {
    let src = tabletop_src().replacen("domain(\"tabletop\");", "domain(\"tabletop\");\nlet x = ;", 1);
    let e = load(&src).unwrap_err();
    let line = line_of(&src, "let x = ;");
    assert!(e.starts_with(&format!("bad.rhai:{line}:")), "{e}");
}

#[test]
fn unknown_predicate_in_an_effect_is_refused_at_the_operator() {
    let src = tabletop_src().replacen("add: [\"AtGrasp(?o)\"]", "add: [\"AtGrsp(?o)\"]", 1);
    let e = load(&src).unwrap_err();
    let line = line_of(&src, "operator(\"moveToGrasp\"");
    assert!(e.starts_with(&format!("bad.rhai:{line}:")), "{e}");
    assert!(e.contains("unknown predicate `AtGrsp`"), "{e}");
    assert!(e.contains("AtGrasp"), "the message lists the declared predicates: {e}");
}

#[test]
fn wrong_parameter_dimension_is_refused() {
    let src = tabletop_src().replacen(
        "let pose_lower = [-0.2, -1.2, -0.1, -3.1416, -0.2];",
        "let pose_lower = [-0.2, -1.2, -0.1, -3.1416];",
        1,
    );
    assert!(src != tabletop_src(), "the test must change the script");
    let e = load(&src).unwrap_err();
    assert!(e.contains("parameter dimension mismatch: 5 names but 4 lower"), "{e}");
    assert!(e.starts_with("bad.rhai:"), "{e}");
}

#[test]
fn runaway_loop_stops_with_the_operation_limit() {
    let src = tabletop_src().replacen("domain(\"tabletop\");", "domain(\"tabletop\");\nlet i = 0; while true { i += 1; }", 1);
    let e = load(&src).unwrap_err();
    let line = line_of(&src, "while true");
    assert!(e.contains("operation limit"), "{e}");
    assert!(e.starts_with(&format!("bad.rhai:{line}:")), "{e}");
}

#[test]
fn missing_function_and_wrong_arity_are_refused_before_planning() {
    let src = tabletop_src().replacen("sampler: \"sample_grasp\"", "sampler: \"sample_grsp\"", 1);
    let e = load(&src).unwrap_err();
    assert!(e.contains("sample_grsp") && e.contains("not defined"), "{e}");
    let src = tabletop_src().replacen("fn loss_holding(th, s, args)", "fn loss_holding(th, s)", 1);
    let e = load(&src).unwrap_err();
    assert!(e.contains("loss_holding") && e.contains("must take 3"), "{e}");
}

#[test]
fn a_loss_returning_nan_is_an_error_with_its_position() {
    let src = tabletop_src().replacen("fn loss_on_table(th, s, args) {", "fn loss_on_table(th, s, args) {\n    return th[0] * 0.0 / 0.0;", 1);
    let d = load(&src).expect("still loads: NaN is only seen when the loss runs");
    let p = generate(&d, "eval_cyl_mid", 2, 1).expect("problem");
    let e = d.effect_loss("OnTable", &["cylinder_0".into(), "start".into()], &p.view(), &[0.4, -0.4, 0.1, 0.0, 0.0]).unwrap_err().to_string();
    assert!(e.contains("NaN") && e.contains("loss_on_table"), "{e}");
    assert!(e.starts_with("bad.rhai:"), "{e}");
}

#[test]
fn eval_and_file_imports_are_refused() {
    let src = tabletop_src().replacen("domain(\"tabletop\");", "domain(\"tabletop\");\nlet y = eval(\"1\");", 1);
    assert!(load(&src).is_err());
    let src = tabletop_src().replacen("domain(\"tabletop\");", "import \"/etc/passwd\" as p;\ndomain(\"tabletop\");", 1);
    let e = load(&src).unwrap_err();
    let line = line_of(&src, "import \"/etc/passwd\"");
    assert!(e.starts_with(&format!("bad.rhai:{line}:")) && e.contains("absolute paths are not allowed"), "{e}");
}

#[test]
fn garbage_never_panics() {
    let src = tabletop_src();
    for cut in [10, 100, 1000, 3000, src.len() / 2, src.len() - 5] {
        let _ = load(&src[..cut.min(src.len())]);
    }
    for s in ["", "domain(1);", "operator(\"x\", 5);", "predicate(\"P\", [\"nope\"], \"\");", "task(\"t\", \"weird\", #{});"] {
        assert!(load(s).is_err(), "{s}");
    }
}
