//! HiPPO: its mode (`hippo.latents`: from scratch, or adapting the extracted skills) picks
//! its section's defaults and whether it takes a skills file; one segment is one
//! commitment, at most its longest period.

use super::RunSetup;
use crate::config::{Checker, HippoConfig, RunConfig};
use crate::grpc::RunSpec;
use crate::skills::SkillsMeta;

pub(super) struct Hippo;

impl RunSetup for Hippo {
    fn defaults(&self, config: &mut RunConfig, spec: &RunSpec) {
        let latents = spec.hippo.as_ref().and_then(|o| o.latents).unwrap_or(HippoConfig::default().latents);
        config.hippo = HippoConfig::for_latents(latents);
    }

    fn needs_skills(&self, config: &RunConfig) -> bool {
        config.hippo.latents == 0
    }

    fn describe(&self, config: &RunConfig) -> String {
        if config.hippo.latents == 0 {
            "hippo adapting extracted skills (hippo.latents = 0)".into()
        } else {
            format!("hippo from scratch (hippo.latents = {})", config.hippo.latents)
        }
    }

    fn segment_steps(&self, config: &RunConfig, _skills: Option<&SkillsMeta>) -> u32 {
        config.hippo.longest_period()
    }

    fn check(&self, config: &RunConfig, c: &mut Checker) {
        let h = &config.hippo;
        c.range_u64("hippo.min_period", u64::from(h.min_period), 1, u64::from(h.max_period.max(1)));
        if h.bottleneck && h.latents == 0 {
            c.fail("hippo.bottleneck", true, "the adapted decoder (hippo.latents = 0) reads the whole observation it was trained on");
        }
        if config.segment_steps != h.longest_period() {
            let which = if h.random_period { "hippo.max_period" } else { "hippo.period" };
            c.fail(
                "segment_steps",
                config.segment_steps,
                format!("a hippo segment is one commitment of at most {which} = {} steps: segment_steps must equal it", h.longest_period()),
            );
        }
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
