//! table_cleanup (docs/tasks.md): pick a cube up and put it down at a goal on the table.
//! Downstream and paper (the same change): the goal is inside a tray of four outward-tilted
//! walls, and success is the cube resting on the tray's floor, as ReSkill's reward
//! (`cleanup_1block` in its `fetch_stack_env.py`) counts a block on its tray.

use rapier3d::prelude::*;

use super::{ManipulationEnv, Params, Scene, Task, Variant};
use crate::robot::Graspable;

/// Tray of downstream table_cleanup: inner half-size, wall height, thickness, outward tilt.
pub const TRAY_INNER_HALF: f32 = 0.06;
pub const TRAY_WALL_HEIGHT: f32 = 0.07;
const TRAY_WALL_HALF_THICKNESS: f32 = 0.005;
const TRAY_TILT_RAD: f32 = 0.26;

pub(super) const SCENE: Scene = Scene { task: Task::TableCleanup, params, build, success };

fn params(base: Params, _variant: Variant) -> Params {
    base
}

fn build(env: &mut ManipulationEnv, world: &mut PhysicsWorld, graspables: &mut Vec<Graspable>, home: Vector) {
    let cube = env.table_point(0.15, 0.15, &[home], 0.05);
    let goal = env.table_point(0.15, 0.15, &[cube], 0.15);
    env.place_cube(world, graspables, cube);
    env.goal = goal + Vector::Z * env.params.object_half;
    if env.variant.shifted() {
        add_tray(world, goal);
    }
}

fn success(env: &ManipulationEnv) -> bool {
    let object = env.object_position();
    let released = env.gripper.held().is_none();
    let half = env.params.object_half;
    match env.variant {
        Variant::Source => (object.truncate() - env.goal.truncate()).length() < 0.03 && object.z < half + 0.01 && released,
        Variant::Downstream | Variant::Paper => {
            let inside = (object.x - env.goal.x).abs() < TRAY_INNER_HALF - 0.01 && (object.y - env.goal.y).abs() < TRAY_INNER_HALF - 0.01;
            inside && object.z < half + 0.015 && released
        }
    }
}

/// A tray of four walls tilted outward around `centre` (on the table).
fn add_tray(world: &mut PhysicsWorld, centre: Vector) {
    let half_height = TRAY_WALL_HEIGHT / 2.0;
    let half_length = TRAY_INNER_HALF + 2.0 * TRAY_WALL_HALF_THICKNESS;
    for (offset, along_x) in [(Vector::X, false), (-Vector::X, false), (Vector::Y, true), (-Vector::Y, true)] {
        // Tilt each wall outward about the axis along it.
        let axis = if along_x { Vector::X } else { Vector::Y };
        let sign = if along_x { -offset.y } else { offset.x };
        let tilt = axis * sign * TRAY_TILT_RAD;
        let lean = offset * (half_height * TRAY_TILT_RAD.sin());
        let at = centre + offset * (TRAY_INNER_HALF + TRAY_WALL_HALF_THICKNESS) + lean + Vector::Z * half_height;
        let (hx, hy) = if along_x { (half_length, TRAY_WALL_HALF_THICKNESS) } else { (TRAY_WALL_HALF_THICKNESS, half_length) };
        world.insert(RigidBodyBuilder::fixed().translation(at).rotation(tilt), ColliderBuilder::cuboid(hx, hy, half_height));
    }
}
