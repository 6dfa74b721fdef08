//! `metatamp run SCRIPT --executor slurm`: an experiment's units
//! (`crate::units`) as Slurm job arrays.
//!
//! ```text
//! preflight: sbatch/squeue/scontrol on PATH, `scontrol ping` UP, OUT writable
//! loop:
//!     wait for this folder's array jobs still in the queue (squeue)
//!     pass = the script, collecting (stored results or placeholders)
//!     pass complete (nothing missing)  → its prints, tables and plots: done
//!     missing units → OUT/slurm/round-R.{keys,sbatch}, `sbatch --array=0-(n-1)%M`
//!                     one array task per unit: `metatamp unit OUT --list .. --index $SLURM_ARRAY_TASK_ID`
//!     --detach → return; a later `metatamp run SCRIPT --out OUT --executor slurm` goes on
//! ```
//!
//! A unit whose task ended without a result (failed, timed out, cancelled)
//! is reported with its log and submitted again in the next round, up to
//! `--slurm-retries` times; `meta_train` resumes from its checkpoint. The
//! driver's record is `OUT/slurm/state.json` (jobs, attempts per unit);
//! task states come from `squeue` while queued and from the
//! `jobcomp/filetxt` file when the cluster writes one (no `sacct`, which
//! needs `slurmdbd`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::experiment::{ExperimentContext, run_script_since, write_atomic};
use crate::units::{Collector, Executor, UnitSpec, UnitStore};

/// Where the units of a driven run go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runner {
    /// Slurm job arrays (`sbatch`), watched with `squeue`.
    Slurm,
    /// `jobs` child processes of this binary on this machine (`run
    /// --jobs N`), each with `cores / jobs` worker threads.
    Local { jobs: usize },
}

/// How units are submitted (`metatamp run --executor slurm` flags; with
/// `Runner::Local`, only `detach` is refused and the rest is unused).
#[derive(Debug, Clone)]
pub struct SlurmConfig {
    pub runner: Runner,
    /// `--partition` (the cluster's default when `None`).
    pub partition: Option<String>,
    /// `--time` for every task of an array (`None`: derived from the units).
    pub time: Option<String>,
    /// `--mem` per task.
    pub mem: String,
    /// `--cpus-per-task` (the unit's worker threads).
    pub cpus: usize,
    /// The `%M` limit of running tasks per array.
    pub max_parallel: Option<usize>,
    /// Anything else for `sbatch`, as given.
    pub extra: Vec<String>,
    /// Submit and return.
    pub detach: bool,
    /// Submissions of a unit after its first.
    pub retries: usize,
    pub poll: Duration,
}

impl Default for SlurmConfig {
    fn default() -> Self {
        Self { runner: Runner::Slurm, partition: None, time: None, mem: "4G".into(), cpus: 1, max_parallel: None, extra: Vec::new(), detach: false, retries: 2, poll: Duration::from_secs(2) }
    }
}

