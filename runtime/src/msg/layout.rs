//! The contract's memory layout as data: what another language's twin of the types must match.
//!
//! Python (`python/flowrt`) declares the same types with ctypes; `flowrt-contract` prints this
//! layout as JSON and the Python layout check compares every size, alignment, field offset, type
//! name, enum code and topic setting against it, so a Rust change without its twin fails CI.
//!
//! ```
//! use flowrt_runtime::msg::layout;
//! let stamp = layout::types().into_iter().find(|t| t.type_name == "flowrt::Stamp").unwrap();
//! assert_eq!((stamp.size, stamp.fields[1].name, stamp.fields[1].offset), (16, "publish_ns", 8));
//! ```

use iceoryx2::prelude::ZeroCopySend;

use super::{
    ActionChunk, CameraId, EventKind, FlowEncoding, FlowHeader, FrameHeader, InferRequest,
    PixelFormat, ProducerTiming, Reason, RecorderAction, RecorderCommand, RobotState, ServoEvent,
    Stamp, WorldObject, WorldState,
};

/// One field of a message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name as declared (the Python twin uses the same).
    pub name: &'static str,
    /// Byte offset from the start of the type.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
}

/// One `#[repr(C)]` message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeLayout {
    /// The iceoryx2 type name both sides register services with.
    pub type_name: &'static str,
    /// Size in bytes.
    pub size: usize,
    /// Alignment in bytes.
    pub align: usize,
    /// Fields in declaration order.
    pub fields: Vec<FieldLayout>,
}

/// One wire enum: its variants' names and codes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnumLayout {
    /// The Rust enum's name.
    pub name: &'static str,
    /// `(variant, code)` in code order.
    pub variants: Vec<(String, u32)>,
}

/// Size of the field `f` selects; only its type matters.
const fn field_size<T, F>(_f: fn(&T) -> &F) -> usize {
    size_of::<F>()
}

macro_rules! layout {
    ($ty:ty, [$($field:ident),+ $(,)?]) => {
        TypeLayout {
            // SAFETY: type_name only returns the static string of `#[type_name]`.
            type_name: unsafe { <$ty as ZeroCopySend>::type_name() },
            size: size_of::<$ty>(),
            align: align_of::<$ty>(),
            fields: vec![$(FieldLayout {
                name: stringify!($field),
                offset: core::mem::offset_of!($ty, $field),
                size: field_size(|v: &$ty| &v.$field),
            }),+],
        }
    };
}

/// Every message type of the contract.
pub fn types() -> Vec<TypeLayout> {
    vec![
        layout!(Stamp, [seq, publish_ns]),
        layout!(
            FrameHeader,
            [
                contract,
                camera,
                format,
                width,
                height,
                stride_bytes,
                seq,
                capture_ns,
                publish_ns
            ]
        ),
        layout!(
            FlowHeader,
            [
                contract,
                encoding,
                h_f,
                height,
                width,
                _pad,
                seq,
                obs_seq,
                t_obs_ns,
                request_seq,
                infer_start_ns,
                infer_end_ns
            ]
        ),
        layout!(ProducerTiming, [request_seq, start_ns, end_ns]),
        layout!(
            ActionChunk,
            [
                contract, len, chunk_id, obs_seq, t_obs_ns, dt_ns, timing, actions
            ]
        ),
        layout!(
            InferRequest,
            [
                contract,
                _pad,
                seq,
                request_ns,
                needed_by_ns,
                current_chunk_id
            ]
        ),
        layout!(
            RobotState,
            [
                contract,
                robot_mode,
                safety_mode,
                runtime_state,
                safety_status_bits,
                action_index,
                seq,
                host_ns,
                controller_time_s,
                tcp_pose,
                tcp_speed,
                q,
                qd,
                target_pose,
                gripper_width_m,
                gripper_target_m,
                speed_scaling,
                chunk_id,
                wake_latency_ns
            ]
        ),
        layout!(
            ServoEvent,
            [contract, kind, reason, _pad, seq, t_ns, chunk_id, value]
        ),
        layout!(RecorderCommand, [contract, action, seq, episode, sent_ns]),
        layout!(WorldObject, [label, on_table, x_m, y_m, yaw_rad, base_z_m]),
        layout!(
            WorldState,
            [
                contract,
                task,
                len,
                success,
                distance_to_goal_m,
                capture_ns,
                robot_seq,
                robot_host_ns,
                objects
            ]
        ),
    ]
}

fn variants<E: Copy + core::fmt::Debug>(all: &[E], code: fn(E) -> u32) -> Vec<(String, u32)> {
    all.iter().map(|&v| (format!("{v:?}"), code(v))).collect()
}

/// Every enum carried as a `u32` code.
pub fn enums() -> Vec<EnumLayout> {
    vec![
        EnumLayout {
            name: "CameraId",
            variants: variants(CameraId::ALL, CameraId::code),
        },
        EnumLayout {
            name: "PixelFormat",
            variants: variants(PixelFormat::ALL, PixelFormat::code),
        },
        EnumLayout {
            name: "FlowEncoding",
            variants: variants(FlowEncoding::ALL, FlowEncoding::code),
        },
        EnumLayout {
            name: "EventKind",
            variants: variants(EventKind::ALL, EventKind::code),
        },
        EnumLayout {
            name: "Reason",
            variants: variants(Reason::ALL, Reason::code),
        },
        EnumLayout {
            name: "RecorderAction",
            variants: variants(RecorderAction::ALL, RecorderAction::code),
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_each_type_without_gaps() {
        // Explicit `_pad` fields mean no implicit padding: a twin that lists the same fields
        // cannot disagree on a hidden gap.
        for t in types() {
            let mut end = 0;
            for f in &t.fields {
                assert_eq!(f.offset, end, "{}.{} leaves a gap", t.type_name, f.name);
                end = f.offset + f.size;
            }
            assert_eq!(end, t.size, "{} has trailing padding", t.type_name);
        }
    }

    #[test]
    fn reason_codes_are_listed_by_name() {
        let reason = enums().into_iter().find(|e| e.name == "Reason").unwrap();
        assert!(reason.variants.contains(&("NonFinite".to_owned(), 1)));
    }
}
