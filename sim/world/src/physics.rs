//! Planar rigid-body physics of the tabletop (rapier2d) seen from above, driven by the robot's tool.
//!
//! The table is the xy plane of the base frame. Rapier resolves the contacts between the tool's
//! fingers and the objects and among the objects; the table's own friction is a top-down Coulomb
//! model applied to each body's velocity before every substep, since a 2D engine has no floor. The
//! fingers are a kinematic body that collides with an object only while the fingertips are lower
//! than the object's top. The towel has no contacts: pressing the fingertips onto it grips the cloth
//! and drags it, and the pea rides on it while it lies on it. An object whose centre crosses a table
//! edge falls off and is taken out of the simulation.
//!
//! Human demonstrations add two ways of moving an object without pushing it: a grasped object
//! follows the tool rigidly (and rises with it, touching nothing while held), and a flick is an
//! impulse after which the object slides freely until the table's friction stops it.

use rapier2d::prelude::*;

use crate::objects::{Footprint, ObjectKind, ObjectState};
use crate::table;
use crate::tool::{FINGER_HALF_X_M, FINGER_HALF_Y_M, PARKED_TCP, ToolPose};

/// Longest physics substep; a step of the world is cut into equal substeps no longer than this.
const MAX_SUBSTEP_S: f32 = 1.0 / 240.0;
const GRAVITY_M_S2: f32 = 9.81;
/// Friction between the fingers and objects and among objects (rapier's contact friction).
const CONTACT_FRICTION: f32 = 0.5;

const TOOL_GROUP: Group = Group::GROUP_1;

/// The rapier world and the handles linking it to the task's objects.
pub struct Physics {
    world: PhysicsWorld,
    tool: RigidBodyHandle,
    fingers: [ColliderHandle; 2],
    /// One body per object, in the order of `objects`.
    bodies: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    /// Each object's collision groups, restored when a held object is let go.
    groups: Vec<InteractionGroups>,
    objects: Vec<ObjectState>,
    /// The tool pose of the previous step, from which the next one is interpolated.
    last_tool: Option<ToolPose>,
    /// Where the fingertips hold the towel, in the towel's frame, while they press on it.
    towel_grip_m: Option<Vector>,
    /// The object the tool has grasped, if any.
    held: Option<Held>,
}

/// A grasped object: its pose in the tool's planar frame, and the fingertip height it was taken
/// at, so raising the tool lifts it by as much.
#[derive(Clone, Copy)]
struct Held {
    index: usize,
    in_tool: Pose,
    grip_z_m: f32,
    lift_m: f32,
}

/// The tool's planar state at one substep.
#[derive(Clone, Copy)]
struct ToolSample {
    xy_m: Vector,
    yaw_rad: f32,
    tip_z_m: f32,
    width_m: f32,
}

impl Physics {
    /// Builds the simulation of `objects` at their start poses, the tool parked out of reach.
    pub fn new(objects: Vec<ObjectState>) -> Self {
        let mut world = PhysicsWorld {
            gravity: Vector::ZERO,
            ..PhysicsWorld::default()
        };
        let parked = Vector::new(
            PARKED_TCP.position_m[0] as f32,
            PARKED_TCP.position_m[1] as f32,
        );
        let tool =
            world.insert_body(RigidBodyBuilder::kinematic_position_based().translation(parked));
        let finger = || {
            ColliderBuilder::cuboid(FINGER_HALF_X_M, FINGER_HALF_Y_M)
                .friction(CONTACT_FRICTION)
                .collision_groups(InteractionGroups::new(
                    TOOL_GROUP,
                    Group::NONE,
                    InteractionTestMode::And,
                ))
        };
        let fingers = [
            world.insert_collider(finger(), Some(tool)),
            world.insert_collider(finger(), Some(tool)),
        ];
        let towel_group = objects
            .iter()
            .position(|o| o.kind == ObjectKind::Towel)
            .map(object_group);
        let (mut bodies, mut colliders, mut all_groups) = (Vec::new(), Vec::new(), Vec::new());
        for (i, object) in objects.iter().enumerate() {
            let body = RigidBodyBuilder::dynamic()
                .translation(Vector::new(object.x_m, object.y_m))
                .rotation(object.yaw_rad)
                .can_sleep(false);
            let shape = match object.kind.footprint() {
                Footprint::Rect { half_x_m, half_y_m } => {
                    ColliderBuilder::cuboid(half_x_m, half_y_m)
                }
                Footprint::Disc { radius_m } => ColliderBuilder::ball(radius_m),
            };
            let groups = match object.kind {
                // Cloth lies flat under the pea: it touches nothing.
                ObjectKind::Towel => InteractionGroups::none(),
                _ => {
                    let filter = Group::ALL.difference(towel_group.unwrap_or(Group::NONE));
                    InteractionGroups::new(object_group(i), filter, InteractionTestMode::And)
                }
            };
            let collider = shape
                .mass(object.kind.mass_kg())
                .friction(CONTACT_FRICTION)
                .collision_groups(groups);
            let (body, collider) = world.insert(body, collider);
            bodies.push(body);
            colliders.push(collider);
            all_groups.push(groups);
        }
        let mut physics = Physics {
            world,
            tool,
            fingers,
            bodies,
            colliders,
            groups: all_groups,
            objects,
            last_tool: None,
            towel_grip_m: None,
            held: None,
        };
        // Report poses as the engine stores them from the start, so they only change on contact.
        physics.refresh_states();
        physics
    }

