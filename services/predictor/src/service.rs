//! The predictor's loop: hold the newest agent frames, coalesce requests, predict, publish.

use std::fmt;
use std::time::Duration;

use flowrt_runtime::bus::{Bus, BusError, ReceivedSlice};
use flowrt_runtime::lifecycle::Process;
use flowrt_runtime::msg::{CONTRACT_VERSION, FlowHeader, FrameHeader, InferRequest, topic};
use flowrt_runtime::time::now_ns;
use rt_config::Trigger;

use super::masks::MaskEncoder;
use super::model::FlowModel;
use flowrt_infer::coalesce::Coalescer;
use flowrt_infer::latency::{LatencyLog, LatencySummary};
use flowrt_infer::skips::Skips;
use flowrt_infer::window::FrameWindow;

/// How long the loop sleeps on its trigger topic before it checks for shutdown again.
const IDLE_WAIT: Duration = Duration::from_millis(10);
/// How often the latency histogram is logged.
const REPORT_PERIOD_NS: u64 = 5_000_000_000;

/// What the predictor did, printed at exit.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Summary {
    /// Flows published.
    pub flows: u64,
    /// Requests received.
    pub requests: u64,
    /// Requests replaced by a newer one before they ran.
    pub coalesced: u64,
    /// Requests the bus overwrote before they were read.
    pub requests_lost: u64,
    /// Requests skipped: another contract version, or no frame yet.
    pub requests_skipped: u64,
    /// Frames skipped as unusable (size, format, contract).
    pub frames_skipped: u64,
    /// Frames the bus overwrote before they were read.
    pub frames_lost: u64,
    /// Inferences that failed.
    pub failed: u64,
    /// Inference latency.
    pub latency: LatencySummary,
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "flows={} requests={} coalesced={} requests_lost={} requests_skipped={} frames_skipped={} frames_lost={} failed={} {}",
            self.flows,
            self.requests,
            self.coalesced,
            self.requests_lost,
            self.requests_skipped,
            self.frames_skipped,
            self.frames_lost,
            self.failed,
            self.latency
        )
    }
}

/// Runs until SIGTERM or SIGINT; announces readiness once its ports are open.
pub fn run(process: &mut Process, mut model: FlowModel) -> Result<Summary, BusError> {
    let cfg = &process.config().clone();
    let stop = process.stop();
    let bus = Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-predictor")
        .create()?;
    let frames = bus
        .slice_subscriber::<FrameHeader>(topic::FRAMES_AGENT)
        .create()?;
    let requests = bus
        .subscriber::<InferRequest>(topic::INFER_REQUEST)
        .create()?;
    let (h_f, mask_h, mask_w) = model.mask_shape();
    let mask_len = h_f * mask_h * mask_w;
    let flow = bus
        .slice_publisher::<FlowHeader>(topic::FLOW)
        .max_len(mask_len)
        .create()?;
    let encoder = MaskEncoder::new(cfg.predictor.output, cfg.predictor.threshold);
    let spacing_ns = (cfg.cadence.action_dt_ms * 1e6) as u64;
    let trigger = cfg.predictor.model.trigger;

    // One borrowed slot stays free for the sample being received.
    let mut window = FrameWindow::new(topic::FRAMES_AGENT.max_borrowed - 1);
    let mut pending = Coalescer::default();
    let mut latency = LatencyLog::new("flowrt-predictor", REPORT_PERIOD_NS, now_ns());
    let mut frame_skips = Skips::new("agent frame");
    let mut request_skips = Skips::new("inference request");
    let (mut failed, mut last_obs_seq) = (0, 0);
    process.ready("");

    while !stop.requested() {
        process.health().watchdog();
        while let Some(frame) = frames.receive()? {
            match model.check_frame(frame.header(), frame.payload().len()) {
                Ok(()) => window.push(frame),
                Err(e) => frame_skips.skip(&e),
            }
        }
        while let Some(request) = requests.receive()? {
            if request.contract == CONTRACT_VERSION {
                pending.offer(*request);
            } else {
                request_skips.skip(&format_args!(
                    "contract version {} (this service speaks {CONTRACT_VERSION})",
                    request.contract
                ));
            }
        }
        let newest = window.newest().map(|f| f.header().seq);
        let request_seq = match trigger {
            Trigger::Request => pending.take().map(|r| r.seq),
            Trigger::Continuous => newest.filter(|&s| s > last_obs_seq).map(|_| 0),
        };
        let (Some(request_seq), Some(obs_seq)) = (request_seq, newest) else {
            if request_seq.is_some() {
                request_skips.skip(&"no agent frame has arrived yet");
            }
            stop.unless_stopping(match trigger {
                Trigger::Request => requests.wait(IDLE_WAIT),
                Trigger::Continuous => frames.wait(IDLE_WAIT),
            })?;
            latency.maybe_report(now_ns(), process.health());
            continue;
        };
        let start_ns = now_ns();
        let Some(steps) = window.select(obs_seq, model.h_o(), spacing_ns) else {
            continue;
        };
        let picked: Vec<&ReceivedSlice<FrameHeader>> =
            steps.iter().map(|&i| window.get(i)).collect();
        let t_obs_ns = picked.last().map_or(0, |f| f.header().capture_ns);
        match model.predict(&picked) {
            Ok(logits) => {
                let mut loan = flow.loan(mask_len)?;
                encoder.encode(&logits, loan.payload_mut());
                let end_ns = now_ns();
                *loan.header_mut() = FlowHeader {
                    encoding: encoder.encoding().code(),
                    h_f: h_f as u32,
                    height: mask_h as u32,
                    width: mask_w as u32,
                    obs_seq,
                    t_obs_ns,
                    request_seq,
                    infer_start_ns: start_ns,
                    infer_end_ns: end_ns,
                    ..Default::default()
                };
                loan.send()?;
                latency.record(end_ns - start_ns);
            }
            Err(e) => {
                failed += 1;
                tracing::error!(obs_seq, request_seq, "prediction failed: {e}");
            }
        }
        last_obs_seq = obs_seq;
        latency.maybe_report(now_ns(), process.health());
    }
    Ok(Summary {
        flows: flow.sent(),
        requests: pending.received(),
        coalesced: pending.coalesced(),
        requests_lost: requests.lost(),
        requests_skipped: request_skips.count(),
        frames_skipped: frame_skips.count(),
        frames_lost: frames.lost(),
        failed,
        latency: latency.summary(),
    })
}
