//! The scripted pushing expert of the robot demos: from the world's ground truth and the TCP it
//! plans a chunk of base-frame delta actions that bring the tool behind the black box, lower it
//! and push it square to a face: across onto the goal's line, then along it to the goal.
//!
//! Like a teleoperator it is not perfect: its speed differs per episode, its hand wavers (a
//! smooth, autoregressive jitter on every step) and now and then it pauses for a moment. A
//! recovering expert ([`Expert::recovering`]) also gives up once, short of the goal, and comes back.

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use flowrt_runtime::msg::{ACTION_DIM, WorldState};
use flowrt_world::objects::{Footprint, ObjectKind};
use flowrt_world::table;
use flowrt_world::tool::FINGER_HALF_X_M;
use rt_config::{ActionFrame, Rotation};

/// The convention of the expert's actions: base-frame translations, extrinsic Euler XYZ rotations
/// (the embedded default's `robot.action_frame` and `robot.rotation`).
pub const CONVENTION: (ActionFrame, Rotation) = (ActionFrame::Base, Rotation::EulerXyz);

/// Fingertip height while pushing: below the box's top (3.5 cm), clear of the table.
const PUSH_Z_M: f64 = 0.012;
/// Height at which the tool travels to the box, above every object.
const TRAVEL_Z_M: f64 = 0.07;
/// How far behind the box's face the tool lowers itself.
const STANDOFF_M: f64 = 0.045;
/// Gripper opening while pushing: both fingers on the box's 6 cm face, a two-point pusher that
/// keeps the box from turning.
pub const PUSH_GRIPPER_M: f64 = 0.02;
/// The plan stops pushing when its model of the box is this close to the point it aims at
/// (success is within 3 cm of the goal). A teleoperator aims at the goal mark, not at the edge of
/// what counts: policies trained on demos whose plan stopped 1.2 cm short stopped 3.1-5.8 cm
/// short, their own error on top, and backed off as the demos do at the end.
const DONE_M: f64 = 0.004;
/// A push along the goal's line aims this far past the goal. The arm lags the plan, so the boxes
/// of a plan aimed at the goal ended 0.8-2.0 cm short of it, and the policies trained on those
/// demos failed 3.2-9 cm short (11 of 12 failures): aimed past, the demos' boxes end around it.
const AIM_PAST_M: f64 = 0.012;
/// Leaving the push line by more than this sends the tool back behind the box.
const LOST_LATERAL_M: f64 = 0.022;
/// The tool this far past the box's face has slipped by it. Generous: the box's pose comes from
/// the last camera frame, up to a few action steps older than the measured TCP, so a tool pushing
/// at speed seems to sink a centimetre or more into the face.
const PAST_FACE_M: f64 = 0.025;
/// Longest step of an action, clear of the servo's default `max_step_m` (3 cm).
const MAX_STEP_M: f64 = 0.025;
/// A box further than this across the table from its goal's line is first pushed across to it.
const ACROSS_M: f64 = 0.012;
/// A push across ends this close to the goal's line.
const ACROSS_DONE_M: f64 = 0.003;
/// Where a recovering expert gives up its first push along, m from the goal: where the policies
/// trained on straight demos stopped and backed off for good (3.2-9 cm in 11 of 12 failures).
const GIVE_UP_M: std::ops::Range<f64> = 0.035..0.08;
/// How long it then waits, backed off, before it pushes again: actions.
const HESITATE_STEPS: std::ops::Range<usize> = 8..25;

/// Which way the box is pushed. Both goals lie on a line along the table's x axis, and the box
/// must be pushed square to a face: pushed at an angle it slips sideways along the fingers, so a
/// push aimed straight at the goal arrived beside it, the line to the goal turned steeply at the
/// end, the tool fell off the face and the expert went round again (13 times in 48 rollouts of
/// the test below, against once).
/// Each holds its direction, +1 or -1, fixed for the push: re-aimed at the goal, a box pushed
/// past it would turn the push around.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Leg {
    /// Along y, onto the goal's line.
    Across(f64),
    /// Along x, to the goal.
    Along(f64),
}

impl Leg {
    fn direction(self) -> DVec2 {
        match self {
            Leg::Across(sign) => DVec2::new(0.0, sign),
            Leg::Along(sign) => DVec2::new(sign, 0.0),
        }
    }
}

