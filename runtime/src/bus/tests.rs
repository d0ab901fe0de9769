use std::time::{Duration, Instant};

use super::*;
use crate::msg::{ActionChunk, FrameHeader, ServoEvent, topic};

/// A namespace no other test (or process) uses.
fn bus(test: &str) -> Bus {
    let ns = format!("t{}_{test}", std::process::id());
    Bus::builder()
        .namespace(&ns)
        .name(test)
        .create()
        .expect("bus")
}

#[test]
fn fixed_messages_round_trip_with_stamps() {
    let bus = bus("roundtrip");
    let publisher = bus
        .publisher::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let subscriber = bus
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    assert!(subscriber.receive().unwrap().is_none());
    for id in 1..=3 {
        publisher
            .send(ActionChunk {
                chunk_id: id,
                ..Default::default()
            })
            .unwrap();
    }
    for id in 1..=3 {
        let got = subscriber.receive().unwrap().expect("sample");
        assert_eq!(got.chunk_id, id);
        assert_eq!(got.stamp().seq, id);
        assert!(got.stamp().publish_ns > 0);
    }
    assert_eq!(subscriber.lost(), 0);
    assert_eq!(publisher.sent(), 3);
}

#[test]
fn a_slow_subscriber_loses_its_oldest_samples_and_counts_them() {
    let bus = bus("overflow");
    let publisher = bus
        .publisher::<ServoEvent>(topic::SERVO_EVENTS)
        .create()
        .unwrap();
    let subscriber = bus
        .subscriber::<ServoEvent>(topic::SERVO_EVENTS)
        .buffer(4)
        .create()
        .unwrap();
    let event = |seq| ServoEvent {
        seq,
        ..ServoEvent::new(
            crate::msg::EventKind::Late,
            crate::msg::Reason::None,
            0,
            0,
            0.0,
        )
    };
    publisher.send(event(1)).unwrap();
    assert_eq!(subscriber.receive().unwrap().unwrap().seq, 1);
    // The publisher never blocks, however far behind the subscriber is.
    for seq in 2..=11 {
        publisher.send(event(seq)).unwrap();
    }
    let got: Vec<u64> =
        std::iter::from_fn(|| subscriber.receive().unwrap().map(|s| s.seq)).collect();
    assert_eq!(got, vec![8, 9, 10, 11], "the newest four survive");
    assert_eq!(subscriber.lost(), 6);
}

#[test]
fn latest_drains_to_the_newest_without_counting_loss() {
    let bus = bus("latest");
    let publisher = bus
        .publisher::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let subscriber = bus
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    for id in 1..=5 {
        publisher
            .send(ActionChunk {
                chunk_id: id,
                ..Default::default()
            })
            .unwrap();
    }
    assert_eq!(subscriber.latest().unwrap().unwrap().chunk_id, 5);
    assert_eq!(subscriber.lost(), 0);
    assert!(subscriber.latest().unwrap().is_none());
}

#[test]
fn a_late_joiner_gets_the_history() {
    let bus = bus("history");
    let publisher = bus
        .publisher::<crate::msg::InferRequest>(topic::INFER_REQUEST)
        .create()
        .unwrap();
    for seq in 1..=3 {
        publisher
            .send(crate::msg::InferRequest {
                seq,
                ..Default::default()
            })
            .unwrap();
    }
    let late = bus
        .subscriber::<crate::msg::InferRequest>(topic::INFER_REQUEST)
        .create()
        .unwrap();
    publisher.update_connections().unwrap();
    // history = 1 for requests: the newest one is delivered on connection.
    let got = late.receive().unwrap().expect("history sample");
    assert_eq!(got.seq, 3);
    assert!(late.receive().unwrap().is_none());
}

#[test]
fn slices_are_written_in_place_with_their_header() {
    let bus = bus("slices");
    let len = 64 * 48 * 3;
    let publisher = bus
        .slice_publisher::<FrameHeader>(topic::FRAMES_AGENT)
        .max_len(len)
        .create()
        .unwrap();
    let subscriber = bus
        .slice_subscriber::<FrameHeader>(topic::FRAMES_AGENT)
        .create()
        .unwrap();
    let mut loan = publisher.loan(len).unwrap();
    for (i, b) in loan.payload_mut().iter_mut().enumerate() {
        *b = (i % 251) as u8;
    }
    *loan.header_mut() = FrameHeader {
        width: 64,
        height: 48,
        stride_bytes: 192,
        capture_ns: 42,
        ..Default::default()
    };
    let sent = loan.send().unwrap();
    assert_eq!(sent.seq, 1);
    let frame = subscriber.receive().unwrap().expect("frame");
    assert_eq!(frame.header().capture_ns, 42);
    assert_eq!(frame.header().seq, 1);
    assert!(frame.header().publish_ns >= 42);
    assert_eq!(frame.payload().len(), frame.header().payload_len());
    assert!(
        frame
            .payload()
            .iter()
            .enumerate()
            .all(|(i, &b)| b == (i % 251) as u8)
    );
}

#[test]
fn an_oversized_loan_is_an_error_naming_the_sizes() {
    let bus = bus("oversize");
    let publisher = bus
        .slice_publisher::<FrameHeader>(topic::FRAMES_HAND)
        .max_len(100)
        .create()
        .unwrap();
    let err = publisher.loan(101).err().expect("too large");
    assert!(
        err.to_string()
            .contains("101 bytes exceeds the publisher's 100"),
        "{err}"
    );
}

#[test]
fn wait_wakes_on_publish_and_times_out_without_one() {
    let bus = bus("wait");
    let subscriber = bus
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let t = Instant::now();
    assert!(!subscriber.wait(Duration::from_millis(30)).unwrap());
    assert!(t.elapsed() >= Duration::from_millis(25));
    let publisher = bus
        .publisher::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    publisher.send(ActionChunk::default()).unwrap();
    assert!(subscriber.wait(Duration::from_secs(5)).unwrap());
    assert!(subscriber.receive().unwrap().is_some());
}

#[test]
fn namespaces_keep_deployments_apart() {
    let a = Bus::builder()
        .namespace(&format!("t{}_nsA", std::process::id()))
        .create()
        .unwrap();
    let b = Bus::builder()
        .namespace(&format!("t{}_nsB", std::process::id()))
        .create()
        .unwrap();
    let publisher = a.publisher::<ActionChunk>(topic::ACTIONS).create().unwrap();
    let other = b
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    publisher.send(ActionChunk::default()).unwrap();
    assert!(other.receive().unwrap().is_none());
}
