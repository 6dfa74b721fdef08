//! `metatamp migrate CKPT --from-domain OLD --domain NEW --out FILE`: a
//! checkpoint trained on one script, re-addressed to an edited copy of it
//! after [`Checkpoint::migrate`] has checked that the edit changes nothing
//! the networks see or mean (a checkpoint is otherwise tied to its script's
//! source hash, so even a comment would mean retraining).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use metatamp_tamp::Domain;
use metatamp_tamp::learn::Checkpoint;

use super::Global;

#[derive(Debug, Args)]
pub struct MigrateArgs {
    /// The checkpoint (written by meta-train or adapt).
    pub checkpoint: PathBuf,
    /// The script the checkpoint was trained on (its source hash must be the
    /// checkpoint's), e.g. `git show REV:domains/tabletop.rhai > old.rhai`.
    #[arg(long, value_name = "FILE")]
    pub from_domain: PathBuf,
    /// The edited script.
    #[arg(long, value_name = "FILE", default_value = "domains/tabletop.rhai")]
    pub domain: PathBuf,
    /// Where to write the migrated checkpoint (never the input).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Problems per task on which features and bases are compared.
    #[arg(long, default_value_t = 8)]
    pub problems: u64,
    /// Replace an existing `--out` file.
    #[arg(long)]
    pub force: bool,
}

pub fn run(_global: &Global, a: MigrateArgs) -> anyhow::Result<ExitCode> {
    super::check_outputs(&[("--out", a.out.as_path())], &[("CHECKPOINT", a.checkpoint.as_path()), ("--from-domain", a.from_domain.as_path()), ("--domain", a.domain.as_path())])?;
    anyhow::ensure!(a.force || !a.out.exists(), "--out {} exists (use --force to replace it)", a.out.display());
    let ck = Checkpoint::load(&a.checkpoint).map_err(|e| anyhow::anyhow!("{e}"))?;
    // The old script may predate declared tables (it then gets the paper's two).
    let from = Domain::load_legacy(&a.from_domain).map_err(|e| anyhow::anyhow!("--from-domain: {e}"))?;
    let to = Domain::load(&a.domain).map_err(|e| anyhow::anyhow!("--domain: {e}"))?;
    let (migrated, m) = ck.migrate(&a.checkpoint, &from, &to, a.problems).map_err(|e| anyhow::anyhow!("{e}"))?;
    migrated.save(&a.out).map_err(|e| anyhow::anyhow!("{e}"))?;
    println!(
        "{}: migrated from {} ({:016x}) to {} ({:016x}); checked {} tasks × {} problems at {} objects: {} feature and {} base calls equal bit for bit; wrote {}",
        a.checkpoint.display(),
        a.from_domain.display(),
        from.source_hash,
        a.domain.display(),
        to.source_hash,
        m.tasks,
        a.problems,
        ck.n_objects,
        m.feature_calls,
        m.base_calls,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
