//! The learning benchmarks and tools of the skill-based algorithms: `praxis bench learn`
//! (algos × seeds at one env-step budget, a table and one plot), `praxis bench transfer`
//! (policies trained on a source variant evaluated zero-shot on its downstream variant,
//! the HiPPO paper's Table 1), `praxis bench learner`
//! (samples/s of each update phase), `praxis probe-rnd` (DSR appendix D.4) and
//! `praxis plot` (learning curves of finished runs).

use praxis_proto::config::{Algo, Task, Variant};
use praxis_proto::registry::{MAIN_JOB, NAMED_VARIANTS};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use praxis_proto::grpc::{DsrOverrides, EpochMetrics, RunSpec};
use serde_json::json;

use crate::plot::{Axis, Series, write_curves, write_learning_curves};

mod claims;
mod dsr_claims;
mod learner;
mod probe;
mod table;
mod transfer;
mod with_without;

pub use learner::{LearnerBenchArgs, learner_bench};
pub(crate) use learner::{bench_python, bench_venv_python, script_json_lines};
pub use probe::{ProbeArgs, probe_rnd};
pub use table::{TableArgs, table};
pub use transfer::{TransferArgs, transfer};
pub use with_without::{WithWithoutArgs, with_without};

#[derive(Debug, Args)]
pub struct LearnArgs {
    /// Comma-separated tasks, or `all`: every task with demonstrations and the variant.
    #[arg(long, default_value = "slippery_push", value_delimiter = ',')]
    pub task: Vec<String>,
    /// The variant the arms train on: the DSR paper's shift by default; `downstream` is
    /// the shift the fresh-seed records ran, `source` where the demonstrations come from.
    #[arg(long, default_value = "paper")]
    pub variant: Variant,
    /// Comma-separated arms: an algo, or an arm with overrides of its own
    /// (`hippo+hippo.latents=0`), or an alias (`hippo_fixed_p` = hippo with a fixed period
    /// of 10; `hippo_adapt` = hippo adapting the skills file's skills), or a spec file
    /// (`@deploy/specs/hippo_gather/ppo.toml`, named by its stem; the bench's task, seeds,
    /// budget and steps per epoch replace the file's), or `all`: every algorithm. See [`Arm`].
    #[arg(long, default_value = "dsr,no_refinement,ppo", value_delimiter = ',')]
    pub algos: Vec<String>,
    /// Seeds per algo: `--first-seed` … `--first-seed` + N − 1.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// The first seed. Seeds on which defaults were tuned (1–3) are kept apart from
    /// those a reported table uses (from 101): see docs/results/README.md.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Env steps per run. The default is the main job's budget (500 epochs of 4096 steps),
    /// where dsr's curve on downstream slippery_push has flattened.
    #[arg(long, default_value_t = 2_048_000)]
    pub budget: u64,
    /// Run every run again, also those `--out` already holds completed with the same spec
    /// (by default those are reused, so an interrupted benchmark continues where it was).
    #[arg(long)]
    pub fresh: bool,
    #[arg(long, default_value_t = 4096)]
    pub steps_per_epoch: u64,
    /// Actor processes per run (default: available cores).
    #[arg(long)]
    pub actors: Option<u32>,
    /// Skills file (default: made or reused from the task's dataset).
    #[arg(long)]
    pub skills: Option<PathBuf>,
    /// Episodes of the dataset the arms' skills and clones are made from, where no
    /// --skills is given: the DSR paper's 40 000 by default (the fresh-seed records used 600).
    #[arg(long, default_value_t = crate::demos::EPISODES)]
    pub demos: u64,
    /// Folder of the runs, the table and the plot.
    #[arg(long, default_value = "bench-learn")]
    pub out: PathBuf,
    /// Override a spec field of every run: `--set dsr.rnd_c=0.02` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Episodes of each run's final evaluation: its last checkpoint, deterministic, on the
    /// same episodes for every arm of a seed (recorded in bench.json; a completed run
    /// without one is evaluated when its checkpoints are there); 0: none.
    #[arg(long, default_value_t = 100)]
    pub eval_episodes: u32,
}

/// The most episodes of a run's final evaluation.
pub const MAX_EVAL_EPISODES: u32 = 100_000;

/// A run's final evaluation, as bench.json records it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct FinalEval {
    /// The checkpoint's epoch.
    epoch: u32,
    episodes: u32,
    /// The evaluation's seed (`praxis evaluate --seed`): the run's seed + [`EVAL_SEED_OFFSET`].
    seed: u64,
    success_rate: f64,
    mean_return: f64,
}

/// The final evaluation of a run of seed s plays `praxis evaluate --seed s + 1000`'s
/// episodes: the same for every arm of that seed, none of them training's.
pub const EVAL_SEED_OFFSET: u64 = 1000;

