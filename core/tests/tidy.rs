//! Workspace tidy checks in the rust-analyzer manner: invariants of
//! ARCHITECTURE.md that reading the sources can hold.
//! - Every `extern "C" fn` with a body catches unwinding (a panic crossing
//!   the C ABI is undefined behaviour): its body calls `catch_unwind`, or a
//!   helper of the same file that does.
//! - Only `core/src/plugin.rs` loads libraries.
//! - `core/world` and `core/symbolic` do not depend on rhai (scripting stays
//!   in `core/script` and above).
//! - The crates form the layers ARCHITECTURE.md draws: each depends only on
//!   crates of lower layers, and a plugin on nothing above the plugin API
//!   (its tests on nothing above the world).
//! - Every end-to-end test (a file of the top-level `tests/`) runs the binary
//!   and is a target of the app's manifest.
//! - No engine crate's library code names a predicate or operator of a
//!   shipped domain.
//! - A solve rate quoted in README.md or docs/results.md and marked
//!   `<!-- result: PREFIX -->` is the one its eval reports
//!   (`PREFIX_eval_*.json`) give; every `±` in README.md is so marked.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Rust sources under `core/`, `plugins/` and `tests/` (not build outputs).
fn sources() -> Vec<(PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<(PathBuf, String)>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if name != "target" && !name.starts_with('.') {
                    walk(&p, out);
                }
            } else if name.ends_with(".rs") {
                out.push((p.clone(), std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    let mut v = Vec::new();
    walk(&root().join("core"), &mut v);
    walk(&root().join("plugins"), &mut v);
    walk(&root().join("tests"), &mut v);
    assert!(v.len() > 50, "found only {} source files", v.len());
    v
}

/// `extern "C"` functions that cannot unwind by construction, with why.
const CANNOT_UNWIND: &[(&str, &str)] = &[
    ("metatamp_plugin_declaration", "returns the address of a static"),
    ("on_sigint", "a signal handler: an atomic swap or `_exit`, nothing that panics (and catch_unwind is not async-signal-safe)"),
];

/// The body (from its `{` to the matching `}`) of the item starting at `at`.
fn body_at(text: &str, at: usize) -> &str {
    let b = text.as_bytes();
    let Some(open) = text[at..].find('{').map(|o| at + o) else { return "" };
    // A declaration without a body (`fn f();`) ends before any `{`.
    if text[at..open].contains(';') {
        return "";
    }
    let mut depth = 0usize;
    for (i, &c) in b.iter().enumerate().skip(open) {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return &text[open..=i];
                }
            }
            _ => {}
        }
    }
    &text[open..]
}

/// Named functions defined in `text`: (name, byte offset of `fn`).
fn functions(text: &str, prefix: &str) -> Vec<(String, usize)> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(p) = text[from..].find(prefix).map(|p| p + from) {
        from = p + prefix.len();
        let rest = &text[from..];
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if name.is_empty() {
            continue; // a function pointer type, `extern "C" fn(..)`
        }
        let line_start = text[..p].rfind('\n').map_or(0, |i| i + 1);
        if text[line_start..p].trim_start().starts_with("//") {
            continue;
        }
        out.push((name, p));
    }
    out
}

/// Every `extern "C" fn` with a body catches unwinding.
#[test]
fn every_extern_c_function_catches_panics() {
    let mut checked = 0;
    let mut unguarded = Vec::new();
    for (path, text) in sources() {
        // Helpers of this file that catch unwinding themselves.
        let helpers: Vec<String> = functions(&text, "fn ").into_iter().filter(|(_, at)| body_at(&text, *at).contains("catch_unwind")).map(|(n, _)| n).collect();
        for (name, at) in functions(&text, "extern \"C\" fn ") {
            let body = body_at(&text, at);
            if body.is_empty() {
                continue;
            }
            checked += 1;
            if CANNOT_UNWIND.iter().any(|(n, _)| *n == name) {
                continue;
            }
            let guarded = body.contains("catch_unwind") || helpers.iter().any(|h| *h != name && body.contains(&format!("{h}(")) || body.contains(&format!("{h}::<")));
            if !guarded {
                let line = text[..at].matches('\n').count() + 1;
                unguarded.push(format!("{}:{line}: extern \"C\" fn {name}", path.strip_prefix(root()).unwrap_or(&path).display()));
            }
        }
    }
    assert!(checked > 40, "found only {checked} extern \"C\" functions: is the scan broken?");
    assert!(unguarded.is_empty(), "extern \"C\" functions whose bodies do not catch unwinding (wrap them in std::panic::catch_unwind, or list them in CANNOT_UNWIND with the reason):\n{}", unguarded.join("\n"));
}

