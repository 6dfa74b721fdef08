//! The sandbox: refused features, import confinement, limits, cancellation, and
//! error positions a user can act on. No input may panic.

use std::fs;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use metatamp_script::rhai::{Dynamic, Engine};
use metatamp_script::{Limits, ScriptError, compile_file, compile_str, sandboxed_engine};

/// Compiles and runs `src`, returning the error (compile or run) as a ScriptError.
fn run(engine: &Engine, src: &str, file: &str) -> Result<Dynamic, ScriptError> {
    let ast = compile_str(engine, src, file)?;
    engine
        .eval_ast::<Dynamic>(&ast)
        .map_err(|e| ScriptError::from_eval(engine, &e, file))
}

fn engine() -> Engine {
    sandboxed_engine(&Limits::default(), None)
}

#[test]
fn eval_is_refused_with_position() {
    let err = run(&engine(), "let a = 1;\nlet x = eval(\"1\");", "e.rhai").unwrap_err();
    assert_eq!(
        (err.file.as_str(), err.line, err.column),
        ("e.rhai", 2, 9),
        "{err}"
    );
    assert!(err.message.contains("eval"), "{err}");
}

#[test]
fn syntax_error_has_file_line_col() {
    let err = run(&engine(), "let a = 1;\nlet b = ;\n", "domains/bad.rhai").unwrap_err();
    assert!(
        err.to_string().starts_with("domains/bad.rhai:2:9: "),
        "{err}"
    );
    assert!(err.chain.is_empty());
}

#[test]
fn infinite_loop_stops_with_operation_limit_and_position() {
    let limits = Limits {
        max_operations: 10_000,
        ..Limits::default()
    };
    let e = sandboxed_engine(&limits, None);
    let err = run(&e, "let i = 0;\nwhile true {\n    i += 1;\n}", "loop.rhai").unwrap_err();
    assert!(
        err.message
            .starts_with("script exceeded the operation limit (10000) — an infinite loop?"),
        "{err}"
    );
    assert_eq!(err.file, "loop.rhai");
    assert!(
        (2..=3).contains(&err.line),
        "position inside the loop: {err}"
    );
    assert!(err.column > 0);
}

#[test]
fn deep_recursion_stops_with_clear_message() {
    // Runs on a test thread (2 MiB stack): the call-depth limit must trigger well
    // before the native stack overflows.
    let err = run(&engine(), "fn down(n) { down(n + 1) }\ndown(0)", "rec.rhai").unwrap_err();
    assert!(
        err.message.contains("call-depth limit (48 nested calls)"),
        "{err}"
    );
    // rhai reports the overflow at the call that started the recursion.
    assert_eq!((err.line, err.column), (2, 1), "{err}");
    // Mutual recursion through modules-free helpers too.
    let err = run(
        &engine(),
        "fn a(n) { b(n) }\nfn b(n) { a(n) }\na(1)",
        "rec.rhai",
    )
    .unwrap_err();
    assert!(err.message.contains("call-depth limit"), "{err}");
}

#[test]
fn nested_call_error_reports_root_cause_and_chain() {
    let src = "fn inner(x) {\n    x / 0\n}\nfn outer(x) {\n    let y = 1;\n    inner(x + y)\n}\nouter(1)\n";
    let err = run(&engine(), src, "nest.rhai").unwrap_err();
    assert_eq!(
        (err.line, err.column),
        (2, 7),
        "root cause is the division: {err}"
    );
    assert!(err.message.contains("Division by zero"), "{err}");
    assert_eq!(
        err.chain,
        vec![
            "in `inner`, called at nest.rhai:6:5".to_string(),
            "in `outer`, called at nest.rhai:8:1".to_string()
        ]
    );
    assert_eq!(
        err.to_string(),
        "nest.rhai:2:7: Division by zero: 2 / 0\n  in `inner`, called at nest.rhai:6:5\n  in `outer`, called at nest.rhai:8:1"
    );
}

#[test]
fn thrown_and_host_errors_read_plainly() {
    let err = run(
        &engine(),
        "fn f() { throw \"cup not reachable\"; }\nf()",
        "t.rhai",
    )
    .unwrap_err();
    assert_eq!(err.message, "cup not reachable");
    assert_eq!((err.line, err.column), (1, 10));
    let err = ScriptError::at("x.rhai", metatamp_script::rhai::Position::new(3, 4), "bad");
    assert_eq!(err.to_string(), "x.rhai:3:4: bad");
}

