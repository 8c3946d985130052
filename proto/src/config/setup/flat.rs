//! The flat algos: a run needs a skills file when it starts from, or learns from, the
//! task's behaviour-cloned policy ([`LearnsFrom`]).

use super::RunSetup;
use crate::config::{Checker, RunConfig};
use crate::registry::LearnsFrom;

pub(super) struct Flat;

impl RunSetup for Flat {
    fn needs_skills(&self, config: &RunConfig) -> bool {
        config.algo.info().learns_from != LearnsFrom::EnvSteps
    }

    fn check(&self, config: &RunConfig, c: &mut Checker) {
        if config.algo.reads("sac", "buffer_size") {
            c.0.extend(super::replay_errors(config, config.task_info().act_dim));
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Algo, RunConfig, Task};

    #[test]
    fn a_replay_buffer_must_hold_a_batch_its_warm_up_and_fit_the_memory_bound() {
        let mut config = RunConfig { algo: Algo::Sac, task: Task::Reach, ..crate::config::tests::valid() };
        config.validate().unwrap();
        (config.sac.buffer_size, config.sac.batch_size, config.sac.learning_starts) = (100, 256, 101);
        let text = config.validate().unwrap_err().to_string();
        assert!(text.contains("sac.batch_size = 256: must be at most sac.buffer_size (100)"), "{text}");
        assert!(text.contains("sac.learning_starts = 101: must be at most sac.buffer_size (100)"), "{text}");
        config.sac = Default::default();
        config.sac.buffer_size = 20_000_000;
        config.task = Task::ComplexHook;
        let text = config.validate().unwrap_err().to_string();
        assert!(text.contains("sac.buffer_size = 20000000: 7360000000 bytes of replay (task complex_hook)"), "{text}");
    }
}