    /// The objects' current poses, in the order they were given.
    pub fn objects(&self) -> &[ObjectState] {
        &self.objects
    }

    /// Moves the tool from its previous pose to `tool` over `dt_s` and advances the objects with it.
    /// The first step places the tool without sweeping it across the table.
    pub fn step(&mut self, tool: &ToolPose, dt_s: f32) {
        let end = ToolSample::of(tool);
        let start = self.last_tool.as_ref().map_or(end, ToolSample::of);
        if self.last_tool.is_none() {
            self.world.bodies[self.tool].set_position(Pose::new(end.xy_m, end.yaw_rad), true);
        }
        let substeps = (dt_s / MAX_SUBSTEP_S).ceil().max(1.0) as u32;
        let h_s = dt_s / substeps as f32;
        self.world.integration_parameters.dt = h_s;
        for k in 1..=substeps {
            let sample = start.lerp(&end, k as f32 / substeps as f32);
            self.place_tool(&sample);
            self.apply_table_contact(&sample, h_s);
            self.world.step();
            self.drop_fallen();
        }
        self.last_tool = Some(*tool);
        self.refresh_states();
    }

    /// Attaches the object at `index` to the tool where it is now; it touches nothing until
    /// [`Physics::release`]. Before the first step the tool is nowhere, so nothing is taken.
    pub fn grasp(&mut self, index: usize) {
        let Some(tool) = self.last_tool.as_ref().map(ToolSample::of) else {
            return;
        };
        let body = &self.world.bodies[self.bodies[index]];
        self.held = Some(Held {
            index,
            in_tool: tool.pose().inverse() * *body.position(),
            grip_z_m: tool.tip_z_m,
            lift_m: 0.0,
        });
        self.world.colliders[self.colliders[index]].set_collision_groups(InteractionGroups::none());
    }

    /// Lets go of the held object: it drops onto the table with the tool's velocity and touches
    /// the other objects again.
    pub fn release(&mut self) {
        if let Some(held) = self.held.take() {
            self.world.colliders[self.colliders[held.index]]
                .set_collision_groups(self.groups[held.index]);
            self.refresh_states();
        }
    }

    /// The index of the held object.
    pub fn held(&self) -> Option<usize> {
        self.held.map(|h| h.index)
    }

    /// Adds `dv_m_s` to the velocity of the object at `index`, as an impulse through its centre.
    pub fn flick(&mut self, index: usize, dv_m_s: [f32; 2]) {
        let body = &mut self.world.bodies[self.bodies[index]];
        let impulse = Vector::new(dv_m_s[0], dv_m_s[1]) * body.mass();
        body.apply_impulse(impulse, true);
    }

    /// Sets the fingers' target for this substep and which objects they can touch at this height.
    fn place_tool(&mut self, sample: &ToolSample) {
        self.world.bodies[self.tool]
            .set_next_kinematic_position(Pose::new(sample.xy_m, sample.yaw_rad));
        let mut touchable = Group::NONE;
        for (i, object) in self.objects.iter().enumerate() {
            if object.on_table && sample.tip_z_m < object.base_z_m + object.kind.height_m() {
                touchable |= object_group(i);
            }
        }
        let offset_m = sample.width_m / 2.0 + FINGER_HALF_Y_M;
        for (finger, side) in self.fingers.into_iter().zip([1.0, -1.0]) {
            let collider = &mut self.world.colliders[finger];
            collider
                .set_position_wrt_parent(Pose::from_translation(Vector::new(0.0, side * offset_m)));
            collider.set_collision_groups(InteractionGroups::new(
                TOOL_GROUP,
                touchable,
                InteractionTestMode::And,
            ));
        }
    }

