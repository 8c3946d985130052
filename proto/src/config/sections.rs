//! The algorithm settings sections of the run config (`[ppo]`, `[dsr]`, `[hippo]`, …).
//! Each is declared once, as a `@section` message of `control.proto` — its fields, their
//! docs, defaults and ranges — and generated from there by `proto/build.rs` (the struct,
//! its `Default`, the mapping to and from its gRPC message, its range checks). What a
//! section needs beyond that is written here: defaults that depend on the task or on
//! another field.

use super::{Checker, FieldError, RunConfig, SkillObjective, Task};

include!(concat!(env!("OUT_DIR"), "/sections.rs"));

impl DsrConfig {
    /// The defaults for `task`: α_max of DSR Table 1, (k, c) of S(e) on Praxis's RND error
    /// (the per-output mean squared difference, `praxis_policy::hier::rnd_errors`) and
    /// ReSkill's schedule. Table 1's (k, c) stay where they separate novel from refined
    /// pairs on this error; elsewhere they are re-derived with DSR appendix D.4's procedure
    /// (`praxis probe-rnd`). The measurements are in docs/defaults.md.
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
                // The residual's first σ is all the exploration refinement adds where success
                // is the only reward: it starts wider (docs/defaults.md).
                config.low_init_log_std = -2.0;
            }
            // Table 1's (1, −300, 0.025): slippery_push, table_cleanup, and a task without
            // measurements of its own.
            _ => {}
        }
        config
    }
}

impl HippoConfig {
    /// The defaults for a mode. From scratch (`latents` > 0): the paper's appendix F, the
    /// skill policy exploring with σ = 1 as flat PPO does. Adapting extracted skills
    /// (`latents` = 0): DSR's high-level step sizes for the manager and a ten times slower
    /// decoder, which otherwise loses its skills (docs/defaults.md has the measurements).
    pub fn for_latents(latents: u32) -> Self {
        if latents > 0 {
            return Self { latents, bottleneck: true, ..Self::default() };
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

    /// The mean period E\[p\] of the distribution.
    pub fn mean_period(&self) -> f64 {
        if self.random_period { f64::from(self.min_period + self.max_period) / 2.0 } else { f64::from(self.period) }
    }
}
