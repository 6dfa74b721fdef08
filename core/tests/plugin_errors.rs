//! The plugin loader's refusals: each is a typed error whose one-paragraph
//! message names the file, what was expected, what was found, and the command
//! that rebuilds it.
//!
//! The wrong declarations come from `plugins/test-bad-plugin`, a cdylib that
//! picks its fault from the name it is loaded under; `cargo test -p
//! metatamp-core` builds it (dev-dependency) into `target/<profile>/deps/`.

use std::path::{Path, PathBuf};

use metatamp::plugin::{PluginError, discover, load, open_planner, search_path};
use metatamp_plugin_api::{ABI_VERSION, PLANNER_API_VERSION, PlannerParams, RUSTC_VERSION};

const SO: &str = std::env::consts::DLL_SUFFIX;

/// The built fixture library, next to this test binary or one directory up.
fn fixture() -> PathBuf {
    let name = format!("{}bad_plugin_fixture{SO}", std::env::consts::DLL_PREFIX);
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap();
    [dir.join(&name), dir.parent().unwrap().join(&name)]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("fixture {name} not built near {}; run `cargo build --workspace`", dir.display()))
}

/// A copy of the fixture named `name` (a fresh file, hence a fresh loaded object).
fn fixture_as(dir: &Path, name: &str) -> PathBuf {
    let to = dir.join(format!("{name}{SO}"));
    std::fs::copy(fixture(), &to).unwrap();
    to
}

fn assert_paragraph(e: &PluginError, file: &Path, needles: &[&str]) {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "not one paragraph: {msg}");
    assert!(msg.contains(&file.display().to_string()), "file missing: {msg}");
    for n in needles {
        assert!(msg.contains(n), "`{n}` missing from: {msg}");
    }
    assert_eq!(e.file(), Some(file));
}

#[test]
fn a_file_that_is_not_a_library() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join(format!("notes{SO}"));
    std::fs::write(&f, "this is text, not a shared object\n").unwrap();
    let e = load(&f).unwrap_err();
    assert!(matches!(e, PluginError::NotALibrary { .. }), "{e:?}");
    assert_paragraph(&e, &f, &["expected a dynamic library", "found", "cargo build --workspace"]);
}

#[cfg(target_os = "linux")]
#[test]
fn a_library_without_the_declaration_symbol() {
    // The C library this process already uses: a real library, not a plugin.
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    let libc = maps
        .lines()
        .filter_map(|l| l.split_whitespace().nth(5))
        .find(|p| p.rsplit('/').next().is_some_and(|n| n.starts_with("libc.so") || n.starts_with("libc-")))
        .map(PathBuf::from)
        .expect("libc mapped");
    let e = load(&libc).unwrap_err();
    assert!(matches!(e, PluginError::MissingDeclaration { .. }), "{e:?}");
    assert_paragraph(&e, &libc, &["expected it to export the symbol `metatamp_plugin_declaration`", "found a library without it", "cargo build"]);
}

#[test]
fn wrong_abi_version() {
    let dir = tempfile::tempdir().unwrap();
    let f = fixture_as(dir.path(), "bad_abi");
    let e = load(&f).unwrap_err();
    match &e {
        PluginError::AbiMismatch { expected, found, .. } => {
            assert_eq!(*expected, ABI_VERSION);
            assert_eq!(*found, ABI_VERSION + 1000);
        }
        other => panic!("expected AbiMismatch, got {other:?}"),
    }
    let exp = format!("expected ABI version {ABI_VERSION}");
    let found = format!("found ABI version {}", ABI_VERSION + 1000);
    assert_paragraph(&e, &f, &[&exp, &found, "cargo build --workspace"]);
}

#[test]
fn wrong_planner_api_version() {
    let dir = tempfile::tempdir().unwrap();
    let f = fixture_as(dir.path(), "bad_api");
    let e = load(&f).unwrap_err();
    assert!(matches!(e, PluginError::ApiMismatch { .. }), "{e:?}");
    let exp = format!("expected motion-planner API version {PLANNER_API_VERSION}");
    let found = format!("found version {}", PLANNER_API_VERSION + 1000);
    assert_paragraph(&e, &f, &[&exp, &found, "cargo build"]);
}

