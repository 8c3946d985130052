//! `[env]`: a task variant's constants, overridden, and per-episode ranges.

use serde::{Deserialize, Serialize};

use super::{Checker, ConfigErrors, Task};
use crate::registry::{GATHER_APPLES, GATHER_BOMBS, gather_cells};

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
    /// Gather's robot: each scaled body's mass times this, its rotational inertia unchanged
    /// (MuJoCo's `body_mass`), 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_scale: Option<f64>,
    /// Gather's robot: each scaled body's rotational inertia times this (`body_inertia`), 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_scale: Option<f64>,
    /// Gather's robot: viscous damping of each damped actuated joint, N·m·s/rad (the
    /// snake's 0, the ant's 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_damping: Option<f64>,
    /// Gather's robot: how many of its bodies, in its model file's order (the head or torso
    /// first), `mass_scale` and `inertia_scale` change (all: the snake's 5, the ant's 13).
    /// The HiPPO paper's Table 1 changes the first half of the model's bodies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scaled_bodies: Option<u32>,
    /// Gather's robot: how many of its actuated joints, in the model file's order, take
    /// `joint_damping`; the rest keep the robot's own (all: the snake's 4, the ant's 8).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damped_joints: Option<u32>,
    /// ant_gather: the friction of the floor and of the ant's limbs, 1 (the snake touches
    /// nothing and takes none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor_friction: Option<f64>,
    /// Gather's apples (8) and bombs (8) per episode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub apples: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bombs: Option<u32>,
    /// Gather's arena extent A: objects lie on the even points of [−A, A)² (6).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub activity_range: Option<f64>,
    /// Each action held for this many simulator steps, their rewards summed (rllab's
    /// `ActionRepeatingEnv`, the HiPPO paper's "PPO with action repeat"); 1 = none. A step
    /// the runtime counts (`steps_per_epoch`, `segment_steps`, `total_env_steps`) is then
    /// one decision of that many simulator steps; `max_steps` still counts simulator steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub action_repeat: Option<u32>,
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
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_scale: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_scale: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_damping: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor_friction: Option<[f64; 2]>,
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
    fn floats(&self) -> [(&'static str, Option<f64>, Option<[f64; 2]>, f64, f64, bool); 13] {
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
            ("mass_scale", self.mass_scale, r.mass_scale, 0.0, 10.0, true),
            ("inertia_scale", self.inertia_scale, r.inertia_scale, 0.0, 10.0, true),
            ("joint_damping", self.joint_damping, r.joint_damping, 0.0, 100.0, false),
            ("floor_friction", self.floor_friction, r.floor_friction, 0.0, 10.0, false),
            ("activity_range", self.activity_range, None, 2.0, 40.0, false),
        ]
    }

    /// The fields set (as values or ranges) that only the manipulation tasks read, and
    /// those only Gather reads.
    fn set_fields(&self) -> (Vec<&'static str>, Vec<&'static str>) {
        let r = &self.randomize;
        let manipulation = [
            ("table_friction", self.table_friction.is_some() || r.table_friction.is_some()),
            ("object_friction", self.object_friction.is_some() || r.object_friction.is_some()),
            ("object_density", self.object_density.is_some() || r.object_density.is_some()),
            ("object_half", self.object_half.is_some() || r.object_half.is_some()),
            ("ceiling", self.ceiling.is_some()),
            ("max_speed", self.max_speed.is_some() || r.max_speed.is_some()),
            ("fingers_locked", self.fingers_locked.is_some()),
        ];
        let gather = [
            ("mass_scale", self.mass_scale.is_some() || r.mass_scale.is_some()),
            ("inertia_scale", self.inertia_scale.is_some() || r.inertia_scale.is_some()),
            ("joint_damping", self.joint_damping.is_some() || r.joint_damping.is_some()),
            ("floor_friction", self.floor_friction.is_some() || r.floor_friction.is_some()),
            ("scaled_bodies", self.scaled_bodies.is_some()),
            ("damped_joints", self.damped_joints.is_some()),
            ("apples", self.apples.is_some()),
            ("bombs", self.bombs.is_some()),
            ("activity_range", self.activity_range.is_some()),
        ];
        let set = |fields: &[(&'static str, bool)]| fields.iter().filter(|f| f.1).map(|f| f.0).collect();
        (set(&manipulation), set(&gather))
    }

    /// The range of one step's reward of `task` with these overrides (Gather's depends on
    /// its counts of apples and bombs, and sums over a repeated action's steps; a success
    /// ends the episode, so a success task's stays {0, 1}).
    pub fn reward_range(&self, task: Task) -> (f32, f32) {
        let (low, high) = task.info().reward_range(self.apples.unwrap_or(GATHER_APPLES), self.bombs.unwrap_or(GATHER_BOMBS));
        if task.info().has_success() {
            return (low, high);
        }
        let repeat = self.repeat() as f32;
        (low * repeat, high * repeat)
    }

    /// Simulator steps per step the runtime counts: `action_repeat`, at least 1.
    pub fn repeat(&self) -> u32 {
        self.action_repeat.unwrap_or(1).max(1)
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
            mass_scale: other.mass_scale.or(self.mass_scale),
            inertia_scale: other.inertia_scale.or(self.inertia_scale),
            joint_damping: other.joint_damping.or(self.joint_damping),
            floor_friction: other.floor_friction.or(self.floor_friction),
            scaled_bodies: other.scaled_bodies.or(self.scaled_bodies),
            damped_joints: other.damped_joints.or(self.damped_joints),
            apples: other.apples.or(self.apples),
            bombs: other.bombs.or(self.bombs),
            activity_range: other.activity_range.or(self.activity_range),
            action_repeat: other.action_repeat.or(self.action_repeat),
            randomize: EnvRandomize {
                table_friction: o.table_friction.or(r.table_friction),
                object_friction: o.object_friction.or(r.object_friction),
                object_density: o.object_density.or(r.object_density),
                object_half: o.object_half.or(r.object_half),
                max_speed: o.max_speed.or(r.max_speed),
                obs_noise: o.obs_noise.or(r.obs_noise),
                mass_scale: o.mass_scale.or(r.mass_scale),
                inertia_scale: o.inertia_scale.or(r.inertia_scale),
                joint_damping: o.joint_damping.or(r.joint_damping),
                floor_friction: o.floor_friction.or(r.floor_friction),
            },
        }
    }

    pub(super) fn validate(&self, task: Task, c: &mut Checker) {
        if task == Task::Reach && !(EnvConfig { max_speed: None, obs_noise: None, action_repeat: None, ..self.clone() }).is_default() {
            c.fail(
                "env",
                "{…}",
                "task reach is kinematic: of [env] it takes only max_speed, obs_noise and action_repeat, no physical constant or range",
            );
            return;
        }
        let (manipulation, gather) = self.set_fields();
        let is_gather = task.info().reward == crate::registry::Reward::Gather;
        let floor_friction = gather.contains(&"floor_friction");
        for field in if is_gather { manipulation } else { gather } {
            let reason = match task {
                Task::SnakeGather => {
                    "snake_gather's snake swims and touches nothing: the table, objects, gripper and their friction are the manipulation tasks'"
                }
                Task::AntGather => {
                    "ant_gather's ant walks on a bare floor: the table, objects, gripper and their friction are the manipulation tasks'"
                }
                _ => "the robot's masses, joints and the arena's objects are Gather's (snake_gather, ant_gather)",
            };
            c.fail(&format!("env.{field}"), format!("(set for task {task})"), reason);
        }
        if task == Task::SnakeGather && floor_friction {
            c.fail("env.floor_friction", "(set for task snake_gather)", "the snake swims and touches nothing: no floor, no friction");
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
            // Gather's episodes are long (HiPPO's horizon of 8000 steps).
            c.range_u64("env.max_steps", u64::from(v), 1, if is_gather { 20_000 } else { 2000 });
        }
        if let Some(v) = self.action_repeat {
            c.range_u64("env.action_repeat", u64::from(v), 1, 100);
        }
        if let Some((bodies, joints)) = crate::registry::gather_robot_parts(task) {
            if let Some(v) = self.scaled_bodies {
                c.range_u64("env.scaled_bodies", u64::from(v), 1, bodies);
            }
            if let Some(v) = self.damped_joints {
                c.range_u64("env.damped_joints", u64::from(v), 1, joints);
            }
        }
        for (field, value) in [("env.apples", self.apples), ("env.bombs", self.bombs)] {
            if let Some(v) = value {
                c.range_u64(field, u64::from(v), 0, 400);
            }
        }
        if is_gather {
            let (apples, bombs) = (self.apples.unwrap_or(GATHER_APPLES), self.bombs.unwrap_or(GATHER_BOMBS));
            let objects = u64::from(apples) + u64::from(bombs);
            let range = self.activity_range.unwrap_or(crate::registry::GATHER_ACTIVITY_RANGE);
            let cells = gather_cells(range);
            if objects == 0 || objects > cells {
                c.fail(
                    "env.apples",
                    format!("{apples} apples and {bombs} bombs"),
                    format!("an arena of activity_range {range} has {cells} cells for at least one and at most {cells} objects"),
                );
            }
        }
    }
}
