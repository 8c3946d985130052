//! The four manipulation tasks of ReSkill/DSR on the common robot, each in a source and a
//! downstream variant (docs/tasks.md). A scene is a plain function of the episode's random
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

// One module a scene file, and its scene in `SCENES`: declared here, not found by a build
// script, so a new task's scene is its file and these two lines.
mod complex_hook;
mod pyramid_stack;
mod slippery_push;
mod table_cleanup;

/// Every scene file's scene.
const SCENES: &[&Scene] = &[&slippery_push::SCENE, &table_cleanup::SCENE, &pyramid_stack::SCENE, &complex_hook::SCENE];

pub use complex_hook::{HOOK_HANDLE_HALF, HOOK_TIP_CENTRE, HOOK_TIP_HALF, ObjectShape};
pub use praxis_proto::config::{EnvConfig, EnvRandomize, Task, Variant};
pub use pyramid_stack::BIG_CUBE_HALF;
pub use slippery_push::PUSH_REST_SPEED;
pub use table_cleanup::{TRAY_INNER_HALF, TRAY_WALL_HEIGHT};

/// One manipulation task, in its own file of this folder (listed in `SCENES`): the
/// registry's task it is, its physics and control parameters per variant, its scene
/// (built from the episode's random draws into a fresh world) and its success test.
pub(crate) struct Scene {
    task: Task,
    params: fn(Params, Variant) -> Params,
    build: fn(&mut ManipulationEnv, &mut PhysicsWorld, &mut Vec<Graspable>, Vector),
    success: fn(&ManipulationEnv) -> bool,
}

/// Builds the env of `task` in `variant` for the episode seed `seed`: the one place a
/// task's name becomes a scene. A task that is neither kinematic (`reach`), nor Gather
/// (`snake_gather`, `ant_gather`, [`crate::locomotion`]), nor has a scene is an error naming it.
pub fn make_env(task: Task, variant: Variant, seed: u64) -> Result<Box<dyn Env>, String> {
    make_env_with(task, variant, &EnvConfig::default(), seed)
}

/// [`make_env`] with a run's `[env]` overrides and per-episode ranges (validated by
/// `RunConfig::validate`; reach, kinematic, takes only `max_speed` and `obs_noise`; Gather
/// only its robot's and arena's), each action repeated `env.action_repeat` times.
pub fn make_env_with(task: Task, variant: Variant, env: &EnvConfig, seed: u64) -> Result<Box<dyn Env>, String> {
    let inner: Box<dyn Env> = if task == Task::Reach {
        Box::new(crate::reach::ReachEnv::with_env(env, seed))
    } else if let Some(gather) = crate::locomotion::any_gather_env(task, env, seed) {
        gather
    } else {
        Box::new(ManipulationEnv::with_env(task, variant, env, seed)?)
    };
    Ok(if env.repeat() > 1 { Box::new(crate::env::Repeat { inner, times: env.repeat() }) } else { inner })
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
        Ok(StepOutcome::sparse(self.success(), self.steps, self.params.max_steps))
    }
}

#[cfg(test)]
mod tests;
