//! The reader thread every device shares: poll(2) an fd, hand the bytes to a device's decoder,
//! send the events; and [`Input`], the handle that owns that thread.
//!
//! The thread wakes at least every [`super::InputOptions::poll_interval`], so dropping an
//! [`Input`] stops it within that time, whatever the device does.

use std::io;
use std::os::fd::{AsRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::{Event, InputError};

/// A device's decoding, over the bytes its fd delivers; the reader thread drives it.
pub(crate) trait Stream: Send + 'static {
    /// `bytes` arrived at `now`; push what they decode to into `out`.
    fn bytes(&mut self, bytes: &[u8], now: Instant, out: &mut Vec<Event>);
    /// Called after every wake-up (data or not), for what time alone changes.
    fn tick(&mut self, _now: Instant, _out: &mut Vec<Event>) {}
    /// When [`Stream::tick`] next has something to do, if ever.
    fn deadline(&self) -> Option<Instant> {
        None
    }
    /// The stream ended (EOF): why, for [`Event::Lost`].
    fn end(&mut self) -> String {
        "stream ended".to_string()
    }
}

/// Starts the reader thread of `name` over `fd`.
///
/// A read of 0 bytes is the end. That holds for a FIFO opened `O_NONBLOCK` too: before any
/// writer came, poll(2) reports neither data nor a hang-up (Linux's `fifo_open` suppresses
/// POLLHUP "until we have seen a writer"), so the reader does not read and waits.
pub(crate) fn spawn(
    name: String,
    fd: OwnedFd,
    stream: Box<dyn Stream>,
    poll_interval: Duration,
) -> Result<Input, InputError> {
    let (tx, rx) = mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    let count = Arc::new(AtomicU64::new(0));
    let reader = Reader {
        name: name.clone(),
        stream,
        fd,
        poll_interval: poll_interval.max(Duration::from_millis(1)),
        tx,
        stop: stop.clone(),
        count: count.clone(),
    };
    let thread = std::thread::Builder::new()
        .name("teleop-input".to_string())
        .spawn(move || reader.run())
        .map_err(|source| InputError::Thread {
            device: name.clone(),
            source,
        })?;
    Ok(Input {
        name,
        events: rx,
        count,
        rate: Mutex::new(Rate {
            since: Instant::now(),
            count_then: 0,
            hz: 0.0,
        }),
        stop,
        thread: Some(thread),
    })
}

struct Reader {
    name: String,
    /// Before `fd`: fields drop in order, and a stream may still need the fd when it drops
    /// (the keyboard restores the terminal's settings).
    stream: Box<dyn Stream>,
    fd: OwnedFd,
    poll_interval: Duration,
    tx: Sender<Event>,
    stop: Arc<AtomicBool>,
    count: Arc<AtomicU64>,
}

impl Reader {
    fn run(mut self) {
        let mut buf = [0u8; 4096];
        let mut out = Vec::new();
        while !self.stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            let timeout = match self.stream.deadline() {
                Some(at) => at.saturating_duration_since(now).min(self.poll_interval),
                None => self.poll_interval,
            };
            let revents = match poll_in(&self.fd, timeout) {
                Ok(r) => r,
                Err(e) => {
                    self.lost(format!("poll failed: {e}"));
                    return;
                }
            };
            let hangup = revents & (libc::POLLHUP | libc::POLLERR) != 0;
            if revents & libc::POLLNVAL != 0 {
                self.lost("the file descriptor was closed under the reader".to_string());
                return;
            }
            if revents & libc::POLLIN != 0 || hangup {
                match read(&self.fd, &mut buf) {
                    Ok(0) => {
                        let why = self.stream.end();
                        self.lost(why);
                        return;
                    }
                    Ok(n) => {
                        self.stream.bytes(&buf[..n], Instant::now(), &mut out);
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                        ) => {}
                    Err(e) => {
                        self.lost(describe_read_error(&e));
                        return;
                    }
                }
            }
            self.stream.tick(Instant::now(), &mut out);
            if !self.send(&mut out) {
                return;
            }
        }
    }

    /// Sends `out`, draining it; false when the thread must end (a Lost went out, or nobody
    /// listens any more).
    fn send(&mut self, out: &mut Vec<Event>) -> bool {
        for event in out.drain(..) {
            let lost = matches!(event, Event::Lost(_));
            let event = match event {
                Event::Lost(why) => Event::Lost(format!("{}: {why}", self.name)),
                other => other,
            };
            // Counted before it is sent, so a consumer holding the event sees it counted.
            self.count.fetch_add(1, Ordering::Relaxed);
            if self.tx.send(event).is_err() {
                return false;
            }
            if lost {
                return false;
            }
        }
        true
    }

    fn lost(&mut self, why: String) {
        let mut out = vec![Event::Lost(why)];
        self.send(&mut out);
    }
}

fn describe_read_error(e: &io::Error) -> String {
    match e.raw_os_error() {
        Some(libc::ENODEV) => "unplugged (read: ENODEV)".to_string(),
        Some(libc::EIO) => format!("hung up ({e})"),
        _ => format!("read error: {e}"),
    }
}

