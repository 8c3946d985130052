//! rllab's ant as HiPPO runs it (rllab-finetuning's `vendor/mujoco_models/low_gear_ratio_ant.xml`
//! and `sandbox/finetuning/envs/mujoco/ant_env.py`), in rapier3d.
//!
//! A torso sphere (radius 0.25) with four legs at 45°, each a hip of ±30° about z and an
//! ankle about the horizontal axis across the leg (30°–70° folded down); capsules of radius
//! 0.08, density 5, from the XML's `fromto`s: 0.28 m to the hip, 0.28 m thigh, 0.57 m shin.
//! Every leg joint has MuJoCo's armature 1 (reflected rotor inertia, which dominates the
//! 0.04–0.07 kg links) and damping 1, and a motor of torque 30 · action (the low gear ratio,
//! ctrlrange ±1). The legs touch the floor (friction 1) and not each other, as the XML's
//! contype/conaffinity say. It is a rapier multibody: its armature and implicit damping are
//! terms of the joint-space mass matrix, as MuJoCo's.
//!
//! qpos as MuJoCo's: the torso's position and quaternion (w, x, y, z), then hip and ankle of
//! legs 1–4 (front left, front right, back, right back); qvel: the torso's linear velocity
//! (world), its angular velocity (torso frame), the joint rates. Proprioception (27, the
//! `ego_obs` HiPPO runs with): qpos[2..] then qvel. The actions drive the XML's actuators in
//! their order: leg 4, leg 1, leg 2, leg 3, hip before ankle.
//!
//! One env step is 0.01 s (the XML's timestep, frame skip 1), one rapier step of four solver
//! iterations (docs/tasks.md has the measurement). The episode fails when the
//! torso's height leaves [0.3, 1.0] (`ant_env.py`: a fall, or a jump off the floor).

use rapier3d::prelude::*;

use super::{QPOS_NOISE, QVEL_NOISE, Robot, RobotPhysics};
use crate::env::{ActionError, validate_action};
use praxis_policy::rng::Rng;

pub const LEGS: usize = 4;
pub const JOINTS: usize = 2 * LEGS;
pub const TORSO_RADIUS: f32 = 0.25;
pub const LIMB_RADIUS: f32 = 0.08;
const DENSITY: f32 = 5.0;
/// Motor torque at |action| = 1 (gear 30, ctrlrange ±1).
pub const GEAR: f32 = 30.0;
/// Every leg joint's armature, kg·m² (the XML's default joint).
pub const ARMATURE: f32 = 1.0;
/// Every leg joint's damping, N·m·s/rad (the XML's default joint).
pub const JOINT_DAMPING: f32 = 1.0;
/// The floor's and the limbs' sliding friction (the XML's geoms; `[env]` floor_friction).
pub const FRICTION: f32 = 1.0;
/// Simulated seconds per env step (the XML's 10 ms timestep, frame skip 1).
pub const STEP_S: f32 = 0.01;
/// Physics substeps per env step, each of [`SOLVER_ITERATIONS`] (docs/tasks.md: a trot's
/// 10 s displacement at 1 × 4 lies within the spread of the finer settings', at half the
/// cost of 2 × 4).
pub const SUBSTEPS: usize = 1;
/// rapier's solver iterations per substep (its default).
pub const SOLVER_ITERATIONS: usize = 4;
/// The torso's initial height and the ankles' initial angles (the XML's `init_qpos`).
pub const INIT_Z: f32 = 0.55;
const INIT_ANKLE: [f32; LEGS] = [1.0, -1.0, -1.0, 1.0];
/// The torso's height outside this range ends the episode (`ant_env.py`).
pub const ALIVE_Z: (f32, f32) = (0.3, 1.0);
const HIP_LIMIT: f32 = 30.0 * std::f32::consts::PI / 180.0;
/// Each ankle's range, radians (legs 1 and 4 fold down with positive angles, 2 and 3 with
/// negative).
const ANKLE_RANGE: [(f32, f32); LEGS] = [(30.0, 70.0), (-70.0, -30.0), (-70.0, -30.0), (30.0, 70.0)];
/// Where each leg points in the plane, legs 1–4.
const DIRECTIONS: [(f32, f32); LEGS] = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
/// Each ankle's axis before normalising (the XML's).
const ANKLE_AXES: [(f32, f32); LEGS] = [(-1.0, 1.0), (1.0, 1.0), (-1.0, 1.0), (1.0, 1.0)];
/// Which joint (leg · 2 + ankle) each action drives: the XML's actuator order.
pub const ACTUATED: [usize; JOINTS] = [6, 7, 0, 1, 2, 3, 4, 5];