/// The driver's record in `OUT/slurm/state.json`.
#[derive(Debug, Default, Serialize, Deserialize)]
struct DriverState {
    jobs: Vec<JobRecord>,
    /// Submissions per unit key.
    attempts: BTreeMap<String, usize>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct JobRecord {
    job_id: String,
    round: usize,
    keys: Vec<String>,
    /// Final task states, once known (index → state).
    #[serde(default)]
    states: BTreeMap<usize, String>,
}

/// `OUT/slurm` (Slurm) or `OUT/jobs` (local processes): the driver's
/// record, round files and logs.
fn driver_dir(out: &Path, runner: Runner) -> PathBuf {
    out.join(match runner {
        Runner::Slurm => "slurm",
        Runner::Local { .. } => "jobs",
    })
}

fn log_path(out: &Path, runner: Runner, round: usize, index: usize) -> PathBuf {
    driver_dir(out, runner).join("logs").join(format!("round-{round}-{index}.log"))
}

impl DriverState {
    fn path(out: &Path, runner: Runner) -> PathBuf {
        driver_dir(out, runner).join("state.json")
    }
    fn load(out: &Path, runner: Runner) -> Result<Self, String> {
        let p = Self::path(out, runner);
        match std::fs::read_to_string(&p) {
            Err(_) => Ok(Self::default()),
            Ok(text) => serde_json::from_str(&text).map_err(|e| format!("{}: not the slurm driver's record ({e}); move it away to start the bookkeeping over (stored results are kept)", p.display())),
        }
    }
    fn save(&self, out: &Path, runner: Runner) -> Result<(), String> {
        let p = Self::path(out, runner);
        let text = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        write_atomic(&p, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", p.display()))
    }
}

/// `name` found on PATH.
fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

/// What must hold before anything is submitted.
pub fn preflight(out: &Path) -> Result<(), String> {
    for tool in ["sbatch", "squeue", "scontrol"] {
        if on_path(tool).is_none() {
            return Err(format!(
                "`{tool}` is not on PATH: the slurm executor submits with sbatch and watches with squeue and scontrol. Install Slurm's client tools (Debian: apt-get install slurm-client) or, for a single-node cluster on this machine, run `bash tools/slurm-local.sh start`"
            ));
        }
    }
    let ping = Command::new("scontrol").arg("ping").output().map_err(|e| format!("cannot run `scontrol ping`: {e}"))?;
    let text = format!("{}{}", String::from_utf8_lossy(&ping.stdout), String::from_utf8_lossy(&ping.stderr));
    if !ping.status.success() || !text.contains("is UP") {
        return Err(format!(
            "the Slurm controller does not answer (`scontrol ping`: {}): start it (on this machine: `bash tools/slurm-local.sh start`) or point SLURM_CONF at the cluster's slurm.conf",
            text.trim()
        ));
    }
    writable(out, Runner::Slurm)
}

/// The driver's folder can be created and written.
fn writable(out: &Path, runner: Runner) -> Result<(), String> {
    let dir = driver_dir(out, runner);
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| format!("the output folder {} is not writable: cannot create {}: {e}", out.display(), dir.display()))?;
    let probe = dir.join(".write-test");
    std::fs::write(&probe, b"ok").map_err(|e| format!("the output folder {} is not writable: {e}", out.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// Array task states of a job still known to `squeue` (index → state);
/// empty when the job has left the queue.
fn queued(job: &str) -> Result<BTreeMap<usize, String>, String> {
    let out = Command::new("squeue").args(["-h", "-r", "-j", job, "-o", "%K %T"]).output().map_err(|e| format!("cannot run squeue: {e}"))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        if stderr.contains("Invalid job id") {
            return Ok(BTreeMap::new());
        }
        return Err(format!("squeue -j {job} failed: {}", stderr.trim()));
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            Some((it.next()?.parse().ok()?, it.next()?.to_string()))
        })
        .collect())
}

/// Final states of an array's tasks from the `jobcomp/filetxt` record, when
/// the cluster keeps one.
fn completed_states(job: &str) -> BTreeMap<usize, String> {
    let mut out = BTreeMap::new();
    let Ok(cfg) = Command::new("scontrol").args(["show", "config"]).output() else { return out };
    let cfg = String::from_utf8_lossy(&cfg.stdout).to_string();
    let get = |k: &str| cfg.lines().find(|l| l.trim_start().starts_with(k)).and_then(|l| l.split_once('=')).map(|(_, v)| v.trim().to_string());
    if get("JobCompType ").as_deref() != Some("jobcomp/filetxt") {
        return out;
    }
    let Some(loc) = get("JobCompLoc ") else { return out };
    let Ok(text) = std::fs::read_to_string(loc) else { return out };
    let field = |l: &str, k: &str| l.split_whitespace().find_map(|f| f.strip_prefix(k)).map(str::to_string);
    for l in text.lines() {
        if field(l, "ArrayJobId=").as_deref() == Some(job)
            && let (Some(i), Some(s)) = (field(l, "ArrayTaskId=").and_then(|i| i.parse().ok()), field(l, "JobState="))
        {
            out.insert(i, s);
        }
    }
    out
}

/// Says that a unit's run ended without a result: its final state and the
/// end of its log.
fn report_missing(who: &str, state: &str, log: &Path) {
    eprintln!("{who} ended without a result, state {state}; log {}:\n{}", log.display(), tail(log, 6));
}

/// The last lines of a log, indented.
fn tail(p: &Path, n: usize) -> String {
    let Ok(text) = std::fs::read_to_string(p) else { return "    (no log)".into() };
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].iter().map(|l| format!("    {l}")).collect::<Vec<_>>().join("\n")
}