/// The evaluation seed of a run's final checkpoint: its seed + [`EVAL_SEED_OFFSET`].
fn eval_seed(config: &praxis_proto::config::RunConfig) -> anyhow::Result<u64> {
    config.seed.checked_add(EVAL_SEED_OFFSET).with_context(|| format!("seed {}: no evaluation seed above it", config.seed))
}

/// The final evaluation of the run in `run_dir` on `episodes` episodes.
fn final_eval(run_dir: &Path, episodes: u32) -> anyhow::Result<FinalEval> {
    let config = praxis_proto::config::RunConfig::load(run_dir).map_err(|e| anyhow::anyhow!("{}: {e}", run_dir.display()))?;
    let seed = eval_seed(&config)?;
    let e = praxis_actor::evaluate::evaluate(&config, None, episodes, seed, None)
        .map_err(|e| anyhow::anyhow!("final evaluation of {}: {e}", run_dir.display()))?;
    Ok(FinalEval { epoch: e.epoch, episodes, seed, success_rate: e.success_rate, mean_return: e.mean_return })
}

/// Adds the final evaluation to the bench.json of a completed run that lacks one (or has
/// one of fewer episodes), where its checkpoints are: a committed record has none and
/// stays as it is. Only the `final_eval` field changes, and the file is replaced whole
/// (written beside it, then renamed), so a crash leaves the old record.
fn ensure_final_eval(run_dir: &Path, episodes: u32) -> anyhow::Result<()> {
    let path = run_dir.join("bench.json");
    let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
    let mut record: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).with_context(|| path.display().to_string())?;
    let recorded = record.get("final_eval").and_then(|v| serde_json::from_value::<FinalEval>(v.clone()).ok());
    if episodes == 0 || recorded.is_some_and(|e| e.episodes >= episodes) {
        return Ok(());
    }
    if praxis_proto::checkpoint::latest(run_dir).is_err() {
        eprintln!("{}: no checkpoint, so no final evaluation", run_dir.display());
        return Ok(());
    }
    record.insert("final_eval".into(), serde_json::to_value(final_eval(run_dir, episodes)?)?);
    let fresh = run_dir.join("bench.json.new");
    std::fs::write(&fresh, serde_json::to_string_pretty(&record)?)?;
    std::fs::rename(&fresh, &path)?;
    Ok(())
}

impl LearnArgs {
    /// The seeds of every arm, in order.
    fn seed_range(&self) -> std::ops::Range<u64> {
        self.first_seed..self.first_seed + self.seeds
    }

    /// "3 seeds (101–103)", as the tables name them.
    fn seeds_text(&self) -> String {
        match self.seeds {
            1 => format!("1 seed ({})", self.first_seed),
            n => format!("{n} seeds ({}–{})", self.first_seed, self.first_seed + n - 1),
        }
    }
}

/// One arm of a benchmark: an algo and spec overrides of its own, named by how it was
/// written. `algo[+key=value…]`, or a named variant of the registry
/// (`praxis_proto::registry::NAMED_VARIANTS`: `hippo_fixed_p`, the HiPPO paper's p = 10
/// ablation; `hippo_adapt`; `hippo_adapt_fixed_p`), or `<algo>_h<N>` (skills of horizon N),
/// or `<algo>_skill_dagger` (skills refined by the scripted controller as an interactive
/// expert, which the paper's arms do not have), or `@<spec file>[+key=value…]`: the file's
/// spec (its algo and settings), named by the file's stem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Arm {
    pub label: String,
    pub algo: Algo,
    pub sets: Vec<String>,
    /// The horizons of its skills (`<algo>_h<N>`: one of N steps); `None` = the algo's
    /// defaults ([`crate::pretrain::default_horizons`]).
    pub horizons: Option<Vec<usize>>,
    /// The skills' DAgger rounds of the skills made for it (`<algo>_skill_dagger`:
    /// [`crate::pretrain::LABELLED_SKILL_DAGGER_ROUNDS`]; otherwise none, as in the paper).
    pub skill_dagger_rounds: u32,
    /// The spec file it starts from; `None` = the built-in defaults.
    pub file: Option<PathBuf>,
}

impl Arm {
    /// The arm of spec file `path` with overrides `sets`, named by the file's stem (and
    /// the overrides, as other arms are).
    fn of_file(path: &str, sets: &[&str]) -> Result<Self, String> {
        let file = PathBuf::from(path);
        let spec = crate::spec_file::load(Some(&file), &[]).map_err(|e| format!("arm @{path}: {e:#}"))?;
        if spec.algo.is_empty() {
            return Err(format!("arm @{path}: the spec file names no algo"));
        }
        let algo = spec.algo.parse::<Algo>().map_err(|e| format!("arm @{path}: {e}"))?;
        let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).filter(|s| !s.is_empty());
        let stem = stem.ok_or_else(|| format!("arm @{path}: a spec file's path names the arm"))?;
        let label = std::iter::once(stem.as_str()).chain(sets.iter().copied()).collect::<Vec<_>>().join("+");
        let sets = sets.iter().map(|s| s.to_string()).collect();
        Ok(Self { label, algo, sets, horizons: None, skill_dagger_rounds: 0, file: Some(file) })
    }
}

