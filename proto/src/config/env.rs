//! `[env]`: a task variant's constants, overridden, and per-episode ranges.

use serde::{Deserialize, Serialize};

use super::{Checker, ConfigErrors, Task};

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

    pub(super) fn validate(&self, task: Task, c: &mut Checker) {
        if task == Task::Reach && !(EnvConfig { max_speed: None, obs_noise: None, ..self.clone() }).is_default() {
            c.fail("env", "{…}", "task reach is kinematic: of [env] it takes only max_speed and obs_noise, no physical constant or range");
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
