//! `reach`: move the gripper to a random target; success within 5 cm.
//!
//! The smoke-test task of docs/tasks.md: the common robot's kinematic, position-driven end
//! effector over a fixed table, in rapier3d. The gripper moves with velocities rapier
//! sees (`set_next_kinematic_translation` per substep), never by teleporting.
//!
//! Observation (12):
//!
//! | index | meaning |
//! |---|---|
//! | 0–2 | gripper position (m) |
//! | 3–5 | gripper velocity · dt (m per env step) |
//! | 6–8 | target position (m) |
//! | 9–11 | target − gripper (m) |
//!
//! Action (4): dx, dy, dz ∈ [−1, 1] scaled by 0.05 m per env step; grip (unused here).

use rapier3d::prelude::*;

use crate::env::{ActionError, Env, StepOutcome, validate_action};
use praxis_policy::rng::Rng;

/// Simulated seconds per env step (25 Hz).
pub const STEP_S: f32 = 0.04;
/// Physics substeps per env step: nothing here collides, two keep kinematics smooth.
pub const SUBSTEPS: usize = 2;
/// Metres per unit action per env step.
pub const ACTION_SCALE: f32 = 0.05;
/// Success radius.
pub const SUCCESS_DISTANCE: f32 = 0.05;
/// Time limit in env steps.
pub const MAX_STEPS: u32 = 50;
/// Half-extents of the table top; its surface is at z = 0.
const TABLE_HALF: Vector = Vector::new(0.4, 0.4, 0.02);
/// The workspace box the gripper is clipped to.
pub const WORKSPACE_MIN: Vector = Vector::new(-0.25, -0.25, 0.02);
pub const WORKSPACE_MAX: Vector = Vector::new(0.25, 0.25, 0.30);
const HOME: Vector = Vector::new(0.0, 0.0, 0.15);

pub struct ReachEnv {
    world: PhysicsWorld,
    gripper: RigidBodyHandle,
    target: Vector,
    previous: Vector,
    steps: u32,
    rng: Rng,
}

impl ReachEnv {
    pub fn new(seed: u64) -> Self {
        let mut world = PhysicsWorld { gravity: Vector::Z * -9.81, ..Default::default() };
        world.integration_parameters.dt = STEP_S / SUBSTEPS as f32;
        world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -TABLE_HALF.z)),
            ColliderBuilder::cuboid(TABLE_HALF.x, TABLE_HALF.y, TABLE_HALF.z),
        );
        let (gripper, _) = world
            .insert(RigidBodyBuilder::kinematic_position_based().translation(HOME), ColliderBuilder::cuboid(0.02, 0.02, 0.02).sensor(true));
        Self { world, gripper, target: Vector::ZERO, previous: HOME, steps: 0, rng: Rng::new(seed) }
    }

    pub fn gripper_position(&self) -> Vector {
        self.world.bodies[self.gripper].translation()
    }

    pub fn target(&self) -> Vector {
        self.target
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let position = self.gripper_position();
        let velocity_dt = position - self.previous;
        let to_target = self.target - position;
        for (chunk, v) in obs.chunks_exact_mut(3).zip([position, velocity_dt, self.target, to_target]) {
            chunk.copy_from_slice(&v.to_array());
        }
    }
}

impl Env for ReachEnv {
    fn random_state(&self) -> u64 {
        self.rng.state()
    }

    fn set_random_state(&mut self, state: u64) {
        self.rng = Rng::new(state);
    }

    fn obs_dim(&self) -> usize {
        12
    }

    fn act_dim(&self) -> usize {
        4
    }

