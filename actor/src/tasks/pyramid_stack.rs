//! pyramid_stack (docs/tasks.md): stack the small cube on the big one. Paper: a raised
//! ceiling, the gripper reaching higher (the DSR paper's only change). Downstream adds a
//! 40 Hz control rate, so the same command moves the gripper 5/8 as far.

use rapier3d::prelude::*;

use super::{ManipulationEnv, Params, Scene, Task, Variant, dynamic_box};
use crate::robot::Graspable;

/// Half-size of pyramid_stack's big cube.
pub const BIG_CUBE_HALF: f32 = 0.035;

/// The raised ceiling of pyramid_stack's shifted variants, m above the table (source 0.30).
pub const PAPER_CEILING: f32 = 0.45;

pub(super) const SCENE: Scene = Scene { task: Task::PyramidStack, params, build, success };

fn params(base: Params, variant: Variant) -> Params {
    match variant {
        Variant::Source => base,
        Variant::Downstream => Params { step_s: 0.025, substeps: 2, workspace_max: Vector::new(0.25, 0.25, PAPER_CEILING), ..base },
        Variant::Paper => Params { workspace_max: Vector::new(0.25, 0.25, PAPER_CEILING), ..base },
    }
}

fn build(env: &mut ManipulationEnv, world: &mut PhysicsWorld, graspables: &mut Vec<Graspable>, home: Vector) {
    let p = env.params;
    let small = env.table_point(0.15, 0.15, &[home], 0.05);
    let big = env.table_point(0.15, 0.15, &[small], 0.13);
    env.place_cube(world, graspables, small);
    let big_body = dynamic_box(world, big + Vector::Z * BIG_CUBE_HALF, BIG_CUBE_HALF, p.object_friction, p.object_density);
    env.big_cube = Some(big_body);
    env.goal = big + Vector::Z * (2.0 * BIG_CUBE_HALF + p.object_half);
}

/// The small cube rests on the big one's top, released.
fn success(env: &ManipulationEnv) -> bool {
    let object = env.object_position();
    let big = env.world.bodies[env.big_cube.expect("pyramid_stack has a big cube")].translation();
    let on_top =
        (object.truncate() - big.truncate()).length() < 0.02 && (object.z - (big.z + BIG_CUBE_HALF + env.params.object_half)).abs() < 0.01;
    on_top && env.gripper.held().is_none()
}
