//! DSR, its ablations and baselines, and the multi-resolution algos: their `[dsr]`
//! defaults per task, one segment per skill (H = the skills file's horizon, the longest
//! with several), and a skills file of the resolutions they choose among.

use super::RunSetup;
use crate::config::{Checker, DsrConfig, FieldError, RunConfig, SkillObjective, Task};
use crate::grpc::RunSpec;
use crate::skills::SkillsMeta;

pub(super) struct Skill;

impl RunSetup for Skill {
    fn defaults(&self, config: &mut RunConfig, _spec: &RunSpec) {
        config.dsr = DsrConfig::for_task(config.task);
        if config.algo.reads("sac", "target_divergence") {
            // SPiRL's warm-up: 5000 transitions of its skill MDP (the SPiRL and Skill-Critic
            // codes' n_warmup_steps).
            config.sac.learning_starts = 5000;
        }
        if config.algo.reads("sac", "low_target_divergence") {
            // Skill-Critic's high-level δ: its Fetch configs keep the code's default of 1.
            config.sac.target_divergence = 1.0;
        }
    }

    fn needs_skills(&self, _config: &RunConfig) -> bool {
        true
    }

    fn segment_steps(&self, _config: &RunConfig, skills: Option<&SkillsMeta>) -> u32 {
        skills.map_or(crate::config::defaults::SEGMENT_STEPS, |meta| meta.horizon as u32)
    }

    fn check(&self, config: &RunConfig, c: &mut Checker) {
        if config.algo.is_multires() && config.dsr.skill_objective == SkillObjective::Segment {
            c.fail(
                "dsr.skill_objective",
                "\"segment\"",
                format!("algo {} chooses skills of several horizons; it learns with the per_step objective", config.algo),
            );
        }
    }

    fn check_skills(&self, config: &RunConfig, meta: &SkillsMeta, errors: &mut Vec<FieldError>) {
        if config.algo.reads("sac", "buffer_size") {
            errors.extend(super::replay_errors(config, meta.latent_dim));
        }
        if config.segment_steps as usize != meta.horizon {
            let what = if meta.is_multires() { "the longest horizon" } else { "the skill horizon H" };
            errors.push(FieldError {
                field: "segment_steps".into(),
                value: config.segment_steps.to_string(),
                reason: format!("must equal {what} = {} of the skills file", meta.horizon),
            });
        }
    }
}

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
