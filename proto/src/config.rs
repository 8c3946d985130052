//! The resolved run configuration: what every process of a run reads from
//! `<run_dir>/config.toml`, and its validation.
//!
//! Validation reports every problem at once, each naming the field and its value.

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::ids::validate_run_id;

pub use crate::registry::{Algo, Dataset, Family, SkillObjective, TASKS, Task, TaskInfo, UnknownName, Variant};

/// Settings of the skill-based algorithms (DSR and its ablations and baselines).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DsrConfig {
    /// `per_step` (DSR appendix D.1, γ = γ̃^(1/H)) or `segment` (DSR Fig. 3).
    pub skill_objective: SkillObjective,
    /// α_max of S(e) = α_max / (1 + exp(−k (e − c))).
    pub alpha_max: f64,
    /// k of S(e); negative, so well-trained (low-error) pairs get α → α_max.
    pub rnd_k: f64,
    /// c of S(e): the RND error at which α = α_max / 2.
    pub rnd_c: f64,
    /// Predictor passes over the epoch's (s, z) pairs.
    pub rnd_rounds: u32,
    /// Adam learning rate of the RND predictor (DSR Table 2).
    pub rnd_learning_rate: f64,
    /// ReSkill's weight schedule w = 1 / (1 + exp(−k_s (step − C))): k_s.
    pub reskill_k: f64,
    /// ReSkill's C, in env steps of one of its workers (see `reskill_workers`).
    pub reskill_c: f64,
    /// ReSkill's schedule clock: the public ReSkill code evaluates the schedule at
    /// `env_step_cnt`, the env steps of *one* of its 15 MPI workers, so its weight reaches
    /// 0.5 after C × 15 steps of the whole run. Praxis evaluates the schedule at
    /// (global env steps) / `reskill_workers`, which keeps the published (k_s, C) and their
    /// clock. 1 = the schedule on the global count.
    pub reskill_workers: u32,
    /// SPiRL: target KL(π_h ‖ prior) per decision; the penalty coefficient adapts to it.
    pub spirl_target_kl: f64,
    /// SPiRL: initial coefficient of the KL penalty.
    pub spirl_kl_coef: f64,
    /// Minibatches per pass of the high-level PPO (it sees 1/H as many samples).
    pub high_minibatches: u32,
    /// Early stop of the high-level PPO passes on approx-KL (ALGORITHMS.md §2.1); 0 = never.
    pub high_target_kl: f64,
    /// Epochs in which the high-level update trains V_h only (π_h starts as the prior).
    pub critic_warmup_epochs: u32,
    /// Initial log σ of the residual (and of the direct-refinement) Gaussian.
    pub low_init_log_std: f64,
    /// Multi-resolution algos (`multires`, `multires_dsr`): the horizon H_ref that `ppo.gamma`
    /// (γ̃) discounts, so a transition of d steps is discounted by γ̃^(d / H_ref) and an env
    /// step by γ̃^(1 / H_ref). The default is DSR's H = 10, so a multi-resolution run
    /// discounts time exactly as `dsr` with 10-step skills. One-resolution algos use their
    /// skills file's H and ignore it.
    pub reference_horizon: u32,
}

