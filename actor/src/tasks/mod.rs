//! The four manipulation tasks of ReSkill/DSR on the common robot, each in a source and a
//! downstream variant (TASKS.md). A scene is a plain function of the episode's random
//! draws that builds a fresh world; the same seed gives a bit-identical episode.
//!
//! Observation of the block tasks (25, the ReSkill layout):
//!
//! | index | meaning |
//! |---|---|
//! | 0–2 | gripper (grasp-centre) position |
//! | 3–4 | finger positions relative to the grasp centre (each half the opening) |
//! | 5–7 | gripper velocity · dt |
//! | 8–9 | finger velocities · dt |
//! | 10–12 | object position (the cube pushed / picked / stacked; the hook task's target object) |
//! | 13–15 | object − gripper |
//! | 16–18 | (object velocity − gripper velocity) · dt |
//! | 19–21 | goal position |
//! | 22–24 | zeros |
//!
//! `complex_hook` adds (43 in all): 25–27 hook position, 28–30 hook rotation (Euler
//! XYZ, radians), 31–33 hook − gripper, 34–36 hook velocity · dt, 37–39 hook angular
//! velocity · dt, 40–42 (hook velocity − gripper velocity) · dt.
//!
//! Action (4): dx, dy, dz ∈ [−1, 1] times `max_speed · step_s` (0.05 m at 25 Hz), clipped
//! to the workspace; grip ∈ [−1, 1] sets the finger opening from closed to fully open.

use rapier3d::prelude::*;

use crate::env::{ActionError, Env, StepOutcome, validate_action};
use crate::robot::{GraspRegion, Graspable, Gripper, MAX_OPENING, table_world};
use praxis_policy::rng::Rng;

include!(concat!(env!("OUT_DIR"), "/scenes.rs"));

pub use complex_hook::{HOOK_HANDLE_HALF, HOOK_TIP_CENTRE, HOOK_TIP_HALF, ObjectShape};
pub use praxis_proto::config::{EnvConfig, EnvRandomize, Task, Variant};
pub use pyramid_stack::BIG_CUBE_HALF;
pub use slippery_push::PUSH_REST_SPEED;
pub use table_cleanup::{TRAY_INNER_HALF, TRAY_WALL_HEIGHT};

/// One manipulation task, in its own file of this folder (the build finds it): the
/// registry's task it is, its physics and control parameters per variant, its scene
/// (built from the episode's random draws into a fresh world) and its success test.
pub(crate) struct Scene {
    task: Task,
    params: fn(Params, Variant) -> Params,
    build: fn(&mut ManipulationEnv, &mut PhysicsWorld, &mut Vec<Graspable>, Vector),
    success: fn(&ManipulationEnv) -> bool,
}

/// Builds the env of `task` in `variant` for the episode seed `seed`: the one place a
/// task's name becomes a scene.
pub fn make_env(task: Task, variant: Variant, seed: u64) -> Box<dyn Env> {
    make_env_with(task, variant, &EnvConfig::default(), seed)
}

/// [`make_env`] with a run's `[env]` overrides and per-episode ranges (validated by
/// `RunConfig::validate`; reach, kinematic, takes none).
pub fn make_env_with(task: Task, variant: Variant, env: &EnvConfig, seed: u64) -> Box<dyn Env> {
    match ManipulationEnv::with_env(task, variant, env, seed) {
        Ok(env) => Box::new(env),
        Err(_) => Box::new(crate::reach::ReachEnv::new(seed)),
    }
}

/// The scene of `task`; `None` for a task without one (`reach`, which is kinematic).
pub(crate) fn scene(task: Task) -> Option<&'static Scene> {
    SCENES.iter().copied().find(|s| s.task == task)
}

/// Whether `task` is simulated with rapier3d (it has a scene file).
pub fn is_manipulation(task: Task) -> bool {
    scene(task).is_some()
}

/// The manipulation tasks, in the registry's order.
pub fn manipulation_tasks() -> Vec<Task> {
    Task::ALL.iter().copied().filter(|&t| is_manipulation(t)).collect()
}

/// What a body of a scene is: the table, the robot, the task's object, a second object
/// (big cube, hook), or a fixture (tray, walls, goal marker).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Table,
    Gripper,
    Object,
    Other,
    Fixture,
}

