use super::*;
use crate::decode::FrameDecoder;
use prost::Message as _;

fn header(w: u32, h: u32, seq: u64) -> FrameHeader {
    FrameHeader {
        width: w,
        height: h,
        stride_bytes: w * 3,
        seq,
        capture_ns: 1_000_000_000 + seq * 33_333_333,
        ..FrameHeader::default()
    }
}

/// A smooth test picture that moves with `t`.
fn picture(w: u32, h: u32, t: u32) -> Vec<u8> {
    (0..w * h)
        .flat_map(|i| {
            let (x, y) = (i % w + t * 2, i / w);
            [(x * 3) as u8, (y * 2) as u8, ((x + y) / 2) as u8]
        })
        .collect()
}

fn spec_of(settings: &Settings, channel: Channel) -> ChannelSpec {
    channels(settings)
        .into_iter()
        .find(|(c, _)| *c == channel)
        .map(|(_, s)| s)
        .unwrap()
}

/// A message as the decoder reads it from a file.
fn as_mcap<'a>(spec: &ChannelSpec, data: &'a [u8]) -> mcap::Message<'a> {
    mcap::Message {
        channel: std::sync::Arc::new(mcap::Channel {
            id: 1,
            topic: spec.topic.to_owned(),
            schema: Some(std::sync::Arc::new(mcap::Schema {
                id: 1,
                name: spec.schema_name.clone(),
                encoding: spec.schema_encoding.clone(),
                data: spec.schema_data.clone(),
            })),
            message_encoding: spec.message_encoding.to_owned(),
            metadata: Default::default(),
        }),
        sequence: 0,
        log_time: 0,
        publish_time: 0,
        data: std::borrow::Cow::Borrowed(data),
    }
}

#[test]
fn the_channels_follow_the_camera_encodings() {
    let raw = Settings::default();
    let names: Vec<(&str, String)> = channels(&raw)
        .into_iter()
        .map(|(c, s)| (c.topic(), s.schema_name))
        .collect();
    assert_eq!(names.len(), Channel::ALL.len());
    assert!(names.contains(&("/frames/agent", "foxglove.RawImage".into())));
    assert!(names.contains(&("/tf", "foxglove.FrameTransform".into())));
    assert!(names.contains(&("/flow/annotations", "foxglove.ImageAnnotations".into())));
    assert!(names.contains(&("/robot/state", "flowrt.RobotState".into())));
    let mixed = Settings {
        agent: CameraEncoding::Jpeg,
        hand: CameraEncoding::H264,
        tf_hz: 0.0,
        ..Settings::default()
    };
    assert_eq!(
        spec_of(&mixed, Channel::FramesAgent).schema_name,
        "foxglove.CompressedImage"
    );
    assert_eq!(
        spec_of(&mixed, Channel::FramesHand).schema_name,
        "foxglove.CompressedVideo"
    );
    assert!(channels(&mixed).iter().all(|(c, _)| *c != Channel::Tf));
    for (_, s) in channels(&mixed) {
        assert!(!s.schema_data.is_empty(), "{}", s.topic);
    }
}

#[test]
fn raw_frames_keep_their_bytes_and_frame_every_skips() {
    let settings = Settings {
        frame_every: 2,
        ..Settings::default()
    };
    let mut enc = Encoder::new(&settings).unwrap();
    let clock = enc.clock();
    let px = picture(8, 4, 0);
    assert_eq!(
        enc.frame(Channel::FramesAgent, &header(8, 4, 1), &px, 5)
            .unwrap()
            .len(),
        0
    );
    let m: Vec<_> = enc
        .frame(Channel::FramesAgent, &header(8, 4, 2), &px, 5)
        .unwrap()
        .collect();
    assert_eq!(m.len(), 1);
    let img = foxglove::messages::RawImage::decode(m[0].data).unwrap();
    assert_eq!(
        (img.width, img.height, img.encoding.as_str()),
        (8, 4, "rgb8")
    );
    assert_eq!(&img.data[..], &px[..]);
    let publish = m[0].publish_unix_ns;
    assert_eq!(publish, clock.unix_ns(header(8, 4, 2).capture_ns));
}