impl std::str::FromStr for Arm {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let mut parts = text.split('+');
        let head = parts.next().unwrap_or_default();
        if let Some(path) = head.strip_prefix('@') {
            let sets: Vec<&str> = parts.collect();
            if let Some(bad) = sets.iter().find(|s| !s.contains('=')) {
                return Err(format!("arm {text:?}: {bad:?} is not key=value"));
            }
            return Self::of_file(path, &sets);
        }
        // `<algo>_h<N>`: the algo on one-resolution skills of horizon N (e.g. dsr_h5).
        let with_horizon = head.rsplit_once("_h").and_then(|(algo, h)| Some((algo.parse::<Algo>().ok()?, h.parse::<usize>().ok()?)));
        let with_expert = head.strip_suffix("_skill_dagger").and_then(|algo| algo.parse::<Algo>().ok());
        let (mut horizons, mut skill_dagger_rounds) = (None, 0);
        let named = NAMED_VARIANTS.iter().find(|v| v.name == head);
        let (algo, mut sets) = match head {
            _ if let Some(named) = named => (named.algo, named.sets.iter().map(|s| s.to_string()).collect()),
            _ if let Some(algo) = with_expert => {
                if algo.family() != praxis_proto::config::Family::Skill || algo.is_multires() {
                    return Err(format!("arm {text:?}: _skill_dagger takes a one-resolution skill algo"));
                }
                skill_dagger_rounds = crate::pretrain::LABELLED_SKILL_DAGGER_ROUNDS;
                (algo, Vec::new())
            }
            _ if with_horizon.is_some() => {
                let (algo, h) = with_horizon.expect("checked");
                if algo.family() != praxis_proto::config::Family::Skill || algo.is_multires() || !(1..=1024).contains(&h) {
                    return Err(format!("arm {text:?}: _h<N> takes a one-resolution skill algo and a horizon in 1..=1024"));
                }
                horizons = Some(vec![h]);
                (algo, Vec::new())
            }
            name => (
                name.parse::<Algo>().map_err(|e| {
                    let aliases: Vec<&str> = NAMED_VARIANTS.iter().map(|v| v.name).collect();
                    format!("{e}; or a named variant: {}, or <algo>_h<N> (e.g. dsr_h5), or <algo>_skill_dagger", aliases.join(", "))
                })?,
                Vec::new(),
            ),
        };
        for set in parts {
            if !set.contains('=') {
                return Err(format!("arm {text:?}: {set:?} is not key=value"));
            }
            sets.push(set.to_string());
        }
        Ok(Self { label: text.to_string(), algo, sets, horizons, skill_dagger_rounds, file: None })
    }
}

impl Arm {
    /// The arm's spec: its file's (or the defaults) with the algo, the overrides of `--set`,
    /// then the arm's own.
    fn spec(&self, global_sets: &[String]) -> anyhow::Result<RunSpec> {
        let sets: Vec<String> = global_sets.iter().chain(&self.sets).cloned().collect();
        let mut spec = crate::spec_file::load(self.file.as_deref(), &sets)?;
        spec.algo = self.algo.to_string();
        Ok(spec)
    }

    /// Its skills file for `task`: `given` (for arms without horizons or an expert of their
    /// own), or the one `praxis pretrain` makes for its horizons and skills' DAgger rounds,
    /// made once per both in `made`.
    fn skills(
        &self,
        task: Task,
        given: Option<&std::path::Path>,
        episodes: u64,
        made: &mut BTreeMap<(Vec<usize>, u32), String>,
    ) -> anyhow::Result<String> {
        let horizons = self.horizons.clone().unwrap_or_else(|| crate::pretrain::default_horizons(self.algo));
        if let (Some(given), None, 0) = (given, &self.horizons, self.skill_dagger_rounds) {
            return crate::pretrain::skills_with_horizons(task, Some(given), &horizons, 0, episodes);
        }
        let key = (horizons, self.skill_dagger_rounds);
        if let Some(path) = made.get(&key) {
            return Ok(path.clone());
        }
        let path = crate::pretrain::skills_with_horizons(task, None, &key.0, key.1, episodes)?;
        made.insert(key, path.clone());
        Ok(path)
    }

    /// Whether its runs need a skills file.
    fn needs_skills(&self, global_sets: &[String]) -> anyhow::Result<bool> {
        let spec = self.spec(global_sets)?;
        Ok(praxis_coordinator::spec::needs_skills(&spec))
    }
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("the tokio runtime should start")
}