/// What the expert is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Up to travel height and over to the point behind the box.
    Approach,
    /// Down to pushing height behind the box.
    Descend,
    /// Along the line from the box to its goal.
    Push,
    /// The box is at its goal: back off and hold.
    Done,
}

/// One episode's expert.
#[derive(Debug, Clone)]
pub struct Expert {
    goal: DVec2,
    phase: Phase,
    rng: ChaCha8Rng,
    /// Travel speed of this episode, m/s.
    speed_m_s: f64,
    /// The hand's current waver, m per step.
    jitter: DVec2,
    /// The way the current (or next) push goes; chosen while approaching.
    leg: Leg,
    /// Actions left of a pause.
    pause_left: usize,
    /// A recovering expert's first push along ends this far from the goal (once).
    give_up_m: Option<f64>,
    /// Actions left of waiting, backed off, after giving up.
    hesitate_left: usize,
    dt_s: f64,
    /// Actions of each plan that execute before the next (`cadence.h_e`).
    h_e: usize,
}

/// Where the box is and how it is turned.
#[derive(Debug, Clone, Copy)]
struct BoxPose {
    xy: DVec2,
    yaw: f64,
}

impl BoxPose {
    /// Distance from the box's centre to its face along `u`, plus a finger's half thickness: where
    /// the tool's centre is when it touches the box from behind.
    fn contact_m(&self, u: DVec2) -> f64 {
        let (hx, hy) = match ObjectKind::BlackBox.footprint() {
            Footprint::Rect { half_x_m, half_y_m } => (f64::from(half_x_m), f64::from(half_y_m)),
            Footprint::Disc { radius_m } => (f64::from(radius_m), f64::from(radius_m)),
        };
        let a = u.y.atan2(u.x) - self.yaw;
        (hx * a.cos()).abs() + (hy * a.sin()).abs() + f64::from(FINGER_HALF_X_M)
    }
}

impl Expert {
    /// The expert for a box task (1-4) whose goal is the left (red) or right (blue) point, seeded
    /// for its speed, jitter and pauses.
    pub fn new(goal_is_left: bool, seed: u64, dt_s: f64, h_e: usize) -> Self {
        let goal = if goal_is_left {
            table::RED_GOAL_XY_M
        } else {
            table::BLUE_GOAL_XY_M
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_e4be_27);
        let speed_m_s = rng.random_range(0.12..0.17);
        Self {
            goal: DVec2::new(f64::from(goal[0]), f64::from(goal[1])),
            phase: Phase::Approach,
            rng,
            speed_m_s,
            jitter: DVec2::ZERO,
            leg: Leg::Along(1.0),
            pause_left: 0,
            give_up_m: None,
            hesitate_left: 0,
            dt_s,
            h_e,
        }
    }

