//! slippery_push (docs/tasks.md): push a cube to a target on the table. Downstream and paper
//! (the same change): table and cube at friction 0.25 and the fingers locked closed, as
//! ReSkill's `FetchSlipperyPushEnv` (`reskill/rl/envs/envs.py`: every geom's friction 0.25,
//! `block_gripper=True`), so the cube slides past a target a push tuned on normal friction
//! stops at.

use rapier3d::prelude::*;

use super::{ManipulationEnv, Params, Scene, Task, Variant};
use crate::robot::Graspable;

/// slippery_push counts a cube as at the target only below this speed (m/s).
pub const PUSH_REST_SPEED: f32 = 0.05;

pub(super) const SCENE: Scene = Scene { task: Task::SlipperyPush, params, build, success };

fn params(base: Params, variant: Variant) -> Params {
    match variant {
        Variant::Source => Params { max_steps: 100, ..base },
        Variant::Downstream | Variant::Paper => {
            Params { max_steps: 100, table_friction: 0.25, object_friction: 0.25, fingers_locked: true, ..base }
        }
    }
}

fn build(env: &mut ManipulationEnv, world: &mut PhysicsWorld, graspables: &mut Vec<Graspable>, home: Vector) {
    let cube = env.table_point(0.12, 0.12, &[home], 0.06);
    let goal = env.table_point(0.18, 0.18, &[cube], 0.12);
    env.place_cube(world, graspables, cube);
    env.goal = goal + Vector::Z * env.params.object_half;
}

/// At the target means resting there, not sliding across it: ReSkill pays its reward on
/// every step of a fixed horizon that the cube is within 3 cm, which a cube sliding through
/// collects once and a cube stopped there collects to the end; Praxis's episode ends at
/// success, so success is the stopped cube.
fn success(env: &ManipulationEnv) -> bool {
    let xy = (env.object_position().truncate() - env.goal.truncate()).length();
    xy < 0.03 && env.world.bodies[env.object].linvel().length() < PUSH_REST_SPEED
}
