//! The evdev decoder on bytes, and the reader on FIFOs.

use super::*;
use proptest::prelude::*;

fn rec(kind: u16, code: u16, value: i32) -> [u8; RECORD_BYTES] {
    RawEvent::new(kind, code, value).to_bytes()
}
fn stream(records: &[[u8; RECORD_BYTES]]) -> Vec<u8> {
    records.concat()
}

#[test]
fn a_frame_of_abs_axes_is_one_event_in_the_axes_frame() {
    let mut d = Decoder::new([350.0; 6]);
    let bytes = stream(&[
        rec(EV_ABS, 0, 175),
        rec(EV_ABS, 1, 350),
        rec(EV_ABS, 2, -700),
        rec(EV_ABS, 5, 35),
        rec(EV_SYN, SYN_REPORT, 0),
    ]);
    assert_eq!(
        d.push(&bytes),
        vec![Event::Axes([0.5, -1.0, 1.0, 0.0, 0.0, -0.1])]
    );
    // The same values again: nothing changed, nothing sent.
    assert_eq!(d.push(&bytes), vec![]);
    // Values persist: a frame changing rx keeps the rest.
    let rx = stream(&[rec(EV_ABS, 3, -350), rec(EV_SYN, SYN_REPORT, 0)]);
    assert_eq!(
        d.push(&rx),
        vec![Event::Axes([0.5, -1.0, 1.0, -1.0, 0.0, -0.1])]
    );
}