    /// The same expert, but its first push along the goal's line stops 3.5-8 cm short; it backs off
    /// as if done, waits a second or two, and pushes again: demos of the policies' one failure
    /// (backing off short of the goal, for good) and of the way out of it.
    pub fn recovering(mut self) -> Self {
        self.give_up_m = Some(self.rng.random_range(GIVE_UP_M));
        self.hesitate_left = self.rng.random_range(HESITATE_STEPS);
        self
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The next `len` actions from the TCP at `tcp_m` (base frame) and the world `world`; each
    /// moves the tool by its delta, orientation unchanged, gripper at [`PUSH_GRIPPER_M`]. Only the
    /// first few run before the next plan, so the box is predicted simply: it moves with the tool
    /// once touched.
    pub fn plan(
        &mut self,
        tcp_m: [f64; 3],
        world: &WorldState,
        len: usize,
    ) -> Vec<[f64; ACTION_DIM]> {
        let Some(black) = world.object(u32::from(ObjectKind::BlackBox.label())) else {
            return vec![hold(); len];
        };
        let mut b = BoxPose {
            xy: DVec2::new(black.x_m, black.y_m),
            yaw: black.yaw_rad,
        };
        let real_to_goal = (self.goal - b.xy).length();
        if black.on_table == 0 {
            self.phase = Phase::Done;
        } else if self.phase == Phase::Done && self.give_up_m.is_none() && self.hesitate_left > 0 {
            // Given up short on purpose: wait backed off before pushing again.
            self.hesitate_left = self.hesitate_left.saturating_sub(self.h_e);
        } else if self.phase == Phase::Done
            && real_to_goal > f64::from(table::SUCCESS_RADIUS_M) - 0.005
        {
            // The plan thought the box arrived; it stopped short of success: push again.
            self.phase = Phase::Approach;
        }
        // A pause now and then, decided once per plan: the first actions stand still.
        if self.pause_left == 0 && self.phase != Phase::Done && self.rng.random_bool(0.06) {
            self.pause_left = self.rng.random_range(3..9);
        }
        // The arm trails its plan by a few centimetres: a push planned from where the plan
        // thinks the tool is would start with the tool still above the box's top, and ride onto
        // it. The measured tool must be down first.
        if self.phase == Phase::Push && tcp_m[2] > PUSH_Z_M + 0.01 {
            self.phase = Phase::Descend;
        }
        let mut p = tcp_m;
        let mut actions = Vec::with_capacity(len);
        let mut sim = self.clone();
        for k in 0..len {
            if sim.pause_left > 0 {
                sim.pause_left -= 1;
                actions.push(hold());
            } else {
                let next = sim.step(p, &mut b);
                actions.push([
                    next[0] - p[0],
                    next[1] - p[1],
                    next[2] - p[2],
                    0.0,
                    0.0,
                    0.0,
                    PUSH_GRIPPER_M,
                ]);
                p = next;
            }
            // The next plan starts where the executed actions leave the expert.
            if k + 1 == self.h_e.min(len) {
                self.phase = sim.phase;
                self.pause_left = sim.pause_left;
                self.leg = sim.leg;
                self.give_up_m = sim.give_up_m;
            }
        }
        self.rng = sim.rng;
        self.jitter = sim.jitter;
        actions
    }

    /// One action period of the controller: the tool's next position; advances `b` when pushed.
    fn step(&mut self, p: [f64; 3], b: &mut BoxPose) -> [f64; 3] {
        let xy = DVec2::new(p[0], p[1]);
        let to_goal = self.goal - b.xy;
        if self.phase == Phase::Approach {
            self.leg = if to_goal.y.abs() > ACROSS_M {
                Leg::Across(to_goal.y.signum())
            } else {
                Leg::Along(to_goal.x.signum())
            };
        }
        let u = self.leg.direction();
        let across = matches!(self.leg, Leg::Across(_));
        // Pushed along x the box may pass beside the point it aims at: done once level with it.
        let to_aim = if across {
            to_goal
        } else {
            to_goal + u * AIM_PAST_M
        };
        let mut arrived = to_aim.length() < DONE_M || (!across && to_aim.dot(u) < 0.0);
        if let Some(give_up_m) = self
            .give_up_m
            .filter(|_| self.phase == Phase::Push && !across)
            && to_goal.length() < give_up_m
        {
            self.give_up_m = None;
            arrived = true;
        }
        let across_done = across && to_goal.dot(u) < ACROSS_DONE_M;
        let contact = b.contact_m(u);
        let behind = b.xy - u * (contact + STANDOFF_M);
        let rel = xy - b.xy;
        let (along, lateral) = (rel.dot(u), rel.dot(u.perp()));
        self.phase = match self.phase {
            _ if arrived => Phase::Done,
            // Still low behind the face it is to push (the arm trails its plan, and a plan that
            // thought the box had arrived ends the push early): push on without going round.
            Phase::Approach
                if p[2] < PUSH_Z_M + 0.006
                    && lateral.abs() < LOST_LATERAL_M * 0.5
                    && (-(contact + STANDOFF_M)..-contact + 0.005).contains(&along) =>
            {
                Phase::Push
            }
            Phase::Approach
                if (xy - behind).length() < 0.006 && (p[2] - TRAVEL_Z_M).abs() < 0.01 =>
            {
                Phase::Descend
            }
            Phase::Descend if p[2] < PUSH_Z_M + 0.004 => Phase::Push,
            Phase::Push
                if across_done
                    || lateral.abs() > LOST_LATERAL_M
                    || along > -contact + PAST_FACE_M =>
            {
                Phase::Approach
            }
            phase => phase,
        };
        let v = self.speed_m_s * self.dt_s;
        self.jitter = self.jitter * 0.7
            + DVec2::new(
                self.rng.random_range(-1.0..1.0),
                self.rng.random_range(-1.0..1.0),
            ) * 0.0012;
        let (target, z, step) = match self.phase {
            Phase::Approach => {
                // Rise first where the tool is low near the box, then travel.
                let high = p[2] > TRAVEL_Z_M - 0.015;
                (if high { behind } else { xy }, TRAVEL_Z_M, v)
            }
            Phase::Descend => (behind, PUSH_Z_M, v * 0.7),
            Phase::Push => {
                // Into the box's face behind its centre, towards the goal; slower near it.
                let remaining = if across {
                    to_goal.dot(u)
                } else {
                    to_aim.length() - DONE_M * 0.5
                };
                let s = (v * 0.8).min(remaining.max(0.002));
                (b.xy - u * (contact - s), PUSH_Z_M, s * 1.5)
            }
            // Back off behind the box and wait there.
            Phase::Done => (b.xy - u * (contact + STANDOFF_M), 0.05, v * 0.5),
        };
        let mut d = target - xy;
        if d.length() > step {
            d = d.normalize() * step;
        }
        if self.phase != Phase::Done {
            d += self.jitter;
        }
        // Lowered slowly onto the table, so the arm keeps up (see `plan`).
        let dz_max = if self.phase == Phase::Descend {
            0.6 * v
        } else {
            1.5 * v
        };
        let mut dz = (z - p[2]).clamp(-dz_max, dz_max);
        // The servo rejects a chunk with a step over `servo.max_step_m` (3 cm by default).
        let length = d.length().hypot(dz);
        if length > MAX_STEP_M {
            d *= MAX_STEP_M / length;
            dz *= MAX_STEP_M / length;
        }
        let next = [p[0] + d.x, p[1] + d.y, (p[2] + dz).max(0.006)];
        if self.phase == Phase::Push {
            // The box moves with the tool once touched.
            let ahead = (DVec2::new(next[0], next[1]) - b.xy).dot(u) + contact;
            if ahead > 0.0 {
                b.xy += u * ahead;
            }
        }
        next
    }
}

/// Standing still, gripper at the pushing width.
fn hold() -> [f64; ACTION_DIM] {
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, PUSH_GRIPPER_M]
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_camera::synthetic::world_state;
    use flowrt_world::{TcpPose, ViewSize, World, WorldConfig};