    /// The table's part of the dynamics: Coulomb friction, the towel held by pressing fingertips,
    /// and the pea carried by the towel. The towel comes first in `objects`, so the pea is given
    /// the towel's velocity of this substep.
    fn apply_table_contact(&mut self, sample: &ToolSample, h_s: f32) {
        for i in 0..self.objects.len() {
            let object = self.objects[i];
            if !object.on_table {
                continue;
            }
            let handle = self.bodies[i];
            let held = match object.kind {
                _ if self.held.is_some_and(|h| h.index == i) => self.carry(handle, sample, h_s),
                ObjectKind::Towel => self.drag_towel(handle, &object, sample, h_s),
                ObjectKind::Pea => self.ride_towel(i),
                ObjectKind::BlackBox | ObjectKind::RedBox => false,
            };
            if !held {
                coulomb_friction(&mut self.world.bodies[handle], object.kind, h_s);
            }
        }
    }

    /// Moves the held object with the tool, so it sits at its grasp pose at the end of the substep.
    fn carry(&mut self, handle: RigidBodyHandle, sample: &ToolSample, h_s: f32) -> bool {
        let Some(held) = self.held.as_mut() else {
            return false;
        };
        held.lift_m = (sample.tip_z_m - held.grip_z_m).max(0.0);
        let target = sample.pose() * held.in_tool;
        let body = &mut self.world.bodies[handle];
        let now = *body.position();
        let turn = wrap_rad(target.rotation.angle() - now.rotation.angle());
        body.set_linvel((target.translation - now.translation) / h_s, true);
        body.set_angvel(turn / h_s, true);
        true
    }

    /// Holds the towel under pressing fingertips; true while it is held.
    fn drag_towel(
        &mut self,
        handle: RigidBodyHandle,
        towel: &ObjectState,
        sample: &ToolSample,
        h_s: f32,
    ) -> bool {
        let body = &mut self.world.bodies[handle];
        let pressing = sample.tip_z_m < towel.kind.height_m();
        if !pressing {
            self.towel_grip_m = None;
            return false;
        }
        if self.towel_grip_m.is_none() && contains(body.position(), towel, sample.xy_m) {
            self.towel_grip_m = Some(body.position().inverse_transform_point(sample.xy_m));
        }
        let Some(grip_m) = self.towel_grip_m else {
            return false;
        };
        let grip_now = body.position().transform_point(grip_m);
        body.set_linvel((sample.xy_m - grip_now) / h_s, true);
        body.set_angvel(0.0, true);
        true
    }

    /// Moves the pea at `pea` with the towel under it; true while it lies on the towel.
    fn ride_towel(&mut self, pea: usize) -> bool {
        let Some(towel) = self.towel_under(pea) else {
            return false;
        };
        let pea_body = self.bodies[pea];
        let pea_xy = self.world.bodies[pea_body].translation();
        let carried = self.world.bodies[self.bodies[towel]].velocity_at_point(pea_xy);
        let body = &mut self.world.bodies[pea_body];
        body.set_linvel(carried, true);
        body.set_angvel(0.0, true);
        true
    }

    /// The towel (index) the object at `index` lies on, if it lies on one still on the table.
    fn towel_under(&self, index: usize) -> Option<usize> {
        let xy = self.world.bodies[self.bodies[index]].translation();
        (0..self.objects.len()).find(|&t| {
            let towel = &self.objects[t];
            t != index
                && towel.kind == ObjectKind::Towel
                && towel.on_table
                && contains(self.world.bodies[self.bodies[t]].position(), towel, xy)
        })
    }

    /// Takes out of the simulation every object whose centre has crossed a table edge, and
    /// whatever lies on a towel that goes over.
    fn drop_fallen(&mut self) {
        for i in 0..self.objects.len() {
            let xy = self.world.bodies[self.bodies[i]].translation();
            if !self.objects[i].on_table || table::on_table([xy.x, xy.y]) {
                continue;
            }
            if self.objects[i].kind == ObjectKind::Towel {
                self.towel_grip_m = None;
                let riders = (0..self.objects.len())
                    .filter(|&r| self.objects[r].on_table && self.towel_under(r) == Some(i));
                for rider in riders.collect::<Vec<_>>() {
                    self.fall(rider);
                }
            }
            self.fall(i);
        }
    }

    fn fall(&mut self, index: usize) {
        if self.held.is_some_and(|h| h.index == index) {
            self.held = None;
        }
        self.objects[index].on_table = false;
        self.world.bodies[self.bodies[index]].set_enabled(false);
    }