/// Mean and (max − min) / 2 of `values`.
fn mean_spread(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    (mean, if values.is_empty() { 0.0 } else { (hi - lo) / 2.0 })
}

/// A figure as the tables print it (a rate in percent, a return as it is).
fn figure_text(axis: Axis, value: f64) -> String {
    match axis {
        Axis::SuccessRate => format!("{:.1}", 100.0 * value),
        Axis::Return => format!("{value:.2}"),
    }
}

/// The figure of a task on `axis`, smoothed over the last `window` epochs up to index `at`.
fn smoothed(epochs: &[EpochMetrics], at: usize, window: usize, axis: Axis) -> f64 {
    let from = (at + 1).saturating_sub(window);
    let slice = &epochs[from..=at];
    slice.iter().map(|e| axis.of_epoch(e)).sum::<f64>() / slice.len() as f64
}

/// Each run's final figure: the mean of its last 3 epochs (the tables' "final" figure).
fn finals(runs: &[Vec<EpochMetrics>], axis: Axis) -> Vec<f64> {
    runs.iter().filter(|r| !r.is_empty()).map(|r| smoothed(r, r.len() - 1, 3, axis)).collect()
}

/// The tasks of `--task`: names, or `all` (every task with demonstrations and `variant`).
fn resolve_tasks(names: &[String], variant: Variant) -> anyhow::Result<Vec<Task>> {
    let mut tasks = Vec::new();
    for name in names {
        let more: Vec<Task> = if name == "all" {
            Task::ALL.iter().copied().filter(|t| t.info().dataset.is_some() && t.variants().contains(&variant)).collect()
        } else {
            vec![name.parse::<Task>().map_err(|e| anyhow::anyhow!("--task: {e}; or all"))?]
        };
        for task in more {
            if !tasks.contains(&task) {
                tasks.push(task);
            }
        }
    }
    if tasks.is_empty() {
        bail!("--task: no task given");
    }
    Ok(tasks)
}

/// The arms of `--algos`: arms (see [`Arm`]), or `all` (every algorithm).
fn resolve_arms(names: &[String]) -> anyhow::Result<Vec<Arm>> {
    let mut arms: Vec<Arm> = Vec::new();
    for name in names {
        let more: Vec<Arm> = if name == "all" {
            Algo::ALL.iter().map(|a| a.name().parse::<Arm>().map_err(anyhow::Error::msg)).collect::<anyhow::Result<_>>()?
        } else {
            vec![name.parse::<Arm>().map_err(|e| anyhow::anyhow!("--algos: {e}; or all"))?]
        };
        for arm in more {
            match arms.iter().find(|a| a.label == arm.label) {
                None => arms.push(arm),
                // Runs and tables are named by label: one name, one arm.
                Some(same) if *same != arm => {
                    bail!("--algos: two arms named {:?} (a spec file's stem names its arm; rename one)", arm.label)
                }
                Some(_) => {}
            }
        }
    }
    Ok(arms)
}

/// What `bench.json` of a completed benchmark run records: the spec it ran (the `Debug`
/// text of its [`portable`] form, exact for every field), its epochs, its wall time and the
/// CRC-32 of its skills file's bytes (`None` for an algo without skills).
///
/// Where the run folder and the skills file lie is not part of it, so a benchmark folder
/// can be moved, committed (docs/results/benchmark) or copied to another machine and
/// still continue: the skills are matched by content, the run by its folder's name.
#[derive(serde::Serialize, serde::Deserialize)]
struct Completed {
    spec: String,
    epochs: u32,
    wall_s: f64,
    #[serde(default)]
    skills_crc32: Option<u32>,
    /// The machine it ran on ([`crate::machine::machine`]); records made before it was
    /// recorded have none.
    #[serde(default)]
    machine: Option<serde_json::Value>,
    /// What it learned from beyond its own env steps (`SkillsMeta::provenance`).
    #[serde(default)]
    provenance: Option<String>,
    /// The commit of the working tree it ran from (`git describe`), where git knew it.
    #[serde(default)]
    commit: Option<String>,
    /// Its final checkpoint's evaluation (`--eval-episodes`), where one was made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    final_eval: Option<FinalEval>,
}

impl Completed {
    /// The record of a run of `spec` in the benchmark folder `out`.
    fn of(spec: &RunSpec, wall_s: f64, out: &Path) -> anyhow::Result<Self> {
        Ok(Self {
            spec: format!("{:?}", portable(spec)),
            epochs: spec.epochs,
            wall_s,
            skills_crc32: skills_crc32(spec)?,
            machine: Some(crate::machine::machine()),
            provenance: Some(provenance(spec)?),
            commit: commit(out),
            final_eval: None,
        })
    }
}

