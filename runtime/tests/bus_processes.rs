//! The bus between real processes: frames cross with their headers, and the shared memory of a
//! process killed with SIGKILL is reclaimed by the next process that creates a bus.
//!
//! The test binary re-executes itself as the child process (the `child_publisher` test, which does
//! nothing unless FLOWRT_BUS_CHILD names a namespace).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{CameraId, FrameHeader, PixelFormat, topic};

const W: u32 = 32;
const H: u32 = 24;

fn spawn_child(namespace: &str) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_publisher",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("FLOWRT_BUS_CHILD", namespace)
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn the child publisher")
}

#[test]
fn child_publisher() {
    let Ok(namespace) = std::env::var("FLOWRT_BUS_CHILD") else {
        return;
    };
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("child")
        .create()
        .unwrap();
    let len = (W * H * 3) as usize;
    let publisher = bus
        .slice_publisher::<FrameHeader>(topic::FRAMES_HAND)
        .max_len(len)
        .create()
        .unwrap();
    // Publish until killed.
    for n in 0u64.. {
        let mut loan = publisher.loan(len).unwrap();
        loan.payload_mut().fill((n % 256) as u8);
        *loan.header_mut() = FrameHeader {
            camera: CameraId::Hand.code(),
            format: PixelFormat::Rgb8.code(),
            width: W,
            height: H,
            stride_bytes: W * 3,
            capture_ns: flowrt_runtime::time::now_ns(),
            ..Default::default()
        };
        loan.send().unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn frames_cross_processes_and_a_killed_publisher_is_reclaimed() {
    let namespace = format!("t{}_procs", std::process::id());
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("parent")
        .create()
        .unwrap();
    let subscriber = bus
        .slice_subscriber::<FrameHeader>(topic::FRAMES_HAND)
        .create()
        .unwrap();
    let mut child = spawn_child(&namespace);

    let deadline = Instant::now() + Duration::from_secs(20);
    let mut received = 0;
    while received < 20 {
        assert!(
            Instant::now() < deadline,
            "no frames from the child process"
        );
        subscriber.wait(Duration::from_millis(100)).unwrap();
        while let Some(frame) = subscriber.receive().unwrap() {
            let h = frame.header();
            assert_eq!((h.width, h.height, h.camera), (W, H, CameraId::Hand.code()));
            assert_eq!(frame.payload().len(), h.payload_len());
            let first = frame.payload()[0];
            assert!(
                frame.payload().iter().all(|&b| b == first),
                "a frame is written whole"
            );
            assert_eq!(
                u64::from(first),
                (h.seq - 1) % 256,
                "header and pixels belong together"
            );
            received += 1;
        }
    }

    child.kill().unwrap(); // SIGKILL: no destructor runs in the child.
    child.wait().unwrap();

    // The next bus created on this host reclaims the dead node's resources.
    let after = Bus::builder()
        .namespace(&namespace)
        .name("after")
        .create()
        .unwrap();
    assert!(
        after.reclaimed_dead_nodes() >= 1,
        "the killed child's node was not reclaimed"
    );
    // Its publisher slot is free again: a new publisher (and a restarted child) can attach.
    let _publisher = after
        .slice_publisher::<FrameHeader>(topic::FRAMES_HAND)
        .max_len((W * H * 3) as usize)
        .create()
        .unwrap();
    let mut restarted = spawn_child(&namespace);
    let deadline = Instant::now() + Duration::from_secs(20);
    let fresh = loop {
        assert!(
            Instant::now() < deadline,
            "no frames from the restarted child"
        );
        subscriber.wait(Duration::from_millis(100)).unwrap();
        if let Some(frame) = subscriber.receive().unwrap() {
            if frame.header().seq < 5 {
                break frame.header().seq;
            }
        }
    };
    assert!(fresh >= 1);
    restarted.kill().unwrap();
    restarted.wait().unwrap();
}
