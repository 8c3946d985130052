//! The flat algos: a run needs a skills file when it starts from, or learns from, the
//! task's behaviour-cloned policy ([`LearnsFrom`]).

use super::RunSetup;
use crate::config::RunConfig;
use crate::registry::LearnsFrom;

pub(super) struct Flat;

impl RunSetup for Flat {
    fn needs_skills(&self, config: &RunConfig) -> bool {
        config.algo.info().learns_from != LearnsFrom::EnvSteps
    }
}