#[test]
fn wrong_rustc_version() {
    let dir = tempfile::tempdir().unwrap();
    let f = fixture_as(dir.path(), "bad_rustc");
    let e = load(&f).unwrap_err();
    assert!(matches!(e, PluginError::RustcMismatch { .. }), "{e:?}");
    let exp = format!("expected `{RUSTC_VERSION}`");
    assert_paragraph(&e, &f, &[&exp, "found `rustc 0.0.0-fixture", "cargo build"]);
}

#[test]
fn unknown_kind_null_declaration_and_a_learner_of_another_api() {
    let dir = tempfile::tempdir().unwrap();
    let f = fixture_as(dir.path(), "bad_kind");
    let e = load(&f).unwrap_err();
    assert!(matches!(e, PluginError::UnknownKind { found: 77, .. }), "{e:?}");
    assert_paragraph(&e, &f, &["expected one of motion-planner", "found kind 77", "cargo build"]);

    let f = fixture_as(dir.path(), "null_decl");
    let e = load(&f).unwrap_err();
    assert!(matches!(e, PluginError::NullDeclaration { .. }), "{e:?}");
    assert_paragraph(&e, &f, &["expected", "found a null pointer", "cargo build"]);

    let f = fixture_as(dir.path(), "learner");
    let e = load(&f).unwrap_err();
    assert!(matches!(e, PluginError::ApiMismatch { kind: "learner", .. }), "{e:?}");
    let exp = format!("expected learner API version {}", metatamp_plugin_api::LEARNER_API_VERSION);
    assert_paragraph(&e, &f, &[&exp, "found version", "cargo build"]);
}

#[test]
fn the_fixture_under_its_own_name_is_refused_too() {
    let e = load(&fixture()).unwrap_err();
    assert!(matches!(e, PluginError::UnknownKind { .. }), "{e:?}");
}

#[test]
fn discovery_lists_broken_files_with_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let abi = fixture_as(dir.path(), "bad_abi");
    let text = dir.path().join(format!("garbage{SO}"));
    std::fs::write(&text, "not a library").unwrap();
    std::fs::write(dir.path().join("README.txt"), "not a candidate: wrong suffix").unwrap();
    let infos = discover(&[dir.path().to_path_buf()]);
    let of = |p: &Path| infos.iter().find(|i| i.path == p).unwrap_or_else(|| panic!("{} not listed", p.display()));
    assert!(matches!(of(&abi).result, Err(PluginError::AbiMismatch { .. })));
    assert!(matches!(of(&text).result, Err(PluginError::NotALibrary { .. })));
    assert!(!infos.iter().any(|i| i.path.ends_with("README.txt")));
    // The workspace plugin is found through the implicit directories, and the
    // fixture's own build output there is not a candidate.
    let rrt = infos.iter().find(|i| i.meta().is_some_and(|m| m.name == "rrt-connect")).expect("rrt-connect found");
    let meta = rrt.meta().unwrap();
    assert_eq!(meta.rustc_version, RUSTC_VERSION);
    assert!(meta.describe.as_deref().unwrap_or("").contains("RRTConnect"));
    assert!(!infos.iter().any(|i| i.path == fixture()));
    // --plugin-dir comes first on the search path.
    assert_eq!(search_path(&[dir.path().to_path_buf()])[0].path, dir.path());
}

#[test]
fn unknown_planner_lists_what_exists_and_where_it_looked() {
    let Err(e) = open_planner("no-such-planner", &PlannerParams::default(), 0, &[]) else {
        panic!("an unknown planner was opened")
    };
    assert!(matches!(e, PluginError::UnknownPlanner { .. }), "{e:?}");
    let msg = e.to_string();
    let exe_dir = std::env::current_exe().unwrap().parent().unwrap().display().to_string();
    for n in ["no-such-planner", "`rrt-connect`", &exe_dir, "--plugin-dir", "METATAMP_PLUGIN_PATH", "cargo build --workspace"] {
        assert!(msg.contains(n), "`{n}` missing from: {msg}");
    }
    assert!(!msg.contains('\n'));
}

