//! A scripted human demonstrator: a hand or litter picker drawn at the tool pose moves the task's
//! object to its goal by one [`Behavior`], closed-loop on the world's ground truth.
//!
//! The script is a queue of segments (smooth minimum-jerk moves, pauses, waits for the object to
//! come to rest, and the instant grasp, release and flick); when it runs dry the demonstrator looks
//! at where the object is now and plans the next stroke, so a flick that falls short is followed
//! by a correcting one. Moves are about as fast as a person's (the paper's human demos average
//! 2.42 s against 6.61 s for the robot's), with seeded variation in speed and placement.
//!
//! ```
//! use flowrt_world::human::HumanDemo;
//! use flowrt_world::{Behavior, ToolKind, WorldConfig};
//!
//! let config = WorldConfig { task: 3, ..WorldConfig::default() };
//! let mut demo = HumanDemo::new(&config, Behavior::GraspCarry, ToolKind::Hand)?;
//! let mut agent = vec![0u8; demo.world().agent_rgb_len()];
//! while demo.step(1.0 / 30.0)? {
//!     demo.world_mut().render_agent_view(&mut agent)?;
//! }
//! assert!(demo.world().success());
//! # Ok::<(), flowrt_world::WorldError>(())
//! ```

use std::collections::VecDeque;

use glam::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::behavior::Behavior;
use crate::config::{Task, WorldConfig};
use crate::objects::{Footprint, ObjectState};
use crate::physics::stopping_speed_m_s;
use crate::table;
use crate::tool::{FINGER_HALF_X_M, GRIPPER_MAX_WIDTH_M, TcpPose, ToolKind};
use crate::{World, WorldError};

/// A demonstration gives up (unsuccessful) after this long.
pub const MAX_DEMO_S: f64 = 12.0;
/// Fingertip heights: travelling over the table, grasping a box by its sides, pressing on its top
/// to slide it, and pushing or flicking it near its base.
const HOVER_Z_M: f32 = 0.07;
const GRASP_Z_M: f32 = 0.015;
const ON_TOP_Z_M: f32 = 0.036;
const PRESS_Z_M: f32 = 0.028;
const PUSH_Z_M: f32 = 0.012;
/// Openings: around a 6 cm box, closed on it, and pointing (fingers together).
const OPEN_WIDTH_M: f32 = GRIPPER_MAX_WIDTH_M as f32 - 0.001;
const CLOSED_WIDTH_M: f32 = 0.058;
const POINT_WIDTH_M: f32 = 0.02;
/// A waypoint of a detour counts as reached this close.
const WAYPOINT_TOLERANCE_M: f32 = 0.04;
/// The object is at rest once it moves less than this in a frame.
const AT_REST_M: f32 = 2e-4;
/// Detours of the obstacle tasks pass it on the robot's side of the table at this y.
const DETOUR_Y_M: f32 = -0.43;
/// How far beyond the obstacle's centre (along x) the detour comes back down to the goal.
const DETOUR_BEYOND_M: f32 = 0.09;

/// The fingertips' pose: where over the table, how high, turned how far, opened how wide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPose {
    pub xy_m: Vec2,
    pub z_m: f32,
    pub yaw_rad: f32,
    pub width_m: f32,
}

impl HandPose {
    /// The pose a fraction `s` of the way to `to`, turning the short way round.
    fn lerp(&self, to: &HandPose, s: f32) -> HandPose {
        let turn = (to.yaw_rad - self.yaw_rad + std::f32::consts::PI)
            .rem_euclid(std::f32::consts::TAU)
            - std::f32::consts::PI;
        HandPose {
            xy_m: self.xy_m.lerp(to.xy_m, s),
            z_m: self.z_m + (to.z_m - self.z_m) * s,
            yaw_rad: self.yaw_rad + turn * s,
            width_m: self.width_m + (to.width_m - self.width_m) * s,
        }
    }