/// The collision groups: the ant's limbs collide with the floor only.
const ANT_GROUP: Group = Group::GROUP_1;
const FLOOR_GROUP: Group = Group::GROUP_2;

/// An open-loop trot at env step `t` (actions, in actuator order): diagonal legs (1 and 3,
/// 2 and 4) in phase, the pairs in antiphase, at 0.5 Hz and 0.8 of full torque; each hip
/// swings its foot backwards and forwards, its ankle a quarter period ahead, so the foot
/// presses down as it pushes back. The straightest gait of a grid (0.5 and 1 Hz,
/// amplitudes 0.4–1, ankle phases 0, π/2 and 3π/2) that never fell in 30 s: about 4.7 m
/// in 10 s. What the tests, `praxis render` and `praxis bench sim` drive the ant by.
pub fn trot(t: u32) -> [f32; JOINTS] {
    use std::f32::consts::{FRAC_PI_2, PI};
    let phase = 2.0 * PI * t as f32 * STEP_S * 0.5;
    let mut joints = [0.0f32; JOINTS];
    for leg in 0..LEGS {
        let pair = if leg % 2 == 0 { 0.0 } else { PI };
        // A positive hip angle turns legs 1 and 2 backwards (−x), legs 3 and 4 forwards.
        let backwards = DIRECTIONS[leg].1;
        // A positive ankle angle folds legs 1 and 4 down, legs 2 and 3 up.
        let down = ANKLE_RANGE[leg].0.signum();
        joints[2 * leg] = 0.8 * backwards * (phase + pair).sin();
        joints[2 * leg + 1] = 0.8 * down * (phase + pair + FRAC_PI_2).sin();
    }
    std::array::from_fn(|a| joints[ACTUATED[a]])
}

/// The XML's `init_qpos`: the torso at [`INIT_Z`], upright, the ankles folded down.
pub fn init_qpos() -> [f32; 15] {
    let mut qpos = [0.0f32; 15];
    qpos[2] = INIT_Z;
    qpos[3] = 1.0;
    for leg in 0..LEGS {
        qpos[7 + 2 * leg + 1] = INIT_ANKLE[leg];
    }
    qpos
}

/// A unit vector in the plane.
fn planar(x: f32, y: f32) -> Vector {
    Vector::new(x, y, 0.0).normalize()
}

/// The mass properties of `shapes`, each at its pose in the body and part of the model
/// file's body of the given index: its mass times that body's `mass_scale` and its
/// rotational inertia about its own centre times that body's `inertia_scale` (MuJoCo's
/// `body_mass` and `body_inertia`; the torso carries the four fixed leg bodies' capsules).
fn body_mass(shapes: &[(SharedShape, Pose, usize)], physics: &RobotPhysics) -> MassProperties {
    shapes
        .iter()
        .map(|(shape, pose, index)| {
            let own = shape.mass_properties(DENSITY);
            let (mass, inertia) = physics.body_scales(*index);
            let scaled = if (mass, inertia) == (1.0, 1.0) {
                own
            } else {
                MassProperties::with_inertia_matrix(own.local_com, own.mass() * mass, own.reconstruct_inertia_matrix() * inertia)
            };
            scaled.transform_by(pose)
        })
        .sum()
}

/// A capsule from the body's origin to `to`, of the model file's body `index`.
fn limb(to: Vector, index: usize) -> (SharedShape, Pose, usize) {
    (SharedShape::capsule(Vector::ZERO, to, LIMB_RADIUS), Pose::IDENTITY, index)
}