/// poll(2) for input on `fd`; the revents (0 on timeout).
fn poll_in(fd: &OwnedFd, timeout: Duration) -> io::Result<libc::c_short> {
    let mut pfd = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let timeout_ms = timeout.as_millis().min(i32::MAX as u128) as libc::c_int;
    // SAFETY: `pfd` is one valid pollfd that outlives the call.
    let r = unsafe { libc::poll(&mut pfd, 1, timeout_ms) };
    if r < 0 {
        let e = io::Error::last_os_error();
        return if e.kind() == io::ErrorKind::Interrupted {
            Ok(0)
        } else {
            Err(e)
        };
    }
    Ok(if r == 0 { 0 } else { pfd.revents })
}

/// read(2) into `buf`.
fn read(fd: &OwnedFd, buf: &mut [u8]) -> io::Result<usize> {
    // SAFETY: `buf` is valid for writes of `buf.len()` bytes.
    let n = unsafe { libc::read(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
    if n < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(n as usize)
    }
}

/// An open input device: its reader thread and the channel of its [`Event`]s.
///
/// Dropping it stops the thread (within the poll interval) and, for the keyboard, restores
/// the terminal.
pub struct Input {
    name: String,
    events: Receiver<Event>,
    count: Arc<AtomicU64>,
    rate: Mutex<Rate>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

struct Rate {
    since: Instant,
    count_then: u64,
    hz: f64,
}

/// How long [`Input::rate_hz`] averages over.
const RATE_WINDOW: Duration = Duration::from_secs(1);

impl Input {
    /// What the device is and where, e.g. "3Dconnexion SpaceMouse Compact (/dev/input/event5)".
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The next event, waiting at most `timeout`: `Ok(None)` when none came in time,
    /// [`InputError::Ended`] once the reader has stopped and every event was taken.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Event>, InputError> {
        match self.events.recv_timeout(timeout) {
            Ok(e) => Ok(Some(e)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(self.ended()),
        }
    }

    /// The next event if one is waiting (for a control loop that drains once per tick).
    pub fn try_recv(&self) -> Result<Option<Event>, InputError> {
        match self.events.try_recv() {
            Ok(e) => Ok(Some(e)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(self.ended()),
        }
    }

    /// The channel itself, for callers that want `iter()` or their own waiting.
    pub fn receiver(&self) -> &Receiver<Event> {
        &self.events
    }

    /// Events the reader has sent since it started.
    pub fn events_total(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }

    /// Events per second the device produced, averaged over the last second or so (over the
    /// time since the previous call if that is longer), for a status line. A SpaceMouse held
    /// still reports nothing, so 0 Hz is normal at rest.
    pub fn rate_hz(&self) -> f64 {
        let now = Instant::now();
        let count = self.events_total();
        let Ok(mut rate) = self.rate.lock() else {
            return 0.0;
        };
        let dt_s = now.duration_since(rate.since).as_secs_f64();
        if dt_s >= RATE_WINDOW.as_secs_f64() {
            rate.hz = count.saturating_sub(rate.count_then) as f64 / dt_s;
            rate.since = now;
            rate.count_then = count;
        }
        rate.hz
    }

    fn ended(&self) -> InputError {
        InputError::Ended {
            device: self.name.clone(),
        }
    }
}

impl std::fmt::Debug for Input {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Input")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Drop for Input {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Echoes each byte as a button press; counts ticks.
    struct Echo;
    impl Stream for Echo {
        fn bytes(&mut self, bytes: &[u8], _now: Instant, out: &mut Vec<Event>) {
            out.extend(bytes.iter().map(|&b| Event::button(b, true)));
        }
    }

    fn pipe() -> (OwnedFd, std::fs::File) {
        let mut fds = [0; 2];
        // SAFETY: `fds` has room for the two descriptors pipe(2) writes.
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        use std::os::fd::FromRawFd;
        // SAFETY: pipe(2) just returned these two fresh descriptors; each is owned once.
        unsafe {
            (
                OwnedFd::from_raw_fd(fds[0]),
                std::fs::File::from_raw_fd(fds[1]),
            )
        }
    }

    #[test]
    fn events_flow_then_eof_is_lost_naming_the_device() {
        use std::io::Write;
        let (r, mut w) = pipe();
        let input = spawn(
            "test pipe".into(),
            r,
            Box::new(Echo),
            Duration::from_millis(20),
        )
        .unwrap();
        w.write_all(&[3, 4]).unwrap();
        drop(w);
        let mut got = Vec::new();
        loop {
            match input.recv_timeout(Duration::from_secs(5)) {
                Ok(Some(e)) => got.push(e),
                Ok(None) => panic!("timed out; got {got:?}"),
                Err(InputError::Ended { device }) => {
                    assert_eq!(device, "test pipe");
                    break;
                }
                Err(e) => panic!("{e}"),
            }
        }
        assert_eq!(got.len(), 3, "{got:?}");
        assert_eq!(got[0], Event::button(3, true));
        assert_eq!(got[2], Event::Lost("test pipe: stream ended".into()));
        assert_eq!(input.events_total(), 3);
    }

    #[test]
    fn drop_stops_a_reader_whose_device_stays_silent() {
        let (r, w) = pipe();
        let input = spawn(
            "silent".into(),
            r,
            Box::new(Echo),
            Duration::from_millis(20),
        )
        .unwrap();
        assert!(
            input
                .recv_timeout(Duration::from_millis(50))
                .unwrap()
                .is_none()
        );
        let t0 = Instant::now();
        drop(input);
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "drop took {:?}",
            t0.elapsed()
        );
        drop(w);
    }
}