/// Only `core/src/plugin.rs` opens libraries (benches of a plugin's own
/// workspace aside).
#[test]
fn only_the_loader_opens_libraries() {
    for (path, text) in sources() {
        let rel = path.strip_prefix(root()).unwrap_or(&path).to_string_lossy().to_string();
        if rel == "core/src/plugin.rs" || rel.contains("/benches/") || rel == "core/tests/tidy.rs" {
            continue;
        }
        for needle in ["Library::new(", "dlopen("] {
            let code_lines = text.lines().filter(|l| !l.trim_start().starts_with("//") && l.contains(needle)).count();
            assert_eq!(code_lines, 0, "{rel} calls `{needle}`: only core/src/plugin.rs loads libraries");
        }
    }
}

/// The workspace's crates by layer, bottom first (ARCHITECTURE.md, "Layers").
/// Every other crate under `plugins/` is a plugin.
const LAYERS: &[(&str, &str, u8)] = &[
    ("plugins/api", "metatamp-plugin-api", 0),
    ("plugins/conformance", "metatamp-planner-conformance", 1),
    ("core/world", "metatamp-world", 1),
    ("core/symbolic", "metatamp-symbolic", 1),
    ("core/script", "metatamp-script", 1),
    ("core/tamp", "metatamp-tamp", 2),
    ("core", "metatamp-core", 3),
];

/// The `metatamp-*` crates a manifest names, by section: `(section, crate)`
/// for `[dependencies]`, `[dev-dependencies]` and `[build-dependencies]`.
fn metatamp_dependencies(manifest: &str) -> Vec<(String, String)> {
    let mut section = String::new();
    let mut out = Vec::new();
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line.trim_matches(|c| c == '[' || c == ']').to_string();
            continue;
        }
        if !section.ends_with("dependencies") || line.starts_with('#') {
            continue;
        }
        let key = line.split(['=', '.']).next().unwrap_or("").trim();
        if key.starts_with("metatamp-") {
            out.push((section.clone(), key.to_string()));
        }
    }
    out
}

/// The layers hold: a crate's dependencies and build dependencies are of
/// lower layers; its dev-dependencies are of lower layers or plugins (whose
/// cdylibs the tests load); a plugin depends on the plugin API alone, and its
/// tests and examples on nothing above layer 1 and on no other plugin. Every
/// workspace member is in [`LAYERS`] or is a plugin.
#[test]
fn crates_depend_only_on_lower_layers() {
    let layer_of = |krate: &str| LAYERS.iter().find(|(_, name, _)| *name == krate).map(|(_, _, l)| *l);
    let workspace = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let members_line = workspace.lines().find(|l| l.starts_with("members")).expect("a members list");
    let mut dirs: Vec<String> = members_line.split('"').skip(1).step_by(2).map(str::to_string).collect();
    dirs.push("plugins/specializer-tch".into()); // its own workspace, still a plugin
    let mut broken = Vec::new();
    let mut plugins = 0;
    for dir in &dirs {
        let manifest = std::fs::read_to_string(root().join(dir).join("Cargo.toml")).unwrap();
        let deps = metatamp_dependencies(&manifest);
        match LAYERS.iter().find(|(d, _, _)| d == dir) {
            Some((_, name, layer)) => {
                for (section, dep) in &deps {
                    let ok = match layer_of(dep) {
                        Some(l) => l < *layer,
                        None => section == "dev-dependencies", // a plugin, for its cdylib
                    };
                    if !ok {
                        broken.push(format!("{dir} ({name}, layer {layer}) [{section}] names {dep}"));
                    }
                }
            }
            None => {
                assert!(dir.starts_with("plugins/"), "{dir} is a workspace member but neither in LAYERS nor a plugin");
                plugins += 1;
                for (section, dep) in &deps {
                    let ok = if section == "dev-dependencies" { layer_of(dep).is_some_and(|l| l <= 1) } else { dep == "metatamp-plugin-api" };
                    if !ok {
                        broken.push(format!("plugin {dir} [{section}] names {dep}"));
                    }
                }
            }
        }
    }
    assert!(plugins >= 8, "found {plugins} plugins in {dirs:?}");
    assert!(broken.is_empty(), "dependencies against the layers (ARCHITECTURE.md, \"Layers\"):\n{}", broken.join("\n"));
}