    /// The TCP pose the world is stepped with.
    pub fn tcp(&self) -> TcpPose {
        TcpPose::pointing_down_yawed(
            [
                f64::from(self.xy_m.x),
                f64::from(self.xy_m.y),
                f64::from(self.z_m),
            ],
            f64::from(self.yaw_rad),
        )
    }

    fn at(self, xy_m: Vec2, z_m: f32) -> HandPose {
        HandPose { xy_m, z_m, ..self }
    }
}

/// One piece of the script.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Segment {
    /// A minimum-jerk move to a pose.
    Move {
        to: HandPose,
        duration_s: f32,
    },
    /// Hold still.
    Pause {
        duration_s: f32,
    },
    /// Hold still until the object is at rest, at most this long.
    Settle {
        max_s: f32,
    },
    Grasp,
    Release,
    Flick {
        dv_m_s: Vec2,
    },
}

/// A human demonstration of one episode: the world, the manipulator and its script.
pub struct HumanDemo {
    world: World,
    behavior: Behavior,
    rng: ChaCha8Rng,
    hand: HandPose,
    /// Where the segment at the queue's front started, and how long it has run.
    segment_from: HandPose,
    segment_s: f32,
    queue: VecDeque<Segment>,
    /// Waypoints of the object: detours around an obstacle, then the goal.
    route: Vec<Vec2>,
    leg: usize,
    elapsed_s: f64,
    retreating: bool,
    finished: bool,
}

impl HumanDemo {
    /// The start of the episode of `config`, the manipulator `tool` hovering at the robot's edge
    /// of the table. The config's seed picks the layout and the demonstrator's variations.
    pub fn new(
        config: &WorldConfig,
        behavior: Behavior,
        tool: ToolKind,
    ) -> Result<Self, WorldError> {
        let mut world = World::new(config)?;
        let task = world.task();
        let goal = match task.goal_is_left() {
            Some(true) => Vec2::from(table::RED_GOAL_XY_M),
            Some(false) => Vec2::from(table::BLUE_GOAL_XY_M),
            None => {
                return Err(WorldError::HumanTask {
                    task: task.number(),
                });
            }
        };
        world.set_tool_kind(tool);
        let start = Vec2::from(world.objects()[0].xy_m());
        let route = route(task, start, goal, &world);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x4855_4d41_4e00_0000);
        let hand = HandPose {
            xy_m: Vec2::new(start.x + rng.random_range(-0.08..=0.08), -0.34),
            z_m: 0.20,
            yaw_rad: rng.random_range(-0.3..=0.3),
            width_m: 0.04,
        };
        Ok(HumanDemo {
            world,
            behavior,
            rng,
            hand,
            segment_from: hand,
            segment_s: 0.0,
            queue: VecDeque::new(),
            route,
            leg: 0,
            elapsed_s: 0.0,
            retreating: false,
            finished: false,
        })
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, to render its views between steps.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    pub fn behavior(&self) -> Behavior {
        self.behavior
    }

    /// Seconds demonstrated so far.
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// Advances the demonstration by one frame of `dt_s`; false once it is over (the object at
    /// its goal and the hand withdrawn, or [`MAX_DEMO_S`] passed), the world left as it ended.
    pub fn step(&mut self, dt_s: f64) -> Result<bool, WorldError> {
        self.run_instant()?;
        if self.finished {
            return Ok(false);
        }
        let before = Vec2::from(self.world.objects()[0].xy_m());
        let dt = dt_s as f32;
        self.segment_s += dt;
        let done = match self.queue.front() {
            Some(&Segment::Move { to, duration_s }) => {
                let t = (self.segment_s / duration_s).min(1.0);
                self.hand = self.segment_from.lerp(&to, min_jerk(t));
                t >= 1.0
            }
            Some(&Segment::Pause { duration_s }) => self.segment_s >= duration_s,
            // Instant segments ran in run_instant; only a wait can be at the front here.
            _ => false,
        };
        let hand = self.hand;
        self.world
            .step(&hand.tcp(), f64::from(hand.width_m), dt_s)?;
        self.elapsed_s += dt_s;
        let moved = (Vec2::from(self.world.objects()[0].xy_m()) - before).length();
        let settled = matches!(self.queue.front(), Some(&Segment::Settle { max_s })
            if moved < AT_REST_M || self.segment_s >= max_s);
        if done || settled {
            self.next_segment();
        }
        Ok(true)
    }