    /// Runs the expert against the world with a tool that follows its actions with a lag; returns
    /// whether the box reached its goal, after how many seconds, how often it was lost and how
    /// often the expert backed off short of success.
    fn rollout(task: u32, seed: u64, scenario: flowrt_world::Scenario, recover: bool) -> Rollout {
        let small = ViewSize {
            width_px: 32,
            height_px: 24,
        };
        let mut world = World::new(&WorldConfig {
            task,
            scenario,
            seed,
            agent: small,
            hand: small,
        })
        .unwrap();
        // Where flowrt-ursim's default start pose holds the TCP.
        let mut tcp = [0.133, -0.492, 0.388];
        world
            .step(&TcpPose::pointing_down(tcp), PUSH_GRIPPER_M, 0.02)
            .unwrap();
        let mut expert = Expert::new(task == 1, seed, 0.1, 4);
        if recover {
            expert = expert.recovering();
        }
        let mut short = 0;
        // A push that carried the box along the table and ended short of the goal lost it (a push
        // across onto the goal's line barely moves the box in x and ends there by plan).
        let (mut t, mut lost, mut push_from_x) = (0.0, 0, None);
        let start_x = world.objects()[0].x_m;
        let lowered = |e: &Expert| matches!(e.phase(), Phase::Descend | Phase::Push);
        while t < 25.0 {
            let state = world_state(&world, 0, (0, 0));
            if state.succeeded() && expert.phase() == Phase::Done {
                break;
            }
            let box_x = state.objects()[0].x_m;
            match (lowered(&expert), push_from_x) {
                (true, None) => push_from_x = Some(box_x),
                (false, Some(from_x)) => {
                    lost += usize::from(!state.succeeded() && (box_x - from_x).abs() > 0.03);
                    push_from_x = None;
                }
                _ => {}
            }
            // The chunk is anchored at the measured pose; the arm follows its waypoints with a
            // lag, as the servo's jerk-limited tracking does.
            let mut waypoint = tcp;
            let was_done = expert.phase() == Phase::Done;
            let plan = expert.plan(tcp, &state, 16);
            short += usize::from(!was_done && expert.phase() == Phase::Done && !state.succeeded());
            for a in &plan[..4] {
                waypoint = [0, 1, 2].map(|j| waypoint[j] + a[j]);
                let from = tcp;
                let to = [0, 1, 2].map(|j| from[j] + (waypoint[j] - from[j]) * 0.6);
                for i in 1..=5 {
                    let u = f64::from(i) / 5.0;
                    let p = [0, 1, 2].map(|j| from[j] + (to[j] - from[j]) * u);
                    world.step(&TcpPose::pointing_down(p), a[6], 0.02).unwrap();
                }
                tcp = to;
                t += 0.1;
            }
        }
        Rollout {
            success: world.success(),
            t_s: t,
            lost,
            short,
            final_m: world.distance_to_goal_m(),
            past_m: {
                let goal_x = expert.goal.x as f32;
                (world.objects()[0].x_m - goal_x) * (goal_x - start_x).signum()
            },
        }
    }

