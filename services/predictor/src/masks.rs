//! Mask logits to the bytes of a `flow` sample, as `predictor.output` says.

use flowrt_runtime::msg::FlowEncoding;
use rt_config::FlowOutput;

/// How one logit becomes one byte.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MaskEncoder {
    /// 1 where the probability exceeds the threshold: `logit > ln(t / (1 - t))`.
    Binary { logit_threshold: f32 },
    /// The probability scaled to 0..=255.
    Probability,
}

impl MaskEncoder {
    /// The encoder `output` and `threshold` (a probability) describe.
    pub fn new(output: FlowOutput, threshold: f64) -> Self {
        match output {
            FlowOutput::Binary => Self::Binary {
                // t = 0 or 1 give -inf or +inf: every or no pixel set, as asked.
                logit_threshold: (threshold / (1.0 - threshold)).ln() as f32,
            },
            FlowOutput::Probability => Self::Probability,
        }
    }

    /// The encoding the flow header announces.
    pub fn encoding(&self) -> FlowEncoding {
        match self {
            Self::Binary { .. } => FlowEncoding::Binary,
            Self::Probability => FlowEncoding::Probability8,
        }
    }

    /// Writes one byte per logit into `out` (same length).
    pub fn encode(&self, logits: &[f32], out: &mut [u8]) {
        for (o, &l) in out.iter_mut().zip(logits) {
            *o = match *self {
                Self::Binary { logit_threshold } => u8::from(l > logit_threshold),
                Self::Probability => (255.0 / (1.0 + (-l).exp())).round() as u8,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_masks_threshold_the_probability() {
        let e = MaskEncoder::new(FlowOutput::Binary, 0.8);
        let mut out = [9u8; 3];
        // sigmoid(1.0) = 0.73, sigmoid(1.5) = 0.82.
        e.encode(&[-3.0, 1.0, 1.5], &mut out);
        assert_eq!(out, [0, 0, 1]);
        assert_eq!(e.encoding(), FlowEncoding::Binary);
    }

    #[test]
    fn probabilities_scale_to_a_byte() {
        let e = MaskEncoder::new(FlowOutput::Probability, 0.5);
        let mut out = [0u8; 3];
        e.encode(&[-100.0, 0.0, 100.0], &mut out);
        assert_eq!(out, [0, 128, 255]);
    }
}
