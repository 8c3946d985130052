//! `praxis pretrain`: demonstrations → skills. Records (or reuses) the dataset, trains
//! the skill VAE, the prior and the BC policies, and caches the skills file by the content
//! hash of its inputs (dataset bytes, settings, format), so a second call is instant.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use praxis_actor::safetensors::Tensors;
use praxis_learner::error::PretrainError;
use praxis_learner::skills::{BcExpert, Demos, ExpertRollouts, PretrainConfig, RolloutPolicy, pretrain, pretrain_multires};
use praxis_proto::config::{Algo, Dataset, Task};
use praxis_proto::skills::{SKILLS_FORMAT, SkillsFile};

#[derive(Debug, Args, Clone)]
pub struct PretrainArgs {
    /// The demonstrations (recorded by `praxis demos` unless cached); their seed also
    /// seeds the training.
    #[command(flatten)]
    pub demos: crate::demos::DemosArgs,
    /// Gradient steps of the skill VAE.
    #[arg(long, default_value_t = 3000)]
    pub steps: u64,
    /// Gradient steps of each task's behaviour cloning (for ppo_bc).
    #[arg(long, default_value_t = 1500)]
    pub bc_steps: u64,
    /// DAgger rounds after the behaviour cloning (0: clone the demonstrations only). Each
    /// runs 100 source episodes with the policy cloned so far, labels the states it visits
    /// with the scripted controller's action and trains 1000 more steps on everything.
    #[arg(long, default_value_t = 4)]
    pub dagger_rounds: u32,
    /// DAgger rounds for the skills after their training on the demonstrations (0: the
    /// demonstrations only, as in the DSR paper). Each runs 100 source episodes per task
    /// with the skills as the policy (z from the prior every H steps), labels the visited
    /// states with the scripted controller's action and trains the VAE and the prior 750
    /// more steps on the demonstrations' and all visited windows. One resolution only.
    /// An interactive expert the paper does not have: `praxis bench learn`'s labelled
    /// arms `<algo>_skill_dagger` use [`LABELLED_SKILL_DAGGER_ROUNDS`].
    #[arg(long, default_value_t = 0)]
    pub skill_dagger_rounds: u32,
    /// Skill horizon H.
    #[arg(long, default_value_t = 10)]
    pub horizon: usize,
    /// Skill libraries at several horizons, ascending (e.g. 5,10,20): L VAEs with shared
    /// trunks trained in one pass, for `multires` and `multires_dsr`. One horizon is the
    /// same as --horizon.
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    pub horizons: Option<Vec<usize>>,
    /// Latent size n_z.
    #[arg(long, default_value_t = 4)]
    pub latent: usize,
    /// β of the KL term.
    #[arg(long, default_value_t = 1e-4)]
    pub beta: f64,
}

impl PretrainArgs {
    /// The defaults of the command line, for `dataset`.
    pub fn defaults(dataset: Dataset) -> Self {
        Self {
            demos: crate::demos::DemosArgs {
                dataset,
                episodes: crate::demos::EPISODES,
                seed: 1,
                workers: None,
                cache_dir: PathBuf::from(CACHE_DIR),
            },
            steps: 3000,
            bc_steps: 1500,
            dagger_rounds: 4,
            skill_dagger_rounds: 0,
            horizon: 10,
            horizons: None,
            latent: 4,
            beta: 1e-4,
        }
    }

    /// The defaults of the command line for skills of `horizons` (several: a
    /// multi-resolution file).
    pub fn with_horizons(dataset: Dataset, horizons: &[usize]) -> Self {
        match horizons {
            [h] => Self { horizon: *h, ..Self::defaults(dataset) },
            _ => Self { horizons: Some(horizons.to_vec()), ..Self::defaults(dataset) },
        }
    }

    /// The defaults for the skills of `task` (of its dataset, from its demonstrations
    /// alone) at `horizons`.
    pub fn for_task(task: Task, horizons: &[usize]) -> anyhow::Result<Self> {
        let dataset = task.info().dataset.with_context(|| format!("task {task} has no demonstrations"))?;
        Ok(Self::with_horizons(dataset, horizons))
    }