/// The model file's index of leg `leg`'s body `part` (0: the fixed capsule from the torso,
/// 1: the thigh, 2: the shin), the torso being 0.
fn model_body(leg: usize, part: usize) -> usize {
    1 + 3 * leg + part
}

/// The ant: its own physics world (the floor and the multibody), stepped by [`Robot::step`].
pub struct Ant {
    world: PhysicsWorld,
    torso: RigidBodyHandle,
    /// Per leg: thigh, shin.
    limbs: [[RigidBodyHandle; 2]; LEGS],
    /// The joints' multibody handles, hip then ankle per leg.
    joints: [MultibodyJointHandle; JOINTS],
    /// Each joint's axis in its child link's frame.
    axes: [Vector; JOINTS],
    substeps: usize,
}

impl Ant {
    /// The ant at MuJoCo's generalised position `qpos` (15) and velocity `qvel` (14).
    pub fn at(physics: &RobotPhysics, qpos: &[f32; 15], qvel: &[f32; 14]) -> Self {
        let mut world = PhysicsWorld { gravity: Vector::Z * -9.81, ..Default::default() };
        world.integration_parameters.dt = physics.step_s / physics.substeps as f32;
        world.integration_parameters.num_solver_iterations = SOLVER_ITERATIONS;
        let floor = world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -1.0)));
        let ground = ColliderBuilder::cuboid(100.0, 100.0, 1.0).friction(physics.friction).collision_groups(InteractionGroups::new(
            FLOOR_GROUP,
            ANT_GROUP,
            InteractionTestMode::And,
        ));
        world.insert_collider(ground, Some(floor));
        let groups = InteractionGroups::new(ANT_GROUP, FLOOR_GROUP, InteractionTestMode::And);
        let attach = |world: &mut PhysicsWorld, body: RigidBodyHandle, shapes: Vec<(SharedShape, Pose, usize)>| {
            let mass = body_mass(&shapes, physics);
            world.bodies[body].set_additional_mass_properties(mass, false);
            for (shape, pose, _) in shapes {
                world.insert_collider(
                    ColliderBuilder::new(shape).position(pose).density(0.0).friction(physics.friction).collision_groups(groups),
                    Some(body),
                );
            }
            world.bodies[body].recompute_mass_properties_from_colliders(&world.colliders);
        };
        // Every body at the zero pose (legs straight out), the torso where qpos puts it; the
        // joints then take qpos's angles.
        let rotation = Rotation::from_xyzw(qpos[4], qpos[5], qpos[6], qpos[3]).normalize();
        let origin = Vector::new(qpos[0], qpos[1], qpos[2]);
        let body = |at: Vector| RigidBodyBuilder::dynamic().translation(at).rotation(rotation.to_scaled_axis()).can_sleep(false);
        let torso = world.insert_body(body(origin));
        let mut torso_shapes = vec![(SharedShape::ball(TORSO_RADIUS), Pose::IDENTITY, 0)];
        torso_shapes
            .extend(DIRECTIONS.iter().enumerate().map(|(leg, &(x, y))| limb(Vector::new(0.2 * x, 0.2 * y, 0.0), model_body(leg, 0))));
        attach(&mut world, torso, torso_shapes);
        let mut limbs = [[torso; 2]; LEGS];
        let mut joints = Vec::with_capacity(JOINTS);
        let mut axes = [Vector::Z; JOINTS];
        for leg in 0..LEGS {
            let (x, y) = DIRECTIONS[leg];
            let thigh = world.insert_body(body(origin + rotation * Vector::new(0.2 * x, 0.2 * y, 0.0)));
            attach(&mut world, thigh, vec![limb(Vector::new(0.2 * x, 0.2 * y, 0.0), model_body(leg, 1))]);
            let shin = world.insert_body(body(origin + rotation * Vector::new(0.4 * x, 0.4 * y, 0.0)));
            attach(&mut world, shin, vec![limb(Vector::new(0.4 * x, 0.4 * y, 0.0), model_body(leg, 2))]);
            let hip = RevoluteJointBuilder::new(Vector::Z)
                .local_anchor1(Vector::new(0.2 * x, 0.2 * y, 0.0))
                .limits([-HIP_LIMIT, HIP_LIMIT])
                .contacts_enabled(false);
            let (ax, ay) = ANKLE_AXES[leg];
            let axis = planar(ax, ay);
            let (low, high) = ANKLE_RANGE[leg];
            let ankle = RevoluteJointBuilder::new(axis)
                .local_anchor1(Vector::new(0.2 * x, 0.2 * y, 0.0))
                .limits([low.to_radians(), high.to_radians()])
                .contacts_enabled(false);
            joints.push(world.insert_multibody_joint(torso, thigh, hip).expect("a tree"));
            joints.push(world.insert_multibody_joint(thigh, shin, ankle).expect("a tree"));
            (axes[2 * leg], axes[2 * leg + 1]) = (Vector::Z, axis);
            limbs[leg] = [thigh, shin];
        }
        let joints: [MultibodyJointHandle; JOINTS] = joints.try_into().expect("eight joints");
        let mut ant = Self { world, torso, limbs, joints, axes, substeps: physics.substeps };
        ant.set_state(physics, qpos, qvel);
        ant
    }

    /// Sets the joints' angles and every velocity from MuJoCo's qpos and qvel (the torso's
    /// pose is the bodies' already), with each joint's armature and damping.
    fn set_state(&mut self, physics: &RobotPhysics, qpos: &[f32; 15], qvel: &[f32; 14]) {
        let world = &mut self.world;
        // The first forward kinematics gives the free torso its six coordinates.
        let (multibody, _) = world.multibody_joints.get_mut(self.joints[0]).expect("the ant's multibody");
        multibody.forward_kinematics(&world.bodies, true);
        let ids = self.assembly_ids();
        let world = &mut self.world;
        let (multibody, _) = world.multibody_joints.get_mut(self.joints[0]).expect("the ant's multibody");
        let ndofs = multibody.ndofs();
        let mut disp = vec![0.0; ndofs];
        // rapier damps every free rotation by 0.1 by default; the XML's free torso has none.
        multibody.damping_mut().fill(0.0);
        multibody.armature_mut().fill(0.0);
        for (j, &id) in ids.iter().enumerate() {
            disp[id] = qpos[7 + j];
            multibody.armature_mut()[id] = ARMATURE;
            // The model file orders the joints hip then ankle per leg, as `ids` does.
            multibody.damping_mut()[id] = physics.damping_of(j, JOINT_DAMPING);
        }
        multibody.apply_displacements(&disp);
        let rotation = *world.bodies[self.torso].rotation();
        let (v, w) = (Vector::new(qvel[0], qvel[1], qvel[2]), rotation * Vector::new(qvel[3], qvel[4], qvel[5]));
        let mut velocity = multibody.generalized_velocity_mut();
        for k in 0..3 {
            velocity[k] = v[k];
            velocity[3 + k] = w[k];
        }
        for (j, &id) in ids.iter().enumerate() {
            velocity[id] = qvel[6 + j];
        }
        multibody.forward_kinematics(&world.bodies, false);
        multibody.update_rigid_bodies(&mut world.bodies, true);
        // The bodies' velocities are the multibody's outputs: set them for the first step's
        // observation (each link's is its Jacobian times the generalised velocity).
        let velocity = multibody.generalized_velocity().into_owned();
        for (i, link) in multibody.links().enumerate() {
            let v = multibody.body_jacobian(i) * &velocity;
            let body = &mut world.bodies[link.rigid_body_handle()];
            body.set_linvel(Vector::new(v[0], v[1], v[2]), false);
            body.set_angvel(Vector::new(v[3], v[4], v[5]), false);
        }
    }

    /// Each joint's index in the multibody's generalised coordinates, hip then ankle per leg.
    fn assembly_ids(&self) -> [usize; JOINTS] {
        let set = &self.world.multibody_joints;
        self.joints.map(|h| {
            let (multibody, link) = set.get(h).expect("the ant's joints");
            multibody.link(link).expect("a link").assembly_id()
        })
    }

    fn multibody(&self) -> &Multibody {
        self.world.multibody_joints.get(self.joints[0]).expect("the ant's multibody").0
    }

    /// The joints' angles and rates, hip then ankle per leg.
    pub fn joint_state(&self) -> ([f32; JOINTS], [f32; JOINTS]) {
        let ids = self.assembly_ids();
        let set = &self.world.multibody_joints;
        let angles = self.joints.map(|h| {
            let (multibody, link) = set.get(h).expect("the ant's joints");
            multibody.link(link).expect("a link").joint().coords()[3]
        });
        let velocity = self.multibody().generalized_velocity();
        (angles, ids.map(|id| velocity[id]))
    }

    /// The torso's position.
    pub fn torso_position(&self) -> Vector {
        self.world.bodies[self.torso].translation()
    }

    /// MuJoCo's qpos (15): the torso's position and quaternion, then the joint angles.
    pub fn qpos(&self) -> [f32; 15] {
        let torso = &self.world.bodies[self.torso];
        let (p, r) = (torso.translation(), torso.rotation());
        let mut q = [0.0; 15];
        q[..7].copy_from_slice(&[p.x, p.y, p.z, r.w, r.x, r.y, r.z]);
        q[7..].copy_from_slice(&self.joint_state().0);
        q
    }

    /// MuJoCo's qvel (14): the torso's linear velocity (world frame) and angular velocity
    /// (torso frame), then the joint rates.
    pub fn qvel(&self) -> [f32; 14] {
        let torso = &self.world.bodies[self.torso];
        let (v, w) = (torso.linvel(), torso.rotation().inverse() * torso.angvel());
        let mut q = [0.0; 14];
        q[..6].copy_from_slice(&[v.x, v.y, v.z, w.x, w.y, w.z]);
        q[6..].copy_from_slice(&self.joint_state().1);
        q
    }

    /// Solver iterations per substep from now on (for the substep measurement).
    pub fn set_solver_iterations(&mut self, iterations: usize) {
        self.world.integration_parameters.num_solver_iterations = iterations;
    }

    /// The whole ant's mass (kg), as the physics sees it.
    pub fn mass(&self) -> f64 {
        self.body_masses().iter().sum()
    }

    /// Each rigid body's mass (kg): the torso (with the four fixed
    /// leg capsules), then thigh and shin per leg.
    pub fn body_masses(&self) -> [f64; 1 + JOINTS] {
        self.bodies().map(|h| f64::from(self.world.bodies[h].mass()))
    }

    /// Each rigid body's principal rotational inertia, in [`Ant::body_masses`]'s order.
    pub fn body_inertias(&self) -> [Vector; 1 + JOINTS] {
        self.bodies().map(|h| self.world.bodies[h].mass_properties().local_mprops.principal_inertia())
    }

    fn bodies(&self) -> [RigidBodyHandle; 1 + JOINTS] {
        std::array::from_fn(|i| if i == 0 { self.torso } else { self.limbs[(i - 1) / 2][(i - 1) % 2] })
    }

    /// Every joint's damping, as the multibody holds it.
    pub fn damping(&self) -> [f32; JOINTS] {
        let damping = self.multibody().damping();
        self.assembly_ids().map(|id| damping[id])
    }

    /// The damping of the free torso's six coordinates (none, as the XML's root).
    pub fn torso_damping(&self) -> [f32; 6] {
        let damping = self.multibody().damping();
        std::array::from_fn(|k| damping[k])
    }

    /// The torso's linear and angular velocity in the world frame.
    pub fn torso_velocity(&self) -> (Vector, Vector) {
        let torso = &self.world.bodies[self.torso];
        (torso.linvel(), torso.angvel())
    }

    /// The torso's rotational inertia about its centre of mass (principal values).
    pub fn torso_inertia(&self) -> Vector {
        self.world.bodies[self.torso].mass_properties().local_mprops.principal_inertia()
    }

    /// One physics substep with joint torques `torques` (N·m), hip then ankle per leg.
    fn substep(&mut self, torques: &[f32; JOINTS]) {
        let bodies = &mut self.world.bodies;
        for h in std::iter::once(self.torso).chain(self.limbs.iter().flatten().copied()) {
            bodies[h].reset_forces(false);
            bodies[h].reset_torques(false);
        }
        for leg in 0..LEGS {
            let [thigh, shin] = self.limbs[leg];
            for (k, (parent, child)) in [(self.torso, thigh), (thigh, shin)].into_iter().enumerate() {
                let j = 2 * leg + k;
                // A motor turns its child about the joint axis and its parent the other way.
                let torque = *bodies[child].rotation() * self.axes[j] * torques[j];
                bodies[child].add_torque(torque, false);
                bodies[parent].add_torque(-torque, false);
            }
        }
        self.world.step();
    }
}