#[test]
fn buttons_follow_pending_motion_and_ignore_repeats_and_other_keys() {
    let mut d = Decoder::new([350.0; 6]);
    let bytes = stream(&[
        rec(EV_ABS, 0, 350),
        rec(EV_KEY, BTN_0, 1),
        rec(EV_SYN, SYN_REPORT, 0),
        rec(EV_MSC, 4, 90001),
        rec(EV_KEY, BTN_0 + 1, 1),
        rec(EV_KEY, BTN_0 + 1, 2),
        rec(EV_KEY, 30, 1), // KEY_A: not a SpaceMouse button
        rec(EV_KEY, BTN_0 + 1, 0),
        rec(EV_ABS, 9, 100), // ABS_RZ+.. out of range: ignored
        rec(EV_SYN, SYN_REPORT, 0),
    ]);
    assert_eq!(
        d.push(&bytes),
        vec![
            Event::Axes([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Event::button(0, true),
            Event::button(1, true),
            Event::button(1, false),
        ]
    );
}

#[test]
fn rel_axes_persist_until_released() {
    let mut d = Decoder::new([350.0; 6]);
    let bytes = stream(&[rec(EV_REL, 4, 70), rec(EV_SYN, SYN_REPORT, 0)]);
    assert_eq!(
        d.push(&bytes),
        vec![Event::Axes([0.0, 0.0, 0.0, 0.0, -0.2, 0.0])]
    );
    assert!(d.rel_active());
    assert_eq!(d.release_rel(), Some(Event::Axes([0.0; 6])));
    assert!(!d.rel_active());
    assert_eq!(d.release_rel(), None);
}

#[test]
fn syn_dropped_discards_up_to_the_next_report() {
    let mut d = Decoder::new([350.0; 6]);
    let bytes = stream(&[
        rec(EV_ABS, 0, 100),
        rec(EV_SYN, SYN_DROPPED, 0),
        rec(EV_ABS, 1, 350),
        rec(EV_KEY, BTN_0, 1),
        rec(EV_SYN, SYN_REPORT, 0),
        rec(EV_ABS, 2, 350),
        rec(EV_SYN, SYN_REPORT, 0),
    ]);
    assert_eq!(
        d.push(&bytes),
        vec![Event::Axes([100.0 / 350.0, 0.0, -1.0, 0.0, 0.0, 0.0])]
    );
}

#[test]
fn garbage_and_truncation_are_lost_with_a_reason() {
    let mut d = Decoder::new([350.0; 6]);
    let mut bad = RawEvent::new(EV_ABS, 0, 1);
    bad.time_us = 2_000_000;
    let bytes = stream(&[rec(EV_ABS, 0, 350), rec(EV_SYN, 0, 0), bad.to_bytes()]);
    let events = d.push(&bytes);
    assert_eq!(events.len(), 2, "{events:?}");
    let Event::Lost(why) = &events[1] else {
        panic!("{events:?}")
    };
    assert!(
        why.contains("byte 48") && why.contains("timestamp"),
        "{why}"
    );
    assert_eq!(d.push(&rec(EV_SYN, 0, 0)), vec![], "nothing after Lost");

    let mut d = Decoder::new([350.0; 6]);
    assert_eq!(d.finish(), "stream ended");
    d.push(&rec(EV_ABS, 0, 1)[..10]);
    assert!(d.finish().contains("10 of 24 bytes"), "{}", d.finish());
    // A 32-bit (16-byte) record stream misaligns at once: type lands in tv_usec's bytes.
    let mut d = Decoder::new([350.0; 6]);
    let mut words = Vec::new();
    for (t, c, v) in [
        (EV_ABS, 0u16, 5i32),
        (EV_SYN, 0, 0),
        (EV_ABS, 1, 7),
        (EV_SYN, 0, 0),
    ] {
        words.extend(1_700_000_000u32.to_ne_bytes());
        words.extend(999_999u32.to_ne_bytes());
        words.extend(t.to_ne_bytes());
        words.extend(c.to_ne_bytes());
        words.extend(v.to_ne_bytes());
    }
    assert!(matches!(d.push(&words).last(), Some(Event::Lost(_))));
}

#[test]
fn bad_full_scales_fall_back_to_the_default() {
    let mut d = Decoder::new([0.0, -1.0, f64::NAN, f64::INFINITY, 700.0, 350.0]);
    let bytes = stream(&[rec(EV_ABS, 0, 175), rec(EV_ABS, 4, 175), rec(EV_SYN, 0, 0)]);
    assert_eq!(
        d.push(&bytes),
        vec![Event::Axes([0.5, 0.0, 0.0, 0.0, -0.25, 0.0])]
    );
}

#[test]
fn a_fifo_is_read_to_its_end() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("spacemouse.fifo");
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: `c` is a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let input = open(&path, &InputOptions::default()).unwrap();
    assert!(input.name().contains("spacemouse.fifo"), "{}", input.name());
    // No writer yet: the reader waits instead of calling that the end.
    assert_eq!(
        input.recv_timeout(Duration::from_millis(150)).unwrap(),
        None
    );
    let mut w = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    w.write_all(&stream(&[
        rec(EV_ABS, 1, -350),
        rec(EV_SYN, 0, 0),
        rec(EV_KEY, BTN_0, 1),
    ]))
    .unwrap();
    drop(w);
    let timeout = Duration::from_secs(5);
    assert_eq!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::Axes([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    );
    assert_eq!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::button(0, true))
    );
    let Some(Event::Lost(why)) = input.recv_timeout(timeout).unwrap() else {
        panic!()
    };
    assert!(
        why.contains("spacemouse.fifo") && why.ends_with("stream ended"),
        "{why}"
    );
    assert!(matches!(
        input.recv_timeout(timeout),
        Err(InputError::Ended { .. })
    ));
}

#[test]
fn a_writer_that_opened_first_still_ends_the_fifo() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("early.fifo");
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: `c` is a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    // The writer blocks in open until the reader opens, as a test harness's writer would.
    let writer_path = path.clone();
    let writer = std::thread::spawn(move || {
        let mut w = std::fs::OpenOptions::new()
            .write(true)
            .open(writer_path)
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
        w.write_all(&stream(&[rec(EV_ABS, 0, 350), rec(EV_SYN, 0, 0)]))
            .unwrap();
    });
    std::thread::sleep(Duration::from_millis(50));
    let input = open(&path, &InputOptions::default()).unwrap();
    writer.join().unwrap();
    let timeout = Duration::from_secs(5);
    assert_eq!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::Axes([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    );
    assert!(matches!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::Lost(_))
    ));
}

#[test]
fn a_rel_device_going_quiet_returns_to_zero() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rel.fifo");
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: `c` is a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let options = InputOptions {
        rel_release: Duration::from_millis(60),
        ..Default::default()
    };
    let input = open(&path, &options).unwrap();
    let mut w = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    w.write_all(&stream(&[rec(EV_REL, 2, 350), rec(EV_SYN, 0, 0)]))
        .unwrap();
    let timeout = Duration::from_secs(5);
    let t0 = Instant::now();
    assert_eq!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::Axes([0.0, 0.0, -1.0, 0.0, 0.0, 0.0]))
    );
    assert_eq!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::Axes([0.0; 6]))
    );
    assert!(
        t0.elapsed() >= Duration::from_millis(50),
        "{:?}",
        t0.elapsed()
    );
    drop(w);
}

