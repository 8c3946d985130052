//! The resolved run configuration: what every process of a run reads from
//! `<run_dir>/config.toml`, and its validation.
//!
//! Validation reports every problem at once, each naming the field and its value.

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::ids::validate_run_id;

mod env;
#[macro_use]
mod sections;
mod setup;

pub use env::{EnvConfig, EnvRandomize};
pub use sections::*;

pub use crate::registry::{Algo, Dataset, Family, SkillObjective, TASKS, Task, TaskInfo, UnknownName, Variant};

run_config! {
    /// The fully resolved configuration of one run: its own fields, then one field per
    /// section of `RunSpec` (`[ppo]`, `[dsr]`, `[hippo]`, …, generated from
    /// `control.proto`; see the `sections` module).
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct RunConfig {
        pub run_id: String = String::new(),
        /// Task the actors simulate.
        pub task: Task = defaults::TASK,
        /// Task variant; `reach` has only `source`.
        pub variant: Variant = defaults::VARIANT,
        /// Learning algorithm.
        pub algo: Algo = defaults::ALGO,
        /// Actor processes.
        pub actors: u32 = 1,
        /// Environments per actor, stepped in lockstep with one batched forward per step.
        pub envs_per_actor: u32 = defaults::ENVS_PER_ACTOR,
        /// Epochs to train.
        pub epochs: u32 = defaults::EPOCHS,
        /// Environment steps collected per epoch over all actors.
        pub steps_per_epoch: u64 = defaults::STEPS_PER_EPOCH,
        /// Seed of every random stream of the run.
        pub seed: u64 = 1,
        /// Environment steps per rollout segment.
        pub segment_steps: u32 = defaults::SEGMENT_STEPS,
        /// The run's folder.
        pub run_dir: PathBuf = PathBuf::new(),
        /// Random suffix of the run's iceoryx2 service names, drawn by the coordinator at
        /// every launch (lowercase hex, at most 16 characters).
        #[serde(default)]
        pub instance: String = String::new(),
        /// The largest actor count `ScaleActors` may set (services are sized for it); 0 = `actors`.
        #[serde(default)]
        pub max_actors: u32 = 0,
        /// Skills file of `praxis pretrain`; required by every algo but `ppo`, empty otherwise.
        #[serde(default)]
        pub skills: PathBuf = PathBuf::new(),
        /// The task variant's constants, overridden, and per-episode ranges.
        #[serde(default, skip_serializing_if = "EnvConfig::is_default")]
        pub env: EnvConfig = EnvConfig::default(),
        /// Threads of the learner's update (data-parallel minibatches); the coordinator
        /// resolves a spec's 0 to the available cores, so config.toml records the count
        /// (a result depends on it through float summation order). 0 here = 1.
        #[serde(default)]
        pub learner_threads: u32 = 1,
        /// The least time the learner waits on an actor that makes no progress before it
        /// reports it stalled ([`RunConfig::patience`]); 0 = [`defaults::ACTOR_PATIENCE_S`].
        #[serde(default)]
        pub actor_patience_s: f64 = 0.0,
        /// The newest `epoch-*` checkpoints kept (older ones are deleted after each epoch's
        /// checkpoint; named snapshots stay); a spec's 0 resolves to
        /// [`defaults::KEEP_CHECKPOINTS`]; 0 here (a config.toml from before the field) keeps
        /// every one.
        #[serde(default)]
        pub keep_checkpoints: u32 = defaults::KEEP_CHECKPOINTS,
        /// Every N-th epoch one deterministic episode of the epoch's checkpoint is rendered
        /// into TensorBoard as the image `render/episode` (manipulation tasks); 0 = off.
        #[serde(default)]
        pub tensorboard_images: u32 = 0,
    }
}