/// What a run of `spec` learns from beyond its own env steps, as the tables name it.
fn provenance(spec: &RunSpec) -> anyhow::Result<String> {
    if spec.skills.is_empty() {
        return Ok("its own env steps only".into());
    }
    let algo: Algo = spec.algo.parse().map_err(|e| anyhow::anyhow!("{e}"))?;
    let path = Path::new(&spec.skills);
    let file = praxis_proto::skills::SkillsFile::read(path).map_err(anyhow::Error::msg)?;
    // A skills file of a cache (`<cache>/skills/<key>/skills.bin`) sits beside its dataset,
    // whose manifest says how many episodes it holds.
    let cache = path.parent().and_then(Path::parent).and_then(Path::parent);
    let episodes = cache.and_then(|cache| crate::demos::episodes_of(cache, file.meta.dataset_crc32));
    Ok(match episodes {
        Some(n) => format!("{} ({n} episodes)", file.meta.provenance(algo)),
        None => file.meta.provenance(algo),
    })
}

/// The commit the benchmark runs from (`git describe`), `+dirty` where tracked files
/// outside `out` differ from it (the benchmark rewrites its own records there, which says
/// nothing of the code); `None` outside a git checkout.
fn commit(out: &Path) -> Option<String> {
    commit_in(Path::new("."), out)
}

/// [`commit`] of the checkout that holds `dir`.
fn commit_in(dir: &Path, out: &Path) -> Option<String> {
    let git = |args: &[&str]| {
        let output = std::process::Command::new("git").current_dir(dir).args(args).output().ok()?;
        output.status.success().then(|| String::from_utf8_lossy(&output.stdout).trim().to_string())
    };
    let head = git(&["describe", "--always", "--abbrev=12"])?;
    let exclude = format!(":(exclude){}", std::path::absolute(out).ok()?.display());
    let status = ["status", "--porcelain", "--untracked-files=no", "--", ":/"];
    // Git refuses a pathspec outside the repository: then nothing of `out` is tracked.
    let changed = git(&[&status[..], &[exclude.as_str()]].concat()).or_else(|| git(&status))?;
    Some(if changed.is_empty() { head } else { format!("{head}+dirty") })
}

/// `spec` without where it runs and where its skills file lies: `run_dir` and `skills`
/// emptied (the skills are compared by content, [`skills_crc32`]).
fn portable(spec: &RunSpec) -> RunSpec {
    RunSpec { run_dir: String::new(), skills: String::new(), ..spec.clone() }
}

/// The CRC-32 of the bytes of `spec`'s skills file; `None` when it names none.
fn skills_crc32(spec: &RunSpec) -> anyhow::Result<Option<u32>> {
    if spec.skills.is_empty() {
        return Ok(None);
    }
    let bytes = std::fs::read(&spec.skills).with_context(|| format!("reading the skills file {}", spec.skills))?;
    Ok(Some(crc32fast::hash(&bytes)))
}

/// The epochs of a completed run in `run_dir` that ran exactly `spec`, if there is one:
/// `bench.json` records its epochs and skills of the same bytes, the run's `config.toml`
/// is the configuration that spec resolves to today ([`ran_as_resolved_today`]), and
/// metrics.csv holds every epoch. The spec's text in bench.json is not compared: the
/// resolved configuration is what decides a run, and the text changes with the wire
/// format (a field added to RunSpec).
fn completed_run(run_dir: &Path, spec: &RunSpec) -> Option<(Vec<EpochMetrics>, f64)> {
    let text = std::fs::read_to_string(run_dir.join("bench.json")).ok()?;
    let completed: Completed = serde_json::from_str(&text).ok()?;
    if completed.epochs != spec.epochs {
        return None;
    }
    if completed.skills_crc32 != skills_crc32(spec).ok()? {
        tracing::warn!(run = %run_dir.display(), "a completed run of this spec ran on other skills: running it again");
        return None;
    }
    if !ran_as_resolved_today(run_dir, spec) {
        tracing::warn!(run = %run_dir.display(), "a completed run of this spec ran with another configuration (a built-in default changed since): running it again");
        return None;
    }
    let rows = praxis_proto::metrics::read(&run_dir.join("metrics.csv")).ok()?;
    let epochs: Vec<EpochMetrics> = rows.into_iter().map(praxis_coordinator::supervisor::epoch_metrics).collect();
    (epochs.len() == spec.epochs as usize && epochs.iter().zip(1..).all(|(e, n)| e.epoch == n)).then_some((epochs, completed.wall_s))
}