    /// The horizons of a multi-resolution pretraining, if it is one.
    fn multires(&self) -> Option<&[usize]> {
        self.horizons.as_deref().filter(|h| h.len() > 1)
    }

    fn config(&self) -> PretrainConfig {
        PretrainConfig {
            horizon: match self.horizons.as_deref() {
                Some([h]) => *h,
                _ => self.horizon,
            },
            latent_dim: self.latent,
            beta: self.beta,
            steps: self.steps,
            bc_steps: self.bc_steps,
            dagger_rounds: self.dagger_rounds,
            skill_dagger_rounds: self.skill_dagger_rounds,
            seed: self.demos.seed,
            ..PretrainConfig::default()
        }
    }
}

/// The cache of demonstrations and skills `praxis pretrain` fills, and `praxis serve`'s
/// default skills root.
pub const CACHE_DIR: &str = ".praxis-cache";

/// The skills' DAgger rounds of the labelled arms that get the scripted controller as an
/// interactive expert (`praxis bench learn`'s `<algo>_skill_dagger`): the rounds that make
/// the hook and pyramid_stack skills a usable start (docs/defaults.md).
pub const LABELLED_SKILL_DAGGER_ROUNDS: u32 = 4;

/// The horizons of the multi-resolution skills `praxis pretrain` makes for the
/// multi-resolution algos unless told otherwise (docs/algorithms.md, multi-resolution skills).
pub const MULTIRES_HORIZONS: [usize; 3] = [5, 10, 20];

/// The default skill horizons of `algo`: [`MULTIRES_HORIZONS`] for the multi-resolution
/// algos, DSR's H = 10 for the others.
pub fn default_horizons(algo: Algo) -> Vec<usize> {
    if algo.is_multires() { MULTIRES_HORIZONS.to_vec() } else { vec![praxis_proto::config::defaults::SKILL_HORIZON as usize] }
}

/// The skills file for `task`: `given`, or the one `praxis pretrain` makes (or reuses) with
/// its defaults from the task's dataset for `algo`'s horizons.
pub fn skills_for(task: Task, given: Option<&Path>, algo: Algo) -> anyhow::Result<String> {
    skills_with_horizons(task, given, &default_horizons(algo), 0, crate::demos::EPISODES)
}

/// As [`skills_for`], for skills of `horizons`, made where none is given from `episodes`
/// of the task's dataset with `skill_dagger_rounds` of the skills' DAgger.
pub fn skills_with_horizons(
    task: Task,
    given: Option<&Path>,
    horizons: &[usize],
    skill_dagger_rounds: u32,
    episodes: u64,
) -> anyhow::Result<String> {
    if let Some(path) = given {
        return Ok(std::path::absolute(path)?.display().to_string());
    }
    let mut args = PretrainArgs { skill_dagger_rounds, ..PretrainArgs::for_task(task, horizons)? };
    args.demos.episodes = episodes;
    Ok(run(&args)?.display().to_string())
}

/// Part of the cache key: bumped whenever pretraining computes other numbers from the same
/// dataset and settings, so skills cached by an older build are made again rather than
/// reused (a fresh clone and a warm cache would train on different skills). 2: the
/// networks' own tanh (`praxis_policy::nets::tanh`).
const NUMERICS: u32 = 2;

fn cached(path: &Path, dataset_crc32: u32) -> Option<SkillsFile> {
    let file = SkillsFile::read(path).ok()?;
    (file.meta.dataset_crc32 == dataset_crc32).then_some(file)
}

