//! Commands to the recorder: where an episode starts and ends when a person decides it (a
//! teleoperator's button, `flowrt record`), instead of one file per recorder run.

use iceoryx2::prelude::ZeroCopySend;

use super::{CONTRACT_VERSION, wire_enum};

/// What the recorder is asked to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RecorderAction {
    /// Finish the open episode, if any, and open `episode-NNNNNN.mcap` for [`RecorderCommand::episode`].
    Start = 1,
    /// Finish the open episode.
    Stop = 2,
}
wire_enum!(RecorderAction, "RecorderCommand.action", [Start, Stop]);

/// Published on `recorder/control` by whoever decides where episodes start and end.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::RecorderCommand")]
#[repr(C)]
pub struct RecorderCommand {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// [`RecorderAction::code`].
    pub action: u32,
    /// Command counter of the sender.
    pub seq: u64,
    /// The episode's number: its file is `episode-NNNNNN.mcap` in `recorder.directory`, so the
    /// sender knows which file to wait for.
    pub episode: u64,
    /// When the command was sent.
    pub sent_ns: u64,
}
const _: () = assert!(size_of::<RecorderCommand>() == 32 && align_of::<RecorderCommand>() == 8);

impl RecorderCommand {
    /// A command of `action` for `episode`.
    pub fn new(action: RecorderAction, seq: u64, episode: u64, sent_ns: u64) -> Self {
        Self {
            contract: CONTRACT_VERSION,
            action: action.code(),
            seq,
            episode,
            sent_ns,
        }
    }

    /// The file the recorder writes commanded episode `episode` to, in `recorder.directory`.
    pub fn file_name(episode: u64) -> String {
        format!("episode-{episode:06}.mcap")
    }
}
