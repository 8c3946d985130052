//! rllab's locomotion robots and its Gather task, in rapier3d (docs/tasks.md), as the
//! HiPPO paper runs them: the robot collects apples (+1) and avoids bombs (−1) in an
//! arena it senses through range sensors.
//!
//! - [`snake`]: rllab's 5-link snake, which moves through a viscous medium (MuJoCo's
//!   inertia-box fluid model, [`fluid_force`]) and touches nothing.
//! - [`ant`]: rllab's four-legged ant, a multibody on a floor, which can fall.
//! - [`gather`]: the arena, its objects, the sensors and the env.

pub mod ant;
pub mod gather;
pub mod snake;

use crate::env::ActionError;
use praxis_policy::rng::Rng;
use praxis_proto::config::EnvConfig;
use praxis_proto::registry::Task;

/// The env of the Gather task `task` with robot `R` and a run's `[env]` overrides and ranges
/// (validated by `EnvConfig::check`) for the episode seed `seed`; `None` for a task that is
/// not `R`'s Gather.
pub fn gather_env<R: Robot>(task: Task, env: &EnvConfig, seed: u64) -> Option<gather::GatherEnv<R>> {
    if task != R::TASK {
        return None;
    }
    let f = |v: Option<f64>, default: f32| v.map_or(default, |v| v as f32);
    let physics = RobotPhysics {
        step_s: f(env.step_s, R::STEP_S),
        substeps: env.substeps.map_or(R::SUBSTEPS, |v| v as usize),
        mass_scale: f(env.mass_scale, 1.0),
        inertia_scale: f(env.inertia_scale, 1.0),
        joint_damping: f(env.joint_damping, R::JOINT_DAMPING),
        friction: f(env.floor_friction, R::FRICTION),
        scaled_bodies: env.scaled_bodies.map_or(usize::MAX, |n| n as usize),
        damped_joints: env.damped_joints.map_or(usize::MAX, |n| n as usize),
    };
    let base = gather::GatherParams::hippo(env.max_steps.unwrap_or(task.info().max_episode_steps));
    let params = gather::GatherParams {
        apples: env.apples.unwrap_or(base.apples),
        bombs: env.bombs.unwrap_or(base.bombs),
        activity_range: env.activity_range.unwrap_or(base.activity_range),
        obs_noise: f(env.obs_noise, base.obs_noise),
        ..base
    };
    let r = &env.randomize;
    let ranges = gather::Ranges {
        mass_scale: r.mass_scale,
        inertia_scale: r.inertia_scale,
        joint_damping: r.joint_damping,
        friction: r.floor_friction,
        obs_noise: r.obs_noise,
    };
    Some(gather::GatherEnv::with_ranges(physics, params, ranges, seed))
}

/// Something done with the robot type of a Gather task: one generic body serves both
/// robots, and [`with_robot`] is the one place a task names its robot.
pub trait RobotVisitor {
    type Out;
    fn visit<R: Robot>(self) -> Self::Out;
}

/// `visitor` run with the robot of the Gather task `task`; `None` for a task that is not
/// Gather.
pub fn with_robot<V: RobotVisitor>(task: Task, visitor: V) -> Option<V::Out> {
    match task {
        Task::SnakeGather => Some(visitor.visit::<snake::Snake>()),
        Task::AntGather => Some(visitor.visit::<ant::Ant>()),
        _ => None,
    }
}

/// The env of a Gather task, whichever its robot; `None` for a task that is not Gather.
pub fn any_gather_env(task: Task, env: &EnvConfig, seed: u64) -> Option<Box<dyn crate::env::Env>> {
    struct Make<'a>(Task, &'a EnvConfig, u64);
    impl RobotVisitor for Make<'_> {
        type Out = Option<Box<dyn crate::env::Env>>;
        fn visit<R: Robot>(self) -> Self::Out {
            gather_env::<R>(self.0, self.1, self.2).map(|env| Box::new(env) as Box<dyn crate::env::Env>)
        }
    }
    with_robot(task, Make(task, env, seed)).flatten()
}

/// rllab's reset noise, every robot's: qpos + N(0, 0.01²), qvel + N(0, 0.1²).
pub(super) const QPOS_NOISE: f64 = 0.01;
pub(super) const QVEL_NOISE: f64 = 0.1;

/// An error naming the bodies of `world` that went non-finite, if any (after a step).
pub(super) fn check_finite(world: &rapier3d::prelude::PhysicsWorld) -> Result<(), ActionError> {
    let quarantine = world.quarantine();
    if quarantine.is_empty() { Ok(()) } else { Err(ActionError::Physics(format!("{} bodies went non-finite", quarantine.bodies().len()))) }
}