/// The physical and control parameters of a task variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Simulated seconds per env step.
    pub step_s: f32,
    /// Physics substeps per env step: 2 for the block tasks (the contact-gated grasp does
    /// not depend on it, and it doubles the steps/s of 4), 4 for the hook.
    pub substeps: usize,
    /// Gripper speed at |action| = 1, m/s.
    pub max_speed: f32,
    pub workspace_min: Vector,
    pub workspace_max: Vector,
    pub max_steps: u32,
    pub table_friction: f32,
    pub object_friction: f32,
    /// kg/m³ of the task's objects (the cubes, the hook task's target).
    pub object_density: f32,
    /// Half-size of the block tasks' cube (m); the hook task's shapes and pyramid_stack's
    /// big cube keep theirs.
    pub object_half: f32,
    pub fingers_locked: bool,
    /// Standard deviation of the Gaussian noise on every observation value.
    pub obs_noise: f32,
}

/// Half-size of the cubes of slippery_push and table_cleanup, and of pyramid_stack's small cube.
pub const CUBE_HALF: f32 = 0.025;

const TABLE_HALF: Vector = Vector::new(0.7, 0.6, 0.02);
const CUBE_DENSITY: f32 = 1000.0;

impl Params {
    /// A GIF frame's delay for one env step: the control period in hundredths of a second
    /// (GIF's unit), at least 1.
    pub fn gif_delay_cs(&self) -> u16 {
        (self.step_s * 100.0).round().max(1.0) as u16
    }

    /// The parameters of `task`'s variant; `None` for a task without a scene.
    pub fn of_task(task: Task, variant: Variant) -> Option<Self> {
        scene(task).map(|scene| Self::of(scene, variant))
    }

    /// The parameters of a manipulation task's variant.
    pub(crate) fn of(scene: &Scene, variant: Variant) -> Self {
        let base = Params {
            step_s: 0.04,
            substeps: 2,
            max_speed: 1.25,
            workspace_min: Vector::new(-0.25, -0.25, 0.022),
            workspace_max: Vector::new(0.25, 0.25, 0.30),
            max_steps: 50,
            table_friction: 1.0,
            object_friction: 1.0,
            object_density: CUBE_DENSITY,
            object_half: CUBE_HALF,
            fingers_locked: false,
            obs_noise: 0.0,
        };
        (scene.params)(base, variant)
    }

    /// These parameters with a run's `[env]` overrides (its ranges are drawn per episode:
    /// [`Params::drawn`]).
    pub fn with(self, env: &EnvConfig) -> Self {
        let f = |v: Option<f64>, default: f32| v.map_or(default, |v| v as f32);
        Self {
            table_friction: f(env.table_friction, self.table_friction),
            object_friction: f(env.object_friction, self.object_friction),
            object_density: f(env.object_density, self.object_density),
            object_half: f(env.object_half, self.object_half),
            workspace_max: Vector::new(self.workspace_max.x, self.workspace_max.y, f(env.ceiling, self.workspace_max.z)),
            step_s: f(env.step_s, self.step_s),
            substeps: env.substeps.map_or(self.substeps, |v| v as usize),
            max_steps: env.max_steps.unwrap_or(self.max_steps),
            max_speed: f(env.max_speed, self.max_speed),
            fingers_locked: env.fingers_locked.unwrap_or(self.fingers_locked),
            obs_noise: f(env.obs_noise, self.obs_noise),
            ..self
        }
    }

    /// One episode's parameters: every range of `randomize` drawn, in field order, from
    /// `rng` (nothing drawn when it is empty, so runs without ranges are unchanged).
    pub fn drawn(self, randomize: &EnvRandomize, rng: &mut Rng) -> Self {
        let mut draw = |range: Option<[f64; 2]>, value: f32| range.map_or(value, |[low, high]| rng.range(low, high) as f32);
        Self {
            table_friction: draw(randomize.table_friction, self.table_friction),
            object_friction: draw(randomize.object_friction, self.object_friction),
            object_density: draw(randomize.object_density, self.object_density),
            object_half: draw(randomize.object_half, self.object_half),
            max_speed: draw(randomize.max_speed, self.max_speed),
            obs_noise: draw(randomize.obs_noise, self.obs_noise),
            ..self
        }
    }

    /// Metres the gripper moves per unit action per env step.
    pub fn action_scale(&self) -> f32 {
        self.max_speed * self.step_s
    }
}

/// Positions a scripted controller needs, read from the simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    pub gripper: Vector,
    pub opening: f32,
    pub held: bool,
    pub object: Vector,
    pub goal: Vector,
    /// The hook's position (complex_hook only).
    pub hook: Vector,
    /// The hook's target object's half-extent along x (complex_hook only).
    pub object_half_x: f32,
}

