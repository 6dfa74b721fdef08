//! Fuzzing in the test command (issue 19): seeded random mutations of the
//! shipped domain script, the bundled URDF and a checkpoint, and pathological
//! CLI numbers, fed to the loaders and the binary. Each input must give a
//! result or a non-empty error: no panic, no hang past a bound.
//!
//! The mutator is seeded (`METATAMP_FUZZ_SEED`, default 19) and sized for the
//! build (fewer cases in a debug build; `METATAMP_FUZZ_CASES` overrides the
//! count per loader). A failing input is written to `target/fuzz-failures/`
//! and named in the failure, so it can be replayed and kept as a regression
//! case. Each test prints what it tried (`--nocapture` shows it).

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use metatamp::specializer::open_backend;
use metatamp_tamp::Domain;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::specializers::SpecializerSet;
use metatamp_world::robot::Robot;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn seed() -> u64 {
    std::env::var("METATAMP_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(19)
}

fn cases(release: usize, debug: usize) -> usize {
    std::env::var("METATAMP_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(if cfg!(debug_assertions) { debug } else { release })
}

/// Pieces that break parsers in interesting ways.
const TOKENS: &[&str] = &[
    "{", "}", "(", ")", "[", "]", ";", ",", "\"", "'", "#{", "//", "/*", "*/", "\n", " ", "fn ", "let ", "loop ", "return ", "throw ", "1e308", "-1e308", "1e-320", "NaN", "-0",
    "18446744073709551616", "0", "-1", "0.0", "()", "true", "import \"x\"", "eval(\"1\")", "<", ">", "/>", "</joint>", "<joint name=\"x\" type=\"revolute\">", "<link name=\"x\">", "</link>",
    "name=", "type=\"prismatic\"", "<limit lower=\"1\" upper=\"-1\"/>", "<!--", "-->", "<![CDATA[", "&amp;", "\u{0}", "\u{feff}", "é", "null", "1e999", "[]", "{}", ":",
];

/// One mutant of `base`: 1 to 8 deletions, duplications, insertions of a
/// token or a random byte, byte flips and span swaps.
fn mutate(base: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut v = base.to_vec();
    for _ in 0..rng.random_range(1..=8) {
        if v.is_empty() {
            v.extend_from_slice(TOKENS[rng.random_range(0..TOKENS.len())].as_bytes());
            continue;
        }
        let at = rng.random_range(0..v.len());
        let len = rng.random_range(1..=32.min(v.len() - at));
        match rng.random_range(0..6) {
            0 => {
                v.drain(at..at + len);
            }
            1 => {
                let span: Vec<u8> = v[at..at + len].to_vec();
                let to = rng.random_range(0..=v.len());
                v.splice(to..to, span);
            }
            2 => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())].as_bytes();
                v.splice(at..at, t.iter().copied());
            }
            3 => v[at] = rng.random::<u8>(),
            4 => v.insert(at, rng.random::<u8>()),
            _ => {
                let other = rng.random_range(0..v.len());
                v.swap(at, other);
            }
        }
    }
    v
}

/// Runs `f` on a thread: `Ok(Some(message))` for an error, `Ok(None)` for a
/// success, `Err` for a panic or a run past `bound`.
fn guarded(bound: Duration, f: impl FnOnce() -> Result<(), String> + Send + 'static) -> Result<Option<String>, String> {
    let (tx, rx) = mpsc::channel();
    let h = std::thread::Builder::new()
        .stack_size(16 << 20)
        .spawn(move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            let _ = tx.send(r);
        })
        .unwrap();
    match rx.recv_timeout(bound) {
        Ok(Ok(Ok(()))) => {
            let _ = h.join();
            Ok(None)
        }
        Ok(Ok(Err(e))) => {
            let _ = h.join();
            Ok(Some(e))
        }
        Ok(Err(p)) => Err(format!("panicked: {}", p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default())),
        Err(_) => Err(format!("ran past {bound:?}")),
    }
}