/// The top-level `tests/` holds the end-to-end tests: each runs the
/// `metatamp` binary, and each is a `[[test]]` of the app's manifest (they
/// would otherwise never run), and the manifest names no other file there.
#[test]
fn every_end_to_end_test_is_a_target() {
    let manifest = std::fs::read_to_string(root().join("core/Cargo.toml")).unwrap();
    let listed: std::collections::BTreeSet<String> =
        manifest.lines().filter_map(|l| l.trim().strip_prefix("path = \"../tests/")).map(|p| p.trim_end_matches('"').to_string()).collect();
    let mut on_disk = std::collections::BTreeSet::new();
    for e in std::fs::read_dir(root().join("tests")).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if name.ends_with(".rs") {
            let text = std::fs::read_to_string(&p).unwrap();
            assert!(text.contains("CARGO_BIN_EXE_metatamp"), "tests/{name} does not run the binary: it belongs beside the crate it tests");
            on_disk.insert(name);
        }
    }
    assert!(on_disk.len() >= 5, "{on_disk:?}");
    assert_eq!(listed, on_disk, "core/Cargo.toml's [[test]] paths into ../tests/ and the files there differ");
}

/// The world and the task planner stay free of the scripting layer.
#[test]
fn world_and_symbolic_do_not_depend_on_rhai() {
    for krate in ["core/world", "core/symbolic"] {
        let manifest = std::fs::read_to_string(root().join(krate).join("Cargo.toml")).unwrap();
        let deps: String = manifest.split("[dependencies]").nth(1).unwrap_or("").split("\n[").next().unwrap_or("").to_string();
        assert!(!deps.lines().any(|l| l.trim_start().starts_with("rhai") || l.contains("metatamp-script")), "{krate} depends on rhai or metatamp-script:\n{deps}");
    }
}

/// Engine crates (everything but the app in `core/src`, whose default domain
/// is tabletop): library code, not their tests or examples.
fn engine_library_sources() -> Vec<(String, String)> {
    sources()
        .into_iter()
        .filter_map(|(path, text)| {
            let rel = path.strip_prefix(root()).unwrap_or(&path).to_string_lossy().replace('\\', "/");
            let library = rel.contains("/src/") && !rel.starts_with("core/src/");
            // Unit tests sit in a `#[cfg(test)]` module at the end of a file.
            let code = text.split("#[cfg(test)]").next().unwrap_or("").to_string();
            library.then_some((rel, code))
        })
        .collect()
}

/// Engine files allowed to name a shipped domain's predicates or operators,
/// with why.
const DOMAIN_NAME_EXCEPTIONS: &[(&str, &str)] = &[(
    "core/symbolic/src/fixtures.rs",
    "reference STRIPS domains (gripper, blocksworld, a pick-and-place) for the task planner's own tests and benches; the engine never reads them",
)];

