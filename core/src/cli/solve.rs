//! Options shared by `plan` and `eval`: the domain, the problem, the strategy,
//! the motion planner and the search budget.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};

use metatamp::plugin_api::{MotionPlanner, PlannerParams};
use metatamp_tamp::Domain;
use metatamp_tamp::eval::StrategySpec;
use metatamp_tamp::search::SearchConfig;

use super::Global;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StrategyName {
    /// The random conditional sampler baseline.
    Random,
    /// The domain script's hand-crafted, task-agnostic specializers.
    Handcrafted,
    /// Learned specializers from a checkpoint (`--specializers FILE`).
    Learned,
}

#[derive(Debug, Clone, Args)]
pub struct SolveArgs {
    /// Domain script.
    #[arg(long, value_name = "FILE", default_value = "domains/tabletop.rhai")]
    pub domain: PathBuf,
    /// Number of objects.
    #[arg(long, default_value_t = 3)]
    pub objects: usize,
    /// How continuous parameters are chosen.
    #[arg(long, value_enum, default_value_t = StrategyName::Handcrafted)]
    pub strategy: StrategyName,
    /// Learned strategy: the specializers (a `meta-train` or `adapt` checkpoint).
    #[arg(long, value_name = "FILE")]
    pub specializers: Option<PathBuf>,
    /// Random strategy: fresh samples per search node before backtracking.
    #[arg(long, default_value_t = 3)]
    pub samples_per_step: usize,
    /// Motion planner plugin (`rrt-connect`, `ompl:RRTConnect`, ...).
    #[arg(long, default_value_t = metatamp::training::DEFAULT_PLANNER.to_string())]
    pub planner: String,
    /// Planner parameters, `name=value`, comma-separated or repeated.
    #[arg(long = "planner-param", value_name = "NAME=VALUE")]
    pub planner_params: Vec<String>,
    /// Seed of everything stochastic.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Wall-clock limit per problem, seconds (the paper: 30).
    #[arg(long, default_value_t = SearchConfig::default().timeout.as_secs_f64())]
    pub timeout: f64,
    /// Cap on motion-planner calls per problem.
    #[arg(long)]
    pub max_motion_calls: Option<u64>,
    /// Cap on search effort (skeletons + θ candidates) per problem: the
    /// compute-comparable budget; `per-object:K` means K × objects.
    #[arg(long, value_name = "N|per-object:K")]
    pub max_effort: Option<String>,
    /// Joint-space distance between collision checks along motions (rad).
    #[arg(long, default_value_t = SearchConfig::default().motion_resolution)]
    pub resolution: f64,
    /// RRT-Connect restarts before a motion is judged infeasible.
    #[arg(long, default_value_t = SearchConfig::default().motion_restarts)]
    pub motion_restarts: u64,
    /// RRT-Connect tree extensions per restart (with --motion-restarts, the
    /// planner's allotment before a motion is judged infeasible).
    #[arg(long, default_value_t = SearchConfig::default().motion_iterations)]
    pub motion_iterations: u64,
    /// How motions are checked: `certified` (conservative advancement: no
    /// collision between checked states) or `discrete` (states
    /// `--resolution` apart, re-checked 4× finer; can step over a graze).
    #[arg(long, default_value_t = metatamp_tamp::search::MotionCheckKind::Certified, value_name = "certified|discrete")]
    pub motion_check: metatamp_tamp::search::MotionCheckKind,
    /// The certified check's tolerance (m): a checked state closer than this
    /// to contact refuses the motion. In (0, 0.001].
    #[arg(long, default_value_t = metatamp_world::collision::DEFAULT_CERTIFIED_TOLERANCE, value_name = "M")]
    pub certified_tolerance: f64,
    /// IK spends its restarts on an arm configuration clear of itself when
    /// the first solution folds the arm into itself (`false`: the first
    /// solution, whatever it hits).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    pub ik_avoid_self_collision: bool,
}

/// `--resolution` bounds (rad): finer makes every motion check crawl, coarser
/// steps over whole links. The validator has its own limits
/// ([`metatamp_tamp::validate::MAX_VALIDATION_RESOLUTION`]).
pub const MIN_RESOLUTION: f64 = 1e-4;
pub const MAX_RESOLUTION: f64 = 0.2;