#[test]
fn a_broken_file_for_the_requested_planner_gives_its_own_error() {
    // Named like the crate `metatamp-bad-rustc`, i.e. planner `bad-rustc`.
    let dir = tempfile::tempdir().unwrap();
    let f = fixture_as(dir.path(), &format!("{}metatamp_bad_rustc", std::env::consts::DLL_PREFIX));
    let Err(e) = open_planner("bad-rustc", &PlannerParams::default(), 0, &[dir.path().to_path_buf()]) else {
        panic!("a broken plugin was opened")
    };
    assert!(matches!(e, PluginError::RustcMismatch { .. }), "{e:?}");
    assert_paragraph(&e, &f, &["expected", "found", "cargo build -p metatamp-bad-rustc"]);
}

#[test]
fn bad_parameters_variants_and_specs_are_reported() {
    let Err(e) = open_planner("rrt-connect", &PlannerParams::parse("rang=0.2").unwrap(), 0, &[]) else {
        panic!("an unknown parameter was accepted")
    };
    let msg = e.to_string();
    assert!(matches!(e, PluginError::CreateFailed { .. }), "{e:?}");
    assert!(msg.contains("rang") && msg.contains("range:") && msg.contains("shortcut:") && !msg.contains('\n'), "{msg}");

    let Err(e) = open_planner("rrt-connect:RRTStar", &PlannerParams::default(), 0, &[]) else {
        panic!("an unknown variant was accepted")
    };
    assert!(e.to_string().contains("RRTStar") && e.to_string().contains("RRTConnect"), "{e}");

    let Err(e) = open_planner(":RRTConnect", &PlannerParams::default(), 0, &[]) else { panic!() };
    assert!(matches!(e, PluginError::BadSpec { .. }), "{e:?}");
}

/// A broken `rrt-connect` in a folder the user named is reported, not
/// silently replaced by the bundled `rrt-connect` next to the executable.
#[test]
fn a_broken_plugin_in_a_named_folder_is_not_shadowed_by_the_bundled_one() {
    let dir = tempfile::tempdir().unwrap();
    let f = fixture_as(dir.path(), &format!("{}metatamp_rrt_connect", std::env::consts::DLL_PREFIX));
    assert!(open_planner("rrt-connect", &PlannerParams::default(), 0, &[]).is_ok(), "the bundled planner opens");
    let Err(e) = open_planner("rrt-connect", &PlannerParams::default(), 0, &[dir.path().to_path_buf()]) else {
        panic!("the bundled planner ran instead of the broken file in --plugin-dir")
    };
    assert_paragraph(&e, &f, &["expected", "found"]);
}

/// A shared object cut short (an interrupted copy) is refused before it is
/// loaded, naming what is missing: loading it would fault (SIGBUS) when a
/// page past its end is touched, killing `metatamp plugins` without a word.
#[test]
fn a_truncated_plugin_is_refused_before_loading() {
    let name = format!("{}metatamp_rrt_connect{SO}", std::env::consts::DLL_PREFIX);
    let built = fixture().with_file_name(&name);
    let bytes = std::fs::read(&built).unwrap_or_else(|e| panic!("{}: {e}; run `cargo build --workspace`", built.display()));
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join(&name);
    std::fs::write(&cut, &bytes[..200_000.min(bytes.len() / 2)]).unwrap();
    let e = metatamp::plugin::load(&cut).expect_err("a truncated library was loaded");
    assert_paragraph(&e, &cut, &["truncated", "bytes"]);
    let Err(e) = open_planner("rrt-connect", &PlannerParams::default(), 0, &[dir.path().to_path_buf()]) else {
        panic!("the truncated planner in --plugin-dir was not reported")
    };
    assert!(e.to_string().contains("truncated"), "{e}");
    // The whole file still loads.
    assert!(metatamp::plugin::check_elf_extent(&built).is_ok());
}
