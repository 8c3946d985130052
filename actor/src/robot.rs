//! The common robot of every manipulation task: a Fetch-like gripper over a table.
//!
//! The gripper is a kinematic, position-driven palm with two kinematic fingers, moved
//! with `set_next_kinematic_*` once per physics substep so rapier sees their velocities
//! (objects are pushed, never teleported). Grasping is the contact-gated constraint of
//! docs/tasks.md: closing fingers stop where they touch an object held between them (they
//! never squeeze into it), and while both touch it a fixed joint ties the object to the
//! palm; opening the fingers past the object removes the joint. This makes a grasp
//! independent of penetration depth and substep count, which position-driven fingers
//! squeezing by contact alone are not (measured before any code: a squeeze that lifts a
//! cube at 4 substeps fails at 10 or 20).
//!
//! Frames: z up, the table surface at z = 0. The gripper position is the grasp centre,
//! midway between the fingertips; fingers open along y.

use rapier3d::prelude::*;

/// Half-extents of a finger plate (x, y thickness, z height).
pub const FINGER_HALF: Vector = Vector::new(0.01, 0.005, 0.025);
/// Finger centres sit this far above the grasp centre.
const FINGER_Z: f32 = 0.005;
/// Largest finger opening (inner faces apart), metres.
pub const MAX_OPENING: f32 = 0.09;
/// Finger travel per env step at full grip command.
const FINGER_SPEED: f32 = 0.03;
/// Clearance kept between a closed finger and the object it holds.
const GRIP_CLEARANCE: f32 = 0.001;
/// A held object pushed this far from where the grasp holds it slips out.
const SLIP_DISTANCE: f32 = 0.01;
/// Half-extents of the palm plate above the fingers.
const PALM_HALF: Vector = Vector::new(0.015, 0.055, 0.005);
const PALM_Z: f32 = FINGER_Z + FINGER_HALF.z + PALM_HALF.z;

/// Where on an object a grasp can hold: a box in the object's frame that the grasp centre
/// must lie in (the fingers' y-extent is checked against the object's width separately).
#[derive(Debug, Clone, Copy)]
pub struct GraspRegion {
    pub centre: Vector,
    pub half: Vector,
}

/// A dynamic object the gripper may hold.
#[derive(Debug, Clone, Copy)]
pub struct Graspable {
    pub body: RigidBodyHandle,
    pub region: GraspRegion,
    /// Half-extents of what the fingers close on, in the object's frame.
    pub grip_half: Vector,
}

/// The gripper's state.
pub struct Gripper {
    pub palm: RigidBodyHandle,
    pub fingers: [RigidBodyHandle; 2],
    /// Grasp-centre position.
    pub position: Vector,
    /// Inner-face distance between the fingers.
    pub opening: f32,
    /// Fingers cannot move (downstream slippery_push): the grip command is ignored.
    pub locked: bool,
    /// The held object's index, its joint, and its pose relative to the palm.
    held: Option<(usize, ImpulseJointHandle, Pose)>,
}

impl Gripper {
    pub fn new(world: &mut PhysicsWorld, position: Vector, opening: f32) -> Self {
        let palm = world.insert(
            RigidBodyBuilder::kinematic_position_based().translation(position + Vector::Z * PALM_Z),
            ColliderBuilder::cuboid(PALM_HALF.x, PALM_HALF.y, PALM_HALF.z).friction(1.0),
        );
        let finger = |world: &mut PhysicsWorld, side: f32| {
            world
                .insert(
                    RigidBodyBuilder::kinematic_position_based().translation(Self::finger_position(position, opening, side)),
                    ColliderBuilder::cuboid(FINGER_HALF.x, FINGER_HALF.y, FINGER_HALF.z).friction(1.0),
                )
                .0
        };
        let fingers = [finger(world, 1.0), finger(world, -1.0)];
        Self { palm: palm.0, fingers, position, opening, locked: false, held: None }
    }

    fn finger_position(position: Vector, opening: f32, side: f32) -> Vector {
        position + Vector::new(0.0, side * (opening / 2.0 + FINGER_HALF.y), FINGER_Z)
    }

    /// Index (into the task's graspables) of the object held, if any.
    pub fn held(&self) -> Option<usize> {
        self.held.map(|(i, _, _)| i)
    }

    /// Puts the gripper at `position` with `opening` at once (episode reset only).
    pub fn teleport(&mut self, world: &mut PhysicsWorld, position: Vector, opening: f32) {
        if let Some((_, joint, _)) = self.held.take() {
            world.remove_impulse_joint(joint);
        }
        self.position = position;
        self.opening = opening;
        world.bodies[self.palm].set_translation(position + Vector::Z * PALM_Z, true);
        for (finger, side) in self.fingers.into_iter().zip([1.0, -1.0]) {
            world.bodies[finger].set_translation(Self::finger_position(position, opening, side), true);
        }
    }

