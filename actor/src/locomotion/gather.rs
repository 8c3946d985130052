//! rllab's Gather (`rllab/envs/mujoco/gather/gather_env.py`, which HiPPO's code reuses):
//! apples and bombs on a grid of an arena, sensed by range sensors, collected by touching.
//!
//! - **Objects.** At each reset, `apples` apples then `bombs` bombs on distinct cells of
//!   the grid {2k : k ∈ [−⌊A/2⌋, ⌊A/2⌋)}² of the arena's `activity_range` A (6: the
//!   asymmetric {−6, −4, …, 4}² of rllab's `randint`), none nearer the origin than 2.
//! - **Collecting.** After each step every object whose distance to the robot's centre of
//!   mass is under 1 is collected and removed: an apple gives +1, a bomb −1. The episode
//!   ends when every object is collected, when the robot falls, or at the time limit.
//! - **Sensors** ([`readings`]): 10 bins over the full circle around the robot's heading,
//!   for apples and for bombs separately; a bin reads 1 − d/6 of the nearest object of its
//!   kind within range 6 whose bearing falls in it, else 0.
//! - **Observation:** the robot's proprioception, then the 10 apple and the 10 bomb bins.

use super::{Robot, RobotPhysics};
use crate::env::{ActionError, Env, EpisodeEnd, StepOutcome};
use praxis_policy::rng::Rng;

/// An object's position and kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    pub x: f64,
    pub y: f64,
    pub apple: bool,
}

/// The arena's constants (rllab's `GatherEnv` defaults with HiPPO's overrides).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatherParams {
    pub apples: u32,
    pub bombs: u32,
    /// The arena's extent A: objects lie on the grid of even coordinates in [−A, A).
    pub activity_range: f64,
    /// No object nearer the origin than this.
    pub robot_object_spacing: f64,
    /// An object nearer the robot's centre of mass than this is collected.
    pub catch_range: f64,
    pub bins: usize,
    pub sensor_range: f64,
    /// The angle the bins cover, centred on the heading (HiPPO: the full circle).
    pub sensor_span: f64,
    /// The reward of the step the robot falls on (rllab's `dying_cost`).
    pub dying_cost: f32,
    pub max_steps: u32,
    /// Standard deviation of Gaussian noise added to every observation value.
    pub obs_noise: f32,
}

impl GatherParams {
    /// HiPPO's arena: 8 apples, 8 bombs, range 6, sensors over 2π, for `max_steps`.
    pub fn hippo(max_steps: u32) -> Self {
        use praxis_proto::registry::{GATHER_ACTIVITY_RANGE, GATHER_APPLES, GATHER_BOMBS, GATHER_DYING_COST};
        Self {
            apples: GATHER_APPLES,
            bombs: GATHER_BOMBS,
            activity_range: GATHER_ACTIVITY_RANGE,
            robot_object_spacing: 2.0,
            catch_range: 1.0,
            bins: 10,
            sensor_range: 6.0,
            sensor_span: 2.0 * std::f64::consts::PI,
            dying_cost: GATHER_DYING_COST,
            max_steps,
            obs_noise: 0.0,
        }
    }

    /// The grid's cells an object may take (rllab's `randint(−A/2, A/2) · 2`, off the
    /// origin's spacing).
    pub fn cells(&self) -> Vec<(i64, i64)> {
        let half = (self.activity_range / 2.0).floor() as i64;
        let spacing2 = self.robot_object_spacing * self.robot_object_spacing;
        let mut cells = Vec::new();
        for i in -half..half {
            for j in -half..half {
                let (x, y) = ((2 * i) as f64, (2 * j) as f64);
                if x * x + y * y >= spacing2 {
                    cells.push((2 * i, 2 * j));
                }
            }
        }
        cells
    }
}

/// The objects of a new episode: apples then bombs, each on a cell drawn uniformly from
/// those left (rllab redraws on a taken cell, which is the same distribution). The caller
/// has checked there are enough cells.
pub fn place_objects(params: &GatherParams, rng: &mut Rng) -> Vec<Object> {
    let mut free = params.cells();
    let count = (params.apples + params.bombs) as usize;
    assert!(free.len() >= count, "validated: {count} objects on {} cells", free.len());
    (0..count)
        .map(|n| {
            let at = (rng.uniform() * free.len() as f64) as usize;
            let (x, y) = free.swap_remove(at.min(free.len() - 1));
            Object { x: x as f64, y: y as f64, apple: n < params.apples as usize }
        })
        .collect()
}

/// The sensors' bins (`apples`, `bombs`, each `params.bins` long) of a robot at `xy` with
/// heading `heading`: each bin holds 1 − d/range of the nearest object of its kind in range
/// whose bearing from the heading, in (−π, π], falls in it, else 0. A bearing of exactly
/// +span/2 falls in the last bin (rllab's index would run past it).
pub fn readings(objects: &[Object], xy: [f64; 2], heading: f64, params: &GatherParams, apples: &mut [f32], bombs: &mut [f32]) {
    use std::f64::consts::PI;
    apples.fill(0.0);
    bombs.fill(0.0);
    let resolution = params.sensor_span / params.bins as f64;
    let half_span = params.sensor_span / 2.0;
    for o in objects {
        let (dx, dy) = (o.x - xy[0], o.y - xy[1]);
        let distance = (dx * dx + dy * dy).sqrt();
        if distance > params.sensor_range {
            continue;
        }
        let mut angle = (dy.atan2(dx) - heading).rem_euclid(2.0 * PI);
        if angle > PI {
            angle -= 2.0 * PI;
        }
        if angle.abs() > half_span {
            continue;
        }
        let bin = (((angle + half_span) / resolution) as usize).min(params.bins - 1);
        let intensity = (1.0 - distance / params.sensor_range) as f32;
        let out = if o.apple { &mut apples[bin] } else { &mut bombs[bin] };
        // The nearest object of its kind wins its bin (rllab writes them farthest first).
        *out = out.max(intensity);
    }
}