/// Runs `praxis pretrain`; returns the skills file's path.
pub fn run(args: &PretrainArgs) -> anyhow::Result<PathBuf> {
    let kind = args.demos.dataset;
    check(args)?;
    let data_path = crate::demos::run(args.demos.clone())?;
    let bytes = std::fs::read(&data_path).with_context(|| format!("reading {}", data_path.display()))?;
    let dataset_crc32 = crc32fast::hash(&bytes);
    let config = args.config();
    // A one-resolution key is what it was before multi-resolution files existed.
    let resolutions = args.multires().map_or(String::new(), |h| format!("|horizons {h:?}"));
    let key = crc32fast::hash(format!("{SKILLS_FORMAT}|{NUMERICS}|{}|{dataset_crc32:08x}|{config:?}{resolutions}", kind.name()).as_bytes());
    let dir = args.demos.cache_dir.join("skills").join(format!("{}-{key:08x}", kind.name()));
    let path = dir.join("skills.bin");
    if let Some(file) = cached(&path, dataset_crc32) {
        println!("cached skills: {} (validation reconstruction MSE {:.4})", path.display(), file.meta.validation.reconstruction_mse);
        return Ok(std::path::absolute(&path)?);
    }
    let tensors = Tensors::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", data_path.display()))?;
    let obs = tensors.f32("obs").map_err(|e| anyhow::anyhow!("obs: {e}"))?;
    let actions = tensors.f32("actions").map_err(|e| anyhow::anyhow!("actions: {e}"))?;
    let episode_ends = tensors.i64("episode_ends").map_err(|e| anyhow::anyhow!("episode_ends: {e}"))?;
    let task_id = tensors.i32("task_id").map_err(|e| anyhow::anyhow!("task_id: {e}"))?;
    let task_names: Vec<String> = Task::ALL.iter().map(|t| t.to_string()).collect();
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &episode_ends, task_id: &task_id, obs_dim: kind.obs_dim(), act_dim: 4 };

    let bar = crate::progress::Progress::new("pretrain");
    let started = std::time::Instant::now();
    // A phase without a loss (the expert's episodes, validation) passes NaN.
    let mut progress = |name: &str, step, total, loss: f64| bar.update(name, step, total, (!loss.is_nan()).then_some(loss));
    let out = match args.multires() {
        Some(horizons) => {
            pretrain_multires(&demos, &task_names, kind.name(), dataset_crc32, &config, horizons, Some(&mut ScriptedExpert), &mut progress)
        }
        None => pretrain(&demos, &task_names, kind.name(), dataset_crc32, &config, Some(&mut ScriptedExpert), &mut progress),
    }
    .map_err(|e| anyhow::anyhow!("{}: {e}", data_path.display()))?;
    bar.finish();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = dir.join("skills.bin.tmp");
    std::fs::write(&tmp, &out.file).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    print_validation(&path, &out.meta, started.elapsed().as_secs_f64());
    Ok(std::path::absolute(&path)?)
}

/// The arguments' ranges, each failure naming its flag and value.
fn check(args: &PretrainArgs) -> anyhow::Result<()> {
    if args.horizon == 0 || args.horizon > 1024 {
        bail!("--horizon {}: must be in 1..=1024", args.horizon);
    }
    if let Some(horizons) = &args.horizons {
        let ascending = horizons.windows(2).all(|w| w[0] < w[1]);
        if horizons.is_empty() || horizons.len() > 8 || !ascending || horizons.iter().any(|&h| h == 0 || h > 1024) {
            bail!("--horizons {horizons:?}: must be 1 to 8 ascending horizons in 1..=1024");
        }
    }
    if args.latent == 0 || args.latent > 256 {
        bail!("--latent {}: must be in 1..=256", args.latent);
    }
    if args.dagger_rounds > 64 {
        bail!("--dagger-rounds {}: must be in 0..=64", args.dagger_rounds);
    }
    let rounds = args.skill_dagger_rounds;
    if rounds > 64 {
        bail!("--skill-dagger-rounds {rounds}: must be in 0..=64");
    }
    if rounds > 0 && args.multires().is_some() {
        bail!("--skill-dagger-rounds {rounds}: the skills' DAgger is built for one resolution, not --horizons {:?}", args.horizons);
    }
    if !(args.beta.is_finite() && args.beta >= 0.0) {
        bail!("--beta {}: must be a finite number ≥ 0", args.beta);
    }
    Ok(())
}

