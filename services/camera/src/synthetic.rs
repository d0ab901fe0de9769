//! The synthetic backend: the tabletop world of `[world]`, stepped with the robot's TCP and
//! rendered straight into the loaned samples.

use flowrt_runtime::msg::{CameraId, MAX_WORLD_OBJECTS, RobotState, WorldObject, WorldState};
use flowrt_world::{Scenario, TcpPose, ViewSize, World, WorldConfig};

use super::drive::{Drive, RobotDrive};
use super::error::CameraError;

/// The world both synthetic views look at, and what drives it.
pub struct SyntheticWorld {
    world: World,
    drive: RobotDrive,
    first_dt_s: f64,
    /// States refused since start (logged once, counted in the summary).
    pub refused_states: u64,
}

fn view(camera: &rt_config::Camera) -> ViewSize {
    ViewSize {
        width_px: camera.width,
        height_px: camera.height,
    }
}

impl SyntheticWorld {
    /// The start of the episode of `[world]`, the tool at `[world] home_tcp_m`.
    pub fn new(cfg: &rt_config::Config) -> Result<Self, CameraError> {
        let w = &cfg.world;
        let mut world = World::new(&WorldConfig {
            task: w.task,
            scenario: match w.scenario {
                rt_config::Scenario::Seen => Scenario::Seen,
                rt_config::Scenario::Unseen => Scenario::Unseen,
            },
            seed: w.seed,
            agent: view(&cfg.cameras.agent),
            hand: view(&cfg.cameras.hand),
        })?;
        let first_dt_s = 1.0 / f64::from(cfg.cameras.agent.fps);
        let [x, y, z] = w.home_tcp_m;
        let [rx, ry, rz] = w.home_rotation_vector_rad;
        let home = TcpPose::from_ur([x, y, z, rx, ry, rz]);
        // The first step places the tool without sweeping it through the objects.
        world.step(&home, 0.0, first_dt_s)?;
        Ok(Self {
            world,
            drive: RobotDrive::default(),
            first_dt_s,
            refused_states: 0,
        })
    }

    /// Steps the world with the newest robot state, if it is a new one (see [`super::drive`]).
    pub fn follow(&mut self, newest: Option<&RobotState>) {
        let refused = match self.drive.next(newest, self.first_dt_s) {
            Drive::Hold => false,
            Drive::Refused => true,
            Drive::Step(s) => self.world.step(&s.tcp, s.gripper_width_m, s.dt_s).is_err(),
        };
        if refused {
            if self.refused_states == 0 {
                tracing::warn!(
                    state = ?newest,
                    "robot/state cannot drive the synthetic world (another contract version or a non-finite pose); the tool holds its last pose"
                );
            }
            self.refused_states += 1;
        }
    }

    /// Renders `camera`'s view into `rgb` (RGB8, the camera's width x height).
    pub fn render(&mut self, camera: CameraId, rgb: &mut [u8]) -> Result<(), CameraError> {
        match camera {
            CameraId::Agent => self.world.render_agent_view(rgb)?,
            CameraId::Hand => self.world.render_hand_view(rgb)?,
        }
        Ok(())
    }

    /// The world's ground truth now, for `sim/world`; `capture_ns` is the agent frame rendered
    /// from it.
    pub fn state(&self, capture_ns: u64) -> WorldState {
        world_state(
            &self.world,
            capture_ns,
            self.drive.last().unwrap_or_default(),
        )
    }

    /// Renders the agent view's object labels into `labels` (one byte per pixel).
    pub fn render_labels(&mut self, labels: &mut [u8]) -> Result<(), CameraError> {
        Ok(self.world.render_agent_labels(labels)?)
    }
}

/// `world`'s ground truth as `sim/world` carries it; `robot` is the (seq, host_ns) of the robot
/// state that last stepped it.
pub fn world_state(world: &World, capture_ns: u64, robot: (u64, u64)) -> WorldState {
    let mut state = WorldState {
        task: u32::from(world.task().number()),
        success: u32::from(world.success()),
        distance_to_goal_m: f64::from(world.distance_to_goal_m()),
        capture_ns,
        robot_seq: robot.0,
        robot_host_ns: robot.1,
        ..WorldState::default()
    };
    for (slot, o) in state
        .objects
        .iter_mut()
        .zip(world.objects().iter().take(MAX_WORLD_OBJECTS))
    {
        *slot = WorldObject {
            label: u32::from(o.kind.label()),
            on_table: u32::from(o.on_table),
            x_m: f64::from(o.x_m),
            y_m: f64::from(o.y_m),
            yaw_rad: f64::from(o.yaw_rad),
            base_z_m: f64::from(o.base_z_m),
        };
        state.len += 1;
    }
    state
}