#[test]
fn a_character_device_that_is_not_evdev_is_refused() {
    let err = open(Path::new("/dev/null"), &InputOptions::default()).unwrap_err();
    assert!(
        err.to_string().contains("/dev/null: not an evdev device"),
        "{err}"
    );
}

#[test]
fn a_missing_node_is_an_open_error_naming_it() {
    let err = open(Path::new("/nonexistent/event9"), &InputOptions::default()).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/event9"), "{err}");
}

/// One frame a device might send: some axes set, maybe a button, then SYN_REPORT.
fn frame() -> impl Strategy<Value = (Vec<(u16, u16, i32)>, Option<(u8, bool)>)> {
    let axis = (
        prop_oneof![Just(EV_ABS), Just(EV_REL)],
        0u16..6,
        -500i32..=500,
    );
    (
        prop::collection::vec(axis, 0..6),
        prop::option::of((0u8..2, any::<bool>())),
    )
}

proptest! {
    #[test]
    fn arbitrary_bytes_in_arbitrary_pieces_never_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..600),
        cuts in prop::collection::vec(0usize..600, 0..8),
    ) {
        let mut whole = Decoder::new([350.0; 6]);
        let expected = whole.push(&bytes);
        let mut pieces = Decoder::new([350.0; 6]);
        let mut got = Vec::new();
        let mut cuts = cuts;
        cuts.push(bytes.len());
        cuts.sort();
        let mut at = 0;
        for cut in cuts {
            let cut = cut.min(bytes.len()).max(at);
            got.extend(pieces.push(&bytes[at..cut]));
            at = cut;
        }
        prop_assert_eq!(&got, &expected);
        let lost = got.iter().filter(|e| matches!(e, Event::Lost(_))).count();
        prop_assert!(lost <= 1);
        if lost == 1 { prop_assert!(matches!(got.last(), Some(Event::Lost(_)))); }
        for e in &got {
            if let Event::Axes(a) = e {
                prop_assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)));
            }
        }
        let _ = pieces.finish();
        let _ = pieces.release_rel();
    }

    #[test]
    fn encoded_frames_decode_to_their_axes_and_buttons(frames in prop::collection::vec(frame(), 0..20)) {
        let mut bytes = Vec::new();
        let mut expected = Vec::new();
        let mut raw = [0i32; 6];
        let mut sent = [0.0f64; 6];
        for (t, (axes, button)) in frames.iter().enumerate() {
            let time = RawEvent { time_s: t as i64, time_us: 999_999, ..RawEvent::new(0, 0, 0) };
            for &(kind, code, value) in axes {
                bytes.extend(RawEvent { kind, code, value, ..time }.to_bytes());
                raw[code as usize] = value;
            }
            let now: [f64; 6] = std::array::from_fn(|i| {
                (raw[i] as f64 / 350.0).clamp(-1.0, 1.0) * EVDEV_TO_AXES[i] + 0.0
            });
            if now != sent {
                expected.push(Event::Axes(now));
                sent = now;
            }
            if let Some((index, pressed)) = *button {
                let code = BTN_0 + index as u16;
                bytes.extend(RawEvent { kind: EV_KEY, code, value: pressed as i32, ..time }.to_bytes());
                expected.push(Event::Button { index, pressed });
            }
            bytes.extend(RawEvent { kind: EV_SYN, code: SYN_REPORT, value: 0, ..time }.to_bytes());
        }
        let mut d = Decoder::new([350.0; 6]);
        prop_assert_eq!(d.push(&bytes), expected);
        prop_assert_eq!(d.finish(), "stream ended");
    }

    #[test]
    fn records_round_trip_through_bytes(
        time_s in any::<i64>(), time_us in any::<i64>(), kind in any::<u16>(),
        code in any::<u16>(), value in any::<i32>(),
    ) {
        let r = RawEvent { time_s, time_us, kind, code, value };
        prop_assert_eq!(RawEvent::from_bytes(&r.to_bytes()), r);
    }
}
