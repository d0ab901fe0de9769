//! Fault injection (issue 9) on flowrt-recorder under the real `flowrt up`: the recorder is
//! SIGKILLed mid-episode, and its disk fills up mid-episode. Neither may touch the loop: a
//! scripted policy on the bus (`[policy] backend = "external"`) keeps answering the servo's
//! requests, and the servo must accept its chunks throughout, without `starved` or a fault (but
//! `LinkLost`, a simulator starved of CPU by a loaded machine, see [`loop_unharmed`]).
//! Reaction times go to `target/fault-reactions.jsonl`; nothing asserts on durations.

use std::collections::BTreeMap;
use std::ffi::CString;
use std::io::Write;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::time::now_ns;
use flowrt_tests::command;
use flowrt_tests::fault::{Reaction, STREAM_ACTION, Up, first_after, moving_after, one_at_a_time};
use flowrt_tests::servo::Producer;
use mcap::read::Options;

/// Long enough for several recorded chunks and executed action chunks.
const RUN: Duration = Duration::from_secs(3);
/// Topics the loop publishes all the time, so each lands in every chunk-sized stretch of file.
const TOPICS: [&str; 5] = [
    "/frames/agent",
    "/actions",
    "/robot/state",
    "/servo/events",
    "/infer/request",
];

/// The episode file the recorder with `pid` writes in `dir` (`episode-<unix s>-<pid>-<n>.mcap`).
fn episode_of(dir: &Path, pid: i32) -> Option<PathBuf> {
    let tag = format!("-{pid}-");
    std::fs::read_dir(dir)
        .ok()?
        .map_while(Result::ok)
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().contains(&tag))
        })
}

/// What the mcap crate reads of an episode, up to the first record it cannot parse.
struct Readable {
    /// Messages per topic.
    messages: BTreeMap<String, u64>,
    /// `seq` of each `/robot/state` message, in file order.
    state_seqs: Vec<u64>,
    /// Complete chunk records.
    chunks: usize,
    /// Whether the file ends in its summary and footer.
    indexed: bool,
}

fn read(path: &Path) -> Readable {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let options = Options::IgnoreEndMagic.into();
    let mut readable = Readable {
        messages: BTreeMap::new(),
        state_seqs: Vec::new(),
        chunks: mcap::read::LinearReader::new_with_options(&bytes, options)
            .expect("the file starts as MCAP")
            .map_while(Result::ok)
            .filter(|r| matches!(r, mcap::records::Record::Chunk { .. }))
            .count(),
        indexed: matches!(mcap::Summary::read(&bytes), Ok(Some(_))),
    };
    let stream = mcap::MessageStream::new_with_options(&bytes, options).expect("MCAP messages");
    for m in stream.map_while(Result::ok) {
        *readable
            .messages
            .entry(m.channel.topic.clone())
            .or_default() += 1;
        if m.channel.topic == "/robot/state" {
            let state: serde_json::Value =
                serde_json::from_slice(&m.data).expect("robot/state is JSON");
            readable
                .state_seqs
                .push(state["seq"].as_u64().expect("a seq"));
        }
    }
    readable
}

/// Asserts that the servo accepted chunks after `from_ns` and neither starved nor faulted since.
/// A `LinkLost` fault is the exception: it is the simulator (a normal process) starved of CPU
/// past `servo.watchdog_ms` on a loaded machine (`fault_link` covers it), not the recorder,
/// which has no part in the RTDE link; it is printed.
fn loop_unharmed(up: &Up, from_ns: u64, why: &str) {
    let accepted = up
        .of(EventKind::Accepted)
        .iter()
        .filter(|e| e.t_ns > from_ns)
        .count();
    assert!(
        accepted >= 3,
        "only {accepted} chunks accepted {why}; events {:?}; log:\n{}",
        up.kinds(),
        up.log()
    );
    assert!(
        first_after(up, from_ns, EventKind::Starved).is_none(),
        "starved {why}: events {:?}; log:\n{}",
        up.kinds(),
        up.log()
    );
    let (link, other): (Vec<_>, Vec<_>) = up
        .of(EventKind::Fault)
        .into_iter()
        .filter(|e| e.t_ns > from_ns)
        .partition(|e| e.reason == Reason::LinkLost.code());
    assert!(
        other.is_empty(),
        "faults {why}: {:?}; events {:?}; log:\n{}",
        other
            .iter()
            .map(|e| Reason::try_from(e.reason))
            .collect::<Vec<_>>(),
        up.kinds(),
        up.log()
    );
    if !link.is_empty() {
        println!(
            "{} LinkLost faults {why}: the simulator starved of CPU, not the recorder",
            link.len()
        );
    }
}