impl SolveArgs {
    /// The input files these options name (for [`super::check_outputs`]).
    pub fn inputs(&self) -> Vec<(&'static str, &std::path::Path)> {
        let mut v: Vec<(&'static str, &std::path::Path)> = vec![("--domain", self.domain.as_path())];
        v.extend(self.specializers.iter().map(|p| ("--specializers", p.as_path())));
        v
    }

    pub fn load_domain(&self) -> anyhow::Result<Domain> {
        Domain::load(&self.domain).map_err(|e| anyhow::anyhow!("{e}"))
    }

    pub fn strategy(&self, global: &Global) -> anyhow::Result<StrategySpec> {
        if let (Some(p), false) = (&self.specializers, matches!(self.strategy, StrategyName::Learned)) {
            anyhow::bail!("--specializers {} is only used by --strategy learned (this run's strategy would ignore it)", p.display());
        }
        Ok(match self.strategy {
            StrategyName::Random => {
                anyhow::ensure!(self.samples_per_step >= 1, "--samples-per-step must be at least 1");
                StrategySpec::Random { samples_per_step: self.samples_per_step }
            }
            StrategyName::Handcrafted => StrategySpec::Handcrafted,
            StrategyName::Learned => self.learned_strategy(global)?,
        })
    }

    /// Loads `--specializers` (its backend found on --plugin-dir, METATAMP_PLUGIN_PATH or
    /// next to the executable).
    fn learned_strategy(&self, global: &Global) -> anyhow::Result<StrategySpec> {
        let path = self.specializers.as_ref().ok_or_else(|| anyhow::anyhow!("--strategy learned needs --specializers FILE (from `metatamp meta-train` or `metatamp adapt`)"))?;
        let domain = self.load_domain()?;
        let ck = metatamp_tamp::learn::Checkpoint::load(path)?;
        anyhow::ensure!(ck.n_objects == self.objects, "{}: the specializers were trained at {} objects; use --objects {}", path.display(), ck.n_objects, ck.n_objects);
        let backend = metatamp::specializer::open_backend(&ck.backend, &global.plugin_dirs).with_context(|| format!("cannot open specializer backend `{}`", ck.backend))?;
        let set = ck.restore(path, &domain, backend)?;
        Ok(StrategySpec::Learned { set: metatamp_tamp::learn::SharedSpecializers::new(set) })
    }

    pub fn params(&self) -> anyhow::Result<PlannerParams> {
        let mut all = PlannerParams::default();
        for p in &self.planner_params {
            let parsed = PlannerParams::parse(p).map_err(|e| anyhow::anyhow!(e))?;
            all.0.extend(parsed.0);
        }
        Ok(all)
    }

    pub fn search_config(&self) -> anyhow::Result<SearchConfig> {
        metatamp_tamp::problem::check_object_count(self.objects).map_err(|e| anyhow::anyhow!("--objects: {e}"))?;
        anyhow::ensure!(
            (MIN_RESOLUTION..=MAX_RESOLUTION).contains(&self.resolution),
            "--resolution {} rad is outside [{MIN_RESOLUTION}, {MAX_RESOLUTION}] (joint-space distance between collision checks; the default is 0.02)",
            metatamp_tamp::search::show_number(self.resolution)
        );
        anyhow::ensure!(
            self.certified_tolerance > 0.0 && self.certified_tolerance <= 1e-3,
            "--certified-tolerance {} m is outside (0, 0.001] (the default is {})",
            metatamp_tamp::search::show_number(self.certified_tolerance),
            metatamp_world::collision::DEFAULT_CERTIFIED_TOLERANCE
        );
        anyhow::ensure!(self.motion_iterations >= 1, "--motion-iterations must be at least 1");
        Ok(SearchConfig {
            motion_check: self.motion_check,
            certified_tolerance: self.certified_tolerance,
            timeout: metatamp_tamp::search::time_limit(self.timeout, "--timeout").map_err(anyhow::Error::msg)?,
            max_motion_calls: self.max_motion_calls,
            max_effort: self.effort_cap()?,
            motion_resolution: self.resolution,
            motion_restarts: self.motion_restarts,
            motion_iterations: self.motion_iterations,
            seed: self.seed,
            ik: metatamp_tamp::search::IkOptionsConfig { avoid_self_collision: self.ik_avoid_self_collision, ..SearchConfig::default().ik },
            ..SearchConfig::default()
        })
    }

    pub fn effort_cap(&self) -> anyhow::Result<Option<usize>> {
        let Some(s) = &self.max_effort else { return Ok(None) };
        let parsed = match s.strip_prefix("per-object:") {
            Some(k) => k.parse::<usize>().ok().map(|k| k * self.objects),
            None => s.parse::<usize>().ok(),
        };
        parsed.filter(|n| *n > 0).map(Some).ok_or_else(|| anyhow::anyhow!("--max-effort must be a positive integer or per-object:K, got `{s}`"))
    }

    /// Opens the planner once (so a wrong name fails before any work).
    pub fn open_planner(&self, global: &Global) -> anyhow::Result<Box<dyn MotionPlanner>> {
        let params = self.params()?;
        metatamp::plugin::open_planner(&self.planner, &params, self.seed, &global.plugin_dirs)
            .with_context(|| format!("cannot open motion planner `{}`", self.planner))
    }
}