    /// How a rollout ended, and how often the expert lost the box while pushing it along.
    #[derive(Debug)]
    struct Rollout {
        success: bool,
        t_s: f64,
        lost: usize,
        /// Times the expert backed off with the box outside the success radius.
        short: usize,
        /// The box's distance to its goal at the end, m.
        final_m: f32,
        /// How far past the goal it ended along the table's x, m (negative: short of it).
        past_m: f32,
    }

    #[test]
    fn the_expert_pushes_the_box_to_its_goal_in_tasks_1_and_3() {
        for scenario in [flowrt_world::Scenario::Seen, flowrt_world::Scenario::Unseen] {
            for task in [1, 3] {
                let runs: Vec<Rollout> =
                    (0..12).map(|s| rollout(task, s, scenario, false)).collect();
                let ok = runs.iter().filter(|r| r.success).count();
                let mean_s = runs.iter().map(|r| r.t_s).sum::<f64>() / runs.len() as f64;
                let lost: usize = runs.iter().map(|r| r.lost).sum();
                let worst_cm = runs.iter().map(|r| r.final_m).fold(0.0, f32::max) * 100.0;
                eprintln!(
                    "task {task} {scenario:?}: {ok}/12 in {mean_s:.1} s on average, lost the box \
                     {lost} times, ended at most {worst_cm:.1} cm from the goal {runs:?}"
                );
                assert!(ok >= 11, "task {task} {scenario:?}: {runs:?}");
                // Aimed past the goal, the boxes end past it, well inside the 3 cm of success: a
                // policy's error comes on top of wherever the demos leave the box, and the
                // policies stopped short. Aimed at the goal this median was -0.1-+0.1 cm here,
                // and the real servo's lag left boxes 0.8-2.0 cm short; aimed 1.2 cm past,
                // +0.9-1.1 cm here, and 6 real demos ended 0.1-1.3 cm past.
                let mut past: Vec<f32> = runs.iter().map(|r| r.past_m).collect();
                past.sort_by(f32::total_cmp);
                assert!(
                    (0.005..0.02).contains(&past[6]),
                    "task {task} {scenario:?}: median {} m past the goal {runs:?}",
                    past[6]
                );
                // Pushed straight at the goal, re-aimed every step, the box was lost 2-4 times here.
                assert!(
                    lost <= 1,
                    "task {task} {scenario:?}: lost the box {lost} times"
                );
            }
        }
    }

    #[test]
    fn a_recovering_expert_backs_off_short_once_then_pushes_the_box_home() {
        for task in [1, 3] {
            let seen = flowrt_world::Scenario::Seen;
            let runs: Vec<Rollout> = (0..12).map(|s| rollout(task, s, seen, true)).collect();
            let ok = runs.iter().filter(|r| r.success).count();
            let gave_up = runs.iter().filter(|r| r.short >= 1).count();
            eprintln!("task {task}: {ok}/12, {gave_up}/12 backed off short {runs:?}");
            assert!(ok >= 11, "task {task}: {runs:?}");
            // Boxes that start within 8 cm of the goal may be given up on only once they are near
            // enough to count as home; the rest back off short once.
            assert!(gave_up >= 8, "task {task}: {runs:?}");
            assert!(runs.iter().all(|r| r.short <= 2), "task {task}: {runs:?}");
            let straight = (0..12)
                .map(|s| rollout(task, s, seen, false).short)
                .sum::<usize>();
            assert!(
                straight <= 2,
                "task {task}: straight expert backed off short {straight} times"
            );
        }
    }
}