/// Keeps a failing input and fails the test naming it.
fn fail(kind: &str, i: usize, input: &[u8], why: &str) -> ! {
    let dir = root().join("target/fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join(format!("{kind}-{}-{i}", seed()));
    let _ = std::fs::write(&p, input);
    panic!("{kind} case {i} (seed {}): {why}; the input is in {}", seed(), p.display());
}

struct Tally {
    tried: usize,
    errors: usize,
    started: Instant,
}

impl Tally {
    fn new() -> Self {
        Self { tried: 0, errors: 0, started: Instant::now() }
    }
    /// Counts one input's outcome; a panic, a hang or an empty message fails
    /// the test with the input kept.
    fn record(&mut self, kind: &str, i: usize, input: &[u8], r: Result<Option<String>, String>) {
        self.tried += 1;
        match r {
            Ok(Some(e)) if e.trim().is_empty() => fail(kind, i, input, "an empty error message"),
            Ok(Some(_)) => self.errors += 1,
            Ok(None) => {}
            Err(why) => fail(kind, i, input, &why),
        }
    }
    fn report(&self, what: &str) {
        eprintln!("fuzz {what}: {} inputs, {} refused with an error, {} accepted, {:.1} s, nothing panicked or hung", self.tried, self.errors, self.tried - self.errors, self.started.elapsed().as_secs_f64());
    }
}

#[test]
fn mutated_domain_scripts_load_or_fail_with_a_message() {
    let base = std::fs::read(root().join("domains/tabletop.rhai")).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed());
    let dir = tempfile::tempdir().unwrap();
    let mut t = Tally::new();
    for i in 0..cases(3000, 1000) {
        let m = mutate(&base, &mut rng);
        let p = dir.path().join(format!("d{i}.rhai"));
        std::fs::write(&p, &m).unwrap();
        let r = guarded(Duration::from_secs(60), move || Domain::load(&p).map(|_| ()).map_err(|e| e.to_string()));
        t.record("domain", i, &m, r);
    }
    t.report("domain scripts (mutants of domains/tabletop.rhai)");
}

#[test]
fn mutated_urdfs_load_or_fail_with_a_message() {
    let base = std::fs::read(root().join("assets/iiwa14.urdf")).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed() ^ 0x0d1f);
    let mut t = Tally::new();
    for i in 0..cases(15000, 5000) {
        let m = mutate(&base, &mut rng);
        let xml = String::from_utf8_lossy(&m).to_string();
        let dir = root().join("assets");
        let r = guarded(Duration::from_secs(30), move || Robot::from_urdf_str(&xml, &dir, "fuzz.urdf").map(|_| ()).map_err(|e| e.to_string()));
        t.record("urdf", i, &m, r);
    }
    t.report("URDFs (mutants of assets/iiwa14.urdf)");
}

/// A small real checkpoint of the tabletop domain.
fn checkpoint_bytes(domain: &Domain) -> Vec<u8> {
    let probe = metatamp_tamp::generate(domain, "train_cyl_thin", 1, 0).unwrap();
    let set = SpecializerSet::new(domain, &probe, open_backend("native", &[]).unwrap(), "native", &[4], 3).unwrap();
    let ck = Checkpoint::capture(domain, &set, metatamp_tamp::learn::meta::Learner::ad(), 0, serde_json::Value::Null).unwrap();
    serde_json::to_vec(&ck).unwrap()
}

/// Replaces one value of the tree (going deeper with probability 3/4).
fn replace_somewhere(v: &mut serde_json::Value, with: serde_json::Value, rng: &mut ChaCha8Rng, depth: usize) {
    let deeper = depth == 0 || rng.random_range(0..4) != 0;
    match v {
        serde_json::Value::Object(o) if deeper && !o.is_empty() => {
            let k = o.keys().nth(rng.random_range(0..o.len())).unwrap().clone();
            replace_somewhere(o.get_mut(&k).unwrap(), with, rng, depth + 1)
        }
        serde_json::Value::Array(a) if deeper && !a.is_empty() => {
            let n = a.len();
            replace_somewhere(&mut a[rng.random_range(0..n)], with, rng, depth + 1)
        }
        _ => *v = with,
    }
}