/// One instance of a manipulation task.
pub struct ManipulationEnv {
    pub task: Task,
    scene: &'static Scene,
    pub variant: Variant,
    /// This episode's parameters: `base` with the ranges drawn.
    pub params: Params,
    /// The variant's parameters with the run's overrides, and the per-episode ranges.
    base: Params,
    randomize: EnvRandomize,
    world: PhysicsWorld,
    gripper: Gripper,
    graspables: Vec<Graspable>,
    object: RigidBodyHandle,
    object_shape: ObjectShape,
    big_cube: Option<RigidBodyHandle>,
    hook: Option<RigidBodyHandle>,
    goal: Vector,
    previous_gripper: Vector,
    previous_opening: f32,
    steps: u32,
    rng: Rng,
}

fn dynamic_box(world: &mut PhysicsWorld, at: Vector, half: f32, friction: f32, density: f32) -> RigidBodyHandle {
    world
        .insert(
            RigidBodyBuilder::dynamic().translation(at).can_sleep(false),
            ColliderBuilder::cuboid(half, half, half).friction(friction).density(density),
        )
        .0
}

fn cube_graspable(body: RigidBodyHandle, half: f32) -> Graspable {
    Graspable {
        body,
        region: GraspRegion { centre: Vector::ZERO, half: Vector::new(half * 0.8, half, half * 0.8) },
        grip_half: Vector::splat(half),
    }
}

impl ManipulationEnv {
    /// The env of a manipulation task ([`is_manipulation`]); another task is an error
    /// naming it.
    pub fn new(task: Task, variant: Variant, seed: u64) -> Result<Self, String> {
        Self::with_env(task, variant, &EnvConfig::default(), seed)
    }

    /// [`ManipulationEnv::new`] with a run's `[env]` overrides and per-episode ranges.
    pub fn with_env(task: Task, variant: Variant, overrides: &EnvConfig, seed: u64) -> Result<Self, String> {
        let scene = scene(task).ok_or_else(|| format!("task {task} has no scene: it is not a manipulation task"))?;
        let params = Params::of(scene, variant).with(overrides);
        let mut world = table_world(params.step_s, params.substeps, TABLE_HALF, params.table_friction);
        let gripper = Gripper::new(&mut world, Vector::new(0.0, 0.0, 0.15), MAX_OPENING);
        let object = world.insert_body(RigidBodyBuilder::fixed());
        let mut env = Self {
            task,
            scene,
            variant,
            params,
            base: params,
            randomize: overrides.randomize,
            world,
            gripper,
            graspables: Vec::new(),
            object,
            object_shape: ObjectShape::Cube,
            big_cube: None,
            hook: None,
            goal: Vector::ZERO,
            previous_gripper: Vector::ZERO,
            previous_opening: 0.0,
            steps: 0,
            rng: Rng::new(seed),
        };
        env.build();
        Ok(env)
    }

    /// Puts the task's cube (its object) on the table at `at` (xy), graspable: the block
    /// scenes' common first body.
    fn place_cube(&mut self, world: &mut PhysicsWorld, graspables: &mut Vec<Graspable>, at: Vector) {
        let half = self.params.object_half;
        self.object = dynamic_box(world, at + Vector::Z * half, half, self.params.object_friction, self.params.object_density);
        graspables.push(cube_graspable(self.object, half));
    }

    fn uniform(&mut self, low: f32, high: f32) -> f32 {
        self.rng.range(f64::from(low), f64::from(high)) as f32
    }

    /// A point on the table at least `min_distance` (xy) from every point in `away`.
    fn table_point(&mut self, half_x: f32, half_y: f32, away: &[Vector], min_distance: f32) -> Vector {
        loop {
            let p = Vector::new(self.uniform(-half_x, half_x), self.uniform(-half_y, half_y), 0.0);
            if away.iter().all(|a| (a.truncate() - p.truncate()).length() >= min_distance) {
                return p;
            }
        }
    }

    /// Builds a fresh world for a new episode from the next random draws.
    fn build(&mut self) {
        if !self.randomize.is_empty() {
            self.params = self.base.drawn(&self.randomize, &mut self.rng);
        }
        let p = self.params;
        let mut world = table_world(p.step_s, p.substeps, TABLE_HALF, p.table_friction);
        let home = Vector::new(self.uniform(-0.05, 0.05), self.uniform(-0.05, 0.05), 0.12);
        let mut gripper = Gripper::new(&mut world, home, if p.fingers_locked { 0.0 } else { MAX_OPENING });
        gripper.locked = p.fingers_locked;
        let mut graspables = Vec::new();
        self.big_cube = None;
        self.hook = None;
        self.object_shape = ObjectShape::Cube;
        (self.scene.build)(self, &mut world, &mut graspables, home);
        self.world = world;
        self.gripper = gripper;
        self.graspables = graspables;
        self.previous_gripper = home;
        self.previous_opening = self.gripper.opening;
        self.steps = 0;
    }