    fn next_segment(&mut self) {
        self.queue.pop_front();
        self.segment_from = self.hand;
        self.segment_s = 0.0;
    }

    /// Carries out the instant segments at the queue's front, planning when it runs dry, until a
    /// timed segment is next or the demonstration is over.
    fn run_instant(&mut self) -> Result<(), WorldError> {
        while !self.finished {
            match self.queue.front().copied() {
                None if self.retreating => self.finished = true,
                None => self.plan(),
                // A person misses now and then; look again and replan.
                Some(Segment::Grasp) => match self.world.grasp(0) {
                    Ok(()) => self.next_segment(),
                    Err(_) => self.queue.clear(),
                },
                Some(Segment::Release) => {
                    self.world.release();
                    self.next_segment();
                }
                Some(Segment::Flick { dv_m_s }) => {
                    self.world.flick(0, dv_m_s.to_array())?;
                    self.next_segment();
                }
                Some(_) => return Ok(()),
            }
        }
        Ok(())
    }

    /// Queues the next stroke toward the current waypoint, or the withdrawal once the task is
    /// done, the object lost or the time up.
    fn plan(&mut self) {
        let object = self.world.objects()[0];
        let at_goal = self.world.success() && self.world.held().is_none();
        if at_goal || !object.on_table || self.elapsed_s >= MAX_DEMO_S {
            self.world.release();
            let away = self.hand.at(self.hand.xy_m + Vec2::new(0.0, 0.12), 0.22);
            self.queue.push_back(Segment::Move {
                to: away,
                duration_s: 0.3,
            });
            self.retreating = true;
            return;
        }
        let xy = Vec2::from(object.xy_m());
        while self.leg + 1 < self.route.len()
            && xy.distance(self.route[self.leg]) < WAYPOINT_TOLERANCE_M
        {
            self.leg += 1;
        }
        match self.behavior {
            // Carried through the air, the object needs no detour.
            Behavior::GraspCarry => self.grasp_carry(&object, *self.route.last().unwrap_or(&xy)),
            Behavior::Flick => self.flick(&object, self.route[self.leg]),
            Behavior::Slide => self.slide(&object, self.route[self.leg]),
            Behavior::FastPush => self.fast_push(&object, self.route[self.leg]),
        }
    }

    /// Over the object, down around it, close, lift, carry to the goal, set down, let go.
    fn grasp_carry(&mut self, object: &ObjectState, goal: Vec2) {
        let xy = Vec2::from(object.xy_m());
        let over = HandPose {
            xy_m: xy,
            z_m: HOVER_Z_M,
            yaw_rad: object.yaw_rad,
            width_m: OPEN_WIDTH_M,
        };
        self.reach(over);
        self.move_to(over.at(xy, GRASP_Z_M), 0.2..0.3);
        self.move_to(
            HandPose {
                width_m: CLOSED_WIDTH_M + 0.006,
                ..over.at(xy, GRASP_Z_M)
            },
            0.08..0.12,
        );
        self.queue.push_back(Segment::Grasp);
        let held = HandPose {
            width_m: CLOSED_WIDTH_M,
            ..over.at(xy, GRASP_Z_M)
        };
        self.move_to(held, 0.05..0.06);
        self.move_to(held.at(xy, 0.08), 0.15..0.25);
        let place = goal + self.jitter(0.008);
        let turn = self.rng.random_range(-0.25..=0.25);
        let carried = HandPose {
            yaw_rad: held.yaw_rad + turn,
            ..held.at(place, 0.08)
        };
        let carry_s = (xy.distance(place) / self.rng.random_range(0.35..0.55)).max(0.3);
        self.queue.push_back(Segment::Move {
            to: carried,
            duration_s: carry_s,
        });
        self.move_to(carried.at(place, GRASP_Z_M), 0.15..0.25);
        self.queue.push_back(Segment::Release);
        self.move_to(
            HandPose {
                width_m: OPEN_WIDTH_M,
                ..carried.at(place, GRASP_Z_M)
            },
            0.08..0.12,
        );
        self.move_to(carried.at(place, HOVER_Z_M), 0.15..0.2);
    }

