//! Action chunks from the policy and the servo's requests for them.

use iceoryx2::prelude::ZeroCopySend;

use super::CONTRACT_VERSION;

/// Largest chunk the contract carries (h_a <= this, checked by the config).
pub const MAX_ACTIONS: usize = 32;

/// Values per action: TCP delta `[dx, dy, dz]` in metres, a rotation delta `[r1, r2, r3]` in
/// radians (Euler XYZ or rotation vector, by `robot.rotation`), and the absolute gripper width in
/// metres.
pub const ACTION_DIM: usize = 7;

/// Timing the producer of a chunk or a flow reports about itself, CLOCK_MONOTONIC ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("flowrt::ProducerTiming")]
#[repr(C)]
pub struct ProducerTiming {
    /// `seq` of the [`InferRequest`] this answers (0 when free-running).
    pub request_seq: u64,
    /// When the producer started working on it.
    pub start_ns: u64,
    /// When the producer finished (just before publishing).
    pub end_ns: u64,
}

/// A chunk of `len` relative TCP actions, action k due at `t_obs_ns + (k + 1) * dt_ns`.
///
/// The servo accepts or rejects a chunk whole; see `runtime::schedule`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::ActionChunk")]
#[repr(C)]
pub struct ActionChunk {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// Number of valid rows in `actions`.
    pub len: u32,
    /// Names the chunk in the servo's events. The servo orders chunks by the request they answer
    /// and their observation (`schedule::ChunkOrder`); only between chunks of one observation
    /// does the higher id count as newer, so a producer may restart its ids.
    pub chunk_id: u64,
    /// `seq` of the newest agent-view frame the policy used.
    pub obs_seq: u64,
    /// Capture time of that frame: the anchor of the chunk's timeline.
    pub t_obs_ns: u64,
    /// Period between actions (`cadence.action_dt`).
    pub dt_ns: u64,
    /// How long the producer took.
    pub timing: ProducerTiming,
    /// The actions; rows past `len` are ignored.
    pub actions: [[f64; ACTION_DIM]; MAX_ACTIONS],
}
const _: () = assert!(size_of::<ActionChunk>() == 64 + 8 * ACTION_DIM * MAX_ACTIONS);
const _: () = assert!(align_of::<ActionChunk>() == 8);

/// [`ActionChunk::push`] on a chunk that already holds [`MAX_ACTIONS`] actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("an action chunk holds at most {MAX_ACTIONS} actions")]
pub struct ChunkFull;

impl Default for ActionChunk {
    fn default() -> Self {
        Self {
            contract: CONTRACT_VERSION,
            len: 0,
            chunk_id: 0,
            obs_seq: 0,
            t_obs_ns: 0,
            dt_ns: 0,
            timing: ProducerTiming::default(),
            actions: [[0.0; ACTION_DIM]; MAX_ACTIONS],
        }
    }
}

impl ActionChunk {
    /// Number of actions.
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// Whether the chunk holds no action.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The valid actions; a `len` beyond [`MAX_ACTIONS`] (a corrupt message) is clamped.
    pub fn actions(&self) -> &[[f64; ACTION_DIM]] {
        &self.actions[..self.len().min(MAX_ACTIONS)]
    }

    /// Appends one action.
    pub fn push(&mut self, action: [f64; ACTION_DIM]) -> Result<(), ChunkFull> {
        let slot = self.actions.get_mut(self.len as usize).ok_or(ChunkFull)?;
        *slot = action;
        self.len += 1;
        Ok(())
    }

    /// When action `k` is due, CLOCK_MONOTONIC ns.
    pub const fn due_ns(&self, k: usize) -> u64 {
        self.t_obs_ns + (k as u64 + 1) * self.dt_ns
    }
}

/// The servo's request for the next chunk, sent early enough that it arrives in time.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::InferRequest")]
#[repr(C)]
pub struct InferRequest {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    #[doc(hidden)]
    pub _pad: u32,
    /// Request counter, +1 per request; answers carry it back.
    pub seq: u64,
    /// When the servo sent it.
    pub request_ns: u64,
    /// When the servo runs out of actions unless a successor is accepted.
    pub needed_by_ns: u64,
    /// The chunk being executed (0 when none).
    pub current_chunk_id: u64,
}
const _: () = assert!(size_of::<InferRequest>() == 40 && align_of::<InferRequest>() == 8);

impl Default for InferRequest {
    fn default() -> Self {
        Self {
            contract: CONTRACT_VERSION,
            _pad: 0,
            seq: 0,
            request_ns: 0,
            needed_by_ns: 0,
            current_chunk_id: 0,
        }
    }
}