/// Built-in defaults of the fields a spec may leave at 0.
pub mod defaults {
    use super::{Algo, Task, Variant};
    pub const TASK: Task = Task::Reach;
    pub const VARIANT: Variant = Variant::Source;
    pub const ALGO: Algo = crate::registry::DEFAULT_ALGO;
    pub const ENVS_PER_ACTOR: u32 = 8;
    pub const EPOCHS: u32 = 20;
    pub const STEPS_PER_EPOCH: u64 = 4096;
    pub const SEGMENT_STEPS: u32 = 16;
    /// The seed of a spec that sets none.
    pub const SEED: u64 = 1;
    /// The floor of the learner's patience with an actor that makes no progress.
    pub const ACTOR_PATIENCE_S: f64 = 10.0;
    /// Checkpoints a run keeps (a resume can pass over a corrupt newest one).
    pub const KEEP_CHECKPOINTS: u32 = 5;
    /// The most checkpoints a run may keep.
    pub const MAX_KEEP_CHECKPOINTS: u32 = 1000;
    /// The most envs a run may step at once (actors × envs_per_actor).
    pub const MAX_ENVS: u64 = 16_384;
    /// The most observation floats an epoch may hold (steps_per_epoch × obs_dim: 1 GiB).
    pub const MAX_EPOCH_OBS_FLOATS: u64 = 1 << 28;
    /// The skill horizon H of `praxis pretrain`.
    pub const SKILL_HORIZON: u32 = 10;
    /// k and c of the RND weight: DSR Table 1's for table_cleanup and slippery_push (see
    /// `DsrConfig::for_task` for the re-derivation and why these stay).
    pub const RND_K: f64 = -300.0;
    pub const RND_C: f64 = 0.025;
}

/// One invalid field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// Dotted field path, e.g. `ppo.clip`.
    pub field: String,
    /// The offending value as written.
    pub value: String,
    pub reason: String,
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.reason)
    }
}

/// Every invalid field of a configuration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigErrors(pub Vec<FieldError>);

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self.0.iter().map(ToString::to_string).collect();
        write!(f, "invalid run spec: {}", parts.join("; "))
    }
}

impl std::error::Error for ConfigErrors {}

#[derive(Default)]
struct Checker(Vec<FieldError>);

impl Checker {
    fn fail(&mut self, field: &str, value: impl fmt::Display, reason: impl Into<String>) {
        self.0.push(FieldError { field: field.to_string(), value: value.to_string(), reason: reason.into() });
    }

    fn range_u64(&mut self, field: &str, value: u64, min: u64, max: u64) {
        if value < min || value > max {
            self.fail(field, value, format!("must be in {min}..={max}"));
        }
    }

    /// `value` must be finite and in the interval; `open_low` excludes `min`.
    fn range_f64(&mut self, field: &str, value: f64, min: f64, max: f64, open_low: bool) {
        let low_ok = if open_low { value > min } else { value >= min };
        if !value.is_finite() || !low_ok || value > max {
            let low = if open_low { "(" } else { "[" };
            self.fail(field, value, format!("must be a finite number in {low}{min}, {max}]"));
        }
    }
}

impl RunConfig {
    /// The task's dimensions.
    pub fn task_info(&self) -> TaskInfo {
        self.task.info()
    }

    /// What every actor state of the run must be (its envs, dimensions and episode limit).
    pub fn actor_state_shape(&self) -> crate::actor_state::Shape {
        let task = self.task_info();
        crate::actor_state::Shape {
            envs: self.envs_per_actor as usize,
            obs_dim: task.obs_dim,
            act_dim: task.act_dim,
            max_episode_steps: self.max_episode_steps() as usize,
        }
    }

    /// Steps after which an episode is truncated: `env.max_steps`, or the task's.
    pub fn max_episode_steps(&self) -> u32 {
        self.env.max_steps.unwrap_or(self.task_info().max_episode_steps)
    }

    /// The most actors the run's services admit ([`RunConfig::max_actors`], at least `actors`).
    pub fn fleet_limit(&self) -> u32 {
        self.max_actors.max(self.actors)
    }

    /// How long the learner waits on an actor without progress before it reports it
    /// stalled: the floor ([`RunConfig::actor_patience_s`]) or 4x the last epoch's
    /// collection time, whichever is longer, and 3x that before the actor's first frame of
    /// an epoch (a new process starting, or an actor between versions). Returns (steady,
    /// before the first frame).
    pub fn patience(&self, last_collect_s: f64) -> (std::time::Duration, std::time::Duration) {
        let floor = if self.actor_patience_s > 0.0 { self.actor_patience_s } else { defaults::ACTOR_PATIENCE_S };
        let steady = floor.max(4.0 * last_collect_s);
        (std::time::Duration::from_secs_f64(steady), std::time::Duration::from_secs_f64(3.0 * steady))
    }