    /// Behind the object, low, a quick strike that sends it sliding toward `target`, then up.
    fn flick(&mut self, object: &ObjectState, target: Vec2) {
        let (xy, dir, distance) = heading(object, target);
        let (behind, reach_m) = self.lower_behind(object, dir, 0.03);
        let strike = xy - dir * (reach_m + 0.008);
        self.move_to(behind.at(strike, PUSH_Z_M), 0.06..0.08);
        let error_rad = self.rng.random_range(-0.05..=0.05f32);
        let speed = stopping_speed_m_s(object.kind, distance) * self.rng.random_range(0.9..=1.1);
        self.queue.push_back(Segment::Flick {
            dv_m_s: Vec2::from_angle(error_rad).rotate(dir) * speed,
        });
        let follow = strike + dir * (0.5 * distance).min(0.03);
        self.move_to(behind.at(follow, HOVER_Z_M), 0.18..0.22);
        self.queue.push_back(Segment::Settle { max_s: 2.5 });
    }

    /// A finger pressed on the object's top drags it one stroke toward `target`, then lifts off
    /// and pauses: several strokes reach a far target.
    fn slide(&mut self, object: &ObjectState, target: Vec2) {
        let (xy, dir, distance) = heading(object, target);
        let stroke_m = distance.min(self.rng.random_range(0.07..0.12));
        let over = HandPose {
            xy_m: xy,
            z_m: HOVER_Z_M,
            yaw_rad: dir.to_angle(),
            width_m: POINT_WIDTH_M,
        };
        self.reach(over);
        self.move_to(over.at(xy, ON_TOP_Z_M), 0.1..0.15);
        self.queue.push_back(Segment::Grasp);
        self.move_to(over.at(xy, PRESS_Z_M), 0.04..0.06);
        let last = stroke_m >= distance;
        let end = xy + dir * stroke_m + if last { self.jitter(0.005) } else { Vec2::ZERO };
        let stroke_s = (stroke_m / self.rng.random_range(0.30..0.45)).max(0.12);
        self.queue.push_back(Segment::Move {
            to: over.at(end, PRESS_Z_M),
            duration_s: stroke_s,
        });
        self.queue.push_back(Segment::Release);
        self.move_to(over.at(end, HOVER_Z_M), 0.1..0.14);
        let pause_s = self.rng.random_range(0.06..0.18);
        self.queue.push_back(Segment::Pause {
            duration_s: pause_s,
        });
    }

    /// Behind the object, low, one fast push that stops where the object should, then up.
    fn fast_push(&mut self, object: &ObjectState, target: Vec2) {
        let (_, dir, distance) = heading(object, target);
        let (behind, reach_m) = self.lower_behind(object, dir, 0.035);
        let end = target - dir * reach_m + self.jitter(0.004);
        let push_s = ((distance + 0.035) / self.rng.random_range(0.28..0.40)).max(0.25);
        self.queue.push_back(Segment::Move {
            to: behind.at(end, PUSH_Z_M),
            duration_s: push_s,
        });
        self.move_to(behind.at(end, HOVER_Z_M), 0.1..0.14);
    }

    /// Over to `standoff_m` behind the object's face that looks away from `dir`, fingers side by
    /// side across `dir`, and down to pushing height. Returns that pose and how far the fingers'
    /// centres are from the object's centre when they touch the face.
    fn lower_behind(
        &mut self,
        object: &ObjectState,
        dir: Vec2,
        standoff_m: f32,
    ) -> (HandPose, f32) {
        let reach_m = extent_m(object, dir) + FINGER_HALF_X_M;
        let xy = Vec2::from(object.xy_m()) - dir * (reach_m + standoff_m);
        let behind = HandPose {
            xy_m: xy,
            z_m: HOVER_Z_M,
            yaw_rad: dir.to_angle(),
            width_m: POINT_WIDTH_M,
        };
        self.reach(behind);
        self.move_to(behind.at(xy, PUSH_Z_M), 0.12..0.18);
        (behind, reach_m)
    }

