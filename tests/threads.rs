//! The same seed gives the same bits whatever the thread count (issue 15
//! item 3): `eval` solves problems in parallel and `meta-train` runs PlanT's
//! draws and deployment on rayon's pool; with 1 and with 2 threads the
//! per-problem results and the trained weights are identical.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn metatamp(threads: &str, args: &[&str], out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_metatamp"))
        .current_dir(root())
        .args(args)
        .arg(out)
        .arg("--quiet")
        .env_remove("RUST_LOG")
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{args:?} with {threads} thread(s): {}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

/// The JSON without what measures time.
fn without_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !(k.ends_with("time_s") || k.ends_with("_ms") || k == "wall_s" || k == "elapsed_s"));
            for x in m.values_mut() {
                without_times(x);
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(without_times),
        _ => {}
    }
}

fn read(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn eval_gives_the_same_results_with_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut runs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("eval{threads}.json"));
        metatamp(threads, &["eval", "--strategy", "random", "--objects", "2", "--task", "eval_mix_all", "--problems", "6", "--seed", "3", "--max-effort", "per-object:15", "--json"], &out);
        let mut v = read(&out);
        without_times(&mut v["results"]);
        runs.push(v);
    }
    assert_eq!(runs[0]["results"].as_array().map(Vec::len), Some(6));
    assert_eq!(runs[0]["results"], runs[1]["results"], "per-problem results differ between 1 and 2 threads");
    assert_eq!(runs[0]["solved"], runs[1]["solved"]);
}

#[test]
fn meta_training_gives_the_same_weights_with_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut sums = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("ck{threads}.json"));
        metatamp(threads, &["meta-train", "--learner", "ad", "--objects", "1", "--iters", "4", "--seed", "5", "--out"], &out);
        let v = read(&out);
        assert_eq!(v["iteration"], 4);
        sums.push(v["weights_checksum"].as_str().unwrap().to_string());
    }
    assert_eq!(sums[0], sums[1], "weights differ between 1 and 2 threads");
}

/// SS searches a batch's problems side by side, and the combinations share
/// each problem's step memo across threads: its choice (and so the weights
/// its gradient steps move) is the same at one and two threads.
#[test]
fn subset_selection_gives_the_same_weights_with_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut sums = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("ss{threads}.json"));
        metatamp(threads, &["meta-train", "--learner", "ss", "--objects", "2", "--iters", "3", "--seed", "6", "--out"], &out);
        let v = read(&out);
        assert_eq!(v["iteration"], 3);
        sums.push(v["weights_checksum"].as_str().unwrap().to_string());
    }
    assert_eq!(sums[0], sums[1], "weights differ between 1 and 2 threads");
}