    /// Copies the engine's poses into `objects`; a fallen object keeps the pose it fell from.
    fn refresh_states(&mut self) {
        for i in 0..self.objects.len() {
            let pose = *self.world.bodies[self.bodies[i]].position();
            let base_z_m = match (self.held, self.towel_under(i)) {
                (Some(held), _) if held.index == i => table::TABLE_Z_M + held.lift_m,
                (_, Some(_)) if self.objects[i].on_table => ObjectKind::Towel.height_m(),
                _ => table::TABLE_Z_M,
            };
            let object = &mut self.objects[i];
            object.x_m = pose.translation.x;
            object.y_m = pose.translation.y;
            object.yaw_rad = pose.rotation.angle();
            object.base_z_m = base_z_m;
        }
    }

    /// How deep two objects' footprints overlap (0 when apart), from the engine's own geometry.
    pub fn penetration_m(&self, a: usize, b: usize) -> f32 {
        let (ca, cb) = (
            &self.world.colliders[self.colliders[a]],
            &self.world.colliders[self.colliders[b]],
        );
        match rapier2d::parry::query::contact(
            ca.position(),
            ca.shape(),
            cb.position(),
            cb.shape(),
            0.0,
        ) {
            Ok(Some(contact)) => (-contact.dist).max(0.0),
            _ => 0.0,
        }
    }
}

impl ToolSample {
    fn of(tool: &ToolPose) -> Self {
        ToolSample {
            xy_m: Vector::new(tool.position_m.x, tool.position_m.y),
            yaw_rad: tool.yaw_rad,
            tip_z_m: tool.tip_z_m(),
            width_m: tool.width_m,
        }
    }

    /// The tool's planar pose.
    fn pose(&self) -> Pose {
        Pose::new(self.xy_m, self.yaw_rad)
    }

    /// The sample a fraction `t` of the way to `end`, turning the short way round.
    fn lerp(&self, end: &ToolSample, t: f32) -> ToolSample {
        let turn = wrap_rad(end.yaw_rad - self.yaw_rad);
        ToolSample {
            xy_m: self.xy_m + (end.xy_m - self.xy_m) * t,
            yaw_rad: self.yaw_rad + turn * t,
            tip_z_m: self.tip_z_m + (end.tip_z_m - self.tip_z_m) * t,
            width_m: self.width_m + (end.width_m - self.width_m) * t,
        }
    }
}

/// An angle in [-pi, pi).
fn wrap_rad(angle_rad: f32) -> f32 {
    (angle_rad + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
}

/// The collision group of the object at `index` (group 1 is the tool's).
fn object_group(index: usize) -> Group {
    Group::from_bits_truncate(1 << (index + 1))
}

/// Whether a base-frame point lies over an object's footprint.
fn contains(pose: &Pose, object: &ObjectState, point: Vector) -> bool {
    let local = pose.inverse_transform_point(point);
    object.kind.footprint().contains([local.x, local.y])
}

/// The speed at which an object of `kind` slides `distance_m` before the table's friction stops it.
pub fn stopping_speed_m_s(kind: ObjectKind, distance_m: f32) -> f32 {
    (2.0 * kind.table_friction() * GRAVITY_M_S2 * distance_m.max(0.0)).sqrt()
}

/// Slows a body sliding on the table by Coulomb friction: mu g of deceleration, and the torque of a
/// uniformly loaded footprint, never reversing the motion.
fn coulomb_friction(body: &mut RigidBody, kind: ObjectKind, h_s: f32) {
    let decel_m_s2 = kind.table_friction() * GRAVITY_M_S2;
    let v = body.linvel();
    let speed = v.length();
    let kept = if speed > 0.0 {
        (1.0 - decel_m_s2 * h_s / speed).max(0.0)
    } else {
        0.0
    };
    body.set_linvel(v * kept, false);
    // Mean lever arm of the contact patch over its squared radius of gyration.
    let (mean_arm_m, gyration_m2) = match kind.footprint() {
        Footprint::Rect { half_x_m, half_y_m } => {
            let (a, b) = (2.0 * half_x_m, 2.0 * half_y_m);
            (0.27 * a.hypot(b), (a * a + b * b) / 12.0)
        }
        Footprint::Disc { radius_m } => (2.0 * radius_m / 3.0, radius_m * radius_m / 2.0),
    };
    let w = body.angvel();
    let dw = decel_m_s2 * mean_arm_m / gyration_m2 * h_s;
    body.set_angvel(
        if w.abs() <= dw {
            0.0
        } else {
            w - dw * w.signum()
        },
        false,
    );
}