impl DsrConfig {
    /// The defaults for `task`: α_max of DSR Table 1, (k, c) of S(e) on Praxis's RND error
    /// (the per-output mean squared difference, `praxis_policy::hier::rnd_errors`), and
    /// ReSkill's schedule constants.
    ///
    /// (k, c) re-derived the way DSR appendix D.4 describes (`praxis probe-rnd --task T
    /// --variant downstream --epochs 10`: "seen once" = epoch 2's median error, "refined" =
    /// epoch 10's; S goes from 5 % to 95 % of α_max between them):
    ///
    /// | task | seen once | refined | probe (k, c) | default (k, c) | S(seen once) / S(refined) |
    /// |---|---|---|---|---|---|
    /// | slippery_push | 0.0584 | 0.0157 | (−138, 0.037) | Table 1 (−300, 0.025) | 0.00 / 0.94 |
    /// | table_cleanup | 0.0704 | 0.0200 | (−117, 0.045) | Table 1 (−300, 0.025) | 0.00 / 0.82 |
    /// | pyramid_stack | 0.0605 | 0.0124 | (−122, 0.036) | probe | 0.03 / 0.57 (of α_max 0.6) |
    /// | complex_hook | 0.1269 | 0.0285 | (−60, 0.078) | probe | 0.05 / 0.95 |
    ///
    /// Table 1's (k, c) separate the two on slippery_push and table_cleanup, and measured
    /// with `praxis bench learn` (3 seeds, 327 680 steps) they are as good there as the
    /// probe's (slippery_push 57.1 ± 7.4 % against 58.7 ± 3.2 %) or better (table_cleanup
    /// 28.6 ± 15.4 % against 10.9 ± 4.4 %), so they stay. On pyramid_stack Table 1's
    /// (−10, 0.01) give S 0.23 / 0.30 and on complex_hook (−20, 0.04) 0.15 / 0.56: the gate
    /// hardly tells novel from refined pairs, the mechanism that keeps the skill space from
    /// collapsing, so those two tasks take the probe's values. The learner's tests check
    /// every task's defaults against these measured errors. complex_hook's residual also
    /// starts wider (`low_init_log_std` −2; the reason is at its line).
    pub fn for_task(task: Task) -> Self {
        let mut config = Self::default();
        match task {
            Task::PyramidStack => {
                (config.alpha_max, config.rnd_k, config.rnd_c) = (0.6, -122.0, 0.036);
                config.reskill_k = 0.000125;
                config.reskill_c = 45_000.0;
            }
            Task::ComplexHook => {
                (config.alpha_max, config.rnd_k, config.rnd_c) = (1.0, -60.0, 0.078);
                // The residual starts at σ = e^-2 ≈ 0.135, not 0.05: on complex_hook the gate
                // opens within a few epochs and PPO then shrinks σ, so the residual's first
                // σ is all the exploration refinement adds where success is the only
                // reward. Measured (`praxis bench learn --task complex_hook --algos dsr
                // --seeds 3 --budget 2048000`, the hook skills with the skills' DAgger):
                // 42.5 ± 6.9 % with −2 against 16.4 ± 3.6 % with −3; the fixed skills
                // (no_refinement) 21.7 ± 9.0 %.
                config.low_init_log_std = -2.0;
            }
            // Table 1: (1, −300, 0.025).
            Task::TableCleanup | Task::SlipperyPush | Task::Reach => {}
        }
        config
    }
}

impl Default for DsrConfig {
    fn default() -> Self {
        Self {
            skill_objective: SkillObjective::PerStep,
            alpha_max: 1.0,
            rnd_k: defaults::RND_K,
            rnd_c: defaults::RND_C,
            rnd_rounds: 10,
            rnd_learning_rate: 3e-4,
            reskill_k: 0.001,
            reskill_c: 18_000.0,
            reskill_workers: 15,
            spirl_target_kl: 1.0,
            spirl_kl_coef: 0.1,
            high_minibatches: 4,
            // Measured: without it the high-level update of a prior-initialised π_h clips
            // 35–40 % of its samples every epoch (approx-KL 0.03–0.04 per minibatch).
            high_target_kl: 0.02,
            critic_warmup_epochs: 2,
            // Measured (bench learn, slippery_push downstream, seed 1, 163 840 steps): σ = 0.2
            // (log σ = −1.6) ends at 24.6 % success, σ = 0.05 at 41.7 %: exploration noise of
            // the residual on top of precise skills costs more than it finds.
            low_init_log_std: -3.0,
            reference_horizon: defaults::SKILL_HORIZON,
        }
    }
}