/// Waits until every task of `job` has left the queue, showing pending /
/// running / done / failed; then records and reports the final states.
fn wait(out: &Path, store: &UnitStore, job: &mut JobRecord, quiet: bool, poll: Duration) -> Result<(), String> {
    let n = job.keys.len();
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(n as u64) };
    bar.set_style(ProgressStyle::with_template("{prefix:24} [{bar:30}] {pos}/{len} {msg} ({elapsed})").expect("static template").progress_chars("=> "));
    bar.set_prefix(format!("slurm job {} round {}", job.job_id, job.round));
    loop {
        let q = queued(&job.job_id)?;
        let pending = q.values().filter(|s| s.as_str() == "PENDING").count();
        let running = q.len() - pending;
        let finished: Vec<usize> = (0..n).filter(|i| !q.contains_key(i)).collect();
        let done = finished.iter().filter(|&&i| store.has_result(&job.keys[i])).count();
        let failed = finished.len() - done;
        bar.set_position((done + failed) as u64);
        bar.set_message(format!("pending {pending} running {running} done {done} failed {failed}"));
        if q.is_empty() {
            break;
        }
        std::thread::sleep(poll);
    }
    bar.finish_and_clear();
    let states = completed_states(&job.job_id);
    for (i, key) in job.keys.iter().enumerate() {
        let ok = store.has_result(key);
        let state = states.get(&i).cloned().unwrap_or_else(|| if ok { "COMPLETED".into() } else { "ENDED".into() });
        if !ok {
            let log = log_path(out, Runner::Slurm, job.round, i);
            report_missing(&format!("slurm: unit {key} (array task {}_{i})", job.job_id), &state, &log);
        }
        job.states.insert(i, state);
    }
    Ok(())
}

/// One pass of the script in collecting mode.
struct Pass {
    complete: bool,
    error: Option<String>,
    units: Vec<UnitSpec>,
    stored: usize,
    blocked: usize,
    prints: Vec<String>,
}

fn pass(script: &Path, exp: &ExperimentContext, store: &UnitStore, started: Instant) -> Pass {
    let col = Arc::new(Collector::new(store.clone()));
    let ctx = ExperimentContext { executor: Executor::Collect(col.clone()), quiet: true, ..exp.clone() };
    let r = run_script_since(script, ctx, started);
    let st = col.take();
    Pass { complete: r.is_ok() && st.placeholders == 0, error: r.err().map(|e| e.to_string()), units: st.units, stored: st.stored, blocked: st.blocked, prints: st.prints }
}

/// Minutes for `--time`: twice the slowest unit's estimate plus 10 minutes.
fn time_request(units: &[UnitSpec], cpus: usize) -> String {
    let s = units.iter().map(|u| u.estimate_s).fold(0.0, f64::max) / cpus.max(1) as f64;
    format!("{}", ((2.0 * s + 600.0) / 60.0).ceil() as u64)
}

fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn submit(out: &Path, exp: &ExperimentContext, cfg: &SlurmConfig, round: usize, units: &[UnitSpec], script: &Path) -> Result<JobRecord, String> {
    let dir = driver_dir(out, Runner::Slurm);
    let keys: Vec<String> = units.iter().map(|u| u.key.clone()).collect();
    let list = dir.join(format!("round-{round}.keys"));
    write_atomic(&list, format!("{}\n", keys.join("\n")).as_bytes()).map_err(|e| format!("cannot write {}: {e}", list.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this executable to run the units with: {e}"))?;
    let stem = script.file_stem().and_then(|s| s.to_str()).unwrap_or("experiment");
    let mut lines = vec!["#!/bin/bash".to_string(), format!("#SBATCH --job-name=metatamp-{stem}")];
    let array = match cfg.max_parallel {
        Some(m) => format!("0-{}%{m}", units.len() - 1),
        None => format!("0-{}", units.len() - 1),
    };
    lines.push(format!("#SBATCH --array={array}"));
    lines.push(format!("#SBATCH --output={}", dir.join("logs").join(format!("round-{round}-%a.log")).display()));
    lines.push(format!("#SBATCH --time={}", cfg.time.clone().unwrap_or_else(|| time_request(units, cfg.cpus))));
    lines.push(format!("#SBATCH --mem={}", cfg.mem));
    lines.push(format!("#SBATCH --cpus-per-task={}", cfg.cpus));
    if let Some(p) = &cfg.partition {
        lines.push(format!("#SBATCH --partition={p}"));
    }
    for a in &cfg.extra {
        lines.push(format!("#SBATCH {a}"));
    }
    lines.push("# One array task per unit of the experiment (docs/cluster.md).".into());
    lines.push("export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"".into());
    // -v: the unit's log says what it did (resumed from a checkpoint, wrote a file).
    let mut cmd = vec![sh_quote(&exe.display().to_string()), "-v".to_string()];
    for d in &exp.plugin_dirs {
        let d = std::fs::canonicalize(d).unwrap_or_else(|_| d.clone());
        cmd.push(format!("--plugin-dir {}", sh_quote(&d.display().to_string())));
    }
    cmd.push(format!("unit {} --list {} --index \"$SLURM_ARRAY_TASK_ID\"", sh_quote(&out.display().to_string()), sh_quote(&list.display().to_string())));
    lines.push(format!("exec {}", cmd.join(" ")));
    let batch = dir.join(format!("round-{round}.sbatch"));
    write_atomic(&batch, format!("{}\n", lines.join("\n")).as_bytes()).map_err(|e| format!("cannot write {}: {e}", batch.display()))?;
    let r = Command::new("sbatch").arg("--parsable").arg(&batch).output().map_err(|e| format!("cannot run sbatch: {e}"))?;
    if !r.status.success() {
        return Err(format!("sbatch {} failed: {}", batch.display(), String::from_utf8_lossy(&r.stderr).trim()));
    }
    let id = String::from_utf8_lossy(&r.stdout).trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() {
        return Err(format!("sbatch {} printed no job id", batch.display()));
    }
    Ok(JobRecord { job_id: id, round, keys, states: BTreeMap::new() })
}

/// Runs a round's units as `jobs` child processes of this binary, at most
/// `jobs` at a time, each logging to its own file; the returned record has
/// the final states (COMPLETED, or FAILED with the exit status).
fn run_local(out: &Path, exp: &ExperimentContext, jobs: usize, round: usize, units: &[UnitSpec]) -> Result<JobRecord, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this executable to run the units with: {e}"))?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / jobs.max(1)).max(1);
    let keys: Vec<String> = units.iter().map(|u| u.key.clone()).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let states = std::sync::Mutex::new(BTreeMap::new());
    let bar = if exp.quiet { ProgressBar::hidden() } else { ProgressBar::new(keys.len() as u64) };
    bar.set_style(ProgressStyle::with_template("{prefix:24} [{bar:30}] {pos}/{len} units ({elapsed}, eta {eta})").expect("static template").progress_chars("=> "));
    bar.set_prefix(format!("round {round}, {jobs} jobs"));
    std::thread::scope(|s| {
        for _ in 0..jobs.min(keys.len()) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(key) = keys.get(i) else { break };
                    let log = log_path(out, Runner::Local { jobs }, round, i);
                    let state = match std::fs::File::create(&log).and_then(|f| Ok((f.try_clone()?, f))) {
                        Err(e) => format!("FAILED (cannot write {}: {e})", log.display()),
                        Ok((o, e)) => {
                            let mut c = Command::new(&exe);
                            for d in &exp.plugin_dirs {
                                c.arg("--plugin-dir").arg(d);
                            }
                            match c.arg("-v").arg("unit").arg(out).arg("--key").arg(key).env("RAYON_NUM_THREADS", threads.to_string()).stdin(std::process::Stdio::null()).stdout(o).stderr(e).status() {
                                Ok(st) if st.success() => "COMPLETED".to_string(),
                                Ok(st) => format!("FAILED ({st})"),
                                Err(e) => format!("FAILED (cannot start: {e})"),
                            }
                        }
                    };
                    states.lock().unwrap_or_else(|p| p.into_inner()).insert(i, state);
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    let states = states.into_inner().unwrap_or_else(|p| p.into_inner());
    let store = UnitStore::new(out);
    for (i, key) in keys.iter().enumerate() {
        if !store.has_result(key) {
            let log = log_path(out, Runner::Local { jobs }, round, i);
            report_missing(&format!("jobs: unit {key}"), states.get(&i).map_or("?", String::as_str), &log);
        }
    }
    Ok(JobRecord { job_id: format!("local-{round}"), round, keys, states })
}

/// Runs an experiment script through Slurm (module docs).
pub fn run(script: &Path, exp: &ExperimentContext, cfg: &SlurmConfig) -> Result<(), String> {
    std::fs::create_dir_all(&exp.out_dir).map_err(|e| format!("the output folder {} cannot be created: {e}", exp.out_dir.display()))?;
    let out = std::fs::canonicalize(&exp.out_dir).map_err(|e| format!("{}: {e}", exp.out_dir.display()))?;
    match cfg.runner {
        Runner::Slurm => preflight(&out)?,
        Runner::Local { .. } => {
            if cfg.detach {
                return Err("--detach needs --executor slurm (local jobs end with the driver)".into());
            }
            writable(&out, cfg.runner)?
        }
    }
    let exp = ExperimentContext { out_dir: out.clone(), ..exp.clone() };
    let store = UnitStore::new(&out);
    let mut state = DriverState::load(&out, cfg.runner)?;
    let started = Instant::now();
    let tag = match cfg.runner {
        Runner::Slurm => "slurm",
        Runner::Local { .. } => "jobs",
    };
    let say = |s: String| {
        if !exp.quiet {
            eprintln!("{s}");
        }
    };
    loop {
        // This folder's arrays still queued (an earlier, detached run).
        for j in 0..state.jobs.len() {
            if state.jobs[j].states.is_empty() {
                let mut job = state.jobs[j].clone();
                if !queued(&job.job_id)?.is_empty() {
                    say(format!("{tag}: waiting for job {} (round {}, {} units)", job.job_id, job.round, job.keys.len()));
                }
                wait(&out, &store, &mut job, exp.quiet, cfg.poll)?;
                state.jobs[j] = job;
                state.save(&out, cfg.runner)?;
            }
        }
        let p = pass(script, &exp, &store, started);
        if p.complete {
            for l in &p.prints {
                println!("{l}");
            }
            let n: usize = state.jobs.iter().map(|j| j.keys.len()).sum();
            say(format!("{tag}: every unit's result is stored ({} read; {n} unit runs in {} rounds)", p.stored, state.jobs.len()));
            return Ok(());
        }
        if p.units.is_empty() && p.blocked == 0 {
            return Err(p.error.unwrap_or_else(|| "the script stopped without finishing".into()));
        }
        let (running, todo): (Vec<UnitSpec>, Vec<UnitSpec>) = p.units.into_iter().partition(|u| store.is_running(&u.key));
        if todo.is_empty() {
            if running.is_empty() {
                let why = p.error.map(|e| format!(" (the pass stopped at: {e})")).unwrap_or_default();
                return Err(format!("the script waits on {} results that no unit produces{why}", p.blocked));
            }
            say(format!("{tag}: {} units are running elsewhere (their locks are held); waiting", running.len()));
            std::thread::sleep(cfg.poll);
            continue;
        }
        for u in &todo {
            let a = state.attempts.get(&u.key).copied().unwrap_or(0);
            if a > cfg.retries {
                let last = state.jobs.iter().rev().find_map(|j| j.keys.iter().position(|k| k == &u.key).map(|i| (j.round, i)));
                let log = last.map(|(r, i)| log_path(&out, cfg.runner, r, i).display().to_string()).unwrap_or_else(|| "(none)".into());
                return Err(format!("unit {} ({} at {}) was submitted {a} time{} without a result; last log {log}; fix the cause and run again (raise --slurm-retries to try more)", u.key, u.func, u.origin, if a == 1 { "" } else { "s" }));
            }
        }
        for u in &todo {
            store.write_spec(u)?;
        }
        let round = state.jobs.len();
        let job = match cfg.runner {
            Runner::Slurm => submit(&out, &exp, cfg, round, &todo, script)?,
            Runner::Local { jobs } => run_local(&out, &exp, jobs, round, &todo)?,
        };
        for u in &todo {
            *state.attempts.entry(u.key.clone()).or_insert(0) += 1;
        }
        say(format!("{tag}: submitted job {} (round {round}): {} units ({} results stored, {} waiting on them)", job.job_id, todo.len(), p.stored, p.blocked));
        state.jobs.push(job);
        state.save(&out, cfg.runner)?;
        if cfg.detach {
            println!("submitted job {} with {} units; run the same command again to collect the results", state.jobs[round].job_id, todo.len());
            return Ok(());
        }
    }
}