/// No domain name in the engine: no engine crate's library code spells a
/// predicate or operator a shipped domain declares (the infeasibility
/// fluent, for one, is the domain's `infeasibility(...)`). The names come
/// from `domains/` itself, so a new domain is covered without editing this.
#[test]
fn engine_crates_name_no_predicate_or_operator_of_a_domain() {
    let mut names = Vec::new();
    let mut scripts = vec![root().join("domains")];
    while let Some(dir) = scripts.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                scripts.push(p);
            } else if p.extension().is_some_and(|x| x == "rhai") {
                let text = std::fs::read_to_string(&p).unwrap();
                for decl in ["predicate(\"", "operator(\""] {
                    for part in text.split(decl).skip(1) {
                        let name: String = part.chars().take_while(|c| *c != '"').collect();
                        if !name.is_empty() && !names.contains(&name) {
                            names.push(name);
                        }
                    }
                }
            }
        }
    }
    assert!(names.iter().any(|n| n == "Obstructs") && names.iter().any(|n| n == "moveToGrasp"), "read no names from domains/: {names:?}");
    let mut found = Vec::new();
    for (rel, code) in engine_library_sources() {
        if DOMAIN_NAME_EXCEPTIONS.iter().any(|(f, _)| *f == rel) {
            continue;
        }
        for (i, line) in code.lines().enumerate() {
            let t = line.trim_start();
            if t.starts_with("//") {
                continue;
            }
            for n in &names {
                if line.contains(&format!("\"{n}\"")) || line.contains(&format!("\"{n}(")) {
                    found.push(format!("{rel}:{}: `{n}` in `{}`", i + 1, t));
                }
            }
        }
    }
    assert!(found.is_empty(), "domain names in engine code (the domain declares them; see ARCHITECTURE.md):\n{}", found.join("\n"));
}

/// The quoted numbers before a `<!-- result: PREFIX -->` marker: the solve
/// % (and its binomial standard error after `±`, when quoted), both as
/// written, and where the quote starts.
fn quote_before(text: &str) -> Option<(String, Option<String>, usize)> {
    let t = text.trim_end().trim_end_matches('%').trim_end();
    let num_start = |t: &str| t.rfind(|c: char| !(c.is_ascii_digit() || c == '.')).map_or(0, |i| i + t[i..].chars().next().unwrap().len_utf8());
    let a = num_start(t);
    let last = &t[a..];
    if last.is_empty() {
        return None;
    }
    let before = t[..a].trim_end();
    if let Some(b) = before.strip_suffix('±') {
        let b = b.trim_end();
        let s = num_start(b);
        (!b[s..].is_empty()).then(|| (b[s..].to_string(), Some(last.to_string()), s))
    } else {
        Some((last.to_string(), None, a))
    }
}

/// Solve % and its standard error over the reports `PREFIX_eval_*.json`;
/// `A + B + ...` pools several rows' reports (a pooled cell).
fn solve_rate_of(prefixes: &str) -> Result<(f64, f64), String> {
    let (mut solved, mut n) = (0u64, 0u64);
    for prefix in prefixes.split(" + ").map(str::trim) {
        let (s, m) = solved_of(prefix)?;
        solved += s;
        n += m;
    }
    let p = solved as f64 / n as f64;
    Ok((100.0 * p, 100.0 * (p * (1.0 - p) / n as f64).sqrt()))
}

/// Problems solved and problems over the reports `PREFIX_eval_*.json`.
fn solved_of(prefix: &str) -> Result<(u64, u64), String> {
    let path = root().join(prefix);
    let (dir, stem) = (path.parent().unwrap().to_path_buf(), format!("{}_eval_", path.file_name().unwrap().to_string_lossy()));
    let (mut solved, mut n) = (0u64, 0u64);
    for e in std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))? {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        if name.starts_with(&stem) && name.ends_with(".json") {
            let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join(&name)).unwrap()).map_err(|e| format!("{name}: {e}"))?;
            solved += j["solved"].as_u64().ok_or(format!("{name}: no `solved`"))?;
            n += j["problems"].as_u64().ok_or(format!("{name}: no `problems`"))?;
        }
    }
    if n == 0 {
        return Err(format!("no eval reports {}*.json", dir.join(&stem).display()));
    }
    Ok((solved, n))
}