#[test]
fn cancel_flag_stops_a_running_script() {
    let flag = Arc::new(AtomicBool::new(false));
    let limits = Limits {
        max_operations: 0,
        cancel: Some(flag.clone()),
        ..Limits::default()
    };
    let e = sandboxed_engine(&limits, None);
    let ast = compile_str(&e, "let i = 0; loop { i += 1; }", "c.rhai").unwrap();
    let stopper = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(50));
        flag.store(true, Ordering::Relaxed);
    });
    let err = e.eval_ast::<Dynamic>(&ast).unwrap_err();
    stopper.join().unwrap();
    let err = ScriptError::from_eval(&e, &err, "c.rhai");
    assert!(err.message.contains("cancelled by the host"), "{err}");
}

#[test]
fn data_size_limits() {
    let limits = Limits {
        max_string_size: 1000,
        max_array_size: 100,
        ..Limits::default()
    };
    let e = sandboxed_engine(&limits, None);
    let err = run(&e, "let s = \"ab\"; loop { s += s; }", "s.rhai").unwrap_err();
    assert!(
        err.message.contains("size limit") || err.message.contains("too large"),
        "{err}"
    );
    let err = run(&e, "let a = []; loop { a.push(1); }", "a.rhai").unwrap_err();
    assert!(
        err.message.contains("size limit") || err.message.contains("too large"),
        "{err}"
    );
}

fn write(dir: &Path, name: &str, text: &str) {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        fs::create_dir_all(parent).unwrap();
    }
    fs::write(p, text).unwrap();
}

#[test]
fn imports_are_confined_to_the_domain_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("domain");
    fs::create_dir_all(&root).unwrap();
    write(tmp.path(), "secret.rhai", "export const KEY = 42;");
    write(
        &root,
        "helpers.rhai",
        "export const R = 0.05;\nfn twice(x) { x * 2 }\nfn bad(x) {\n  x / 0\n}",
    );
    write(&root, "sub/more.rhai", "fn three() { 3 }");
    let e = sandboxed_engine(&Limits::default(), Some(&root));

    // Inside the folder: works, with and without the extension, in subfolders.
    let v = run(&e, "import \"helpers\" as h;\nh::twice(h::R)", "main.rhai").unwrap();
    assert_eq!(v.as_float().unwrap(), 0.1);
    let v = run(
        &e,
        "import \"sub/more.rhai\" as m;\nm::three()",
        "main.rhai",
    )
    .unwrap();
    assert_eq!(v.as_int().unwrap(), 3);

    // Absolute path, parent escape, and a symlink out: refused by name.
    let err = run(&e, "import \"/etc/passwd\" as p;", "main.rhai").unwrap_err();
    assert!(
        err.message.contains("absolute paths are not allowed"),
        "{err}"
    );
    assert_eq!((err.line, err.column), (1, 8), "{err}");
    let err = run(&e, "import \"../secret\" as s;\ns::KEY", "main.rhai").unwrap_err();
    assert!(err.message.contains("`..` is not allowed"), "{err}");
    let err = run(&e, "import \"sub/../../secret\" as s;", "main.rhai").unwrap_err();
    assert!(err.message.contains("`..` is not allowed"), "{err}");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(tmp.path().join("secret.rhai"), root.join("link.rhai")).unwrap();
        let err = run(&e, "import \"link\" as s;", "main.rhai").unwrap_err();
        assert!(
            err.message.contains("resolves outside the domain folder"),
            "{err}"
        );
    }
    let err = run(&e, "import \"missing\" as s;", "main.rhai").unwrap_err();
    assert!(err.message.contains("not found"), "{err}");

    // An error inside a module function points into the module file.
    let err = run(&e, "import \"helpers\" as h;\nh::bad(1)", "main.rhai").unwrap_err();
    let helpers = root.join("helpers.rhai").display().to_string();
    assert_eq!(
        (err.file.as_str(), err.line, err.column),
        (helpers.as_str(), 4, 5),
        "{err}"
    );
    assert_eq!(
        err.chain,
        vec!["in `bad`, called at main.rhai:2:4".to_string()],
        "{err}"
    );
}