/// The objects `xy` collects: each within the catch range is removed; the reward is +1
/// per apple and −1 per bomb.
pub fn collect(objects: &mut Vec<Object>, xy: [f64; 2], catch_range: f64) -> f32 {
    let mut reward = 0.0;
    objects.retain(|o| {
        let caught = (o.x - xy[0]).powi(2) + (o.y - xy[1]).powi(2) < catch_range * catch_range;
        if caught {
            reward += if o.apple { 1.0 } else { -1.0 };
        }
        !caught
    });
    reward
}

/// Per-episode uniform ranges `[low, high]` of a robot's physics and the sensors' noise
/// (`[env.randomize]`), drawn at each reset in field order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ranges {
    pub mass_scale: Option<[f64; 2]>,
    pub inertia_scale: Option<[f64; 2]>,
    pub joint_damping: Option<[f64; 2]>,
    pub friction: Option<[f64; 2]>,
    pub obs_noise: Option<[f64; 2]>,
}

/// Gather with robot `R`.
pub struct GatherEnv<R: Robot> {
    robot: R,
    /// The run's physics and noise; an episode's are drawn from them and `ranges`.
    base: (RobotPhysics, f32),
    ranges: Ranges,
    physics: RobotPhysics,
    params: GatherParams,
    objects: Vec<Object>,
    steps: u32,
    rng: Rng,
}

impl<R: Robot> GatherEnv<R> {
    pub fn new(physics: RobotPhysics, params: GatherParams, seed: u64) -> Self {
        Self::with_ranges(physics, params, Ranges::default(), seed)
    }

    pub fn with_ranges(physics: RobotPhysics, params: GatherParams, ranges: Ranges, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let robot = R::build(&physics, &mut rng);
        Self { robot, base: (physics, params.obs_noise), ranges, physics, params, objects: Vec::new(), steps: 0, rng }
    }

    /// The physics of the episode under way (the run's, or drawn from its ranges).
    pub fn physics(&self) -> &RobotPhysics {
        &self.physics
    }

    pub fn robot(&self) -> &R {
        &self.robot
    }

    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    pub fn params(&self) -> &GatherParams {
        &self.params
    }

    /// Places `robot` in place of the episode's (for tests and hand-built scenes).
    pub fn set_robot(&mut self, robot: R) {
        self.robot = robot;
    }

    /// Places `objects` in place of the episode's (for tests and hand-built scenes).
    pub fn set_objects(&mut self, objects: Vec<Object>) {
        self.objects = objects;
    }

    pub fn write_obs(&mut self, obs: &mut [f32]) {
        let p = R::PROPRIO_DIM;
        let bins = self.params.bins;
        self.robot.write_proprio(&mut obs[..p]);
        let (apples, bombs) = obs[p..p + 2 * bins].split_at_mut(bins);
        readings(&self.objects, self.robot.com_xy(), self.robot.heading(), &self.params, apples, bombs);
        // Drawn from the episode's stream only with noise, so noiseless runs are unchanged.
        if self.params.obs_noise > 0.0 {
            for v in obs.iter_mut() {
                *v += self.params.obs_noise * self.rng.normal() as f32;
            }
        }
    }
}

impl<R: Robot> Env for GatherEnv<R> {
    fn obs_dim(&self) -> usize {
        R::PROPRIO_DIM + 2 * self.params.bins
    }

    fn act_dim(&self) -> usize {
        R::ACT_DIM
    }

    fn reset(&mut self, obs: &mut [f32]) {
        // Nothing is drawn without ranges, so runs without them are unchanged.
        let (base, noise) = self.base;
        let r = self.ranges;
        let rng = &mut self.rng;
        let mut draw = |range: Option<[f64; 2]>, value: f32| range.map_or(value, |[low, high]| rng.range(low, high) as f32);
        self.physics = RobotPhysics {
            mass_scale: draw(r.mass_scale, base.mass_scale),
            inertia_scale: draw(r.inertia_scale, base.inertia_scale),
            joint_damping: draw(r.joint_damping, base.joint_damping),
            friction: draw(r.friction, base.friction),
            ..base
        };
        self.params.obs_noise = draw(r.obs_noise, noise);
        // rllab places the objects, then resets the robot.
        self.objects = place_objects(&self.params, &mut self.rng);
        self.robot = R::build(&self.physics, &mut self.rng);
        self.steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, ActionError> {
        self.robot.step(action)?;
        self.steps += 1;
        if self.robot.fallen() {
            self.write_obs(obs);
            return Ok(StepOutcome { reward: self.params.dying_cost, end: Some(EpisodeEnd::Failure) });
        }
        let reward = collect(&mut self.objects, self.robot.com_xy(), self.params.catch_range);
        self.write_obs(obs);
        let end = if self.objects.is_empty() {
            Some(EpisodeEnd::Finished)
        } else if self.steps >= self.params.max_steps {
            Some(EpisodeEnd::TimeLimit)
        } else {
            None
        };
        Ok(StepOutcome { reward, end })
    }

    fn random_state(&self) -> u64 {
        self.rng.state()
    }

    fn set_random_state(&mut self, state: u64) {
        self.rng = Rng::new(state);
    }
}