    /// Width of `object` along the world y axis (what the fingers close on).
    fn grip_width(world: &PhysicsWorld, object: &Graspable) -> f32 {
        let rotation = world.bodies[object.body].rotation();
        let axes = [*rotation * Vector::X, *rotation * Vector::Y, *rotation * Vector::Z];
        2.0 * (axes[0].y.abs() * object.grip_half.x + axes[1].y.abs() * object.grip_half.y + axes[2].y.abs() * object.grip_half.z)
    }

    /// Whether the grasp centre lies in `object`'s grasp region and the object is between
    /// the fingers.
    fn between_fingers(&self, world: &PhysicsWorld, object: &Graspable) -> bool {
        let pose = world.bodies[object.body].position();
        let local = pose.inverse_transform_point(self.position) - object.region.centre;
        let within_xz = local.x.abs() <= object.region.half.x && local.z.abs() <= object.region.half.z;
        let centre_y = pose.translation.y + (pose.rotation * object.region.centre).y;
        let width = Self::grip_width(world, object);
        within_xz && (centre_y - self.position.y).abs() + width / 2.0 <= self.opening / 2.0 + 0.004
    }

    /// Moves the gripper over one env step toward `goal` (already clipped to the
    /// workspace) and the fingers toward `target_opening`, in `substeps` physics steps,
    /// engaging or releasing the grasp as the fingers touch or leave an object.
    pub fn step(&mut self, world: &mut PhysicsWorld, goal: Vector, target_opening: f32, substeps: usize, objects: &[Graspable]) {
        let start = self.position;
        let target_opening = if self.locked { self.opening } else { target_opening.clamp(0.0, MAX_OPENING) };
        // Release when the command opens past the held object.
        if let Some((index, joint, _)) = self.held
            && target_opening > Self::grip_width(world, &objects[index]) + 4.0 * GRIP_CLEARANCE
        {
            world.remove_impulse_joint(joint);
            self.held = None;
        }
        for substep in 1..=substeps {
            let fraction = substep as f32 / substeps as f32;
            self.position = start.lerp(goal, fraction);
            let max_move = FINGER_SPEED / substeps as f32;
            let mut opening = self.opening + (target_opening - self.opening).clamp(-max_move, max_move);
            if self.held.is_none() && opening < self.opening {
                // Closing: stop at the first object held between the fingers and grasp it.
                if let Some(index) = objects.iter().position(|o| self.between_fingers(world, o)) {
                    let contact = Self::grip_width(world, &objects[index]) + 2.0 * GRIP_CLEARANCE;
                    if opening <= contact {
                        opening = contact.min(self.opening);
                        let palm_pose = Pose::from_translation(self.position + Vector::Z * PALM_Z);
                        let object_pose = *world.bodies[objects[index].body].position();
                        let relative = palm_pose.inverse() * object_pose;
                        let joint = world.insert_impulse_joint(
                            self.palm,
                            objects[index].body,
                            FixedJointBuilder::new().local_frame1(relative).local_frame2(Pose::IDENTITY),
                        );
                        self.held = Some((index, joint, relative));
                    }
                }
            }
            if self.held.is_some() {
                // Holding: the fingers stay where they touch the object.
                opening = self.opening;
            }
            self.opening = opening;
            world.bodies[self.palm].set_next_kinematic_translation(self.position + Vector::Z * PALM_Z);
            for (finger, side) in self.fingers.into_iter().zip([1.0, -1.0]) {
                world.bodies[finger].set_next_kinematic_translation(Self::finger_position(self.position, self.opening, side));
            }
            world.step();
            // A held object that something blocks slips out of the fingers: the grasp
            // holds by friction, which cannot stand a wall in the way.
            if let Some((index, joint, relative)) = self.held {
                let expected = Pose::from_translation(self.position + Vector::Z * PALM_Z) * relative;
                if world.bodies[objects[index].body].translation().distance(expected.translation) > SLIP_DISTANCE {
                    world.remove_impulse_joint(joint);
                    self.held = None;
                }
            }
        }
    }
}

/// A world with gravity along −z, the env step split into `substeps`, and a fixed table
/// whose top is at z = 0 with the given friction.
pub fn table_world(step_s: f32, substeps: usize, table_half: Vector, table_friction: f32) -> PhysicsWorld {
    let mut world = PhysicsWorld { gravity: Vector::Z * -9.81, ..Default::default() };
    world.integration_parameters.dt = step_s / substeps as f32;
    // Contact recycling reuses a pair's old contact points while the pair moves little
    // relative to its shapes; for a fast kinematic gripper it kept stale finger–cube
    // contacts alive 4 cm above the cube and dragged the cube along (regression test
    // `a_gripper_passing_over_a_cube_leaves_it_alone`).
    world.integration_parameters.contact_recycling = false;
    world.insert(
        RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -table_half.z)),
        ColliderBuilder::cuboid(table_half.x, table_half.y, table_half.z).friction(table_friction),
    );
    world
}