impl Robot for Ant {
    const TASK: praxis_proto::registry::Task = praxis_proto::registry::Task::AntGather;
    const PROPRIO_DIM: usize = 27;
    const ACT_DIM: usize = JOINTS;
    const STEP_S: f32 = STEP_S;
    const SUBSTEPS: usize = SUBSTEPS;
    const JOINT_DAMPING: f32 = JOINT_DAMPING;
    const FRICTION: f32 = FRICTION;

    fn build(physics: &RobotPhysics, rng: &mut Rng) -> Self {
        let mut qpos = init_qpos();
        for q in &mut qpos {
            *q += (QPOS_NOISE * rng.normal()) as f32;
        }
        let qvel: [f32; 14] = std::array::from_fn(|_| (QVEL_NOISE * rng.normal()) as f32);
        Self::at(physics, &qpos, &qvel)
    }

    fn initial(physics: &RobotPhysics) -> Self {
        Self::at(physics, &init_qpos(), &[0.0; 14])
    }

    fn gait(t: u32) -> Vec<f32> {
        trot(t).to_vec()
    }

    /// 10 s of trot.
    const GAIT_STEPS: u32 = 1000;

    fn torso_height(&self) -> f64 {
        f64::from(self.torso_position().z)
    }

    fn step(&mut self, action: &[f32]) -> Result<(), ActionError> {
        validate_action(action, JOINTS)?;
        let mut torques = [0.0f32; JOINTS];
        for (a, &joint) in ACTUATED.iter().enumerate() {
            torques[joint] = action[a].clamp(-1.0, 1.0) * GEAR;
        }
        for _ in 0..self.substeps {
            self.substep(&torques);
        }
        super::check_finite(&self.world)
    }