/// The quoted results of `text` against their files: (line, message) per disagreement.
fn check_quoted_results(text: &str, require_marked_pm: bool) -> Vec<(usize, String)> {
    const OPEN: &str = "<!-- result: ";
    let line_of = |at: usize| text[..at].matches('\n').count() + 1;
    let mut bad = Vec::new();
    let mut covered: Vec<std::ops::Range<usize>> = Vec::new();
    let mut from = 0;
    while let Some(i) = text[from..].find(OPEN) {
        let at = from + i;
        let Some(end) = text[at..].find("-->") else {
            bad.push((line_of(at), "unclosed result marker".to_string()));
            break;
        };
        let prefix = text[at + OPEN.len()..at + end].trim();
        from = at + end + 3;
        let Some((quoted, se, start)) = quote_before(&text[..at]) else {
            bad.push((line_of(at), format!("no number before the marker for {prefix}")));
            continue;
        };
        covered.push(start..at);
        match solve_rate_of(prefix) {
            Err(e) => bad.push((line_of(at), e)),
            Ok((pct, err)) => {
                let decimals = quoted.split_once('.').map_or(0, |(_, d)| d.len());
                let want = format!("{pct:.decimals$}");
                if quoted != want {
                    bad.push((line_of(at), format!("quotes {quoted} % for {prefix}; its reports give {want} %")));
                }
                if let Some(se) = se {
                    let want = format!("{err:.1}");
                    if se != want {
                        bad.push((line_of(at), format!("quotes ± {se} for {prefix}; its reports give ± {want}")));
                    }
                }
            }
        }
    }
    if require_marked_pm {
        for (at, _) in text.match_indices('±') {
            if !covered.iter().any(|r| r.contains(&at)) {
                bad.push((line_of(at), "a `±` number without a `<!-- result: PREFIX -->` marker after it: quote results from their files".to_string()));
            }
        }
    }
    bad
}

#[test]
fn quoted_results_agree_with_their_eval_reports() {
    // The check itself, on a report it reads: one right quote, one wrong, one unmarked.
    let ok = "solves 66.7 ± 3.8 %<!-- result: docs/data/issue14/m3/handcrafted3 --> today";
    assert!(check_quoted_results(ok, true).is_empty(), "{:?}", check_quoted_results(ok, true));
    let wrong = "solves 67.7 ± 3.8<!-- result: docs/data/issue14/m3/handcrafted3 -->, and 1.0 ± 0.1 elsewhere";
    let found = check_quoted_results(wrong, true);
    assert!(found.len() == 2 && found[0].1.contains("give 66.7") && found[1].1.contains("without"), "{found:?}");
    // A pooled cell: 100 + 101 of 300 problems.
    let pooled = "67.0 ± 2.7<!-- result: docs/data/issue14/m3/handcrafted3 + docs/data/issue14/m3/random3 -->";
    assert!(check_quoted_results(pooled, true).is_empty(), "{:?}", check_quoted_results(pooled, true));
    let pooled_wrong = "67.3 ± 2.7<!-- result: docs/data/issue14/m3/handcrafted3 + docs/data/issue14/m3/random3 -->";
    assert!(check_quoted_results(pooled_wrong, true)[0].1.contains("give 67.0"));
    for (doc, strict) in [("README.md", true), ("docs/results.md", false)] {
        let text = std::fs::read_to_string(root().join(doc)).unwrap();
        let found = check_quoted_results(&text, strict);
        assert!(found.is_empty(), "{doc}: {}", found.iter().map(|(l, m)| format!("{doc}:{l}: {m}")).collect::<Vec<_>>().join("\n"));
    }
}
