//! The world the camera service drives: step it with the robot's TCP, render its views, check success.

use crate::WorldError;
use crate::config::{Task, ViewSize, WorldConfig};
use crate::layout::initial_objects;
use crate::objects::{ObjectKind, ObjectState};
use crate::physics::Physics;
use crate::render::Renderer;
use crate::render::camera::Camera;
use crate::table;
use crate::tool::{PARKED_TCP, TcpPose, ToolKind, ToolPose};

/// The fastest flick a hand gives a small box here; faster would cross the table in a frame.
pub const MAX_FLICK_M_S: f32 = 3.0;

/// How far above an object's top the fingertips may be and still take hold of it.
pub const GRASP_REACH_M: f32 = 0.01;

/// One episode of one task: objects, tool, cameras and each view's renderer scratch.
pub struct World {
    task: Task,
    physics: Physics,
    tool: ToolPose,
    tool_kind: ToolKind,
    agent_camera: Camera,
    agent: ViewSize,
    hand: ViewSize,
    agent_renderer: Renderer,
    hand_renderer: Renderer,
}

impl World {
    /// Builds the start of an episode; errors name a bad task number or image size.
    pub fn new(config: &WorldConfig) -> Result<Self, WorldError> {
        let task = config.validate()?;
        let tool = ToolPose::new(&PARKED_TCP, 0.0)?;
        Ok(World {
            task,
            physics: Physics::new(initial_objects(task, config.scenario, config.seed)),
            tool,
            tool_kind: ToolKind::Gripper,
            agent_camera: Camera::agent(config.agent.width_px, config.agent.height_px),
            agent: config.agent,
            hand: config.hand,
            agent_renderer: Renderer::new(config.agent.width_px, config.agent.height_px),
            hand_renderer: Renderer::new(config.hand.width_px, config.hand.height_px),
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// Advances the world by `dt_s`, the tool moving from its last pose to `tcp` with the gripper
    /// opening to `gripper_width_m`. The first step places the tool without sweeping it.
    pub fn step(
        &mut self,
        tcp: &TcpPose,
        gripper_width_m: f64,
        dt_s: f64,
    ) -> Result<(), WorldError> {
        if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= 1.0) {
            return Err(WorldError::StepPeriod { dt_s });
        }
        self.tool = ToolPose {
            kind: self.tool_kind,
            ..ToolPose::new(tcp, gripper_width_m)?
        };
        self.physics.step(&self.tool, dt_s as f32);
        Ok(())
    }

    /// Draws `kind` at the tool pose from now on (the robot's gripper until told otherwise).
    pub fn set_tool_kind(&mut self, kind: ToolKind) {
        self.tool_kind = kind;
        self.tool.kind = kind;
    }

    /// The tool pose of the last step.
    pub fn tool(&self) -> &ToolPose {
        &self.tool
    }

    /// Attaches the object at `index` (into [`World::objects`]) to the tool: it follows the tool
    /// rigidly, rises as the tool rises above the height it was taken at, and touches nothing
    /// until [`World::release`]. The fingertips must be over the object, at most
    /// [`GRASP_REACH_M`] above its top (a fingertip pressing on top holds it too).
    pub fn grasp(&mut self, index: usize) -> Result<(), WorldError> {
        let object = *self.object(index)?;
        let tip = [self.tool.position_m.x, self.tool.position_m.y];
        let top_m = object.base_z_m + object.kind.height_m();
        if !object.covers(tip) || self.tool.tip_z_m() > top_m + GRASP_REACH_M {
            return Err(WorldError::OutOfReach {
                index,
                kind: object.kind,
                tip_m: self.tool.position_m.to_array(),
                object_xy_m: object.xy_m(),
                top_m,
            });
        }
        self.physics.grasp(index);
        Ok(())
    }

    /// Lets go of the held object, which drops onto the table with the tool's velocity.
    pub fn release(&mut self) {
        self.physics.release();
    }

    /// The index of the object the tool holds.
    pub fn held(&self) -> Option<usize> {
        self.physics.held()
    }

    /// Flicks the object at `index`: adds `dv_m_s` (base-frame x, y) to its velocity at once,
    /// after which it slides until the table's friction stops it.
    pub fn flick(&mut self, index: usize, dv_m_s: [f32; 2]) -> Result<(), WorldError> {
        self.object(index)?;
        let speed = dv_m_s[0].hypot(dv_m_s[1]);
        if !(speed.is_finite() && speed <= MAX_FLICK_M_S) {
            return Err(WorldError::Flick {
                dv_m_s,
                max_m_s: MAX_FLICK_M_S,
            });
        }
        self.physics.flick(index, dv_m_s);
        Ok(())
    }

    /// The task's objects; the first is the one the task moves (black box, or towel in task 5).
    pub fn objects(&self) -> &[ObjectState] {
        self.physics.objects()
    }

    /// The black box is within [`table::SUCCESS_RADIUS_M`] of its goal (tasks 1-4), or the pea has
    /// left the table (task 5).
    pub fn success(&self) -> bool {
        match self.task {
            Task::WipePea => self.find(ObjectKind::Pea).is_some_and(|pea| !pea.on_table),
            _ => self.distance_to_goal_m() <= table::SUCCESS_RADIUS_M,
        }
    }

    /// How far the task is from done: the box's centre to its goal point (infinite once the box
    /// has fallen off), or the pea's distance to the nearest table edge (0 once off).
    pub fn distance_to_goal_m(&self) -> f32 {
        match self.task.goal_is_left() {
            Some(left) => {
                let goal = if left {
                    table::RED_GOAL_XY_M
                } else {
                    table::BLUE_GOAL_XY_M
                };
                match self.find(ObjectKind::BlackBox) {
                    Some(b) if b.on_table => (b.x_m - goal[0]).hypot(b.y_m - goal[1]),
                    _ => f32::INFINITY,
                }
            }
            None => self.find(ObjectKind::Pea).map_or(0.0, |pea| {
                if pea.on_table {
                    table::distance_to_edge_m(pea.xy_m())
                } else {
                    0.0
                }
            }),
        }
    }

    /// How deep the footprints of objects `a` and `b` (indices into [`World::objects`]) overlap.
    pub fn overlap_m(&self, a: usize, b: usize) -> f32 {
        self.physics.penetration_m(a, b)
    }

    /// Bytes the agent view needs: width * height * 3 (RGB8).
    pub fn agent_rgb_len(&self) -> usize {
        self.agent.pixels() * 3
    }

    /// Bytes the hand view needs: width * height * 3 (RGB8).
    pub fn hand_rgb_len(&self) -> usize {
        self.hand.pixels() * 3
    }

    /// Bytes the label image needs: one per agent-view pixel.
    pub fn labels_len(&self) -> usize {
        self.agent.pixels()
    }

    pub fn agent_size(&self) -> ViewSize {
        self.agent
    }

    pub fn hand_size(&self) -> ViewSize {
        self.hand
    }

    /// The fixed agent-view camera, to project base-frame points into its image.
    pub fn agent_camera(&self) -> &Camera {
        &self.agent_camera
    }

    /// The wrist camera where the tool is now.
    pub fn hand_camera(&self) -> Camera {
        Camera::hand(&self.tool, self.hand.width_px, self.hand.height_px)
    }

    /// Renders the agent view into `rgb` (RGB8, row-major, [`World::agent_rgb_len`] bytes),
    /// e.g. a loaned sample.
    pub fn render_agent_view(&mut self, rgb: &mut [u8]) -> Result<(), WorldError> {
        let objects = self.physics.objects();
        self.agent_renderer
            .rgb(&self.agent_camera, objects, &self.tool, rgb)
    }

    /// Renders the hand view into `rgb` (RGB8, row-major, [`World::hand_rgb_len`] bytes).
    pub fn render_hand_view(&mut self, rgb: &mut [u8]) -> Result<(), WorldError> {
        let camera = self.hand_camera();
        self.hand_renderer
            .rgb(&camera, self.physics.objects(), &self.tool, rgb)
    }

    /// Renders the agent view's ground-truth labels into `labels` ([`World::labels_len`] bytes):
    /// [`ObjectKind::label`] where a task object is visible, 0 elsewhere (the gripper occludes).
    pub fn render_agent_labels(&mut self, labels: &mut [u8]) -> Result<(), WorldError> {
        let objects = self.physics.objects();
        self.agent_renderer
            .labels(&self.agent_camera, objects, &self.tool, labels)
    }

    /// The object at `index`, if it is still on the table.
    fn object(&self, index: usize) -> Result<&ObjectState, WorldError> {
        match self.objects().get(index) {
            Some(object) if object.on_table => Ok(object),
            _ => Err(WorldError::NoSuchObject {
                index,
                on_table: self
                    .objects()
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| o.on_table)
                    .map(|(i, _)| i)
                    .collect(),
            }),
        }
    }

    fn find(&self, kind: ObjectKind) -> Option<&ObjectState> {
        self.objects().iter().find(|o| o.kind == kind)
    }
}