    fn object_position(&self) -> Vector {
        self.world.bodies[self.object].translation()
    }

    /// Privileged state for the scripted controllers.
    pub fn state(&self) -> State {
        let (hook, object_half_x) = match self.hook {
            Some(h) => (
                self.world.bodies[h].translation(),
                match self.object_shape {
                    ObjectShape::Cube => CUBE_HALF,
                    ObjectShape::Cylinder | ObjectShape::Ball => 0.03,
                    ObjectShape::TallBox | ObjectShape::WideBox => 0.02,
                },
            ),
            None => (Vector::ZERO, self.params.object_half),
        };
        State {
            gripper: self.gripper.position,
            opening: self.gripper.opening,
            held: self.gripper.held().is_some(),
            object: self.object_position(),
            goal: self.goal,
            hook,
            object_half_x,
        }
    }

    /// What each body of the scene is (`crate::render` colours by it).
    pub fn roles(&self) -> impl Fn(RigidBodyHandle) -> Role + '_ {
        move |body| {
            if body == self.object {
                Role::Object
            } else if Some(body) == self.big_cube || Some(body) == self.hook {
                Role::Other
            } else if body == self.gripper.palm || self.gripper.fingers.contains(&body) {
                Role::Gripper
            } else if self.world.bodies[body].is_fixed() && self.world.bodies[body].translation().z < 0.0 {
                Role::Table
            } else {
                Role::Fixture
            }
        }
    }

    /// Bodies for rendering: every collider's world pose and shape.
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }

    /// The task's success condition holds (the episode terminates).
    pub fn success(&self) -> bool {
        (self.scene.success)(self)
    }

    /// Writes the current observation (`[obs_dim]`), as a step does after its physics.
    pub fn observe(&self, obs: &mut [f32]) {
        self.write_obs(obs);
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let dt = self.params.step_s;
        let gripper = self.gripper.position;
        let gripper_velocity_dt = gripper - self.previous_gripper;
        let half_opening = self.gripper.opening / 2.0;
        let finger_velocity_dt = (self.gripper.opening - self.previous_opening) / 2.0;
        let object = self.object_position();
        let object_velocity_dt = self.world.bodies[self.object].linvel() * dt;
        obs[..3].copy_from_slice(&gripper.to_array());
        obs[3] = half_opening;
        obs[4] = half_opening;
        obs[5..8].copy_from_slice(&gripper_velocity_dt.to_array());
        obs[8] = finger_velocity_dt;
        obs[9] = finger_velocity_dt;
        obs[10..13].copy_from_slice(&object.to_array());
        obs[13..16].copy_from_slice(&(object - gripper).to_array());
        obs[16..19].copy_from_slice(&(object_velocity_dt - gripper_velocity_dt).to_array());
        obs[19..22].copy_from_slice(&self.goal.to_array());
        obs[22..25].fill(0.0);
        if let Some(hook) = self.hook {
            let body = &self.world.bodies[hook];
            let position = body.translation();
            let (rx, ry, rz) = body.rotation().to_euler(rapier3d::glamx::EulerRot::XYZ);
            let velocity_dt = body.linvel() * dt;
            obs[25..28].copy_from_slice(&position.to_array());
            obs[28..31].copy_from_slice(&[rx, ry, rz]);
            obs[31..34].copy_from_slice(&(position - gripper).to_array());
            obs[34..37].copy_from_slice(&velocity_dt.to_array());
            obs[37..40].copy_from_slice(&(body.angvel() * dt).to_array());
            obs[40..43].copy_from_slice(&(velocity_dt - gripper_velocity_dt).to_array());
        }
    }
}

impl Env for ManipulationEnv {
    fn random_state(&self) -> u64 {
        self.rng.state()
    }

    fn set_random_state(&mut self, state: u64) {
        self.rng = Rng::new(state);
    }

    fn obs_dim(&self) -> usize {
        self.task.info().obs_dim
    }

    fn act_dim(&self) -> usize {
        4
    }