#[test]
fn module_errors_and_cycles() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    write(root, "broken.rhai", "let x = 1;\nlet = 2;");
    write(root, "a.rhai", "import \"b\" as b;");
    write(root, "b.rhai", "import \"a\" as a;");
    write(root, "loopy.rhai", "loop { }");
    let limits = Limits {
        max_operations: 5_000,
        ..Limits::default()
    };
    let e = sandboxed_engine(&limits, Some(root));

    let err = run(&e, "import \"broken\" as m;", "main.rhai").unwrap_err();
    let broken = root.join("broken.rhai").display().to_string();
    assert_eq!((err.file.as_str(), err.line), (broken.as_str(), 2), "{err}");
    assert!(err.chain[0].contains("imported at main.rhai:1:8"), "{err}");

    let err = run(&e, "import \"a\" as a;", "main.rhai").unwrap_err();
    assert!(err.message.contains("import cycle"), "{err}");

    let err = run(&e, "import \"loopy\" as l;", "main.rhai").unwrap_err();
    assert!(err.message.contains("operation limit (5000)"), "{err}");
}

#[test]
fn no_domain_folder_means_no_imports() {
    let err = run(&engine(), "import \"/etc/passwd\" as p;", "x.rhai").unwrap_err();
    assert!(err.message.contains("imports are disabled"), "{err}");
}

#[test]
fn compile_file_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "d.rhai", "fn f() {\n  1 +\n}");
    let path = tmp.path().join("d.rhai");
    let err = compile_file(&engine(), &path).unwrap_err();
    assert_eq!(err.file, path.display().to_string());
    assert_eq!(err.line, 3, "{err}");
    let err = compile_file(&engine(), &tmp.path().join("nope.rhai")).unwrap_err();
    assert!(err.message.contains("cannot read script file"), "{err}");
    assert_eq!(err.line, 0);
}

#[test]
fn malformed_scripts_never_panic() {
    let deep = |open: &str, close: &str| format!("{}1{}", open.repeat(2000), close.repeat(2000));
    let inputs = vec![
        String::new(),
        "fn".into(),
        "fn f(".into(),
        "}}}}".into(),
        "\"unterminated".into(),
        "let x = [1,2,3]; x[10]".into(),
        "vec3(1)".into(),
        "vec3([1, 2])".into(),
        "normalize(vec3(0,0,0))".into(),
        "dual(1) / 0".into(),
        "grad(dual(1), -1)".into(),
        "point_circle_distance([0,0,0], [0,0,0], [0,0,0], 1)".into(),
        "point_box_signed_distance([0,0,0], [0,0,0], [-1,0,0])".into(),
        "let x = dual(1); x.y".into(),
        "'\\u{110000}'".into(),
        "\u{0}\u{1}\u{2}".into(),
        "fn f(x) { f }".into(),
        "Fn(\"eval\").call(\"1\")".into(),
        "call(Fn(\"eval\"), \"1\")".into(),
        "let f = |x| x + 1; f.call(dual(2))".into(),
        "9223372036854775807 + 1".into(),
        "1 << 70".into(),
        "(-9223372036854775807 - 1) / -1".into(),
        "grad(dual(1), 9223372036854775807)".into(),
        "pow(0, -1) + pow(-8, 1.0 / 3)".into(),
        "vec3(1, 2, 3) / 0".into(),
        "sqrt(-1)".into(),
        "dual(1) ** dual(1e308) ** 10".into(),
        "[1, 2, 3].map(|x| x * dual(2))".into(),
        deep("(", ")"),
        deep("[", "]"),
        deep("{", "}"),
        deep("-", ""),
        deep("!", ""),
        deep("#{a:", "}"),
        "1 ".repeat(100_000),
        "x".repeat(100_000),
    ];
    let e = engine();
    for src in &inputs {
        // Errors are expected; what matters is that none panics or overflows the stack.
        let r = run(&e, src, "m.rhai");
        if let Err(err) = r {
            assert!(!err.message.is_empty());
        }
    }
}

#[test]
fn eval_via_function_pointer_is_refused() {
    for src in [
        "Fn(\"eval\").call(\"1\")",
        "call(Fn(\"eval\"), \"1\")",
        "let f = Fn(\"eval\"); f.call(\"40 + 2\")",
    ] {
        let err = run(&engine(), src, "m.rhai").unwrap_err();
        assert!(err.message.contains("eval"), "{src}: {err}");
    }
}
