//! A moving estimate of the inference latency (request sent -> chunk accepted).

/// Rises at once to a slower sample and decays slowly towards faster ones, so the successor is
/// requested early enough after a slow inference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LatencyEstimate {
    estimate_ns: Option<f64>,
}

/// Weight of a faster sample.
const DECAY: f64 = 0.1;

impl LatencyEstimate {
    /// Adds one measured latency `[ns]`.
    pub fn add(&mut self, sample_ns: u64) {
        let s = sample_ns as f64;
        self.estimate_ns = Some(match self.estimate_ns {
            Some(e) if s < e => e + DECAY * (s - e),
            _ => s,
        });
    }

    /// The estimate `[ns]`; 0 before the first sample.
    pub fn ns(&self) -> u64 {
        self.estimate_ns.unwrap_or(0.0) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rises_at_once_and_decays_slowly() {
        let mut e = LatencyEstimate::default();
        assert_eq!(e.ns(), 0);
        e.add(100);
        e.add(300);
        assert_eq!(e.ns(), 300);
        e.add(100);
        assert_eq!(e.ns(), 280);
    }
}
