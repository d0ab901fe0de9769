//! The synthetic tabletop world of the paper's five tasks: planar physics driven by the robot's
//! TCP, two rendered camera views, ground-truth object masks and a success check. No IPC here:
//! the camera service steps it and renders straight into its loaned samples.
//!
//! ```
//! use flowrt_world::{TcpPose, World, WorldConfig};
//!
//! let mut world = World::new(&WorldConfig { task: 3, ..WorldConfig::default() })?;
//! // Each camera period: step with the robot's TCP, then render into the loaned slices.
//! world.step(&TcpPose::pointing_down([0.0, -0.45, 0.10]), 0.0, 1.0 / 30.0)?;
//! let mut agent = vec![0u8; world.agent_rgb_len()];
//! let mut hand = vec![0u8; world.hand_rgb_len()];
//! let mut labels = vec![0u8; world.labels_len()];
//! world.render_agent_view(&mut agent)?;
//! world.render_hand_view(&mut hand)?;
//! world.render_agent_labels(&mut labels)?;
//! assert!(!world.success());
//! # Ok::<(), flowrt_world::WorldError>(())
//! ```

pub mod behavior;
pub mod config;
pub mod error;
pub mod human;
pub mod layout;
pub mod objects;
pub mod physics;
pub mod render;
pub mod table;
pub mod tool;
pub mod world;

pub use behavior::Behavior;
pub use config::{Scenario, Task, ViewSize, WorldConfig};
pub use error::WorldError;
pub use objects::{ObjectKind, ObjectState};
pub use tool::{TcpPose, ToolKind};
pub use world::World;