/// Whether the run in `run_dir` ran with the configuration `spec` resolves to now. A spec
/// leaves most fields at 0 / unset, which take the built-in defaults when the run starts
/// (a task's DSR constants, the residual's first log σ, …): the spec alone would pass a
/// run made before a default changed for the same run. The run's `config.toml` records
/// every resolved field; only its run id, instance tag, folder and the skills file's path
/// are its own, and the fields its algo does not read are not compared.
fn ran_as_resolved_today(run_dir: &Path, spec: &RunSpec) -> bool {
    let Ok(recorded) = praxis_proto::config::RunConfig::load(run_dir) else { return false };
    let Ok(mut expected) = praxis_coordinator::spec::resolve(spec, Path::new("runs")) else { return false };
    expected.run_id.clone_from(&recorded.run_id);
    expected.instance.clone_from(&recorded.instance);
    expected.run_dir.clone_from(&recorded.run_dir);
    // Where the skills file lay when it ran; its bytes are checked by `completed_run`.
    expected.skills.clone_from(&recorded.skills);
    // As the algo reads them: a section it does not read ran at whatever default it had.
    recorded.as_read() == expected.as_read()
}

/// What bench.json in `run_dir` says of where the run came from, as the tables print it.
struct Recorded {
    machine: String,
    provenance: String,
    commit: String,
    /// Its config.toml (`None` where it does not load).
    config: Option<praxis_proto::config::RunConfig>,
    final_eval: Option<FinalEval>,
}

fn recorded(run_dir: &Path) -> Recorded {
    let completed = std::fs::read_to_string(run_dir.join("bench.json")).ok().and_then(|t| serde_json::from_str::<Completed>(&t).ok());
    let unknown = || "not recorded".to_string();
    let (machine, provenance, commit, final_eval) =
        completed.map_or((None, None, None, None), |c| (c.machine, c.provenance, c.commit, c.final_eval));
    Recorded {
        machine: machine.map_or_else(unknown, |m| m.to_string()),
        provenance: provenance.unwrap_or_else(unknown),
        commit: commit.unwrap_or_else(unknown),
        config: praxis_proto::config::RunConfig::load(run_dir).ok(),
        final_eval,
    }
}

impl Outcome {
    fn new(epochs: u32, started: Instant, folder: &Path) -> Self {
        Self {
            folder: folder.to_path_buf(),
            runs: BTreeMap::new(),
            walls: BTreeMap::new(),
            machines: BTreeMap::new(),
            commits: BTreeMap::new(),
            provenance: BTreeMap::new(),
            configs: BTreeMap::new(),
            evals: BTreeMap::new(),
            epochs,
            started,
        }
    }

    /// Adds a run's epochs, wall time and record.
    fn add(&mut self, task: Task, label: &str, epochs: Vec<EpochMetrics>, wall: f64, record: Recorded) {
        self.runs.entry((task, label.to_string())).or_default().push(epochs);
        self.walls.entry((task, label.to_string())).or_default().push(wall);
        self.machines.entry(task).or_default().insert(record.machine);
        self.commits.entry(task).or_default().insert(record.commit);
        self.provenance.entry((task, label.to_string())).or_default().insert(record.provenance);
        self.configs.entry((task, label.to_string())).or_default().push(record.config);
        self.evals.entry((task, label.to_string())).or_default().push(record.final_eval);
    }
}

/// `h:mm:ss` of `seconds`.
fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// One line of progress: a bar, the run about to start, elapsed time and the ETA from the
/// mean wall time of the runs this invocation ran (reused ones cost nothing).
fn progress_line(done: usize, total: usize, what: &str, elapsed: f64, ran: &[f64]) -> String {
    const WIDTH: usize = 30;
    let filled = WIDTH * done / total.max(1);
    let eta = if ran.is_empty() {
        "ETA after the first run".to_string()
    } else {
        format!("ETA {}", clock(ran.iter().sum::<f64>() / ran.len() as f64 * (total - done) as f64))
    };
    format!("[{}{}] {done}/{total} {what}  elapsed {}  {eta}", "#".repeat(filled), "-".repeat(WIDTH - filled), clock(elapsed))
}

/// One run of the benchmark.
struct Job {
    task: Task,
    arm: usize,
    seed: u64,
    run_dir: PathBuf,
    spec: RunSpec,
    /// Simulator steps per counted step (`env.action_repeat`).
    repeat: u64,
}

/// A run's epochs with their steps in simulator steps: a run with `env.action_repeat = k`
/// counts decisions of k simulator steps each, and the tables compare arms at equal
/// simulator steps.
fn in_simulator_steps(mut run: Vec<EpochMetrics>, repeat: u64) -> Vec<EpochMetrics> {
    for epoch in &mut run {
        epoch.env_steps *= repeat;
        epoch.total_env_steps *= repeat;
    }
    run
}

