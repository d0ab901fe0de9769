//! Flow samples from the predictor: checked, matched to the policy's observation, decoded to
//! probabilities.

use flowrt_runtime::msg::{CONTRACT_VERSION, FlowEncoding, FlowHeader, UnknownCode};

/// Why a flow sample cannot be used; it is skipped and counted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FlowError {
    #[error(
        "flow written with contract version {found}, this service speaks {CONTRACT_VERSION}: run a predictor of the same flowrt version"
    )]
    Contract { found: u32 },
    #[error(transparent)]
    Encoding(#[from] UnknownCode),
    #[error(
        "flow holds {found} masks of {height}x{width}, the policy expects {expected} of {expected_height}x{expected_width} (cadence.h_f and the predictor preset's mask size): run predictor and policy with one config"
    )]
    Shape {
        found: u32,
        height: u32,
        width: u32,
        expected: usize,
        expected_height: usize,
        expected_width: usize,
    },
    #[error("flow payload holds {found} bytes, its header describes {needed}")]
    Truncated { found: usize, needed: usize },
}

/// Whether a flow with `header` and `payload_len` bytes fits a policy built for `h_f` masks of
/// `hw` = (height, width).
pub fn check(
    header: &FlowHeader,
    payload_len: usize,
    h_f: usize,
    hw: (usize, usize),
) -> Result<(), FlowError> {
    if header.contract != CONTRACT_VERSION {
        return Err(FlowError::Contract {
            found: header.contract,
        });
    }
    FlowEncoding::try_from(header.encoding)?;
    let found_hw = (header.height as usize, header.width as usize);
    if header.h_f as usize != h_f || found_hw != hw {
        return Err(FlowError::Shape {
            found: header.h_f,
            height: header.height,
            width: header.width,
            expected: h_f,
            expected_height: hw.0,
            expected_width: hw.1,
        });
    }
    if payload_len < header.payload_len() {
        return Err(FlowError::Truncated {
            found: payload_len,
            needed: header.payload_len(),
        });
    }
    Ok(())
}

/// Whether `header` answers the trigger: a request (`request_seq > 0`) is answered by the flow of
/// that or a later request (the predictor coalesces too); a free-running trigger by the flow of the
/// observation `obs_seq` or a newer one.
pub fn answers(header: &FlowHeader, request_seq: u64, obs_seq: u64) -> bool {
    if request_seq > 0 {
        header.request_seq >= request_seq
    } else {
        header.obs_seq >= obs_seq
    }
}

/// Appends the masks of a checked flow to `out` as probabilities in 0..=1.
pub fn decode(header: &FlowHeader, payload: &[u8], out: &mut Vec<f32>) {
    let scale = if header.encoding == FlowEncoding::Probability8.code() {
        1.0 / 255.0
    } else {
        1.0
    };
    out.extend(
        payload[..header.payload_len()]
            .iter()
            .map(|&v| f32::from(v) * scale),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(h_f: u32) -> FlowHeader {
        FlowHeader {
            h_f,
            height: 2,
            width: 2,
            obs_seq: 7,
            request_seq: 3,
            ..Default::default()
        }
    }

    #[test]
    fn a_flow_of_another_shape_is_named_and_rejected() {
        assert_eq!(check(&header(16), 64, 16, (2, 2)), Ok(()));
        let e = check(&header(8), 32, 16, (2, 2)).unwrap_err();
        assert!(e.to_string().contains("expects 16 of 2x2"), "{e}");
        // The right count at another resolution: the flow CNN would take it and compute nonsense.
        let e = check(&header(16), 64, 16, (4, 1)).unwrap_err();
        assert!(
            e.to_string()
                .contains("16 masks of 2x2, the policy expects 16 of 4x1"),
            "{e}"
        );
        assert!(matches!(
            check(&header(16), 10, 16, (2, 2)),
            Err(FlowError::Truncated { .. })
        ));
        let odd = FlowHeader {
            encoding: 9,
            ..header(16)
        };
        assert!(matches!(
            check(&odd, 64, 16, (2, 2)),
            Err(FlowError::Encoding(_))
        ));
    }

    #[test]
    fn requests_match_by_request_seq_free_running_by_obs_seq() {
        let h = header(16);
        assert!(answers(&h, 3, 99) && answers(&h, 2, 99) && !answers(&h, 4, 0));
        assert!(answers(&h, 0, 7) && !answers(&h, 0, 8));
    }

    #[test]
    fn probabilities_decode_to_unit_range() {
        let h = FlowHeader {
            encoding: FlowEncoding::Probability8.code(),
            ..header(1)
        };
        let mut out = Vec::new();
        decode(&h, &[0, 51, 255, 255, 7], &mut out);
        let want = [0.0, 0.2, 1.0, 1.0];
        assert_eq!(out.len(), want.len(), "only the header's h_f * h * w bytes");
        assert!(
            out.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
            "{out:?}"
        );
    }
}