/// A task variant's physical and task constants, overridden (`[env]` of a run spec and of
/// `config.toml`; `--set env.table_friction=0.5`), and per-episode uniform ranges
/// (`[env.randomize]`). Unset fields keep the variant's values (`praxis tasks` lists them);
/// the actors, `praxis evaluate` and `praxis render` of the run simulate with them. The
/// section is `[env]` because `task` is already the task's name in every spec.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_friction: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_friction: Option<f64>,
    /// kg/m³ of the task's object (the cubes' 1000): its mass.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_density: Option<f64>,
    /// Half-size of the block tasks' cube, m (0.025).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_half: Option<f64>,
    /// Highest the gripper may go, m above the table (0.30; pyramid_stack downstream 0.45).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ceiling: Option<f64>,
    /// Simulated seconds per env step (the control rate).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub substeps: Option<u32>,
    /// Steps after which an episode is truncated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u32>,
    /// Gripper speed at |action| = 1, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fingers_locked: Option<bool>,
    /// Standard deviation of Gaussian noise added to every observation value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obs_noise: Option<f64>,
    #[serde(skip_serializing_if = "EnvRandomize::is_empty")]
    pub randomize: EnvRandomize,
}

/// Per-episode uniform ranges `[low, high]` (`[env.randomize]`), drawn at each reset from
/// the env's own random stream, in field order, so episodes are reproducible per seed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvRandomize {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_friction: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_friction: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_density: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_half: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obs_noise: Option<[f64; 2]>,
}