/// `praxis bench learn`.
pub fn learn(args: LearnArgs) -> anyhow::Result<()> {
    let tasks = resolve_tasks(&args.task, args.variant)?;
    let algos = resolve_arms(&args.algos)?;
    if args.first_seed.checked_add(args.seeds).is_none() {
        bail!("--first-seed {} with --seeds {}: past the largest seed", args.first_seed, args.seeds);
    }
    if algos.is_empty() || args.seeds == 0 || args.budget < args.steps_per_epoch {
        bail!("need at least one algo, one seed and a budget of at least one epoch ({} steps)", args.steps_per_epoch);
    }
    if args.skills.is_some() && tasks.len() > 1 {
        bail!("--skills names one task's skills file; give one --task with it");
    }
    if args.eval_episodes > MAX_EVAL_EPISODES {
        bail!("--eval-episodes {}: at most {MAX_EVAL_EPISODES}", args.eval_episodes);
    }
    let epochs = args.budget.div_ceil(args.steps_per_epoch) as u32;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    // Every run's spec first, with its skills, so a bad arm, horizon or dataset fails before
    // any run; skills are made once per (task, horizons).
    let mut jobs = Vec::new();
    for &task in &tasks {
        let mut made = BTreeMap::new();
        for (index, arm) in algos.iter().enumerate() {
            let base = arm.spec(&args.sets)?;
            // An arm that repeats its actions makes as many simulator steps in fewer decisions.
            let env = praxis_coordinator::spec::env_config(base.env.as_ref(), task).with_context(|| format!("arm {}", arm.label))?;
            let repeat = u64::from(env.repeat());
            if !args.steps_per_epoch.is_multiple_of(repeat) {
                bail!("arm {}: env.action_repeat = {repeat} must divide --steps-per-epoch {}", arm.label, args.steps_per_epoch);
            }
            let skills = if arm.needs_skills(&args.sets)? {
                arm.skills(task, args.skills.as_deref(), args.demos, &mut made)?
            } else {
                String::new()
            };
            for seed in args.seed_range() {
                let name = format!("{task}-{}-s{seed}", run_name(&arm.label));
                let run_dir = std::path::absolute(args.out.join(&name))?;
                let spec = RunSpec {
                    task: task.to_string(),
                    variant: args.variant.to_string(),
                    algo: arm.algo.to_string(),
                    actors: args.actors.unwrap_or(0),
                    epochs,
                    steps_per_epoch: args.steps_per_epoch / repeat,
                    seed: Some(seed),
                    // A folder inside the runs root this bench serves (`--out`).
                    run_dir: name,
                    skills: skills.clone(),
                    ..base.clone()
                };
                jobs.push(Job { task, arm: index, seed, run_dir, spec, repeat });
            }
        }
    }
    let exe = std::env::current_exe()?;
    let runtime = rt();
    let started = Instant::now();
    let mut outcome = Outcome::new(epochs, started, &args.out);
    let (mut ran, mut reused) = (Vec::new(), 0usize);
    for (done, job) in jobs.iter().enumerate() {
        let label = algos[job.arm].label.clone();
        let what = format!("{} {label} seed {}", job.task, job.seed);
        let (run, wall) = match completed_run(&job.run_dir, &job.spec).filter(|_| !args.fresh) {
            Some((run, wall)) => {
                reused += 1;
                eprintln!("{what}: reused the completed run in {}", job.run_dir.display());
                if let Err(e) = ensure_final_eval(&job.run_dir, args.eval_episodes) {
                    eprintln!("{what}: no final evaluation: {e:#}");
                }
                (run, wall)
            }
            None => {
                eprintln!("{}", progress_line(done, jobs.len(), &what, started.elapsed().as_secs_f64(), &ran));
                if job.run_dir.exists() {
                    std::fs::remove_dir_all(&job.run_dir)?;
                }
                let run_started = Instant::now();
                let run = runtime.block_on(crate::client::run_to_end(exe.clone(), std::path::absolute(&args.out)?, job.spec.clone()))?;
                let wall = run_started.elapsed().as_secs_f64();
                ran.push(wall);
                let completed = Completed::of(&job.spec, wall, &args.out)?;
                std::fs::write(job.run_dir.join("bench.json"), serde_json::to_string_pretty(&completed)?)?;
                // The run is complete before its evaluation: an evaluation that fails or is
                // interrupted costs the evaluation, not the run.
                if let Err(e) = ensure_final_eval(&job.run_dir, args.eval_episodes) {
                    eprintln!("{what}: no final evaluation: {e:#}");
                }
                let axis = Axis::of(job.task);
                eprintln!(
                    "{what}: {} epochs, final {} {} (mean of the last 3 epochs; last epoch {}, {wall:.0} s)",
                    run.len(),
                    if axis == Axis::SuccessRate { "success %" } else { "return" },
                    figure_text(axis, finals(std::slice::from_ref(&run), axis).first().copied().unwrap_or(0.0)),
                    figure_text(axis, run.last().map_or(0.0, |e| axis.of_epoch(e)))
                );
                (run, wall)
            }
        };
        outcome.add(job.task, &label, in_simulator_steps(run, job.repeat), wall, recorded(&job.run_dir));
    }
    eprintln!("{}", progress_line(jobs.len(), jobs.len(), &format!("done ({reused} reused)"), started.elapsed().as_secs_f64(), &ran));

    write_summary(&args, &tasks, &algos, &outcome, &format!("{reused} of {} reused", jobs.len()))
}