#[test]
fn jpeg_frames_decode_to_the_picture() {
    let settings = Settings {
        agent: CameraEncoding::Jpeg,
        ..Settings::default()
    };
    let mut enc = Encoder::new(&settings).unwrap();
    let (w, h) = (64, 48);
    // Row padding is dropped before encoding.
    let px = picture(w, h, 0);
    let mut padded = Vec::new();
    for row in px.chunks(w as usize * 3) {
        padded.extend_from_slice(row);
        padded.extend_from_slice(&[0; 6]);
    }
    let hd = FrameHeader {
        stride_bytes: w * 3 + 6,
        ..header(w, h, 3)
    };
    let data = enc
        .frame(Channel::FramesAgent, &hd, &padded, 0)
        .unwrap()
        .next()
        .unwrap()
        .data
        .to_vec();
    let m = foxglove::messages::CompressedImage::decode(data.as_slice()).unwrap();
    assert_eq!((m.format.as_str(), m.frame_id.as_str()), ("jpeg", "agent"));
    let spec = spec_of(&settings, Channel::FramesAgent);
    let img = FrameDecoder::new()
        .decode(&as_mcap(&spec, &data))
        .unwrap()
        .unwrap();
    // What the dataset loader keeps: the frame as RawImage bytes.
    let message = as_mcap(&spec, &data);
    let raw = FrameDecoder::new().raw_bytes(&message).unwrap().unwrap();
    let back = foxglove::messages::RawImage::decode(&raw[..]).unwrap();
    assert_eq!(back, img);
    assert_eq!((img.width, img.height, img.step), (w, h, w * 3));
    let mae = px
        .iter()
        .zip(img.data.iter())
        .map(|(a, b)| f64::from(a.abs_diff(*b)))
        .sum::<f64>()
        / px.len() as f64;
    assert!(mae < 4.0, "{mae}");
}

#[test]
fn h264_frames_start_with_a_keyframe_and_decode_in_order() {
    let settings = Settings {
        hand: CameraEncoding::H264,
        camera_fps: 10.0,
        h264_keyframe_s: 0.5,
        ..Settings::default()
    };
    let spec = spec_of(&settings, Channel::FramesHand);
    let mut enc = Encoder::new(&settings).unwrap();
    let mut dec = FrameDecoder::new();
    let (w, h) = (64, 48);
    let mut keyframes = Vec::new();
    for t in 0..12u32 {
        if t == 8 {
            enc.restart();
        }
        let px = picture(w, h, t);
        let data = enc
            .frame(Channel::FramesHand, &header(w, h, u64::from(t)), &px, 0)
            .unwrap()
            .next()
            .unwrap()
            .data
            .to_vec();
        let m = foxglove::messages::CompressedVideo::decode(data.as_slice()).unwrap();
        assert_eq!((m.format.as_str(), m.frame_id.as_str()), ("h264", "hand"));
        let nals: Vec<u8> = h264::nal_units(&m.data).map(h264::nal_type).collect();
        if nals.contains(&5) {
            keyframes.push(t);
            assert!(
                nals.contains(&7) && nals.contains(&8),
                "SPS and PPS with every IDR: {nals:?}"
            );
        }
        let img = dec
            .decode(&as_mcap(&spec, &data))
            .unwrap()
            .expect("one frame per message");
        assert_eq!((img.width, img.height), (w, h));
        let mae = px
            .iter()
            .zip(img.data.iter())
            .map(|(a, b)| f64::from(a.abs_diff(*b)))
            .sum::<f64>()
            / px.len() as f64;
        assert!(mae < 12.0, "frame {t}: {mae}");
    }
    // Every 0.5 s at 10 fps, and at the restart.
    assert_eq!(keyframes, [0, 5, 8]);
}