    fn reset(&mut self, obs: &mut [f32]) {
        self.build();
        self.write_obs(obs);
        self.add_obs_noise(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, ActionError> {
        let outcome = self.step_physics(action)?;
        self.write_obs(obs);
        self.add_obs_noise(obs);
        Ok(outcome)
    }
}

impl ManipulationEnv {
    /// Adds N(0, obs_noise²) to every value the agent observes, from the env's stream
    /// (nothing drawn without noise). [`ManipulationEnv::observe`] stays noiseless.
    fn add_obs_noise(&mut self, obs: &mut [f32]) {
        let sigma = self.params.obs_noise;
        if sigma > 0.0 {
            for v in obs.iter_mut() {
                *v += sigma * self.rng.normal() as f32;
            }
        }
    }

    /// One env step without writing the observation (what `praxis bench sim` calls
    /// "physics only"); [`Env::step`] is this plus the observation.
    pub fn step_physics(&mut self, action: &[f32]) -> Result<StepOutcome, ActionError> {
        validate_action(action, 4)?;
        let clipped: Vec<f32> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
        let delta = Vector::new(clipped[0], clipped[1], clipped[2]) * self.params.action_scale();
        let start = self.gripper.position;
        let goal = (start + delta).clamp(self.params.workspace_min, self.params.workspace_max);
        let target_opening = (clipped[3] + 1.0) / 2.0 * MAX_OPENING;
        self.previous_gripper = start;
        self.previous_opening = self.gripper.opening;
        self.gripper.step(&mut self.world, goal, target_opening, self.params.substeps, &self.graspables);
        if !self.world.quarantine().is_empty() {
            return Err(ActionError::Physics(format!("{} bodies went non-finite", self.world.quarantine().bodies().len())));
        }
        self.steps += 1;
        let success = self.success();
        Ok(StepOutcome {
            reward: if success { 1.0 } else { 0.0 },
            terminated: success,
            truncated: !success && self.steps >= self.params.max_steps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gif_frame_lasts_one_control_period_in_hundredths() {
        let mut params = Params::of(scene(Task::SlipperyPush).unwrap(), Variant::Source);
        assert_eq!(params.gif_delay_cs(), 4, "0.04 s per step");
        params.step_s = 0.025;
        assert_eq!(params.gif_delay_cs(), 3, "40 Hz rounds to 3 cs");
        params.step_s = 0.001;
        assert_eq!(params.gif_delay_cs(), 1, "never 0 (a GIF viewer's 'as fast as possible')");
    }

    fn trace(task: Task, variant: Variant, seed: u64) -> Vec<u32> {
        let mut env = ManipulationEnv::new(task, variant, seed).unwrap();
        let mut obs = vec![0.0; task.info().obs_dim];
        let mut actions = Rng::new(seed + 100);
        let mut bits = Vec::new();
        env.reset(&mut obs);
        for _ in 0..60 {
            let action: Vec<f32> = (0..4).map(|_| actions.range(-1.0, 1.0) as f32).collect();
            let outcome = env.step(&action, &mut obs).unwrap();
            bits.extend(obs.iter().map(|v| v.to_bits()));
            bits.push(outcome.reward.to_bits());
            if outcome.terminated || outcome.truncated {
                env.reset(&mut obs);
            }
        }
        bits
    }

    /// What `actor --resume` relies on: an episode replayed on a fresh env (any seed) from
    /// the random state read before its reset, with the same actions, is the same env from
    /// then on — observations, outcomes and the next episodes' resets, bit for bit.
    #[test]
    fn an_episode_replayed_from_its_reset_state_on_a_fresh_env_goes_on_bit_identically() {
        let bits = |obs: &[f32]| obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let draw = |rng: &mut Rng| (0..4).map(|_| rng.range(-1.0, 1.0) as f32).collect::<Vec<f32>>();
        for &task in Task::ALL {
            for variant in [Variant::Source, Variant::Downstream] {
                let info = task.info();
                let mut env = make_env(task, variant, 11);
                let mut obs = vec![0.0; info.obs_dim];
                let mut actions = Rng::new(3);
                let mut reset_state = env.random_state();
                env.reset(&mut obs);
                let mut since_reset = Vec::new();
                let mut resets = 0;
                // Into the third episode or later: the env has a history the replay lacks.
                for _ in 0..20 * info.max_episode_steps {
                    if resets >= 2 && since_reset.len() >= 5 * 4 {
                        break;
                    }
                    let action = draw(&mut actions);
                    let outcome = env.step(&action, &mut obs).unwrap();
                    since_reset.extend_from_slice(&action);
                    if outcome.terminated || outcome.truncated {
                        reset_state = env.random_state();
                        since_reset.clear();
                        env.reset(&mut obs);
                        resets += 1;
                    }
                }
                let what = format!("{} {}", info.name, variant.name());
                assert!(resets >= 2 && !since_reset.is_empty(), "{what}: {resets} resets, {} actions", since_reset.len());
                let mut replayed = make_env(task, variant, 999);
                let mut replayed_obs = vec![0.0; info.obs_dim];
                replayed.set_random_state(reset_state);
                replayed.reset(&mut replayed_obs);
                for action in since_reset.chunks_exact(4) {
                    replayed.step(action, &mut replayed_obs).unwrap();
                }
                assert_eq!(bits(&replayed_obs), bits(&obs), "{what}: the replay arrives at the observation");
                for t in 0..info.max_episode_steps as usize + 5 {
                    let action = draw(&mut actions);
                    let outcome = env.step(&action, &mut obs).unwrap();
                    assert_eq!(replayed.step(&action, &mut replayed_obs).unwrap(), outcome, "{what}: step {t} after the replay");
                    assert_eq!(bits(&replayed_obs), bits(&obs), "{what}: step {t} after the replay");
                    if outcome.terminated || outcome.truncated {
                        env.reset(&mut obs);
                        replayed.reset(&mut replayed_obs);
                        assert_eq!(bits(&replayed_obs), bits(&obs), "{what}: the next episode's reset");
                    }
                }
            }
        }
    }

    #[test]
    fn same_seed_and_actions_give_bit_identical_observations_and_rewards() {
        for kind in manipulation_tasks() {
            for variant in [Variant::Source, Variant::Downstream] {
                assert_eq!(trace(kind, variant, 5), trace(kind, variant, 5), "{} {}", kind.name(), variant.name());
                assert_ne!(trace(kind, variant, 5), trace(kind, variant, 6), "{} {}: seeds should matter", kind.name(), variant.name());
            }
        }
    }

    #[test]
    fn a_released_cube_falls_and_comes_to_rest_on_the_table() {
        let mut world = table_world(0.04, 4, TABLE_HALF, 1.0);
        let cube = dynamic_box(&mut world, Vector::new(0.0, 0.0, 0.2), CUBE_HALF, 1.0, CUBE_DENSITY);
        for _ in 0..200 {
            world.step();
        }
        let body = &world.bodies[cube];
        assert!((body.translation().z - CUBE_HALF).abs() < 0.002, "{:?}", body.translation());
        assert!(body.linvel().length() < 1e-3);
    }

    #[test]
    fn a_closed_gripper_lifts_the_cube_on_source_table_cleanup() {
        let mut env = ManipulationEnv::new(Task::TableCleanup, Variant::Source, 2).unwrap();
        let mut obs = vec![0.0; 25];
        env.reset(&mut obs);
        let cube = env.state().object;
        env.gripper.teleport(&mut env.world, cube, MAX_OPENING);
        for _ in 0..4 {
            env.step(&[0.0, 0.0, 0.0, -1.0], &mut obs).unwrap();
        }
        assert!(env.state().held, "closing on the cube should grasp it");
        for _ in 0..4 {
            env.step(&[0.0, 0.0, 1.0, -1.0], &mut obs).unwrap();
        }
        let lifted = env.state();
        assert!(lifted.object.z > CUBE_HALF + 0.09, "the cube should rise with the gripper: {:?}", lifted.object);
        env.step(&[0.0, 0.0, 0.0, 1.0], &mut obs).unwrap();
        for _ in 0..20 {
            env.step(&[0.0, 0.0, 0.0, 1.0], &mut obs).unwrap();
        }
        assert!(!env.state().held && env.state().object.z < CUBE_HALF + 0.005, "opening releases the cube and it falls back");
    }

    /// How far a cube slides after a push of the given variant.
    fn slide_after_push(variant: Variant) -> f32 {
        slide_after_push_with(variant, &EnvConfig::default())
    }

    fn slide_after_push_with(variant: Variant, overrides: &EnvConfig) -> f32 {
        let mut env = ManipulationEnv::with_env(Task::SlipperyPush, variant, overrides, 4).unwrap();
        let mut obs = vec![0.0; 25];
        env.reset(&mut obs);
        let cube = env.state().object;
        env.gripper.teleport(&mut env.world, cube - Vector::new(0.05, 0.0, 0.0), 0.0);
        for _ in 0..3 {
            env.step(&[0.8, 0.0, 0.0, -1.0], &mut obs).unwrap();
        }
        env.step(&[0.0, 0.0, 1.0, -1.0], &mut obs).unwrap();
        for _ in 0..30 {
            env.step(&[0.0, 0.0, 0.0, -1.0], &mut obs).unwrap();
        }
        env.state().object.x - cube.x
    }

    #[test]
    fn a_pushed_cube_slides_farther_on_the_slippery_table() {
        let source = slide_after_push(Variant::Source);
        let downstream = slide_after_push(Variant::Downstream);
        assert!(source > 0.02, "the push should move the cube: {source}");
        assert!(downstream > source + 0.02, "low friction should let it slide farther: {downstream} vs {source}");
    }

    /// `[env]` changes the simulated physics: the source table with the downstream
    /// friction slides the cube as far as the downstream variant does (the fingers are
    /// locked there, closed here: the push is the same), and more friction than the
    /// source's slides it less.
    #[test]
    fn a_friction_override_changes_how_far_a_pushed_cube_slides() {
        let source = slide_after_push(Variant::Source);
        let slippery = EnvConfig { table_friction: Some(0.25), object_friction: Some(0.25), ..Default::default() };
        let overridden = slide_after_push_with(Variant::Source, &slippery);
        assert!(overridden > source + 0.02, "friction 0.25 should let it slide farther: {overridden} vs {source}");
        let downstream = slide_after_push(Variant::Downstream);
        assert!((overridden - downstream).abs() < 0.01, "as far as downstream: {overridden} vs {downstream}");
        let sticky = EnvConfig { table_friction: Some(2.0), object_friction: Some(2.0), ..Default::default() };
        assert!(slide_after_push_with(Variant::Source, &sticky) < source, "more friction, less slide");
        // A bigger cube rests higher, and is what the observation's goal height follows.
        let big = EnvConfig { object_half: Some(0.04), ..Default::default() };
        let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &big, 4).unwrap();
        let mut obs = vec![0.0; 25];
        env.reset(&mut obs);
        for _ in 0..10 {
            env.step(&[0.0, 0.0, 0.0, 1.0], &mut obs).unwrap();
        }
        assert!((env.state().object.z - 0.04).abs() < 0.003 && (env.state().goal.z - 0.04).abs() < 1e-6, "{:?}", env.state());
        // A lower ceiling stops the gripper lower.
        let low = EnvConfig { ceiling: Some(0.15), ..Default::default() };
        let mut env = ManipulationEnv::with_env(Task::PyramidStack, Variant::Downstream, &low, 1).unwrap();
        env.reset(&mut obs);
        for _ in 0..20 {
            env.step(&[0.0, 0.0, 1.0, 1.0], &mut obs).unwrap();
        }
        assert!((env.state().gripper.z - 0.15).abs() < 0.01, "{:?}", env.state().gripper);
        // The parameters the env runs are the overridden ones.
        let env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &EnvConfig { max_steps: Some(7), ..slippery }, 1).unwrap();
        assert_eq!((env.params.table_friction, env.params.max_steps, env.params.fingers_locked), (0.25, 7, false));
    }

    /// `[env.randomize]`: every episode draws its own parameters from the env's stream, so
    /// the same seed gives the same episodes and another seed others; observation noise
    /// is drawn the same way.
    #[test]
    fn randomised_episodes_are_reproducible_per_seed() {
        let overrides = EnvConfig {
            obs_noise: Some(0.01),
            randomize: EnvRandomize { table_friction: Some([0.2, 1.0]), object_density: Some([500.0, 2000.0]), ..Default::default() },
            ..Default::default()
        };
        let episodes = |seed: u64| {
            let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &overrides, seed).unwrap();
            let mut obs = vec![0.0; 25];
            let mut out = Vec::new();
            for _ in 0..4 {
                env.reset(&mut obs);
                env.step(&[0.3, 0.0, 0.0, -1.0], &mut obs).unwrap();
                out.push((env.params.table_friction.to_bits(), env.params.object_density.to_bits(), obs[0].to_bits()));
            }
            out
        };
        let (a, b, other) = (episodes(5), episodes(5), episodes(6));
        assert_eq!(a, b, "the same seed, the same episodes");
        assert_ne!(a, other, "another seed, other episodes");
        let frictions: Vec<f32> = a.iter().map(|e| f32::from_bits(e.0)).collect();
        assert!(frictions.iter().all(|f| (0.2..=1.0).contains(f)), "{frictions:?}");
        assert!(frictions.windows(2).any(|w| w[0] != w[1]), "drawn per episode: {frictions:?}");
        // Noise: the observation differs from the noiseless one the env reports.
        let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &overrides, 5).unwrap();
        let (mut noisy, mut clean) = (vec![0.0; 25], vec![0.0; 25]);
        env.reset(&mut noisy);
        env.observe(&mut clean);
        let spread = noisy.iter().zip(&clean).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(spread > 0.0 && spread < 0.06, "noise of σ 0.01: max deviation {spread}");
        // Without ranges or noise nothing extra is drawn: the default env is unchanged.
        let plain = |overrides: &EnvConfig| {
            let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, overrides, 9).unwrap();
            let mut obs = vec![0.0; 25];
            env.reset(&mut obs);
            obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        assert_eq!(plain(&EnvConfig::default()), plain(&EnvConfig { table_friction: Some(1.0), ..Default::default() }));
    }

    #[test]
    fn a_gripper_passing_over_a_cube_leaves_it_alone() {
        // Regression: with rapier's contact recycling, stale finger–cube contacts from a
        // push dragged and lifted the cube while the fingers passed 3.5 cm above it.
        let mut env = ManipulationEnv::new(Task::SlipperyPush, Variant::Source, 1).unwrap();
        let mut obs = vec![0.0; 25];
        env.reset(&mut obs);
        let cube = env.state().object;
        env.gripper.teleport(&mut env.world, cube + Vector::new(0.0, 0.04, 0.0), 0.0);
        let plan = [[0.0, -0.4, 0.0], [0.0, -0.4, 0.0], [0.0, -0.4, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.6], [0.0, 0.0, 0.0]];
        for a in plan {
            env.step(&[a[0], a[1], a[2], -1.0], &mut obs).unwrap();
        }
        let before = env.state().object;
        for _ in 0..4 {
            env.step(&[0.3, -0.6, 0.0, -1.0], &mut obs).unwrap();
        }
        assert!(env.state().object.distance(before) < 1e-3, "{:?} → {:?}", before, env.state().object);
    }

    #[test]
    fn invalid_actions_are_rejected_before_the_physics() {
        let mut env = ManipulationEnv::new(Task::PyramidStack, Variant::Source, 1).unwrap();
        let mut obs = vec![0.0; 25];
        env.reset(&mut obs);
        let before = env.state();
        assert!(matches!(env.step(&[0.0, f32::INFINITY, 0.0, 0.0], &mut obs), Err(ActionError::NonFinite { index: 1, .. })));
        assert!(matches!(env.step(&[0.0; 5], &mut obs), Err(ActionError::Length { got: 5, expected: 4 })));
        assert_eq!(env.state(), before);
    }

    #[test]
    fn observations_follow_the_documented_layout() {
        let mut env = ManipulationEnv::new(Task::ComplexHook, Variant::Source, 3).unwrap();
        let mut obs = vec![f32::NAN; 43];
        env.reset(&mut obs);
        env.step(&[0.5, 0.0, 0.0, 1.0], &mut obs).unwrap();
        let s = env.state();
        assert!(obs.iter().all(|v| v.is_finite()));
        assert_eq!(&obs[0..3], &s.gripper.to_array());
        assert_eq!(&obs[10..13], &s.object.to_array());
        assert_eq!(&obs[13..16], &(s.object - s.gripper).to_array());
        assert_eq!(&obs[19..22], &s.goal.to_array());
        assert_eq!(&obs[22..25], &[0.0; 3]);
        assert_eq!(&obs[25..28], &s.hook.to_array());
        assert!((obs[5] - 0.5 * env.params.action_scale()).abs() < 1e-5, "gripper velocity·dt is the step's displacement");
    }
}

#[cfg(test)]
mod wire_tests {
    use super::*;

