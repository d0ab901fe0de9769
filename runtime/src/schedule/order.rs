//! Which chunk is newer, judged on the servo's own timeline: the requests it issued and the
//! observation clock, never a counter that a publisher restarts. A restarted policy (or a second
//! publisher, e.g. the Python node) answers the next request and is taken at once; a chunk id
//! near `u64::MAX` orders nothing beyond its own observation.

use crate::msg::ActionChunk;

/// Where the last accepted chunk stands, and how far this servo's requests have gone.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ChunkOrder {
    /// The newest request this servo issued (`InferRequest::seq`).
    pub issued: u64,
    /// The newest request an accepted chunk answered (0: none).
    answered: u64,
    /// Observation time and id of the last accepted chunk.
    last: Option<(u64, u64)>,
}

impl ChunkOrder {
    /// Whether `chunk` is newer than every chunk accepted so far: it answers a request this servo
    /// issued and no accepted chunk answered yet, or (free-running, or another answer to the
    /// newest request) it was observed later, or from the same observation with a higher id.
    pub fn admits(&self, chunk: &ActionChunk) -> bool {
        let request = chunk.timing.request_seq;
        if request > self.issued {
            // An earlier servo's request (it restarted), or garbage.
            return false;
        }
        if request != 0 && request != self.answered {
            return request > self.answered;
        }
        self.last
            .is_none_or(|last| (chunk.t_obs_ns, chunk.chunk_id) > last)
    }

    /// Records `chunk` as the newest accepted one.
    pub fn accept(&mut self, chunk: &ActionChunk) {
        self.answered = self.answered.max(chunk.timing.request_seq);
        self.last = Some((chunk.t_obs_ns, chunk.chunk_id));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(request_seq: u64, t_obs_ns: u64, chunk_id: u64) -> ActionChunk {
        let mut c = ActionChunk {
            chunk_id,
            t_obs_ns,
            ..ActionChunk::default()
        };
        c.timing.request_seq = request_seq;
        c
    }

    #[test]
    fn a_restarted_publisher_is_taken_on_the_next_request_whatever_its_ids() {
        let mut order = ChunkOrder::default();
        for k in 1..=500 {
            order.issued = k;
            let c = chunk(k, k * 400, k);
            assert!(order.admits(&c));
            order.accept(&c);
        }
        order.issued = 501;
        // Its ids start at 1 again: it answers request 501, observed later.
        assert!(order.admits(&chunk(501, 501 * 400, 1)));
        // An answer to an older request, or to one never issued, is not newer.
        assert!(!order.admits(&chunk(499, 501 * 400, 2)));
        assert!(!order.admits(&chunk(502, 501 * 400, 2)));
        // Another answer to the newest request is newer only if observed later.
        assert!(!order.admits(&chunk(500, 500 * 400, 2)));
        assert!(order.admits(&chunk(500, 500 * 400 + 1, 2)));
    }

    #[test]
    fn free_running_chunks_are_ordered_by_observation_then_id() {
        let mut order = ChunkOrder::default();
        let near_max = chunk(0, 1_000, u64::MAX - 1);
        assert!(order.admits(&near_max));
        order.accept(&near_max);
        // It does not lock anyone out: the next observation is newer, whatever its id.
        assert!(order.admits(&chunk(0, 1_001, 1)));
        // From the same observation only a higher id is newer; an older observation never is.
        assert!(order.admits(&chunk(0, 1_000, u64::MAX)));
        assert!(!order.admits(&chunk(0, 1_000, 5)));
        assert!(!order.admits(&chunk(0, 999, u64::MAX)));
    }

    #[test]
    fn a_restarted_servo_refuses_answers_to_its_predecessors_requests() {
        let mut order = ChunkOrder::default();
        order.issued = 3;
        assert!(!order.admits(&chunk(4_000, 10, 4_000)));
        assert!(order.admits(&chunk(3, 10, 4_001)));
    }
}