#[test]
fn a_decoder_joining_mid_stream_waits_for_a_keyframe() {
    let settings = Settings {
        agent: CameraEncoding::H264,
        ..Settings::default()
    };
    let spec = spec_of(&settings, Channel::FramesAgent);
    let mut enc = Encoder::new(&settings).unwrap();
    let mut dec = FrameDecoder::new();
    let mut decoded = 0;
    for t in 0..4u32 {
        let px = picture(32, 16, t);
        let data = enc
            .frame(Channel::FramesAgent, &header(32, 16, u64::from(t)), &px, 0)
            .unwrap()
            .next()
            .unwrap()
            .data
            .to_vec();
        if t == 0 {
            continue; // the keyframe is lost (a trimmed recording)
        }
        decoded += usize::from(dec.decode(&as_mcap(&spec, &data)).unwrap().is_some());
    }
    assert_eq!(decoded, 0);
}

#[test]
fn tf_is_decimated_to_its_rate_and_decodes_with_foxgloves_type() {
    let mut enc = Encoder::new(&Settings::default()).unwrap();
    let mut tf = Vec::new();
    for k in 0..100u64 {
        let s = msg::RobotState {
            host_ns: 5_000_000_000 + k * 2_000_000,
            tcp_pose: [0.4, 0.0, 0.3, 0.0, 0.0, 0.1 * k as f64],
            target_pose: [0.41, 0.0, 0.3, 0.0, 0.0, 0.0],
            ..msg::RobotState::default()
        };
        let out: Vec<(Channel, Vec<u8>)> = enc
            .state(&s, s.host_ns, s.host_ns)
            .map(|m| (m.channel, m.data.to_vec()))
            .collect();
        assert_eq!(out[0].0, Channel::RobotState);
        let j: json::RobotState = serde_json::from_slice(&out[0].1).unwrap();
        assert_eq!(j.host_ns, s.host_ns);
        tf.extend(out.into_iter().skip(1).map(|(c, d)| {
            assert_eq!(c, Channel::Tf);
            foxglove::messages::FrameTransform::decode(d.as_slice()).unwrap()
        }));
    }
    // 200 ms of 500 Hz states at 50 Hz: 10 instants, two frames each.
    assert_eq!(tf.len(), 20);
    assert_eq!(tf[0].child_frame_id, "tcp");
    assert_eq!(tf[1].child_frame_id, "tcp_target");
    assert!(tf.iter().all(|t| t.parent_frame_id == "base"));
    assert_eq!(tf[1].translation.unwrap().x, 0.41);
}

#[test]
fn flow_gives_the_masks_and_their_outlines_over_the_agent_view() {
    let mut enc = Encoder::new(&Settings::default()).unwrap();
    let px = picture(320, 240, 0);
    let _ = enc
        .frame(Channel::FramesAgent, &header(320, 240, 0), &px, 0)
        .unwrap();
    let mut masks = vec![0u8; 2 * 8 * 8];
    masks[3 * 8 + 3] = 1;
    let hd = FlowHeader {
        h_f: 2,
        width: 8,
        height: 8,
        t_obs_ns: 1_000_000_000,
        ..FlowHeader::default()
    };
    let out: Vec<_> = enc
        .flow(&hd, &masks, 0)
        .map(|m| (m.channel, m.data.to_vec()))
        .collect();
    assert_eq!(
        out.iter().map(|m| m.0).collect::<Vec<_>>(),
        [Channel::Flow, Channel::FlowAnnotations]
    );
    let img = foxglove::messages::RawImage::decode(out[0].1.as_slice()).unwrap();
    assert_eq!((img.width, img.height), (8, 16));
    let ann = foxglove::messages::ImageAnnotations::decode(out[1].1.as_slice()).unwrap();
    let xs: Vec<f64> = ann.points[0].points.iter().map(|p| p.x).collect();
    // Pixel 3 of 8 is x 120..160 of 320.
    assert_eq!(xs.iter().cloned().fold(f64::MAX, f64::min), 120.0);
    assert_eq!(xs.iter().cloned().fold(f64::MIN, f64::max), 160.0);
}

#[test]
fn a_frame_that_does_not_fit_its_header_is_an_error_naming_the_topic() {
    let mut enc = Encoder::new(&Settings::default()).unwrap();
    let e = enc
        .frame(Channel::FramesHand, &header(8, 4, 0), &[0; 10], 0)
        .unwrap_err();
    assert!(
        e.to_string().starts_with("/frames/hand: a 8x4 frame"),
        "{e}"
    );
}