/// The deployment of both tests: scripted chunks, recorder chunks small enough that a few
/// seconds fill several.
fn start(test: &str, recorder: &str) -> (Up, Producer) {
    let mut up = Up::start(
        test,
        &[("policy", "backend = \"external\""), ("recorder", recorder)],
    );
    up.wait_all_ready();
    let mut policy = Producer::new(Duration::from_millis(30), STREAM_ACTION);
    up.run_for(RUN, Some(&mut policy));
    assert!(
        moving_after(&up, 0),
        "no chunk executed before the fault; events {:?}; log:\n{}",
        up.kinds(),
        up.log()
    );
    (up, policy)
}

/// Fault: kill -9 of flowrt-recorder mid-episode while chunks execute. Expected: the file written
/// so far opens with the mcap crate up to its last complete chunk (several chunks, every topic
/// of the loop, robot states in order) though it has no index; `flowrt episode recover` rewrites
/// it complete with the same messages; `flowrt up` reports the restart and the new recorder
/// writes a new episode, complete after the stop; the servo accepts chunks the whole time with
/// no `starved` and no fault; the run exits 0. Measured: kill -> the restarted recorder's
/// episode file exists (recording again), and how many robot states published before the kill
/// the killed file lacks (its unwritten chunk and queue).
#[test]
fn a_killed_recorder_leaves_its_episode_readable_to_the_last_chunk_and_is_restarted_while_chunks_run()
 {
    let test = "faults/recorder.rs: a_killed_recorder_leaves_its_episode_readable_to_the_last_chunk_and_is_restarted_while_chunks_run";
    let _one = one_at_a_time();
    let (mut up, mut policy) = start("rec_kill", "chunk_kib = 64");
    let rec = PathBuf::from(&up.config.recorder.directory);
    let killed = up.pid("recorder");
    let from_line = up.log_len();
    let t0 = up.kill9("recorder");

    let restarted = up.wait_up("recorder", from_line, Some(&mut policy));
    assert_ne!(restarted, killed, "the same recorder pid after the kill");
    up.until(
        Duration::from_secs(60),
        "the restarted recorder's episode file",
        Some(&mut policy),
        |_| episode_of(&rec, restarted).is_some(),
    );
    let recording = now_ns();
    Reaction::new("kill -9 flowrt-recorder mid-episode", test)
        .expected("file readable up to its last chunk (`flowrt episode recover` completes it); restarted by `flowrt up`, new episode; chunks accepted throughout, no starved, no fault")
        .measured(t0, recording)
        .append();
    up.run_for(Duration::from_secs(2), Some(&mut policy));
    loop_unharmed(&up, t0, "after the recorder's kill");

    let path = episode_of(&rec, killed).expect("the killed recorder's episode");
    let file = read(&path);
    println!(
        "killed episode: {} chunks readable, messages {:?}",
        file.chunks, file.messages
    );
    assert!(!file.indexed, "a killed recorder wrote an index");
    assert!(file.chunks >= 2, "{} complete chunks", file.chunks);
    for topic in TOPICS {
        assert!(
            file.messages.get(topic).is_some_and(|&n| n > 0),
            "no {topic} readable in the killed episode: {:?}",
            file.messages
        );
    }
    assert!(
        file.state_seqs.windows(2).all(|w| w[0] < w[1]),
        "robot states out of order in the killed episode"
    );
    let last = *file.state_seqs.last().expect("robot states");
    let missing = up
        .states
        .iter()
        .filter(|p| p.state.seq > last && p.publish_ns < t0)
        .count();
    println!("the killed episode lacks the last {missing} robot states published before the kill");

    let fixed = up.dir.path().join("recovered.mcap");
    let out = command("flowrt")
        .args(["episode", "recover"])
        .arg(&path)
        .arg("--out")
        .arg(&fixed)
        .output()
        .expect("flowrt episode recover runs");
    assert!(
        out.status.success(),
        "recover: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let recovered = read(&fixed);
    assert!(recovered.indexed, "the recovered episode has no index");
    assert_eq!(recovered.messages, file.messages, "recover lost messages");

    let status = up.stop();
    assert!(
        status.success(),
        "flowrt up exited {status}; log:\n{}",
        up.log()
    );
    let next = read(&episode_of(&rec, restarted).expect("the new episode"));
    assert!(
        next.indexed,
        "the restarted recorder's episode is incomplete"
    );
    assert!(
        next.messages.get("/robot/state").is_some_and(|&n| n > 0),
        "the restarted recorder recorded no robot state: {:?}",
        next.messages
    );
}

/// A tmpfs mounted on a temp dir, unmounted (lazily, should a process still hold a file) on drop.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// Mounts a tmpfs of `size` (`mount -o size=`); Err says why not (not root, no mount
    /// namespace rights).
    fn mount(size: &str) -> Result<Tmpfs, String> {
        let dir = tempfile::tempdir().map_err(|e| format!("a temp dir: {e}"))?;
        let target = CString::new(dir.path().as_os_str().as_bytes()).expect("a path without NUL");
        let options = CString::new(format!("size={size}")).expect("no NUL");
        // SAFETY: valid NUL-terminated strings that outlive the call.
        let rc = unsafe {
            libc::mount(
                c"tmpfs".as_ptr(),
                target.as_ptr(),
                c"tmpfs".as_ptr(),
                0,
                options.as_ptr().cast(),
            )
        };
        if rc != 0 {
            return Err(format!(
                "mount -t tmpfs -o size={size} tmpfs {}: {}",
                dir.path().display(),
                std::io::Error::last_os_error()
            ));
        }
        Ok(Tmpfs { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Writes zeros into `fill` until the file system is full.
    fn fill(&self) -> u64 {
        let mut f = std::fs::File::create(self.path().join("fill")).expect("creating the filler");
        let block = vec![0u8; 1 << 20];
        let mut written = 0;
        loop {
            match f.write(&block) {
                Ok(0) => return written,
                Ok(n) => written += n as u64,
                Err(e) if e.raw_os_error() == Some(libc::ENOSPC) => return written,
                Err(e) => panic!("filling the tmpfs: {e}"),
            }
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let target = CString::new(self.path().as_os_str().as_bytes()).expect("a path without NUL");
        // SAFETY: a valid NUL-terminated path; MNT_DETACH has no other preconditions.
        unsafe { libc::umount2(target.as_ptr(), libc::MNT_DETACH) };
    }
}

/// Fault: the recorder's disk (`recorder.directory` on a 128 MiB tmpfs) fills up mid-episode:
/// the test writes a file until ENOSPC. Expected: the recorder logs one error naming the episode
/// file, the OS error (No space left on device) and the fix (free space, `recorder.directory`),
/// stops recording and keeps running (same pid, no restart, no crash loop); `flowrt up`'s status
/// line says recording STOPPED; the servo keeps publishing its state and accepting chunks
/// after the report, without `starved` or a fault; the run exits 0. Skips, saying why, where
/// no tmpfs can be mounted (not root). Measured: disk full -> the error in the log.
#[test]
fn a_full_disk_stops_recording_with_a_clear_error_while_the_pipeline_runs_on() {
    let test = "faults/recorder.rs: a_full_disk_stops_recording_with_a_clear_error_while_the_pipeline_runs_on";
    let _one = one_at_a_time();
    let disk = match Tmpfs::mount("128m") {
        Ok(disk) => disk,
        Err(why) => {
            println!(
                "SKIPPED {test}: cannot mount a small disk for the recorder ({why}); run as root"
            );
            return;
        }
    };
    let recorder = format!(
        "directory = \"{}\"\nframe_every = 10\nchunk_kib = 64",
        disk.path().display()
    );
    let (mut up, mut policy) = start("rec_full", &recorder);
    let pid = up.pid("recorder");
    let episode = episode_of(disk.path(), pid).expect("the recorder's episode on the small disk");

    let from_line = up.log_len();
    let filled = disk.fill();
    let t0 = now_ns();
    let error = up.until_log(Duration::from_secs(30), from_line, Some(&mut policy), |l| {
        l.contains("cannot write")
    });
    let reported = now_ns();
    println!("disk full after {filled} more bytes; the recorder: {error}");
    for part in [
        episode.display().to_string(),
        "No space left on device".into(),
        "recorder.directory".into(),
        "recording stopped".into(),
    ] {
        assert!(error.contains(&part), "the error lacks {part:?}: {error}");
    }
    Reaction::new("recorder's disk full mid-episode (tmpfs, flowrt up)", test)
        .expected("file, ENOSPC and fix logged, recording STOPPED in the status line; the recorder keeps running, chunks accepted, no starved, no fault")
        .measured(t0, reported)
        .append();

    up.until_log(Duration::from_secs(30), from_line, Some(&mut policy), |l| {
        l.contains("recording STOPPED")
    });
    up.run_for(RUN, Some(&mut policy));
    loop_unharmed(&up, reported, "after the disk filled");
    let states = up.states.iter().filter(|p| p.publish_ns > reported).count();
    assert!(states > 100, "{states} robot states after the disk filled");
    let log = up.log();
    let after: Vec<&str> = log.lines().skip(from_line).collect();
    assert!(
        !after.iter().any(|l| l.contains("recorder exited")),
        "the recorder died on the full disk; log:\n{log}"
    );
    assert_eq!(up.pid("recorder"), pid, "the recorder was restarted");
    assert_eq!(
        after.iter().filter(|l| l.contains("cannot write")).count(),
        1,
        "the write error was not reported once; log:\n{log}"
    );
    let status = up.stop();
    assert!(status.success(), "flowrt up exited {status}; log:\n{log}");
}