/// A robot of the Gather task: what the arena needs of it.
pub trait Robot: Sized + Send + 'static {
    /// The Gather task it is the robot of.
    const TASK: Task;
    /// Length of [`Robot::write_proprio`]'s output: the robot's own joint and body state.
    const PROPRIO_DIM: usize;
    const ACT_DIM: usize;
    /// Its defaults of `[env]` `step_s`, `substeps`, `joint_damping` and `floor_friction`.
    const STEP_S: f32;
    const SUBSTEPS: usize;
    const JOINT_DAMPING: f32;
    const FRICTION: f32;
    /// Builds the robot at its initial pose with rllab's reset noise drawn from `rng`.
    fn build(physics: &RobotPhysics, rng: &mut Rng) -> Self;
    /// The robot at its model file's initial pose, at rest and without noise.
    fn initial(physics: &RobotPhysics) -> Self;
    /// Applies `action` (each in [−1, 1], clipped) for one env step.
    fn step(&mut self, action: &[f32]) -> Result<(), ActionError>;
    /// Its open-loop gait's action at env step `t` (the snake's serpentine, the ant's
    /// trot): what the tests, `praxis render` and `praxis bench sim` drive it by.
    fn gait(t: u32) -> Vec<f32>;
    /// Env steps of the gait drive `praxis bench sim --against-mujoco` measures.
    const GAIT_STEPS: u32;
    /// The whole robot's centre of mass in the plane (rllab's torso subtree CoM).
    fn com_xy(&self) -> [f64; 2];
    /// The yaw of the head's forward axis, radians, unwrapped (rllab's `get_ori`).
    fn heading(&self) -> f64;
    fn write_proprio(&self, out: &mut [f32]);
    /// Its bodies seen from above, for rendering: capsules as (end, end, radius) in the
    /// plane, the head or torso first.
    fn top_view(&self) -> Vec<([f64; 2], [f64; 2], f64)>;
    /// The robot fell irrecoverably (the episode ends as a failure).
    fn fallen(&self) -> bool {
        false
    }
    /// The height of its torso's centre, m (0 for a robot in the plane).
    fn torso_height(&self) -> f64 {
        0.0
    }
}

/// The physical constants of a robot a run may override (`[env]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotPhysics {
    /// Simulated seconds per env step.
    pub step_s: f32,
    /// Physics substeps per env step.
    pub substeps: usize,
    /// A scaled body's mass times this, its rotational inertia unchanged (MuJoCo's
    /// `body_mass`, which rllab-finetuning's dynamics changes scale).
    pub mass_scale: f32,
    /// A scaled body's rotational inertia times this (MuJoCo's `body_inertia`).
    pub inertia_scale: f32,
    /// Viscous damping of a damped joint, N·m·s/rad; the others keep the robot's own.
    pub joint_damping: f32,
    /// Friction of the floor and the robot's contacts (the ant's; the snake touches nothing).
    pub friction: f32,
    /// How many of the robot's bodies, in its model file's order (the torso or head
    /// first), `mass_scale` and `inertia_scale` change; `usize::MAX` for all.
    pub scaled_bodies: usize,
    /// How many of its actuated joints, in the model file's order, take `joint_damping`;
    /// `usize::MAX` for all.
    pub damped_joints: usize,
}

impl RobotPhysics {
    /// A robot's defaults: every body scaled by 1, every joint at `joint_damping`.
    pub fn new(step_s: f32, substeps: usize, joint_damping: f32, friction: f32) -> Self {
        Self {
            step_s,
            substeps,
            mass_scale: 1.0,
            inertia_scale: 1.0,
            joint_damping,
            friction,
            scaled_bodies: usize::MAX,
            damped_joints: usize::MAX,
        }
    }

    /// The (mass, inertia) factors of the model file's body `index`.
    pub fn body_scales(&self, index: usize) -> (f32, f32) {
        if index < self.scaled_bodies { (self.mass_scale, self.inertia_scale) } else { (1.0, 1.0) }
    }

    /// The damping of the model file's actuated joint `index`, given the robot's own.
    pub fn damping_of(&self, index: usize, own: f32) -> f32 {
        if index < self.damped_joints { self.joint_damping } else { own }
    }
}

/// MuJoCo's equivalent inertia box of a body: the sides of the uniform box with the
/// body's mass and principal inertia `[I₀, I₁, I₂]`, bᵢ = √(6 (Iⱼ + Iₖ − Iᵢ) / m).
pub fn inertia_box(mass: f64, inertia: [f64; 3]) -> [f64; 3] {
    let [i0, i1, i2] = inertia;
    let side = |v: f64| (v.max(1e-15) / mass * 6.0).sqrt();
    [side(i1 + i2 - i0), side(i0 + i2 - i1), side(i0 + i1 - i2)]
}

/// MuJoCo's inertia-box fluid model (its "inertia model" of passive fluid forces, what
/// rllab's swimmer and snake move by): the force and torque on a body with equivalent box
/// `b` moving with linear velocity `v` and angular velocity `w` at its centre of mass, all
/// in the body's principal frame, in a medium of `density` and `viscosity` at rest.
///
/// - viscous: f = −3π d μ v and τ = −π d³ μ w, with d = (b₀ + b₁ + b₂)/3;
/// - quadratic: fᵢ −= ½ ρ bⱼ bₖ |vᵢ| vᵢ and τᵢ −= ρ bᵢ (bⱼ⁴ + bₖ⁴) |wᵢ| wᵢ / 64.
pub fn fluid_force(b: [f64; 3], density: f64, viscosity: f64, v: [f64; 3], w: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let d = (b[0] + b[1] + b[2]) / 3.0;
    let mut force = [0.0; 3];
    let mut torque = [0.0; 3];
    for i in 0..3 {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        force[i] = -3.0 * std::f64::consts::PI * d * viscosity * v[i] - 0.5 * density * b[j] * b[k] * v[i].abs() * v[i];
        torque[i] = -std::f64::consts::PI * d.powi(3) * viscosity * w[i]
            - density * b[i] * (b[j].powi(4) + b[k].powi(4)) * w[i].abs() * w[i] / 64.0;
    }
    (force, torque)
}

#[cfg(test)]
mod ant_tests;
#[cfg(test)]
mod tests;