/// Every task's table and plot, and the summary of all of them (`summary-<variant>.md`), in
/// `args.out`; `provenance` says where the runs came from.
fn write_summary(args: &LearnArgs, tasks: &[Task], algos: &[Arm], outcome: &Outcome, provenance: &str) -> anyhow::Result<()> {
    let mut summary = format!(
        "# bench learn: {} variants, {}, {} env steps per run\n\nfinal success (mean ± half-range over seeds, mean of the last 3 epochs; a task without success its mean return) and env steps to 50 % (mean over the seeds that reach it; how many do):\n\n| task | algo | final success | steps to 50 % |\n|---|---|---|---|\n",
        args.variant,
        args.seeds_text(),
        args.budget
    );
    for &task in tasks {
        let arms: Vec<Arm> = algos.iter().filter(|arm| outcome.runs.contains_key(&(task, arm.label.clone()))).cloned().collect();
        summary.push_str(&table::task_report(args, task, &arms, outcome)?);
        if task.info().reward == praxis_proto::registry::Reward::Gather {
            claims::write(&args.out, task, outcome)?;
        }
    }
    dsr_claims::write(&args.out, &outcome.folder)?;
    summary.push_str(&table::grid(tasks, algos, outcome));
    let runs_wall: f64 = outcome.walls.values().flatten().sum();
    summary.push_str(&format!(
        "\nmachine: {}; commit: {}; wall time of the runs {runs_wall:.0} s ({provenance}), of this invocation {:.0} s\n",
        joined(&outcome.machines, None, "; "),
        joined(&outcome.commits, None, ", "),
        outcome.started.elapsed().as_secs_f64()
    ));
    let path = args.out.join(format!("summary-{}.md", args.variant));
    std::fs::write(&path, &summary)?;
    println!("{summary}\nsummary: {}", path.display());
    Ok(())
}

/// The distinct values of one task's runs (`Some(task)`) or of every task's, joined by `sep`:
/// a task's table names only the machines and commits its own runs ran on.
fn joined(by_task: &BTreeMap<Task, BTreeSet<String>>, task: Option<Task>, sep: &str) -> String {
    let values: BTreeSet<&String> = by_task.iter().filter(|(t, _)| task.is_none_or(|task| **t == task)).flat_map(|(_, v)| v).collect();
    values.into_iter().cloned().collect::<Vec<_>>().join(sep)
}

/// Env steps at the end of the first epoch whose success reaches 50 % (`None` for a task
/// without success).
fn steps_to_half(run: &[EpochMetrics], axis: Axis) -> Option<u64> {
    run.iter().find(|e| axis == Axis::SuccessRate && e.success_rate >= 0.5).map(|e| e.total_env_steps)
}

/// What the benchmark's runs gave: each (task, arm label)'s runs (epoch metrics, in seed
/// order), their wall times and machines, the runs' epochs and when the benchmark started.
struct Outcome {
    runs: BTreeMap<(Task, String), Vec<Vec<EpochMetrics>>>,
    walls: BTreeMap<(Task, String), Vec<f64>>,
    /// The machines and commits each task's runs ran on, as their bench.json records them.
    machines: BTreeMap<Task, BTreeSet<String>>,
    commits: BTreeMap<Task, BTreeSet<String>>,
    /// What each (task, arm label)'s runs learned from beyond their env steps.
    provenance: BTreeMap<(Task, String), BTreeSet<String>>,
    /// Each run's config, in the order of `runs`.
    configs: BTreeMap<(Task, String), Vec<Option<praxis_proto::config::RunConfig>>>,
    /// Each run's final evaluation, in the order of `runs`.
    evals: BTreeMap<(Task, String), Vec<Option<FinalEval>>>,
    /// The folder the runs' records are in (Table 1's records lie beside them).
    folder: PathBuf,
    epochs: u32,
    started: Instant,
}

/// A run folder's name for an arm's label (`+`, `=` and `.` become `-`).
fn run_name(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '-' }).collect()
}

/// `praxis plot`.
pub fn plot_runs(runs: &[PathBuf], out: &Path) -> anyhow::Result<()> {
    let mut series = Vec::new();
    for run in runs {
        let label = run.file_name().map_or_else(|| run.display().to_string(), |n| n.to_string_lossy().into_owned());
        series.push(Series { label, points: crate::plot::read_curve(run)?, band: Vec::new() });
    }
    write_learning_curves(out, "success rate", &series)?;
    println!("plot: {}", out.display());
    Ok(())
}

#[cfg(test)]
mod prose_tests;
#[cfg(test)]
mod tests;
