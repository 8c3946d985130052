//! What a run of an algorithm needs beyond its update, one module per acting shape
//! ([`Family`]): the sections' defaults that depend on the run (the task, the overrides
//! that pick a mode), whether it needs a skills file, its segment length, and the checks
//! that combine its settings with the run's and with its skills file. The resolution of a
//! spec (`praxis_coordinator::spec::resolve`) and [`RunConfig::validate`] ask these
//! through [`RunConfig`]'s methods and know no algorithm; what differs between the
//! algorithms of one shape is data of their registry rows ([`crate::registry::AlgoInfo`]).

use super::{Checker, Family, FieldError, RunConfig, defaults};
use crate::grpc::RunSpec;
use crate::skills::SkillsMeta;

mod flat;
mod hippo;
mod skill;

/// The run-setup rules of one acting shape.
pub(super) trait RunSetup: Sync {
    /// Sets the sections' defaults that depend on the run, before `spec`'s overrides apply.
    fn defaults(&self, _config: &mut RunConfig, _spec: &RunSpec) {}

    /// Whether the run needs a skills file.
    fn needs_skills(&self, config: &RunConfig) -> bool;

    /// The run, as an error about its skills file names it.
    fn describe(&self, config: &RunConfig) -> String {
        format!("algo {}", config.algo)
    }

    /// The segment length a spec's 0 resolves to, with the run's skills file, if any.
    fn segment_steps(&self, _config: &RunConfig, _skills: Option<&SkillsMeta>) -> u32 {
        defaults::SEGMENT_STEPS
    }

    /// The checks that combine its settings with the run's.
    fn check(&self, _config: &RunConfig, _c: &mut Checker) {}

    /// The checks of the run against its skills file, beyond the observations it was made for.
    fn check_skills(&self, _config: &RunConfig, _meta: &SkillsMeta, _errors: &mut Vec<FieldError>) {}
}

/// The problems of an off-policy run's replay buffer (`[sac]`), whose transitions carry
/// `action_width` floats of action (the task's, or the skills' latent): it must hold a
/// batch and the warm-up, in at most [`MAX_REPLAY_BYTES`].
pub(super) fn replay_errors(config: &RunConfig, action_width: usize) -> Vec<FieldError> {
    let (sac, task) = (&config.sac, config.task_info());
    let mut c = Checker::default();
    if u64::from(sac.batch_size) > sac.buffer_size {
        c.fail("sac.batch_size", sac.batch_size, format!("must be at most sac.buffer_size ({})", sac.buffer_size));
    }
    if sac.learning_starts > sac.buffer_size {
        c.fail("sac.learning_starts", sac.learning_starts, format!("must be at most sac.buffer_size ({})", sac.buffer_size));
    }
    let bytes = sac.buffer_size.saturating_mul(4 * (2 * task.obs_dim + action_width + 2) as u64);
    if bytes > MAX_REPLAY_BYTES {
        let reason = format!("{bytes} bytes of replay (task {}), at most {MAX_REPLAY_BYTES} (4 GiB)", task.name);
        c.fail("sac.buffer_size", sac.buffer_size, reason);
    }
    c.0
}

/// The most memory a run's replay buffer may take.
pub const MAX_REPLAY_BYTES: u64 = 4 << 30;

/// The rules of `family`.
pub(super) fn of(family: Family) -> &'static dyn RunSetup {
    match family {
        Family::Flat => &flat::Flat,
        Family::Skill => &skill::Skill,
        Family::Hippo => &hippo::Hippo,
    }
}
