//! Starts the real `flowrt-camera` on a temp config with a bus namespace of its own, and collects
//! frames from its topics in the test's process.

use std::collections::HashMap;

use flowrt_runtime::bus::{Bus, Publisher, SliceSubscriber};
use flowrt_runtime::msg::{FrameHeader, RobotState, topic};

use crate::service::Service;
use crate::unique_namespace;

pub use crate::service::WAIT;

/// A running flowrt-camera; killed on drop.
pub struct Camera {
    service: Service,
    /// The bus namespace it publishes in.
    pub namespace: String,
    /// Holds the config and the log.
    pub dir: tempfile::TempDir,
}

/// One received frame: its header and a copy of its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub header: FrameHeader,
    pub bytes: Vec<u8>,
}

/// The three topics of the camera, subscribed in the test's process.
pub struct Views {
    pub agent: SliceSubscriber<FrameHeader>,
    pub hand: SliceSubscriber<FrameHeader>,
    pub masks: SliceSubscriber<FrameHeader>,
    _bus: Bus,
}

impl Views {
    /// Subscribes to `frames/agent`, `frames/hand` and `world/masks` of `namespace` (before the
    /// camera starts, so no frame is published before the test listens).
    pub fn subscribe(namespace: &str) -> Views {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("camera_test")
            .create()
            .expect("the test's bus node");
        let sub = |t| {
            bus.slice_subscriber::<FrameHeader>(t)
                .create()
                .expect("a frame subscriber")
        };
        Views {
            agent: sub(topic::FRAMES_AGENT),
            hand: sub(topic::FRAMES_HAND),
            masks: sub(topic::WORLD_MASKS),
            _bus: bus,
        }
    }
}

/// The test playing the servo: `robot/state` of a namespace, which drives the synthetic world.
pub struct Robot {
    publisher: Publisher<RobotState>,
    _bus: Bus,
}

impl Robot {
    /// A `robot/state` publisher on `namespace`.
    pub fn new(namespace: &str) -> Robot {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("camera_test_servo")
            .create()
            .expect("the test's bus node");
        let publisher = bus
            .publisher::<RobotState>(topic::ROBOT_STATE)
            .create()
            .expect("a robot/state publisher");
        Robot {
            publisher,
            _bus: bus,
        }
    }

    /// Publishes state `seq` at `host_ns` with the TCP at `tcp_pose` (gripper closed).
    pub fn send(&self, seq: u64, host_ns: u64, tcp_pose: [f64; 6]) {
        self.publisher
            .send(RobotState {
                seq,
                host_ns,
                tcp_pose,
                ..RobotState::default()
            })
            .expect("publishing robot/state");
    }
}

/// Every frame waiting on `sub`, copied out.
pub fn drain(sub: &SliceSubscriber<FrameHeader>) -> Vec<Frame> {
    let mut frames = Vec::new();
    while let Some(s) = sub.receive().expect("receiving a frame") {
        frames.push(Frame {
            header: *s.header(),
            bytes: s.payload().to_vec(),
        });
    }
    frames
}

impl Camera {
    /// A fresh namespace and its subscribers, then flowrt-camera on `[bus] namespace` plus
    /// `config` (TOML), once it printed `flowrt-camera ready`.
    pub fn start(test: &str, config: &str) -> (Camera, Views) {
        let namespace = unique_namespace(test);
        let views = Views::subscribe(&namespace);
        (Camera::start_in(&namespace, config), views)
    }

    /// flowrt-camera on `namespace`, without subscribing.
    pub fn start_in(namespace: &str, config: &str) -> Camera {
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("flowrt.toml");
        std::fs::write(
            &path,
            format!("[bus]\nnamespace = \"{namespace}\"\n{config}"),
        )
        .expect("writing the config");
        Camera {
            service: Service::start("flowrt-camera", &path),
            namespace: namespace.to_owned(),
            dir,
        }
    }

    /// What the camera logged so far.
    pub fn log(&self) -> String {
        self.service.log()
    }

    /// SIGTERM; checks it exits 0 and returns the counters of its summary line.
    pub fn stop(self) -> HashMap<String, f64> {
        self.service.stop()
    }
}