    fn reset(&mut self, obs: &mut [f32]) {
        let start = HOME + Vector::new(self.rng.range(-0.02, 0.02) as f32, self.rng.range(-0.02, 0.02) as f32, 0.0);
        let body = &mut self.world.bodies[self.gripper];
        body.set_translation(start, true);
        body.set_linvel(Vector::ZERO, true);
        self.previous = start;
        self.target = loop {
            let target =
                Vector::new(self.rng.range(-0.15, 0.15) as f32, self.rng.range(-0.15, 0.15) as f32, self.rng.range(0.05, 0.25) as f32);
            if target.distance(start) > 0.08 {
                break target;
            }
        };
        self.steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, ActionError> {
        validate_action(action, 4)?;
        let delta = Vector::new(action[0], action[1], action[2]).clamp(Vector::splat(-1.0), Vector::splat(1.0)) * ACTION_SCALE;
        let start = self.gripper_position();
        let goal = (start + delta).clamp(WORKSPACE_MIN, WORKSPACE_MAX);
        for substep in 1..=SUBSTEPS {
            let waypoint = start.lerp(goal, substep as f32 / SUBSTEPS as f32);
            self.world.bodies[self.gripper].set_next_kinematic_translation(waypoint);
            self.world.step();
        }
        self.previous = start;
        self.steps += 1;
        self.write_obs(obs);
        let success = self.gripper_position().distance(self.target) < SUCCESS_DISTANCE;
        Ok(StepOutcome { reward: if success { 1.0 } else { 0.0 }, terminated: success, truncated: !success && self.steps >= MAX_STEPS })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollout(seed: u64, policy: impl Fn(&[f32]) -> [f32; 4], episodes: usize) -> (Vec<f32>, usize) {
        let mut env = ReachEnv::new(seed);
        let mut obs = vec![0.0; 12];
        let mut trace = Vec::new();
        let mut successes = 0;
        for _ in 0..episodes {
            env.reset(&mut obs);
            loop {
                let outcome = env.step(&policy(&obs), &mut obs).unwrap();
                trace.extend_from_slice(&obs);
                if outcome.terminated {
                    successes += 1;
                }
                if outcome.terminated || outcome.truncated {
                    break;
                }
            }
        }
        (trace, successes)
    }

    fn greedy(obs: &[f32]) -> [f32; 4] {
        [obs[9] * 20.0, obs[10] * 20.0, obs[11] * 20.0, 0.0]
    }

    #[test]
    fn moving_towards_the_target_succeeds() {
        let (_, successes) = rollout(1, greedy, 50);
        assert_eq!(successes, 50);
    }

    #[test]
    fn same_seed_and_actions_give_bit_identical_observations() {
        let (a, _) = rollout(7, greedy, 5);
        let (b, _) = rollout(7, greedy, 5);
        assert_eq!(a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), b.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        let (c, _) = rollout(8, greedy, 5);
        assert_ne!(a, c);
    }

    #[test]
    fn the_gripper_moves_by_the_scaled_action_and_stays_in_the_workspace() {
        let mut env = ReachEnv::new(3);
        let mut obs = vec![0.0; 12];
        env.reset(&mut obs);
        let before = env.gripper_position();
        env.step(&[1.0, 0.0, -0.5, 0.0], &mut obs).unwrap();
        let moved = env.gripper_position() - before;
        assert!((moved - Vector::new(0.05, 0.0, -0.025)).length() < 1e-5, "{moved:?}");
        assert!((Vector::from_slice(&obs[3..6]) - moved).length() < 1e-6, "velocity·dt is the step's displacement");
        for _ in 0..20 {
            env.step(&[0.0, 0.0, -5.0, 0.0], &mut obs).unwrap();
        }
        assert!((env.gripper_position().z - WORKSPACE_MIN.z).abs() < 1e-5);
    }

    #[test]
    fn invalid_actions_never_reach_the_physics() {
        let mut env = ReachEnv::new(3);
        let mut obs = vec![0.0; 12];
        env.reset(&mut obs);
        let before = env.gripper_position();
        assert!(env.step(&[f32::NAN, 0.0, 0.0, 0.0], &mut obs).is_err());
        assert!(env.step(&[0.0, 0.0], &mut obs).is_err());
        assert_eq!(env.gripper_position(), before);
    }
}