impl EnvRandomize {
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

impl EnvConfig {
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// The allowed interval of each float parameter: (field, value, ranged, min, max, open_low).
    #[allow(clippy::type_complexity)]
    fn floats(&self) -> [(&'static str, Option<f64>, Option<[f64; 2]>, f64, f64, bool); 8] {
        let r = &self.randomize;
        [
            ("table_friction", self.table_friction, r.table_friction, 0.0, 10.0, false),
            ("object_friction", self.object_friction, r.object_friction, 0.0, 10.0, false),
            ("object_density", self.object_density, r.object_density, 0.0, 100_000.0, true),
            ("object_half", self.object_half, r.object_half, 0.01, 0.06, false),
            ("ceiling", self.ceiling, None, 0.1, 1.0, false),
            ("step_s", self.step_s, None, 0.0, 1.0, true),
            ("max_speed", self.max_speed, r.max_speed, 0.0, 10.0, true),
            ("obs_noise", self.obs_noise, r.obs_noise, 0.0, 1.0, false),
        ]
    }

    /// Checks the overrides for `task` alone (what `RunConfig::validate` checks of them).
    pub fn check(&self, task: Task) -> Result<(), ConfigErrors> {
        let mut c = Checker(Vec::new());
        self.validate(task, &mut c);
        if c.0.is_empty() { Ok(()) } else { Err(ConfigErrors(c.0)) }
    }

    /// Each field set in `other` replaces this one's.
    pub fn overridden_by(&self, other: &EnvConfig) -> EnvConfig {
        let (r, o) = (&self.randomize, &other.randomize);
        EnvConfig {
            table_friction: other.table_friction.or(self.table_friction),
            object_friction: other.object_friction.or(self.object_friction),
            object_density: other.object_density.or(self.object_density),
            object_half: other.object_half.or(self.object_half),
            ceiling: other.ceiling.or(self.ceiling),
            step_s: other.step_s.or(self.step_s),
            substeps: other.substeps.or(self.substeps),
            max_steps: other.max_steps.or(self.max_steps),
            max_speed: other.max_speed.or(self.max_speed),
            fingers_locked: other.fingers_locked.or(self.fingers_locked),
            obs_noise: other.obs_noise.or(self.obs_noise),
            randomize: EnvRandomize {
                table_friction: o.table_friction.or(r.table_friction),
                object_friction: o.object_friction.or(r.object_friction),
                object_density: o.object_density.or(r.object_density),
                object_half: o.object_half.or(r.object_half),
                max_speed: o.max_speed.or(r.max_speed),
                obs_noise: o.obs_noise.or(r.obs_noise),
            },
        }
    }

    fn validate(&self, task: Task, c: &mut Checker) {
        if task == Task::Reach && !self.is_default() {
            c.fail("env", "{…}", "task reach is kinematic: it has no physical constants to override");
            return;
        }
        for (name, value, range, min, max, open_low) in self.floats() {
            if let Some(v) = value {
                c.range_f64(&format!("env.{name}"), v, min, max, open_low);
            }
            if let Some([low, high]) = range {
                let field = format!("env.randomize.{name}");
                c.range_f64(&field, low, min, max, open_low);
                c.range_f64(&field, high, min, max, open_low);
                if low > high {
                    c.fail(&field, format!("[{low}, {high}]"), "low must not exceed high");
                }
            }
        }
        if task == Task::ComplexHook && (self.object_half.is_some() || self.randomize.object_half.is_some()) {
            c.fail("env.object_half", "…", "complex_hook's objects are its own shapes: object_half sizes the block tasks' cube");
        }
        if let Some(v) = self.substeps {
            c.range_u64("env.substeps", u64::from(v), 1, 64);
        }
        if let Some(v) = self.max_steps {
            c.range_u64("env.max_steps", u64::from(v), 1, 2000);
        }
    }
}

/// Settings of HiPPO (ALGORITHMS.md §4; the paper's appendix F unless noted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HippoConfig {
    /// N > 0: a categorical manager over N discrete latents, skills trained from scratch
    /// (the paper's n = 6). 0: a Gaussian manager over the skills file's latent space,
    /// initialised from its prior, and the extracted decoder adapted as the skill policy.
    pub latents: u32,
    /// p ~ Uniform{min_period … max_period} redrawn at every manager decision; false gives
    /// the fixed `period` (the paper's ablation).
    pub random_period: bool,
    pub min_period: u32,
    pub max_period: u32,
    /// The period when `random_period` is false.
    pub period: u32,
    /// Clip range ε of both surrogates.
    pub clip: f64,
    /// Adam learning rate of the manager and its baseline.
    pub learning_rate: f64,
    /// Adam learning rate of the skill policy and its baseline; 0 = `learning_rate`.
    pub skill_learning_rate: f64,
    /// Gradient passes over the epoch's data.
    pub update_epochs: u32,
    /// Minibatches per pass (1: each pass is one full-batch step, as the paper's).
    pub minibatches: u32,
    /// Discount per env step.
    pub gamma: f64,
    /// Hidden width of the manager (2 layers).
    pub manager_hidden: u32,
    /// Hidden width of the skill policy (2 layers) when trained from scratch; an adapted
    /// decoder keeps the skills file's.
    pub skill_hidden: u32,
    /// Hidden width of both baselines (2 layers).
    pub baseline_hidden: u32,
    /// Initial log σ of the skill policy's Gaussian.
    pub skill_init_log_std: f64,
}

impl HippoConfig {
    /// The defaults for a mode. From scratch (`latents` > 0): the paper's appendix F, the
    /// skill policy exploring with σ = 1 as flat PPO does. Adapting extracted skills
    /// (`latents` = 0) in DSR's setting, measured on source table_cleanup (30 epochs × 4096
    /// steps, seeds 1–3, success of the first 3 epochs → the last 5): the paper's settings
    /// (lr 3e-3, one full-batch step per pass, ε = 0.1, σ = e^−2) fall from 2.8 % to 1.4 %;
    /// lr 3e-4 for the manager and 3e-5 for the decoder, 4 minibatches, σ = e^−3 rise from
    /// 8.2 % to 8.2 % with ε = 0.1 and from 8.7 % to 16.5 % with ε = 0.2 (no_refinement,
    /// the high level alone: 7.7 % → 18.8 %). A decoder fine-tuned as fast as the manager
    /// loses its skills (DSR's argument against direct refinement); the manager needs
    /// DSR's high-level step sizes.
    pub fn for_latents(latents: u32) -> Self {
        if latents > 0 {
            return Self { latents, ..Self::default() };
        }
        Self {
            latents,
            learning_rate: 3e-4,
            skill_learning_rate: 3e-5,
            minibatches: 4,
            clip: 0.2,
            skill_init_log_std: -3.0,
            ..Self::default()
        }
    }

    /// The longest commitment: a segment's most steps.
    pub fn longest_period(&self) -> u32 {
        if self.random_period { self.max_period } else { self.period }
    }

    /// The skill level's learning rate.
    pub fn skill_learning_rate(&self) -> f64 {
        if self.skill_learning_rate > 0.0 { self.skill_learning_rate } else { self.learning_rate }
    }

