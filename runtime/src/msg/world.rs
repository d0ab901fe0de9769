//! Ground truth of the synthetic world, published by the camera that steps it: what a scripted
//! expert and an evaluation read instead of guessing from pixels.

use iceoryx2::prelude::ZeroCopySend;

use super::CONTRACT_VERSION;

/// Most objects one task has (tasks 2 and 4: two boxes; task 5: towel and pea).
pub const MAX_WORLD_OBJECTS: usize = 4;

/// One object of the world, in the robot's base frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("flowrt::WorldObject")]
#[repr(C)]
pub struct WorldObject {
    /// Its value in the label image (`world/masks`): 1 black box, 2 red box, 3 towel, 4 pea.
    pub label: u32,
    /// 1 while on the table, 0 once pushed over an edge.
    pub on_table: u32,
    /// Centre of its footprint, m.
    pub x_m: f64,
    pub y_m: f64,
    /// Rotation about the table normal, rad.
    pub yaw_rad: f64,
    /// Height of its underside above the table, m.
    pub base_z_m: f64,
}
const _: () = assert!(size_of::<WorldObject>() == 40 && align_of::<WorldObject>() == 8);

/// Published on `sim/world` once per camera tick, after the world stepped and the agent view
/// was rendered from it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::WorldState")]
#[repr(C)]
pub struct WorldState {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// The paper's task number, 1..=5.
    pub task: u32,
    /// Valid entries of `objects` (the first is the one the task moves).
    pub len: u32,
    /// 1 once the task's success condition holds (`World::success`).
    pub success: u32,
    /// The box's centre to its goal (infinite once fallen), or the pea to the table edge, m.
    pub distance_to_goal_m: f64,
    /// Capture time of the agent frame rendered from this state (0 when none was rendered).
    pub capture_ns: u64,
    /// `seq` and `host_ns` of the robot state that last stepped the world (0: none yet).
    pub robot_seq: u64,
    pub robot_host_ns: u64,
    /// The objects; entries past `len` are zero.
    pub objects: [WorldObject; MAX_WORLD_OBJECTS],
}
const _: () = assert!(size_of::<WorldState>() == 48 + 40 * MAX_WORLD_OBJECTS);
const _: () = assert!(align_of::<WorldState>() == 8);

impl Default for WorldState {
    fn default() -> Self {
        Self {
            contract: CONTRACT_VERSION,
            task: 0,
            len: 0,
            success: 0,
            distance_to_goal_m: f64::INFINITY,
            capture_ns: 0,
            robot_seq: 0,
            robot_host_ns: 0,
            objects: [WorldObject::default(); MAX_WORLD_OBJECTS],
        }
    }
}

impl WorldState {
    /// The valid objects; a `len` beyond [`MAX_WORLD_OBJECTS`] (a corrupt message) is clamped.
    pub fn objects(&self) -> &[WorldObject] {
        &self.objects[..(self.len as usize).min(MAX_WORLD_OBJECTS)]
    }

    /// The object with `label`, if the task has it.
    pub fn object(&self, label: u32) -> Option<&WorldObject> {
        self.objects().iter().find(|o| o.label == label)
    }

    /// Whether the task is done.
    pub fn succeeded(&self) -> bool {
        self.success != 0
    }
}