/// What the held-out validation measured of a new skills file at `path`, made in `seconds`.
fn print_validation(path: &Path, meta: &praxis_proto::skills::SkillsMeta, seconds: f64) {
    let v = &meta.validation;
    println!(
        "skills: {} ({} segments held out, {:.0} s)\n  reconstruction MSE {:.4} (mean-action baseline {:.4}), KL {:.3}, prior NLL {:.3}",
        path.display(),
        v.segments,
        seconds,
        v.reconstruction_mse,
        v.mean_action_mse,
        v.kl,
        v.prior_nll
    );
    let resolutions: Vec<(String, &praxis_proto::skills::SkillsValidation)> = if meta.horizons.is_empty() {
        vec![(String::new(), v)]
    } else {
        meta.horizons.iter().map(|h| format!(" H = {h}")).zip(&meta.resolutions).collect()
    };
    for (label, r) in &resolutions {
        for (task, t) in &r.per_task {
            println!(
                "  {task}{label}: reconstruction MSE {:.4} (mean-action baseline {:.4}, {:.0} % of it), prior NLL {:.3}, {} segments",
                t.reconstruction_mse,
                t.mean_action_mse,
                100.0 * t.reconstruction_mse / t.mean_action_mse.max(f64::MIN_POSITIVE),
                t.prior_nll,
                t.segments
            );
        }
    }
    for (h, r) in meta.horizons.iter().zip(&meta.resolutions) {
        println!(
            "  H = {h:>3}: reconstruction MSE {:.4} (mean-action baseline {:.4}, {:.0} % of it), KL {:.3}, prior NLL {:.3}, {} segments",
            r.reconstruction_mse,
            r.mean_action_mse,
            100.0 * r.reconstruction_mse / r.mean_action_mse.max(f64::MIN_POSITIVE),
            r.kl,
            r.prior_nll,
            r.segments
        );
    }
    let success = |s: Option<&f64>| s.map_or(String::new(), |s| format!(", success {:.0} % of source episodes", 100.0 * s));
    for (task, mse) in &v.bc_mse {
        println!("  behaviour cloning {task} (ppo_bc): action MSE {mse:.4}{}", success(v.bc_success.get(task)));
    }
    for (task, mse) in &v.bc_dagger_mse {
        println!("  the same after DAgger {task} (ppo_bc_dagger): action MSE {mse:.4}{}", success(v.bc_dagger_success.get(task)));
    }
    for (task, success) in &v.skill_success {
        println!("  skills as the policy (z from the prior) {task}: success {:.0} % of source episodes", 100.0 * success);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_skills_made_for_a_task_come_from_its_datasets_demonstrations_alone() {
        // The same settings as `praxis pretrain --dataset D`, so the same cache entry: the main
        // job's skills are not made again.
        for task in [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack, Task::ComplexHook] {
            let made = PretrainArgs::for_task(task, &[10]).unwrap().config();
            assert_eq!(made.skill_dagger_rounds, 0, "{task}");
            let dataset = task.info().dataset.unwrap();
            assert_eq!(format!("{made:?}"), format!("{:?}", PretrainArgs::defaults(dataset).config()), "{task}");
        }
        assert_eq!(PretrainArgs::for_task(Task::PyramidStack, &MULTIRES_HORIZONS).unwrap().config().skill_dagger_rounds, 0);
        let reach = PretrainArgs::for_task(Task::Reach, &[10]).unwrap_err().to_string();
        assert!(reach.contains("reach has no demonstrations"), "{reach}");
    }
}

/// The scripted demonstration controllers as DAgger's expert, on each task's source
/// variant: here, where the learner's pretraining and the actor's controllers meet.
#[derive(Debug, Clone, Copy, Default)]
pub struct ScriptedExpert;

impl BcExpert for ScriptedExpert {
    fn rollouts(
        &mut self,
        task: usize,
        episodes: usize,
        beta: f64,
        seed: u64,
        policy: &mut RolloutPolicy<'_>,
    ) -> Result<ExpertRollouts, PretrainError> {
        let task =
            *praxis_proto::config::Task::ALL.get(task).ok_or_else(|| PretrainError::Expert(format!("task index {task}: no such task")))?;
        praxis_actor::scripted::expert_rollouts(task, praxis_actor::tasks::Variant::Source, episodes, beta, seed, policy)
            .map_err(PretrainError::Expert)
    }
}