    fn com_xy(&self) -> [f64; 2] {
        // rllab's torso subtree CoM: the mass-weighted mean of every body's centre of mass.
        let (mut sum, mut mass) = ([0.0f64; 2], 0.0f64);
        for h in std::iter::once(self.torso).chain(self.limbs.iter().flatten().copied()) {
            let body = &self.world.bodies[h];
            let (m, c) = (f64::from(body.mass()), body.center_of_mass());
            sum[0] += m * f64::from(c.x);
            sum[1] += m * f64::from(c.y);
            mass += m;
        }
        [sum[0] / mass, sum[1] / mass]
    }

    fn heading(&self) -> f64 {
        // rllab's get_ori: the torso's x axis projected on the plane.
        let x = *self.world.bodies[self.torso].rotation() * Vector::X;
        f64::from(x.y).atan2(f64::from(x.x))
    }

    fn top_view(&self) -> Vec<([f64; 2], [f64; 2], f64)> {
        let plane = |v: Vector| [f64::from(v.x), f64::from(v.y)];
        let centre = plane(self.torso_position());
        let mut view = vec![(centre, centre, f64::from(TORSO_RADIUS))];
        for (leg, limbs) in self.limbs.iter().enumerate() {
            let (x, y) = DIRECTIONS[leg];
            for (&h, length) in limbs.iter().zip([0.2, 0.4]) {
                let body = &self.world.bodies[h];
                let end = body.position() * Vector::new(length * x, length * y, 0.0);
                view.push((plane(body.translation()), plane(end), f64::from(LIMB_RADIUS)));
            }
        }
        view
    }

    fn write_proprio(&self, out: &mut [f32]) {
        out[..13].copy_from_slice(&self.qpos()[2..]);
        out[13..27].copy_from_slice(&self.qvel());
    }

    fn fallen(&self) -> bool {
        let z = self.torso_position().z;
        !(ALIVE_Z.0..=ALIVE_Z.1).contains(&z) || !z.is_finite()
    }
}