    #[test]
    fn every_task_with_demonstrations_has_one_scene_and_a_controller_and_reach_has_none() {
        for &task in Task::ALL {
            let scenes = SCENES.iter().filter(|s| s.task == task).count();
            assert!(scenes <= 1, "{task}: {scenes} scene files");
            if task.info().dataset.is_some() {
                assert_eq!(scenes, 1, "{task} has demonstrations, so a scene");
                crate::scripted::Scripted::new(task, 1).unwrap();
            }
        }
        assert!(!is_manipulation(Task::Reach));
        let err = ManipulationEnv::new(Task::Reach, Variant::Source, 1).err().unwrap();
        assert_eq!(err, "task reach has no scene: it is not a manipulation task");
        assert_eq!(crate::scripted::Scripted::new(Task::Reach, 1).err().unwrap(), "task reach has no scripted controller");
        assert_eq!(manipulation_tasks(), [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack, Task::ComplexHook]);
    }

    #[test]
    fn the_wire_task_table_matches_the_simulated_tasks() {
        for &task in Task::ALL {
            let info = task.info();
            for &variant in task.variants() {
                let mut env = make_env(task, variant, 1);
                assert_eq!((env.obs_dim(), env.act_dim()), (info.obs_dim, info.act_dim), "{task} {variant}");
                // The scene writes every observation entry of the table's width.
                let mut obs = vec![f32::NAN; info.obs_dim];
                env.reset(&mut obs);
                assert!(obs.iter().all(|v| v.is_finite()), "{task} {variant}: {obs:?}");
                if let Some(scene) = scene(task) {
                    assert_eq!(scene.task, task);
                    assert_eq!(info.max_episode_steps, Params::of(scene, variant).max_steps, "{task} {variant}");
                }
            }
        }
    }
}