/// Mutated checkpoints, bytewise and by value (numbers replaced by NaN,
/// huge, negative or fractional values), through `load` and `restore`.
#[test]
fn mutated_checkpoints_are_restored_or_refused_with_a_message() {
    let domain = std::sync::Arc::new(Domain::load(&root().join("domains/tabletop.rhai")).unwrap());
    let base = checkpoint_bytes(&domain);
    let json: serde_json::Value = serde_json::from_slice(&base).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed() ^ 0xc4ec);
    let dir = tempfile::tempdir().unwrap();
    let mut t = Tally::new();
    let weird = [serde_json::json!(f64::MAX), serde_json::json!(-1), serde_json::json!(1.5), serde_json::json!(u64::MAX), serde_json::json!("x"), serde_json::Value::Null, serde_json::json!([]), serde_json::json!(0)];
    for i in 0..cases(7500, 2500) {
        let m = if i % 2 == 0 {
            mutate(&base, &mut rng)
        } else {
            // One value somewhere in the tree replaced.
            let mut v = json.clone();
            let w = weird[rng.random_range(0..weird.len())].clone();
            replace_somewhere(&mut v, w, &mut rng, 0);
            serde_json::to_vec(&v).unwrap()
        };
        let p = dir.path().join(format!("c{i}.json"));
        std::fs::write(&p, &m).unwrap();
        let d = domain.clone();
        let r = guarded(Duration::from_secs(30), move || {
            let ck = Checkpoint::load(&p).map_err(|e| e.to_string())?;
            let backend = open_backend(&ck.backend, &[]).map_err(|e| e.to_string())?;
            ck.restore(&p, &d, backend).map(|_| ()).map_err(|e| e.to_string())
        });
        t.record("checkpoint", i, &m, r);
    }
    t.report("checkpoints (mutants of a tabletop checkpoint)");
}

/// Numbers a user might type, or mistype.
const NUMBERS: &[&str] = &["0", "-1", "-0", "1e300", "1e19", "1e-300", "NaN", "inf", "-inf", "18446744073709551616", "18446744073709551615", "", "abc", "1,5", "0x10", "3.7", "99999999"];

/// Pathological values for the numeric flags of `plan`, `eval` and
/// `meta-train`: each run ends within the bound, with exit 0 or an error
/// message (exit 1 or clap's 2), never a signal or a panic.
#[test]
fn pathological_cli_numbers_end_with_an_exit_code_and_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("ck.json");
    let json = dir.path().join("r.json");
    let mut rng = ChaCha8Rng::seed_from_u64(seed() ^ 0xc11);
    let flags: &[(&str, &str)] = &[
        ("plan", "--timeout"),
        ("plan", "--objects"),
        ("plan", "--resolution"),
        ("plan", "--seed"),
        ("eval", "--problems"),
        ("eval", "--threads"),
        ("eval", "--max-effort"),
        ("meta-train", "--iters"),
        ("meta-train", "--lr"),
        ("meta-train", "--t0"),
        ("meta-train", "--n-grad-est"),
        ("meta-train", "--eval-timeout"),
    ];
    let mut t = Tally::new();
    for i in 0..cases(36, 24) {
        let (cmd, flag) = flags[i % flags.len()];
        let value = NUMBERS[rng.random_range(0..NUMBERS.len())];
        let mut args: Vec<String> = vec![cmd.into()];
        match cmd {
            "plan" => args.extend(["--objects", "1", "--timeout", "2"].map(String::from)),
            "eval" => args.extend(["--objects", "1", "--problems", "1", "--timeout", "2", "--json"].map(String::from).into_iter().chain([json.display().to_string()])),
            _ => args.extend(["--objects", "1", "--iters", "0", "--hidden", "4", "--force", "--quiet", "--out"].map(String::from).into_iter().chain([ck.display().to_string()])),
        }
        // The fuzzed flag last: it overrides the one set above.
        args.push(format!("{flag}={value}"));
        let started = Instant::now();
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_metatamp"))
            .current_dir(root())
            .args(&args)
            .env_remove("RUST_LOG")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let bound = Duration::from_secs(90);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if started.elapsed() > bound {
                let _ = child.kill();
                fail("cli", i, args.join(" ").as_bytes(), &format!("ran past {bound:?}"));
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        t.tried += 1;
        match status.code() {
            Some(0) => {}
            Some(1) | Some(2) if !err.trim().is_empty() && !err.contains("panicked") => t.errors += 1,
            other => fail("cli", i, args.join(" ").as_bytes(), &format!("exit {other:?}: {err}")),
        }
    }
    t.report("CLI numbers (plan, eval, meta-train)");
}