    /// The run-setup rules of its algo's acting shape.
    fn setup(&self) -> &'static dyn setup::RunSetup {
        setup::of(self.algo.family())
    }

    /// Whether the run needs a skills file: every skill-based algo and every flat one that
    /// starts from the behaviour-cloned policy, and `hippo` adapting extracted skills
    /// (`hippo.latents = 0`).
    pub fn needs_skills(&self) -> bool {
        self.setup().needs_skills(self)
    }

    /// Sets the sections' defaults that depend on the run (its task, the overrides of
    /// `spec` that pick a mode), as its algorithm declares them: the resolution of a spec
    /// calls it before applying the spec's overrides.
    pub fn set_run_defaults(&mut self, spec: &crate::grpc::RunSpec) {
        self.setup().defaults(self, spec);
    }

    /// The segment length a spec that leaves it at 0 gets, with the run's skills file.
    pub fn default_segment_steps(&self, skills: Option<&crate::skills::SkillsMeta>) -> u32 {
        self.setup().segment_steps(self, skills)
    }

    /// The run, as an error about its skills file names it (`algo dsr`, `hippo from
    /// scratch (hippo.latents = 6)`).
    pub fn describe(&self) -> String {
        self.setup().describe(self)
    }

    /// Every problem of the run with the skills file `meta` (named `skills` as written):
    /// the observations it was made for, its resolutions, and what the algo checks of it.
    pub fn check_skills(&self, meta: &crate::skills::SkillsMeta, skills: &str) -> Vec<FieldError> {
        let mut errors = Vec::new();
        let task = self.task_info();
        if meta.obs_dim != task.obs_dim {
            errors.push(FieldError {
                field: "skills".into(),
                value: format!("{skills:?}"),
                reason: format!(
                    "made for {}-dimensional observations ({} dataset), task {} has {}",
                    meta.obs_dim, meta.dataset, task.name, task.obs_dim
                ),
            });
        }
        self.setup().check_skills(self, meta, &mut errors);
        if let Err(reason) = meta.serves(self.algo) {
            errors.push(FieldError { field: "skills".into(), value: format!("{skills:?}"), reason });
        }
        errors
    }

    /// Every section field `spec` sets that the run's algo does not read, as an error
    /// naming the setting and the algo.
    pub fn unread_overrides(&self, spec: &crate::grpc::RunSpec) -> Vec<FieldError> {
        spec_overrides(spec)
            .into_iter()
            .filter(|(section, field, _)| !self.algo.reads(section, field))
            .map(|(section, field, value)| {
                let reads = self.algo.info().sections.iter().map(|s| format!("[{s}]")).collect::<Vec<_>>().join(", ");
                FieldError {
                    field: format!("{section}.{field}"),
                    value,
                    reason: format!("algo {} does not read it (it reads {reads}, and of a shared section only its own fields)", self.algo),
                }
            })
            .collect()
    }

    /// The config as its algo reads it: every section field it does not read at its
    /// default, so two runs that differ only there compare equal.
    pub fn as_read(&self) -> RunConfig {
        let mut spec = crate::grpc::RunSpec::default();
        self.write_sections(&mut spec);
        retain_overrides(&mut spec, |section, field| self.algo.reads(section, field));
        let mut read = self.clone();
        read.reset_sections();
        read.apply_sections(&spec, &mut Vec::new());
        read
    }

    /// The hidden widths of a flat run's acting policy: `sac.hidden` twice for `sac`,
    /// [`RunConfig::flat_widths`]' policy otherwise (what a weight blob's flat policy is
    /// loaded with).
    pub fn policy_widths(&self) -> [usize; 2] {
        if self.algo.info().sections.contains(&"sac") { [self.sac.hidden as usize; 2] } else { self.flat_widths().0 }
    }

    /// A flat `[ppo]` run's hidden widths: the policy's two layers, then the value MLP's
    /// (each layer `ppo.hidden` where `ppo.second_hidden` or `ppo.value_hidden` is 0).
    pub fn flat_widths(&self) -> ([usize; 2], usize) {
        let or_hidden = |width: u32| if width == 0 { self.ppo.hidden } else { width } as usize;
        ([self.ppo.hidden as usize, or_hidden(self.ppo.second_hidden)], or_hidden(self.ppo.value_hidden))
    }

    /// The widest hidden layer of the run's flat networks (what the footprint sizes them by).
    pub fn widest_hidden(&self) -> usize {
        let ([first, second], value) = self.flat_widths();
        if self.algo.reads("ppo", "second_hidden") { first.max(second).max(value) } else { self.policy_widths()[0] }
    }

    /// Threads of the learner's update: [`RunConfig::learner_threads`], at least 1.
    pub fn update_threads(&self) -> usize {
        self.learner_threads.max(1) as usize
    }

    /// What a frame of the run may carry ([`crate::frame::Bounds`]): the task's reward
    /// range, [`crate::frame::OBS_LIMIT`], log-probabilities of densities over at most
    /// `act_dim + aux_dim` dimensions ([`crate::frame::LOG_PROB_PER_DIM`]), and the run's
    /// envs per actor.
    pub fn frame_bounds(&self, layout: crate::frame::SegmentLayout) -> crate::frame::Bounds {
        use crate::frame::{LOG_PROB_PER_DIM, OBS_LIMIT};
        let dims = (layout.act_dim + layout.aux_dim).max(1) as f32;
        crate::frame::Bounds {
            reward: self.env.reward_range(self.task),
            obs_abs: OBS_LIMIT,
            log_prob: (LOG_PROB_PER_DIM.0 * dims, LOG_PROB_PER_DIM.1 * dims),
            aux_abs: OBS_LIMIT,
            envs: self.envs_per_actor,
        }
    }

    /// Environment steps each actor collects per epoch (the quota): the epoch's steps
    /// split evenly over the actors, rounded up so the epoch never falls short.
    pub fn quota_env_steps(&self) -> u64 {
        self.steps_per_epoch.div_ceil(u64::from(self.actors.max(1)))
    }

    /// Checks every field; all problems are reported together.
    pub fn validate(&self) -> Result<(), ConfigErrors> {
        let mut c = Checker::default();
        if let Err(e) = validate_run_id(&self.run_id) {
            c.fail("run_id", format!("{:?}", self.run_id), e.to_string());
        }
        if !self.task.variants().contains(&self.variant) {
            let known: Vec<&str> = self.task.variants().iter().map(|v| v.name()).collect();
            c.fail("variant", format!("{:?}", self.variant.name()), format!("task {} has only {}", self.task, known.join(", ")));
        }
        c.range_u64("actors", u64::from(self.actors), 1, 256);
        if self.instance.len() > 16 || !self.instance.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
            c.fail("instance", format!("{:?}", self.instance), "must be at most 16 lowercase hex digits");
        }
        if self.max_actors != 0 && (self.max_actors < self.actors || self.max_actors > 256) {
            c.fail("max_actors", self.max_actors, format!("must be 0 or in {}..=256 (at least actors)", self.actors));
        }
        c.range_u64("envs_per_actor", u64::from(self.envs_per_actor), 1, 1024);
        c.range_u64("learner_threads", u64::from(self.learner_threads), 0, 256);
        if self.actor_patience_s != 0.0 {
            c.range_f64("actor_patience_s", self.actor_patience_s, 0.1, 86_400.0, false);
        }
        c.range_u64("epochs", u64::from(self.epochs), 1, 1_000_000);
        c.range_u64("segment_steps", u64::from(self.segment_steps), 1, 1024);
        let min_steps = u64::from(self.actors) * u64::from(self.envs_per_actor);
        if self.steps_per_epoch < min_steps.max(1) || self.steps_per_epoch > 100_000_000 {
            c.fail(
                "steps_per_epoch",
                self.steps_per_epoch,
                format!("must be in {}..=100000000 (at least one step per env)", min_steps.max(1)),
            );
        }
        if self.run_dir.as_os_str().is_empty() {
            c.fail("run_dir", "\"\"", "must not be empty");
        }
        // What one epoch may ask of the machine: every env stepped at once, and the
        // observations the learner holds for the epoch's update.
        let envs = u64::from(self.actors) * u64::from(self.envs_per_actor);
        if envs > defaults::MAX_ENVS {
            c.fail("actors × envs_per_actor", envs, format!("at most {} envs per run", defaults::MAX_ENVS));
        }
        let floats = self.steps_per_epoch.saturating_mul(self.task_info().obs_dim as u64);
        if floats > defaults::MAX_EPOCH_OBS_FLOATS {
            c.fail(
                "steps_per_epoch × obs_dim",
                floats,
                format!("an epoch's observations must fit in {} floats (1 GiB)", defaults::MAX_EPOCH_OBS_FLOATS),
            );
        }
        c.range_u64("keep_checkpoints", u64::from(self.keep_checkpoints), 0, u64::from(defaults::MAX_KEEP_CHECKPOINTS));
        // Each section's declared ranges, then what combines fields.
        self.check_section_ranges(&mut c);
        if u64::from(self.ppo.minibatches) > self.steps_per_epoch {
            c.fail("ppo.minibatches", self.ppo.minibatches, format!("must not exceed steps_per_epoch ({})", self.steps_per_epoch));
        }
        if self.needs_skills() && self.task.info().dataset.is_none() {
            c.fail(
                "algo",
                format!("{:?}", self.algo.name()),
                format!("{} has no demonstrations to extract skills from; use ppo", self.task),
            );
        }
        if self.needs_skills() && self.skills.as_os_str().is_empty() {
            c.fail("skills", "\"\"", format!("{} needs a skills file of `praxis pretrain`", self.describe()));
        }
        self.env.validate(self.task, &mut c);
        c.range_u64("tensorboard_images", u64::from(self.tensorboard_images), 0, 1_000_000);
        if self.tensorboard_images > 0 && self.task == Task::Reach {
            c.fail("tensorboard_images", self.tensorboard_images, "task reach is kinematic and not rendered");
        } else if self.tensorboard_images > 0 && self.task.info().reward == crate::registry::Reward::Gather {
            c.fail("tensorboard_images", self.tensorboard_images, "only the manipulation tasks' episodes are rendered into TensorBoard");
        } else if self.tensorboard_images > 0 && self.env.repeat() > 1 {
            let reason = "the rendered episode acts once per simulator step: not with env.action_repeat";
            c.fail("tensorboard_images", self.tensorboard_images, reason);
        }
        self.setup().check(self, &mut c);
        if c.0.is_empty() { Ok(()) } else { Err(ConfigErrors(c.0)) }
    }

    /// The config as TOML, as written to `<run_dir>/config.toml`.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a run config should serialise to TOML")
    }

    /// Reads and validates `<run_dir>/config.toml`: the one reader of that file. The run
    /// lives where its folder is now, so `run_dir` is set to the folder it was read from
    /// (a moved run folder stays usable). Errors name the file.
    pub fn load(run_dir: &std::path::Path) -> Result<Self, String> {
        let path = run_dir.join("config.toml");
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut config = Self::from_toml(&text).map_err(|e| format!("{}: {}", path.display(), e.trim_start_matches("config.toml: ")))?;
        config.run_dir = run_dir.to_path_buf();
        Ok(config)
    }

    /// Reads and validates a config written by [`RunConfig::to_toml`].
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let config: Self = toml::from_str(text).map_err(|e| format!("config.toml: {e}"))?;
        config.validate().map_err(|e| e.to_string())?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_runs_frame_bounds_are_its_tasks_rewards_and_densities_over_its_dimensions() {
        use crate::frame::{LOG_PROB_PER_DIM, SegmentLayout};
        let config = RunConfig { envs_per_actor: 3, ..valid() };
        let bounds = config.frame_bounds(SegmentLayout { obs_dim: 3, act_dim: 2, aux_dim: 1 });
        assert_eq!((bounds.reward, bounds.envs), ((0.0, 1.0), 3));
        assert_eq!(bounds.log_prob, (LOG_PROB_PER_DIM.0 * 3.0, LOG_PROB_PER_DIM.1 * 3.0));
    }

    pub fn valid() -> RunConfig {
        RunConfig {
            run_id: "reach-test".into(),
            task: Task::Reach,
            variant: Variant::Source,
            algo: Algo::Ppo,
            actors: 2,
            envs_per_actor: 8,
            epochs: 3,
            steps_per_epoch: 4096,
            seed: 1,
            segment_steps: 16,
            run_dir: "runs/reach-test".into(),
            skills: PathBuf::new(),
            env: EnvConfig::default(),
            max_actors: 0,
            instance: String::new(),
            learner_threads: 1,
            actor_patience_s: 0.0,
            keep_checkpoints: 0,
            tensorboard_images: 0,
            ..RunConfig::default()
        }
    }

    #[test]
    fn a_valid_config_round_trips_through_toml() {
        let config = valid();
        config.validate().unwrap();
        assert_eq!(RunConfig::from_toml(&config.to_toml()).unwrap(), config);
        assert_eq!(config.quota_env_steps(), 2048);
        assert_eq!(RunConfig { steps_per_epoch: 4097, ..valid() }.quota_env_steps(), 2049);
    }

    #[test]
    fn patience_has_a_floor_grows_with_collection_and_is_longer_before_a_first_frame() {
        use std::time::Duration;
        let secs = |d: Duration| d.as_secs_f64();
        let (steady, first) = valid().patience(0.5);
        assert_eq!((secs(steady), secs(first)), (defaults::ACTOR_PATIENCE_S, 3.0 * defaults::ACTOR_PATIENCE_S));
        let quick = RunConfig { actor_patience_s: 2.0, ..valid() };
        assert_eq!(secs(quick.patience(0.1).0), 2.0);
        assert_eq!(secs(quick.patience(3.0).0), 12.0, "4x a slow epoch's collection");
        assert_eq!(secs(quick.patience(3.0).1), 36.0);
        for bad in [-1.0, 0.05, f64::NAN, 1e9] {
            let errors = RunConfig { actor_patience_s: bad, ..valid() }.validate().unwrap_err();
            assert_eq!(errors.0.len(), 1, "{bad}: {errors}");
            assert_eq!(errors.0[0].field, "actor_patience_s");
        }
    }

    #[test]
    fn every_problem_is_reported_with_field_and_value() {
        let mut config = valid();
        config.variant = Variant::Downstream;
        config.actors = 0;
        config.ppo.clip = f64::NAN;
        config.ppo.gamma = 1.5;
        config.run_id = "Bad Id".into();
        let errors = config.validate().unwrap_err();
        let fields: Vec<&str> = errors.0.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(fields, ["run_id", "variant", "actors", "ppo.clip", "ppo.gamma"]);
        let text = errors.to_string();
        assert!(text.contains("variant = \"downstream\": task reach has only source"), "{text}");
        assert!(text.contains("ppo.gamma = 1.5"), "{text}");
    }

    #[test]
    fn hippos_bottleneck_is_on_from_scratch_and_refused_when_adapting_the_decoder() {
        assert!(HippoConfig::for_latents(6).bottleneck && !HippoConfig::for_latents(0).bottleneck);
        assert!(!HippoConfig::default().bottleneck, "a config that predates the field ran without it");
        let adapting = HippoConfig { bottleneck: true, ..HippoConfig::for_latents(0) };
        let config = RunConfig { algo: Algo::Hippo, skills: "skills.bin".into(), segment_steps: 15, hippo: adapting, ..valid() };
        let text = config.validate().unwrap_err().to_string();
        assert!(text.contains("hippo.bottleneck = true: the adapted decoder"), "{text}");
    }

    #[test]
    fn multires_algos_need_a_reference_horizon_and_the_per_step_objective() {
        let base =
            RunConfig { algo: Algo::MultiresDsr, task: Task::SlipperyPush, skills: "skills.bin".into(), segment_steps: 20, ..valid() };
        base.validate().unwrap();
        let mut config = base.clone();
        config.dsr.reference_horizon = 0;
        config.dsr.skill_objective = SkillObjective::Segment;
        let text = config.validate().unwrap_err().to_string();
        assert!(text.contains("dsr.reference_horizon = 0"), "{text}");
        assert!(text.contains("dsr.skill_objective = \"segment\": algo multires_dsr chooses skills of several horizons"), "{text}");
        // One-resolution DSR keeps its segment objective.
        RunConfig { algo: Algo::Dsr, dsr: DsrConfig { skill_objective: SkillObjective::Segment, ..DsrConfig::default() }, ..base }
            .validate()
            .unwrap();
    }

    #[test]
    fn skill_based_algos_need_skills_and_valid_dsr_settings() {
        let mut config = RunConfig { algo: Algo::Dsr, task: Task::SlipperyPush, ..valid() };
        config.dsr.alpha_max = 2.0;
        let errors = config.validate().unwrap_err();
        let fields: Vec<&str> = errors.0.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(fields, ["dsr.alpha_max", "skills"]);
        config.skills = "skills.bin".into();
        config.dsr = DsrConfig::for_task(Task::SlipperyPush);
        config.validate().unwrap();
        let errors = RunConfig { algo: Algo::PpoBc, skills: "skills.bin".into(), ..valid() }.validate().unwrap_err();
        assert_eq!(errors.to_string(), "invalid run spec: algo = \"ppo_bc\": reach has no demonstrations to extract skills from; use ppo");
    }

    #[test]
    fn hippo_needs_skills_only_to_adapt_them_and_segments_as_long_as_its_longest_period() {
        let scratch = RunConfig { algo: Algo::Hippo, segment_steps: 15, ..valid() };
        scratch.validate().unwrap();
        assert!(!scratch.needs_skills());
        assert_eq!(RunConfig::from_toml(&scratch.to_toml()).unwrap(), scratch);
        let errors = RunConfig { segment_steps: 10, ..scratch.clone() }.validate().unwrap_err();
        assert_eq!(
            errors.to_string(),
            "invalid run spec: segment_steps = 10: a hippo segment is one commitment of at most hippo.max_period = 15 steps: segment_steps must equal it"
        );
        let fixed =
            RunConfig { segment_steps: 10, hippo: HippoConfig { random_period: false, ..HippoConfig::default() }, ..scratch.clone() };
        fixed.validate().unwrap();
        assert_eq!((fixed.hippo.longest_period(), fixed.hippo.mean_period()), (10, 10.0));
        assert_eq!(HippoConfig::default().mean_period(), 10.0);
        let adapting = RunConfig { hippo: HippoConfig::for_latents(0), ..scratch.clone() };
        assert!(adapting.needs_skills());
        let fields: Vec<String> = adapting.validate().unwrap_err().0.into_iter().map(|e| e.field).collect();
        assert_eq!(fields, ["algo", "skills"], "reach has no demonstrations, and no skills file is named");
        let mut bad = scratch;
        (bad.hippo.min_period, bad.hippo.clip, bad.hippo.latents) = (16, 0.0, 65);
        let fields: Vec<String> = bad.validate().unwrap_err().0.into_iter().map(|e| e.field).collect();
        assert_eq!(fields, ["hippo.latents", "hippo.clip", "hippo.min_period"]);
    }

    #[test]
    fn an_unknown_name_in_config_toml_is_named_with_the_known_ones() {
        let text = valid().to_toml().replace("algo = \"ppo\"", "algo = \"ppo2\"");
        let err = RunConfig::from_toml(&text).unwrap_err();
        assert!(err.contains("ppo2") && err.contains("ppo_bc"), "{err}");
        let text = valid().to_toml().replace("skill_objective = \"per_step\"", "skill_objective = \"episode\"");
        let err = RunConfig::from_toml(&text).unwrap_err();
        assert!(err.contains("episode") && err.contains("per_step"), "{err}");
    }

    #[test]
    fn every_section_round_trips_through_its_message_and_keeps_its_declared_defaults() {
        let mut config = RunConfig { algo: Algo::Dsr, skills: "skills.bin".into(), task: Task::SlipperyPush, ..valid() };
        config.dsr.skill_objective = SkillObjective::Segment;
        (config.ppo.hidden, config.hippo.random_period, config.dsr.rnd_rounds) = (32, false, 3);
        let mut spec = crate::grpc::RunSpec::default();
        config.write_sections(&mut spec);
        assert_eq!(spec.dsr.as_ref().unwrap().skill_objective.as_deref(), Some("segment"));
        let mut again = RunConfig { task: config.task, ..RunConfig::default() };
        let mut errors = Vec::new();
        again.apply_sections(&spec, &mut errors);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!((again.ppo, again.dsr, again.hippo), (config.ppo.clone(), config.dsr.clone(), config.hippo.clone()));
        // Unset fields keep what they were; a name that is not known names its field.
        let overrides = crate::grpc::DsrOverrides { alpha_max: Some(0.5), skill_objective: Some("episode".into()), ..Default::default() };
        let dsr = DsrConfig::default().overridden_by(&overrides, "dsr", &mut errors);
        assert_eq!((dsr.alpha_max, dsr.rnd_k, dsr.skill_objective), (0.5, defaults::RND_K, SkillObjective::PerStep));
        assert_eq!(errors.len(), 1);
        assert_eq!(errors[0].to_string(), "dsr.skill_objective = \"episode\": unknown; known: per_step, segment");
        // The declared defaults (CleanRL's PPO, DSR Table 1's gate, the HiPPO paper's periods).
        let ppo = PpoConfig::default();
        assert_eq!((ppo.learning_rate, ppo.clip, ppo.gamma, ppo.gae_lambda, ppo.minibatches, ppo.hidden), (3e-4, 0.2, 0.99, 0.95, 8, 64));
        let dsr = DsrConfig::default();
        assert_eq!(
            (dsr.alpha_max, dsr.rnd_k, dsr.rnd_c, dsr.reference_horizon),
            (1.0, defaults::RND_K, defaults::RND_C, defaults::SKILL_HORIZON)
        );
        let hippo = HippoConfig::default();
        assert_eq!((hippo.latents, hippo.min_period, hippo.max_period, hippo.period), (6, 5, 15, 10));
        // Every section a registry row reads is a section of the run config, and every
        // section is read by some algo.
        for info in crate::registry::ALGOS {
            assert!(info.sections.iter().all(|s| SECTIONS.contains(s)), "{}: sections {:?} of {SECTIONS:?}", info.algo, info.sections);
        }
        for section in SECTIONS {
            assert!(crate::registry::ALGOS.iter().any(|info| info.sections.contains(section)), "no algo reads [{section}]");
        }
    }

    #[test]
    fn declared_ranges_are_checked_and_name_their_field() {
        let mut config = valid();
        (config.ppo.hidden, config.dsr.rnd_learning_rate, config.hippo.gamma) = (0, 0.0, f64::NAN);
        let text = config.validate().unwrap_err().to_string();
        assert!(text.contains("ppo.hidden = 0: must be in 1..=4096"), "{text}");
        assert!(text.contains("dsr.rnd_learning_rate = 0: must be a finite number in (0, 1]"), "{text}");
        assert!(text.contains("hippo.gamma = NaN: must be a finite number in (0, 1]"), "{text}");
    }

    #[test]
    fn what_one_run_may_ask_for_is_bounded_and_the_error_names_the_product() {
        let huge = RunConfig { actors: 256, envs_per_actor: 1024, steps_per_epoch: 100_000_000, keep_checkpoints: 5000, ..valid() };
        let text = huge.validate().unwrap_err().to_string();
        assert!(text.contains("actors × envs_per_actor = 262144: at most 16384 envs per run"), "{text}");
        assert!(text.contains("steps_per_epoch × obs_dim = 1200000000: an epoch's observations must fit"), "{text}");
        assert!(text.contains("keep_checkpoints = 5000: must be in 0..=1000"), "{text}");
        RunConfig { actors: 16, envs_per_actor: 1024, steps_per_epoch: 1 << 24, ..valid() }.validate().unwrap();
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let text = valid().to_toml().replace("seed = 1", "seed = 1\nsede = 2");
        let err = RunConfig::from_toml(&text).unwrap_err();
        assert!(err.contains("sede"), "{err}");
    }
}
