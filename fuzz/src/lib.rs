//! What the fuzz targets share: a reader of fuzz bytes as typed values, and the layout of the
//! chunk target's input (so `make_seeds` writes inputs that `chunk_plan` reads as intended).

/// Reads typed values from the fuzz input, little-endian; past its end every value reads as zero,
/// so every input is a complete test case.
pub struct Bytes<'a> {
    data: &'a [u8],
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data }
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = N.min(self.data.len());
        out[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        out
    }

    pub fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }

    pub fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.take())
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }

    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }

    pub fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }

    /// What is left.
    pub fn rest(&self) -> &'a [u8] {
        self.data
    }
}

/// The chunk target's input, field by field, in the order it is read (see `chunk_plan.rs`).
pub mod chunk_input {
    /// The anchor pose is read from the input (6 raw f64, UR's `[x, y, z, rx, ry, rz]`), not
    /// the configured home pose.
    pub const RAW_ANCHOR: u8 = 1 << 0;
    /// `dt_ns` is a raw u64, not the configured action period.
    pub const RAW_DT: u8 = 1 << 1;
    /// `t_obs_ns` is a raw u64, not `now - offset`.
    pub const RAW_T_OBS: u8 = 1 << 2;
    /// `contract` is a raw u32, not `CONTRACT_VERSION`.
    pub const RAW_CONTRACT: u8 = 1 << 3;
    /// The actions are raw f64, not i16 scaled to a little past the step and gripper limits.
    pub const RAW_ACTIONS: u8 = 1 << 4;
    /// A chunk was accepted before this one (its request, observation offset and id follow).
    pub const ACCEPTED_BEFORE: u8 = 1 << 5;
    /// The measured joints are read from the input (6 raw f64), not the inverse kinematics of
    /// the anchor nearest a usual UR posture.
    pub const RAW_Q: u8 = 1 << 6;

    /// Writes an input: `flags`, then what they select, then `actions` (as i16 fractions of
    /// [`SCALE`] unless `RAW_ACTIONS`).
    pub struct Input {
        pub flags: u8,
        pub anchor: [f64; 6],
        pub q_now: [f64; 6],
        pub len: u32,
        pub dt_ns: u64,
        /// `now - t_obs` unless `RAW_T_OBS`, then `t_obs` itself.
        pub t_obs: u64,
        pub contract: u32,
        pub chunk_id: u64,
        pub request_seq: u64,
        pub issued: u64,
        /// `(request_seq, now - t_obs, chunk_id)` of the chunk accepted before.
        pub before: (u64, u64, u64),
        /// Extra time since the history's newest state `[ns]`.
        pub now_offset_ns: u32,
        pub actions: Vec<[f64; 7]>,
    }

    /// Scaled actions: `i16::MAX` is this fraction of the limit, so the fuzzer reaches both sides
    /// of every limit.
    pub const SCALE: f64 = 1.25;

    impl Input {
        pub fn to_bytes(&self, max_step_m: f64, max_step_rad: f64, gripper_max_m: f64) -> Vec<u8> {
            let mut out = vec![self.flags];
            out.extend(self.now_offset_ns.to_le_bytes());
            if self.flags & RAW_ANCHOR != 0 {
                for v in self.anchor {
                    out.extend(v.to_le_bytes());
                }
            }
            if self.flags & RAW_Q != 0 {
                for v in self.q_now {
                    out.extend(v.to_le_bytes());
                }
            }
            out.extend(self.len.to_le_bytes());
            if self.flags & RAW_DT != 0 {
                out.extend(self.dt_ns.to_le_bytes());
            }
            out.extend(self.t_obs.to_le_bytes());
            if self.flags & RAW_CONTRACT != 0 {
                out.extend(self.contract.to_le_bytes());
            }
            out.extend(self.chunk_id.to_le_bytes());
            out.extend(self.request_seq.to_le_bytes());
            out.extend(self.issued.to_le_bytes());
            if self.flags & ACCEPTED_BEFORE != 0 {
                out.extend(self.before.0.to_le_bytes());
                out.extend(self.before.1.to_le_bytes());
                out.extend(self.before.2.to_le_bytes());
            }
            for a in &self.actions {
                for (k, &v) in a.iter().enumerate() {
                    if self.flags & RAW_ACTIONS != 0 {
                        out.extend(v.to_le_bytes());
                    } else {
                        let limit = limit_of(k, max_step_m, max_step_rad, gripper_max_m);
                        let q = (v / (limit * SCALE) * f64::from(i16::MAX)).round();
                        out.extend((q.clamp(-32767.0, 32767.0) as i16).to_le_bytes());
                    }
                }
            }
            out
        }
    }

    /// The limit a scaled action value `k` is a fraction of.
    pub fn limit_of(k: usize, max_step_m: f64, max_step_rad: f64, gripper_max_m: f64) -> f64 {
        match k {
            0..=2 => max_step_m,
            3..=5 => max_step_rad,
            _ => gripper_max_m,
        }
    }
}