    /// The mean period E[p] of the distribution.
    pub fn mean_period(&self) -> f64 {
        if self.random_period { f64::from(self.min_period + self.max_period) / 2.0 } else { f64::from(self.period) }
    }
}

impl Default for HippoConfig {
    fn default() -> Self {
        Self {
            latents: 6,
            random_period: true,
            min_period: 5,
            max_period: 15,
            period: 10,
            clip: 0.1,
            learning_rate: 3e-3,
            skill_learning_rate: 0.0,
            update_epochs: 10,
            minibatches: 1,
            gamma: 0.999,
            manager_hidden: 32,
            skill_hidden: 64,
            baseline_hidden: 32,
            skill_init_log_std: 0.0,
        }
    }
}

/// PPO hyperparameters (CleanRL's continuous-control defaults unless noted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Clip range ε of the probability ratio.
    pub clip: f64,
    /// Discount γ per env step.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Entropy bonus coefficient.
    pub entropy_coef: f64,
    /// Value-loss coefficient.
    pub value_coef: f64,
    /// Passes over the epoch's data.
    pub update_epochs: u32,
    /// Minibatches per pass.
    pub minibatches: u32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// Stop the passes early when approx-KL exceeds this; 0 = never.
    pub target_kl: f64,
    /// Width of the two hidden layers of the policy and value MLPs.
    pub hidden: u32,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            learning_rate: 3e-4,
            clip: 0.2,
            gamma: 0.99,
            gae_lambda: 0.95,
            entropy_coef: 0.0,
            value_coef: 0.5,
            update_epochs: 10,
            minibatches: 8,
            max_grad_norm: 0.5,
            target_kl: 0.0,
            hidden: 64,
        }
    }
}

/// The fully resolved configuration of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub run_id: String,
    /// Task the actors simulate.
    pub task: Task,
    /// Task variant; `reach` has only `source`.
    pub variant: Variant,
    /// Learning algorithm.
    pub algo: Algo,
    /// Actor processes.
    pub actors: u32,
    /// Environments per actor, stepped in lockstep with one batched forward per step.
    pub envs_per_actor: u32,
    /// Epochs to train.
    pub epochs: u32,
    /// Environment steps collected per epoch over all actors.
    pub steps_per_epoch: u64,
    /// Seed of every random stream of the run.
    pub seed: u64,
    /// Environment steps per rollout segment.
    pub segment_steps: u32,
    /// The run's folder.
    pub run_dir: PathBuf,
    pub ppo: PpoConfig,
    /// Random suffix of the run's iceoryx2 service names, drawn by the coordinator at every
    /// launch (lowercase hex, at most 16 characters).
    #[serde(default)]
    pub instance: String,
    /// The largest actor count `ScaleActors` may set (services are sized for it); 0 = `actors`.
    #[serde(default)]
    pub max_actors: u32,
    /// Skills file of `praxis pretrain`; required by every algo but `ppo`, empty otherwise.
    #[serde(default)]
    pub skills: PathBuf,
    #[serde(default)]
    pub dsr: DsrConfig,
    #[serde(default)]
    pub hippo: HippoConfig,
    /// The task variant's constants, overridden, and per-episode ranges.
    #[serde(default, skip_serializing_if = "EnvConfig::is_default")]
    pub env: EnvConfig,
    /// Threads of the learner's update (data-parallel minibatches); the coordinator
    /// resolves a spec's 0 to the available cores, so config.toml records the count
    /// (a result depends on it through float summation order). 0 here = 1.
    #[serde(default)]
    pub learner_threads: u32,
    /// The least time the learner waits on an actor that makes no progress before it
    /// reports it stalled ([`RunConfig::patience`]); 0 = [`defaults::ACTOR_PATIENCE_S`].
    #[serde(default)]
    pub actor_patience_s: f64,
    /// The newest `epoch-*` checkpoints kept (older ones are deleted after each epoch's
    /// checkpoint; named snapshots stay); a spec's 0 resolves to
    /// [`defaults::KEEP_CHECKPOINTS`]; 0 here (a config.toml from before the field) keeps
    /// every one.
    #[serde(default)]
    pub keep_checkpoints: u32,
    /// Every N-th epoch one deterministic episode of the epoch's checkpoint is rendered
    /// into TensorBoard as the image `render/episode` (manipulation tasks); 0 = off.
    #[serde(default)]
    pub tensorboard_images: u32,
}