    /// A move through the air at a person's reaching speed; a short one takes a minimum time.
    fn reach(&mut self, to: HandPose) {
        let from = match self.queue.back() {
            Some(Segment::Move { to, .. }) => *to,
            _ => self.hand,
        };
        let distance_m = from.xy_m.distance(to.xy_m).hypot(from.z_m - to.z_m);
        let speed = self.rng.random_range(0.45..0.75);
        self.queue.push_back(Segment::Move {
            to,
            duration_s: (distance_m / speed).max(0.18),
        });
    }

    /// A move taking a time drawn from `seconds`.
    fn move_to(&mut self, to: HandPose, seconds: std::ops::Range<f32>) {
        let duration_s = self.rng.random_range(seconds);
        self.queue.push_back(Segment::Move { to, duration_s });
    }

    /// A planar offset of up to `radius_m` in each axis: where a person puts things down.
    fn jitter(&mut self, radius_m: f32) -> Vec2 {
        Vec2::new(
            self.rng.random_range(-radius_m..=radius_m),
            self.rng.random_range(-radius_m..=radius_m),
        )
    }
}

/// The object's position, the unit direction to `target` and the distance to it.
fn heading(object: &ObjectState, target: Vec2) -> (Vec2, Vec2, f32) {
    let xy = Vec2::from(object.xy_m());
    let to = target - xy;
    (xy, to.normalize_or(Vec2::X), to.length())
}

/// How far the object's footprint reaches from its centre along the unit direction `dir`.
fn extent_m(object: &ObjectState, dir: Vec2) -> f32 {
    let local = Vec2::from_angle(-object.yaw_rad).rotate(dir);
    match object.kind.footprint() {
        Footprint::Rect { half_x_m, half_y_m } => {
            half_x_m * local.x.abs() + half_y_m * local.y.abs()
        }
        Footprint::Disc { radius_m } => radius_m,
    }
}

/// The object's waypoints from `start`: the goal, after a detour around an obstacle on the
/// robot's side of the table (first away from the obstacle's row, then past it).
fn route(task: Task, start: Vec2, goal: Vec2, world: &World) -> Vec<Vec2> {
    let obstacle = world.objects().get(1).filter(|_| task.has_obstacle());
    match obstacle {
        Some(o) => {
            let side = (goal.x - o.x_m).signum();
            vec![
                Vec2::new(start.x, DETOUR_Y_M),
                Vec2::new(o.x_m + side * DETOUR_BEYOND_M, DETOUR_Y_M),
                goal,
            ]
        }
        None => vec![goal],
    }
}

/// The minimum-jerk profile: position fraction at time fraction `t`, zero velocity and
/// acceleration at both ends, like a person's reaching movement.
fn min_jerk(t: f32) -> f32 {
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_starts_and_ends_at_rest() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert!((min_jerk(1.0) - 1.0).abs() < 1e-6);
        assert!((min_jerk(0.5) - 0.5).abs() < 1e-6);
        // Mean velocity over the first and last hundredth: 10 h^2, nearly at rest.
        let h = 1e-2;
        assert!(min_jerk(h) / h < 2e-3 && (1.0 - min_jerk(1.0 - h)) / h < 2e-3);
    }

    #[test]
    fn a_box_reaches_further_along_its_long_side() {
        let object = ObjectState {
            kind: crate::ObjectKind::BlackBox,
            x_m: 0.0,
            y_m: -0.5,
            yaw_rad: 0.0,
            base_z_m: 0.0,
            on_table: true,
        };
        assert!((extent_m(&object, Vec2::X) - 0.045).abs() < 1e-6);
        assert!((extent_m(&object, Vec2::Y) - 0.03).abs() < 1e-6);
    }
}
