//! Inference latency in an HdrHistogram, logged every few seconds and summarised at exit.

use std::fmt;

use flowrt_runtime::health::Health;
use hdrhistogram::Histogram;

/// Percentiles of the latencies recorded so far, ms.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LatencySummary {
    /// Inferences recorded.
    pub count: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Slowest, ms.
    pub max_ms: f64,
}

impl fmt::Display for LatencySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "n={} p50_ms={:.2} p99_ms={:.2} max_ms={:.2}",
            self.count, self.p50_ms, self.p99_ms, self.max_ms
        )
    }
}

/// Records one latency per inference and reports every `period_ns`.
#[derive(Debug)]
pub struct LatencyLog {
    service: &'static str,
    histogram: Histogram<u64>,
    period_ns: u64,
    next_report_ns: u64,
}

impl LatencyLog {
    /// Reports `service`'s latencies every `period_ns`, the first one a period after `now_ns`.
    pub fn new(service: &'static str, period_ns: u64, now_ns: u64) -> Self {
        Self {
            service,
            // 1 us to 1000 s at 3 significant digits: fixed bounds, so recording never allocates.
            histogram: Histogram::new_with_bounds(1_000, 1_000_000_000_000, 3)
                .expect("constant histogram bounds are valid"),
            period_ns,
            next_report_ns: now_ns.saturating_add(period_ns),
        }
    }

    /// Records one inference that took `latency_ns` (clamped into the histogram's range).
    pub fn record(&mut self, latency_ns: u64) {
        self.histogram.saturating_record(latency_ns.max(1_000));
    }

    /// Logs the summary, and sends it as the service's status line (`flowrt up` shows the p50),
    /// when a period has passed since the last report.
    pub fn maybe_report(&mut self, now_ns: u64, health: &mut Health) {
        if now_ns >= self.next_report_ns {
            self.next_report_ns = now_ns.saturating_add(self.period_ns);
            if !self.histogram.is_empty() {
                let summary = self.summary();
                tracing::info!(service = self.service, latency = %summary, "inference latency");
                health.status(&summary.to_string());
            }
        }
    }

    /// Everything recorded so far.
    pub fn summary(&self) -> LatencySummary {
        let ms = |ns: u64| ns as f64 / 1e6;
        let h = &self.histogram;
        LatencySummary {
            count: h.len(),
            p50_ms: ms(h.value_at_quantile(0.5)),
            p99_ms: ms(h.value_at_quantile(0.99)),
            max_ms: ms(h.max()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_follows_the_recorded_latencies() {
        let mut log = LatencyLog::new("test", 1_000_000_000, 0);
        for ms in 1..=100u64 {
            log.record(ms * 1_000_000);
        }
        let s = log.summary();
        assert_eq!(s.count, 100);
        assert!((s.p50_ms - 50.0).abs() < 0.1, "{s}");
        assert!((s.p99_ms - 99.0).abs() < 0.1, "{s}");
        assert!((s.max_ms - 100.0).abs() < 0.1, "{s}");
    }
}