/// Built-in defaults of the fields a spec may leave at 0.
pub mod defaults {
    use super::{Algo, Task, Variant};
    pub const TASK: Task = Task::Reach;
    pub const VARIANT: Variant = Variant::Source;
    pub const ALGO: Algo = Algo::Ppo;
    pub const ENVS_PER_ACTOR: u32 = 8;
    pub const EPOCHS: u32 = 20;
    pub const STEPS_PER_EPOCH: u64 = 4096;
    pub const SEGMENT_STEPS: u32 = 16;
    /// The floor of the learner's patience with an actor that makes no progress.
    pub const ACTOR_PATIENCE_S: f64 = 10.0;
    /// Checkpoints a run keeps (a resume can pass over a corrupt newest one).
    pub const KEEP_CHECKPOINTS: u32 = 5;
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

    /// Whether the run needs a skills file: every skill-based algo and `ppo_bc`, and
    /// `hippo` adapting extracted skills (`hippo.latents = 0`).
    pub fn needs_skills(&self) -> bool {
        self.algo.needs_skills(self.hippo.latents)
    }

    /// Threads of the learner's update: [`RunConfig::learner_threads`], at least 1.
    pub fn update_threads(&self) -> usize {
        self.learner_threads.max(1) as usize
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
        let p = &self.ppo;
        c.range_f64("ppo.learning_rate", p.learning_rate, 0.0, 1.0, true);
        c.range_f64("ppo.clip", p.clip, 0.0, 1.0, true);
        c.range_f64("ppo.gamma", p.gamma, 0.0, 1.0, true);
        c.range_f64("ppo.gae_lambda", p.gae_lambda, 0.0, 1.0, false);
        c.range_f64("ppo.entropy_coef", p.entropy_coef, 0.0, 1.0, false);
        c.range_f64("ppo.value_coef", p.value_coef, 0.0, 100.0, false);
        c.range_f64("ppo.max_grad_norm", p.max_grad_norm, 0.0, 1e6, true);
        c.range_f64("ppo.target_kl", p.target_kl, 0.0, 10.0, false);
        c.range_u64("ppo.update_epochs", u64::from(p.update_epochs), 1, 100);
        c.range_u64("ppo.minibatches", u64::from(p.minibatches), 1, 4096);
        if u64::from(p.minibatches) > self.steps_per_epoch {
            c.fail("ppo.minibatches", p.minibatches, format!("must not exceed steps_per_epoch ({})", self.steps_per_epoch));
        }
        c.range_u64("ppo.hidden", u64::from(p.hidden), 1, 4096);
        if self.needs_skills() && self.task.info().dataset.is_none() {
            c.fail(
                "algo",
                format!("{:?}", self.algo.name()),
                format!("{} has no demonstrations to extract skills from; use ppo", self.task),
            );
        }
        if self.needs_skills() && self.skills.as_os_str().is_empty() {
            let what = if self.algo == Algo::Hippo {
                "hippo adapting extracted skills (hippo.latents = 0)".to_string()
            } else {
                format!("algo {}", self.algo)
            };
            c.fail("skills", "\"\"", format!("{what} needs a skills file of `praxis pretrain`"));
        }
        let d = &self.dsr;
        c.range_f64("dsr.alpha_max", d.alpha_max, 0.0, 1.0, false);
        c.range_f64("dsr.rnd_k", d.rnd_k, -1e9, 1e9, false);
        c.range_f64("dsr.rnd_c", d.rnd_c, -1e9, 1e9, false);
        c.range_u64("dsr.rnd_rounds", u64::from(d.rnd_rounds), 0, 1000);
        c.range_f64("dsr.rnd_learning_rate", d.rnd_learning_rate, 0.0, 1.0, true);
        c.range_f64("dsr.reskill_k", d.reskill_k, 0.0, 1e3, false);
        c.range_f64("dsr.reskill_c", d.reskill_c, -1e12, 1e12, false);
        c.range_u64("dsr.reskill_workers", u64::from(d.reskill_workers), 1, 1 << 20);
        c.range_f64("dsr.spirl_target_kl", d.spirl_target_kl, 0.0, 1e3, true);
        c.range_f64("dsr.spirl_kl_coef", d.spirl_kl_coef, 0.0, 1e3, false);
        c.range_u64("dsr.high_minibatches", u64::from(d.high_minibatches), 1, 4096);
        c.range_f64("dsr.high_target_kl", d.high_target_kl, 0.0, 10.0, false);
        c.range_u64("dsr.critic_warmup_epochs", u64::from(d.critic_warmup_epochs), 0, 1_000_000);
        c.range_f64("dsr.low_init_log_std", d.low_init_log_std, -10.0, 2.0, false);
        c.range_u64("dsr.reference_horizon", u64::from(d.reference_horizon), 1, 1024);
        if self.algo.is_multires() && d.skill_objective == SkillObjective::Segment {
            c.fail(
                "dsr.skill_objective",
                "\"segment\"",
                format!("algo {} chooses skills of several horizons; it learns with the per_step objective", self.algo),
            );
        }
        self.env.validate(self.task, &mut c);
        c.range_u64("tensorboard_images", u64::from(self.tensorboard_images), 0, 1_000_000);
        if self.tensorboard_images > 0 && self.task == Task::Reach {
            c.fail("tensorboard_images", self.tensorboard_images, "task reach is kinematic and not rendered");
        }
        let h = &self.hippo;
        c.range_u64("hippo.latents", u64::from(h.latents), 0, 64);
        c.range_u64("hippo.max_period", u64::from(h.max_period), 1, 1024);
        c.range_u64("hippo.min_period", u64::from(h.min_period), 1, u64::from(h.max_period.max(1)));
        c.range_u64("hippo.period", u64::from(h.period), 1, 1024);
        c.range_f64("hippo.clip", h.clip, 0.0, 1.0, true);
        c.range_f64("hippo.learning_rate", h.learning_rate, 0.0, 1.0, true);
        c.range_f64("hippo.skill_learning_rate", h.skill_learning_rate, 0.0, 1.0, false);
        c.range_u64("hippo.update_epochs", u64::from(h.update_epochs), 1, 100);
        c.range_u64("hippo.minibatches", u64::from(h.minibatches), 1, 4096);
        c.range_f64("hippo.gamma", h.gamma, 0.0, 1.0, true);
        c.range_u64("hippo.manager_hidden", u64::from(h.manager_hidden), 1, 4096);
        c.range_u64("hippo.skill_hidden", u64::from(h.skill_hidden), 1, 4096);
        c.range_u64("hippo.baseline_hidden", u64::from(h.baseline_hidden), 1, 4096);
        c.range_f64("hippo.skill_init_log_std", h.skill_init_log_std, -10.0, 2.0, false);
        if self.algo == Algo::Hippo && self.segment_steps != h.longest_period() {
            let which = if h.random_period { "hippo.max_period" } else { "hippo.period" };
            c.fail(
                "segment_steps",
                self.segment_steps,
                format!("a hippo segment is one commitment of at most {which} = {} steps: segment_steps must equal it", h.longest_period()),
            );
        }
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
            ppo: PpoConfig::default(),
            skills: PathBuf::new(),
            dsr: DsrConfig::default(),
            hippo: HippoConfig::default(),
            env: EnvConfig::default(),
            max_actors: 0,
            instance: String::new(),
            learner_threads: 1,
            actor_patience_s: 0.0,
            keep_checkpoints: 0,
            tensorboard_images: 0,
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
        assert_eq!(fields, ["skills", "dsr.alpha_max"]);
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
        assert_eq!(fields, ["hippo.latents", "hippo.min_period", "hippo.clip"]);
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
    fn unknown_fields_are_rejected() {
        let text = valid().to_toml().replace("seed = 1", "seed = 1\nsede = 2");
        let err = RunConfig::from_toml(&text).unwrap_err();
        assert!(err.contains("sede"), "{err}");
    }
}
