use iceoryx2::prelude::ZeroCopySend;

use super::*;

#[test]
fn type_names_are_explicit_and_stable() {
    // SAFETY: type_name only returns a static string.
    let names = unsafe {
        [
            FrameHeader::type_name(),
            FlowHeader::type_name(),
            ActionChunk::type_name(),
            InferRequest::type_name(),
            RobotState::type_name(),
            ServoEvent::type_name(),
            Stamp::type_name(),
            WorldObject::type_name(),
            WorldState::type_name(),
        ]
    };
    assert_eq!(
        names,
        [
            "flowrt::FrameHeader",
            "flowrt::FlowHeader",
            "flowrt::ActionChunk",
            "flowrt::InferRequest",
            "flowrt::RobotState",
            "flowrt::ServoEvent",
            "flowrt::Stamp",
            "flowrt::WorldObject",
            "flowrt::WorldState"
        ]
    );
}

#[test]
fn wire_enums_round_trip_and_reject_unknown_codes() {
    for &kind in EventKind::ALL {
        assert_eq!(EventKind::try_from(kind.code()), Ok(kind));
    }
    for &reason in Reason::ALL {
        assert_eq!(Reason::try_from(reason.code()), Ok(reason));
    }
    let err = Reason::try_from(Reason::ALL.len() as u32).unwrap_err();
    assert_eq!(err.field, "ServoEvent.reason");
    assert!(PixelFormat::try_from(7).is_err());
    assert_eq!(CameraId::try_from(1), Ok(CameraId::Hand));
}

#[test]
fn chunk_push_stops_at_capacity_and_due_times_follow_dt() {
    let mut chunk = ActionChunk {
        t_obs_ns: 1_000,
        dt_ns: 100,
        ..Default::default()
    };
    for _ in 0..MAX_ACTIONS {
        chunk.push([0.0; ACTION_DIM]).unwrap();
    }
    assert_eq!(chunk.push([0.0; ACTION_DIM]), Err(ChunkFull));
    assert_eq!(chunk.len(), MAX_ACTIONS);
    assert_eq!(chunk.due_ns(0), 1_100);
    assert_eq!(chunk.due_ns(3), 1_400);
}

#[test]
fn corrupt_len_never_reads_past_the_array() {
    let chunk = ActionChunk {
        len: 1_000,
        ..Default::default()
    };
    assert_eq!(chunk.actions().len(), MAX_ACTIONS);
}

#[test]
fn slice_headers_describe_their_payload_size() {
    let frame = FrameHeader {
        width: 640,
        height: 480,
        stride_bytes: 1920,
        ..Default::default()
    };
    assert_eq!(frame.payload_len(), 640 * 480 * 3);
    let flow = FlowHeader {
        h_f: 16,
        height: 32,
        width: 32,
        ..Default::default()
    };
    assert_eq!(flow.payload_len(), 16 * 32 * 32);
}

#[test]
fn config_and_contract_agree_on_the_largest_chunk() {
    assert_eq!(rt_config::MAX_ACTIONS as usize, MAX_ACTIONS);
}
