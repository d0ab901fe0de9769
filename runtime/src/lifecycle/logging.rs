//! Logging that fits where the process runs: `tracing` to stderr, filtered by `RUST_LOG`
//! (default `info`); colours only on a terminal; under systemd (stderr is the journal stream
//! `$JOURNAL_STREAM` names) each line starts with its syslog priority (`<4>` for a warning, as
//! sd-daemon(3) describes), so journald files it with that priority and
//! `journalctl -u flowrt-servo -p warning` finds the warnings.

use std::fmt;
use std::io::IsTerminal;
use std::os::fd::AsRawFd;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::FmtContext;
use tracing_subscriber::fmt::format::{FormatEvent, FormatFields, Writer};
use tracing_subscriber::registry::LookupSpan;

/// Where stderr goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sink {
    /// A terminal: colours and timestamps.
    Terminal,
    /// A file or pipe: plain text, no escape codes.
    Plain,
    /// systemd's journal: plain text with a priority prefix, no timestamp (journald adds one).
    Journal,
}

impl Sink {
    /// What stderr is now.
    pub fn detect() -> Self {
        let stderr = std::io::stderr();
        if journal_stream_is(stderr.as_raw_fd()) {
            Sink::Journal
        } else if stderr.is_terminal() {
            Sink::Terminal
        } else {
            Sink::Plain
        }
    }
}

/// Sets up the process's logging once; later calls do nothing.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(filter);
    // An earlier call (a test, a tool that set its own) already installed one: keep it.
    let _ = match Sink::detect() {
        Sink::Terminal => builder.with_ansi(true).try_init(),
        Sink::Plain => builder.with_ansi(false).try_init(),
        Sink::Journal => builder.with_ansi(false).event_format(Journal).try_init(),
    };
}

/// Whether `fd` is the stream `$JOURNAL_STREAM` (`DEVICE:INODE`) names.
fn journal_stream_is(fd: i32) -> bool {
    let Some(value) = std::env::var_os("JOURNAL_STREAM") else {
        return false;
    };
    let Some((dev, ino)) = value.to_str().and_then(|v| v.split_once(':')) else {
        return false;
    };
    // SAFETY: fstat writes into the zeroed struct we own; fd is ours.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(fd, &mut st) } != 0 {
        return false;
    }
    dev.parse() == Ok(st.st_dev) && ino.parse() == Ok(st.st_ino)
}

/// syslog's priority of a level (sd-daemon(3)).
pub fn priority(level: Level) -> u8 {
    match level {
        Level::ERROR => 3,
        Level::WARN => 4,
        Level::INFO => 6,
        Level::DEBUG | Level::TRACE => 7,
    }
}

/// `<PRIORITY>target: message key=value`.
struct Journal;

impl<S, N> FormatEvent<S, N> for Journal
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        let meta = event.metadata();
        write!(writer, "<{}>{}: ", priority(*meta.level()), meta.target())?;
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warnings_and_errors_keep_their_syslog_priority() {
        assert_eq!(priority(Level::ERROR), 3);
        assert_eq!(priority(Level::WARN), 4);
        assert_eq!(priority(Level::INFO), 6);
    }

    /// A shared buffer the test subscriber writes into.
    #[derive(Clone, Default)]
    struct Buffer(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

    impl std::io::Write for Buffer {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_warning_reaches_the_journal_with_its_priority_and_no_escape_codes() {
        let buffer = Buffer::default();
        let sink = buffer.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_writer(move || sink.clone())
            .with_ansi(false)
            .event_format(Journal)
            .finish();
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!(chunk = 3, "rejected");
            tracing::info!("ready");
        });
        let text = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
        let target = module_path!();
        assert_eq!(
            text,
            format!("<4>{target}: rejected chunk=3\n<6>{target}: ready\n")
        );
    }

    #[test]
    fn the_journal_is_recognised_by_its_device_and_inode_only() {
        let file = tempfile::tempfile().unwrap();
        let fd = file.as_raw_fd();
        // SAFETY: as above.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::fstat(fd, &mut st) }, 0);
        // SAFETY: tests in this module are the only ones that touch JOURNAL_STREAM.
        unsafe { std::env::set_var("JOURNAL_STREAM", format!("{}:{}", st.st_dev, st.st_ino)) };
        assert!(journal_stream_is(fd));
        unsafe { std::env::set_var("JOURNAL_STREAM", format!("{}:{}", st.st_dev, st.st_ino + 1)) };
        assert!(!journal_stream_is(fd));
        unsafe { std::env::remove_var("JOURNAL_STREAM") };
        assert!(!journal_stream_is(fd));
    }
}
