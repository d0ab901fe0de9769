//! The keys on bytes, and the terminal through a pseudo-terminal.

use super::*;
use std::io::Write;
use std::os::fd::FromRawFd;

const HOLD: Duration = Duration::from_millis(700);
const REPEAT: Duration = Duration::from_millis(150);
fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

#[test]
fn a_press_holds_its_axis_and_repeats_keep_it_moving() {
    let mut k = Keys::new(HOLD, REPEAT);
    let t0 = Instant::now();
    assert_eq!(
        k.byte(b'd', t0),
        vec![Event::Axes([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])]
    );
    assert_eq!(k.tick(t0 + ms(500)), None, "still inside the first window");
    // Auto-repeat from 500 ms every 33 ms: no new events, the axis stays on.
    let mut t = t0 + ms(500);
    for _ in 0..10 {
        assert_eq!(k.byte(b'd', t), vec![]);
        t += ms(33);
        assert_eq!(k.tick(t), None);
    }
    // Released: the last repeat was at t - 33 ms; it stops within the short window.
    assert_eq!(k.deadline(), Some(t - ms(33) + REPEAT));
    assert_eq!(k.tick(t - ms(33) + REPEAT), Some(Event::Axes([0.0; 6])));
    assert_eq!(k.deadline(), None);
}

#[test]
fn opposite_keys_reverse_and_axes_combine() {
    let mut k = Keys::new(HOLD, REPEAT);
    let t0 = Instant::now();
    k.byte(b'w', t0);
    assert_eq!(
        k.byte(b'J', t0 + ms(10)),
        vec![Event::Axes([0.0, 1.0, 0.0, 0.0, 0.0, 1.0])]
    );
    assert_eq!(
        k.byte(b's', t0 + ms(20)),
        vec![Event::Axes([0.0, -1.0, 0.0, 0.0, 0.0, 1.0])]
    );
    // 's' is a new press of the y axis: the long window, from its own time.
    assert_eq!(
        k.tick(t0 + ms(710)),
        Some(Event::Axes([0.0, -1.0, 0.0, 0.0, 0.0, 0.0]))
    );
    assert_eq!(k.tick(t0 + ms(720)), Some(Event::Axes([0.0; 6])));
}

#[test]
fn buttons_commands_and_escape_sequences() {
    let mut k = Keys::new(HOLD, REPEAT);
    let t = Instant::now();
    let mut got = Vec::new();
    // Up arrow, F5 (ESC [ 1 5 ~), then space, CR LF, x, Ctrl-C, q.
    for &b in b"\x1b[A\x1b[15~ \r\nx\x03q" {
        got.extend(k.byte(b, t));
    }
    assert_eq!(
        got,
        vec![
            Event::button(0, true),
            Event::button(0, false),
            Event::button(1, true),
            Event::button(1, false),
            Event::Command(Command::Discard),
            Event::Command(Command::Quit),
            Event::Command(Command::Quit),
        ]
    );
    assert_eq!(k.deadline(), None, "the arrow's 'A' moved nothing");
}

#[test]
fn the_help_lists_every_key() {
    let help = help();
    assert_eq!(help.lines().count(), KEYS.len());
    assert!(
        help.contains("space  gripper") && help.contains("enter  start/stop"),
        "{help}"
    );
    // Each axis has a key for each direction.
    for axis in 0..6 {
        for sign in [1.0, -1.0] {
            let n = KEYS
                .iter()
                .filter(|k| k.action == KeyAction::Axis { axis, sign })
                .count();
            assert_eq!(n, 1, "axis {axis} sign {sign}");
        }
    }
}

/// A pseudo-terminal: (master to type into, slave the keyboard reads).
fn pty() -> (std::fs::File, OwnedFd) {
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two fds; the name, termios and winsize pointers may be null.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(r, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: both fds are fresh from openpty, each owned once.
    unsafe {
        (
            std::fs::File::from_raw_fd(master),
            OwnedFd::from_raw_fd(slave),
        )
    }
}

fn lflag(fd: libc::c_int) -> libc::tcflag_t {
    // SAFETY: plain data filled by tcgetattr.
    let mut t: libc::termios = unsafe { std::mem::zeroed() };
    // SAFETY: `t` is a valid termios to write.
    assert_eq!(unsafe { libc::tcgetattr(fd, &mut t) }, 0);
    t.c_lflag
}

#[test]
fn keys_typed_into_a_pty_become_events_and_raw_mode_is_undone() {
    let (mut master, slave) = pty();
    let slave_fd = slave.as_raw_fd();
    // Keep a second handle on the slave to inspect its settings after the reader closed its own.
    // SAFETY: dup of a valid fd.
    let watcher = unsafe { OwnedFd::from_raw_fd(libc::dup(slave_fd)) };
    let before = lflag(watcher.as_raw_fd());
    assert_ne!(before & libc::ICANON, 0, "a fresh pty is canonical");
    let options = InputOptions {
        key_hold: ms(100),
        key_repeat_hold: ms(50),
        ..Default::default()
    };
    let input = open(slave, "pty", &options).unwrap();
    assert_eq!(input.name(), "keyboard (pty)");
    assert_eq!(
        lflag(watcher.as_raw_fd()) & (libc::ICANON | libc::ECHO | libc::ISIG),
        0
    );

    // No newline needed (raw mode), Enter arrives as \r (ICRNL off), Ctrl-C as a byte.
    master.write_all(b"r \r").unwrap();
    let timeout = Duration::from_secs(5);
    let mut got = Vec::new();
    while got.len() < 6 {
        got.push(
            input
                .recv_timeout(timeout)
                .unwrap()
                .expect("an event in time"),
        );
    }
    assert_eq!(
        got,
        vec![
            Event::Axes([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
            Event::button(0, true),
            Event::button(0, false),
            Event::button(1, true),
            Event::button(1, false),
            Event::Axes([0.0; 6]), // the 100 ms window ran out
        ]
    );
    master.write_all(b"\x03").unwrap();
    assert_eq!(
        input.recv_timeout(timeout).unwrap(),
        Some(Event::Command(Command::Quit))
    );
    assert!(input.events_total() >= 7);
    drop(input);
    assert_eq!(
        lflag(watcher.as_raw_fd()),
        before,
        "the terminal's settings came back"
    );
}

#[test]
fn a_closed_terminal_is_lost() {
    let (master, slave) = pty();
    let input = open(slave, "pty", &InputOptions::default()).unwrap();
    drop(master);
    let Some(Event::Lost(why)) = input.recv_timeout(Duration::from_secs(5)).unwrap() else {
        panic!("expected Lost")
    };
    assert!(why.starts_with("keyboard (pty): "), "{why}");
}
