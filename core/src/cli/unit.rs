//! `metatamp unit OUT (--key KEY | --list FILE --index I)`: run one unit of
//! an experiment (`metatamp::units`), as a Slurm array task does.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use super::Global;

#[derive(Debug, Args)]
pub struct UnitArgs {
    /// The experiment's output folder (holds `units/`).
    pub out: PathBuf,
    /// The unit's key (a file `units/KEY.unit.json`).
    #[arg(long, conflicts_with_all = ["list", "index"])]
    pub key: Option<String>,
    /// A file of unit keys, one per line (`slurm/round-R.keys`) ...
    #[arg(long, requires = "index", value_name = "FILE")]
    pub list: Option<PathBuf>,
    /// ... and the line to run (0-based: `$SLURM_ARRAY_TASK_ID`).
    #[arg(long, requires = "list", value_name = "I")]
    pub index: Option<usize>,
}

pub fn run(global: &Global, a: UnitArgs) -> anyhow::Result<ExitCode> {
    let key = match (&a.key, &a.list, a.index) {
        (Some(k), _, _) => k.clone(),
        (None, Some(list), Some(i)) => {
            let text = std::fs::read_to_string(list).map_err(|e| anyhow::anyhow!("{}: cannot read the unit list: {e}", list.display()))?;
            let keys: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
            keys.get(i).map(|k| k.trim().to_string()).ok_or_else(|| anyhow::anyhow!("{}: has {} units, no index {i}", list.display(), keys.len()))?
        }
        _ => anyhow::bail!("name the unit: --key KEY, or --list FILE --index I"),
    };
    let started = std::time::Instant::now();
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    eprintln!("unit {key}: starting on {} (pid {})", host.trim(), std::process::id());
    match metatamp::units::run_unit(&a.out, &key, &global.plugin_dirs) {
        Ok(true) => eprintln!("unit {key}: done in {:.1} s, result in {}", started.elapsed().as_secs_f64(), metatamp::units::UnitStore::new(&a.out).result_path(&key).display()),
        Ok(false) => eprintln!("unit {key}: its result was already stored; nothing to do"),
        Err(e) => anyhow::bail!("unit {key}: {e}"),
    }
    Ok(ExitCode::SUCCESS)
}
