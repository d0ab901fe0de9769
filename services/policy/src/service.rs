//! The policy's loop: hold both views, the robot state history and the newest flow; on a trigger
//! encode the observation, wait for its flow up to the deadline, sample and publish a chunk.

use std::fmt;
use std::time::Duration;

use candle_core::Tensor;
use flowrt_runtime::bus::{Bus, BusError, ReceivedSlice, SliceSubscriber, Subscriber};
use flowrt_runtime::lifecycle::Process;
use flowrt_runtime::msg::{
    ActionChunk, CONTRACT_VERSION, FlowHeader, FrameHeader, InferRequest, ProducerTiming,
    RobotState, topic,
};
use flowrt_runtime::time::now_ns;
use rt_config::{FlowTimeout, Trigger};

use super::flow;
use super::model::{PolicyModel, View};
use super::workspace::Workspace;
use flowrt_infer::coalesce::Coalescer;
use flowrt_infer::latency::{LatencyLog, LatencySummary};
use flowrt_infer::model::InferError;
use flowrt_infer::proprio::{PROPRIO_DIM, ProprioHistory, tcp_pose};
use flowrt_infer::skips::Skips;
use flowrt_infer::window::FrameWindow;

/// How long the loop sleeps on a topic before it checks for shutdown again.
const IDLE_WAIT: Duration = Duration::from_millis(10);
/// How often the latency histogram is logged.
const REPORT_PERIOD_NS: u64 = 5_000_000_000;
/// Robot states kept for interpolation: 2 s at 500 Hz.
const STATE_HISTORY: usize = 1000;

/// What the policy did, printed at exit.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Summary {
    /// Chunks published.
    pub chunks: u64,
    /// Requests received.
    pub requests: u64,
    /// Requests replaced by a newer one before they ran.
    pub coalesced: u64,
    /// Requests the bus overwrote before they were read.
    pub requests_lost: u64,
    /// Chunks whose flow arrived in time.
    pub flows_matched: u64,
    /// Of those, chunks re-encoded at the flow's observation (a frame arrived in between).
    pub reanchored: u64,
    /// Flows that missed the deadline (`policy.on_flow_timeout` decided what followed).
    pub flow_timeouts: u64,
    /// Triggers skipped: no frame or robot state yet, a timed-out flow under "skip", a request
    /// of another contract version.
    pub skipped: u64,
    /// Frames skipped as unusable (size, format, contract).
    pub frames_skipped: u64,
    /// Flows skipped as unusable (shape, encoding, contract).
    pub flows_skipped: u64,
    /// Inferences that failed.
    pub failed: u64,
    /// Chunks with waypoints moved into the servo's workspace box ([`super::workspace`]).
    pub kept_inside: u64,
    /// Trigger to chunk, flow wait included.
    pub latency: LatencySummary,
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "chunks={} requests={} coalesced={} requests_lost={} flows_matched={} reanchored={} flow_timeouts={} skipped={} frames_skipped={} flows_skipped={} failed={} kept_inside={} {}",
            self.chunks,
            self.requests,
            self.coalesced,
            self.requests_lost,
            self.flows_matched,
            self.reanchored,
            self.flow_timeouts,
            self.skipped,
            self.frames_skipped,
            self.flows_skipped,
            self.failed,
            self.kept_inside,
            self.latency
        )
    }
}

/// Everything the policy reads, drained without blocking.
struct Inputs {
    agent: SliceSubscriber<FrameHeader>,
    hand: SliceSubscriber<FrameHeader>,
    states: Subscriber<RobotState>,
    flows: SliceSubscriber<FlowHeader>,
    requests: Subscriber<InferRequest>,
    agent_window: FrameWindow<ReceivedSlice<FrameHeader>>,
    hand_window: FrameWindow<ReceivedSlice<FrameHeader>>,
    history: ProprioHistory,
    /// The newest usable flow, borrowed from shared memory.
    flow: Option<ReceivedSlice<FlowHeader>>,
    pending: Coalescer<InferRequest>,
    frame_skips: Skips,
    flow_skips: Skips,
    trigger_skips: Skips,
}

impl Inputs {
    fn open(bus: &Bus) -> Result<Self, BusError> {
        // One borrowed slot per topic stays free for the sample being received.
        let window = || FrameWindow::new(topic::FRAMES_AGENT.max_borrowed - 1);
        Ok(Self {
            agent: bus.slice_subscriber(topic::FRAMES_AGENT).create()?,
            hand: bus.slice_subscriber(topic::FRAMES_HAND).create()?,
            states: bus.subscriber(topic::ROBOT_STATE).create()?,
            flows: bus.slice_subscriber(topic::FLOW).create()?,
            requests: bus.subscriber(topic::INFER_REQUEST).create()?,
            agent_window: window(),
            hand_window: window(),
            history: ProprioHistory::new(STATE_HISTORY),
            flow: None,
            pending: Coalescer::default(),
            frame_skips: Skips::new("camera frame"),
            flow_skips: Skips::new("flow"),
            trigger_skips: Skips::new("inference trigger"),
        })
    }

    fn drain(&mut self, model: &PolicyModel) -> Result<(), BusError> {
        for (view, sub, window) in [
            (View::Agent, &self.agent, &mut self.agent_window),
            (View::Hand, &self.hand, &mut self.hand_window),
        ] {
            while let Some(frame) = sub.receive()? {
                match model.check_frame(view, frame.header(), frame.payload().len()) {
                    Ok(()) => window.push(frame),
                    Err(e) => self.frame_skips.skip(&e),
                }
            }
        }
        while let Some(state) = self.states.receive()? {
            if state.contract == CONTRACT_VERSION {
                self.history.push(&state);
            }
        }
        while let Some(f) = self.flows.receive()? {
            match flow::check(f.header(), f.payload().len(), model.h_f(), model.flow_hw()) {
                Ok(()) => self.flow = Some(f),
                Err(e) => self.flow_skips.skip(&e),
            }
        }
        while let Some(request) = self.requests.receive()? {
            if request.contract == CONTRACT_VERSION {
                self.pending.offer(*request);
            } else {
                self.trigger_skips.skip(&format_args!(
                    "request of contract version {} (this service speaks {CONTRACT_VERSION})",
                    request.contract
                ));
            }
        }
        Ok(())
    }

    /// The encoded observation ending at agent frame `obs_seq`, and its capture time; None (and
    /// a counted skip) without the frames or robot state it needs.
    fn encode(
        &mut self,
        model: &mut PolicyModel,
        obs_seq: u64,
        spacing_ns: u64,
    ) -> Result<Option<(Tensor, u64)>, InferError> {
        let Some(steps) = self.agent_window.select(obs_seq, model.h_o(), spacing_ns) else {
            self.trigger_skips
                .skip(&format_args!("agent frame {obs_seq} is no longer held"));
            return Ok(None);
        };
        let agent: Vec<_> = steps.iter().map(|&i| self.agent_window.get(i)).collect();
        let times: Vec<u64> = agent.iter().map(|f| f.header().capture_ns).collect();
        let Some(hand_steps) = self.hand_window.nearest_to(&times) else {
            self.trigger_skips.skip(&"no hand frame has arrived yet");
            return Ok(None);
        };
        let hand: Vec<_> = hand_steps
            .iter()
            .map(|&i| self.hand_window.get(i))
            .collect();
        let proprio: Option<Vec<[f64; PROPRIO_DIM]>> =
            times.iter().map(|&t| self.history.at(t)).collect();
        let Some(proprio) = proprio else {
            self.trigger_skips.skip(&"no robot/state has arrived yet");
            return Ok(None);
        };
        let t_obs_ns = times.last().copied().unwrap_or(0);
        Ok(Some((
            model.encode_steps(&agent, &hand, &proprio)?,
            t_obs_ns,
        )))
    }
}

/// Runs until SIGTERM or SIGINT; announces readiness once its ports are open.
pub fn run(process: &mut Process, mut model: PolicyModel) -> Result<Summary, BusError> {
    let cfg = &process.config().clone();
    let stop = process.stop();
    let bus = Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-policy")
        .create()?;
    let mut inputs = Inputs::open(&bus)?;
    let actions = bus.publisher::<ActionChunk>(topic::ACTIONS).create()?;
    let p = &cfg.policy;
    let spacing_ns = (cfg.cadence.action_dt_ms * 1e6) as u64;
    let deadline_ns = (p.flow_deadline_ms * 1e6) as u64;
    let mut latency = LatencyLog::new("flowrt-policy", REPORT_PERIOD_NS, now_ns());
    let mut summary = Summary::default();
    let mut last_obs_seq = 0;
    let mut last_request_seq = 0;
    // Flows published before this (monotonic ns) answer no request: see below.
    let mut renumbered_ns = 0;
    let mut flow_values = Vec::new();
    let workspace = Workspace::new(cfg);
    process.ready("");

    while !stop.requested() {
        process.health().watchdog();
        inputs.drain(&model)?;
        latency.maybe_report(now_ns(), process.health());
        let newest = inputs.agent_window.newest().map(|f| f.header().seq);
        let request_seq = match p.model.trigger {
            Trigger::Request => inputs.pending.take().map(|r| r.seq),
            Trigger::Continuous => newest.filter(|&s| s > last_obs_seq).map(|_| 0),
        };
        let Some(request_seq) = request_seq else {
            stop.unless_stopping(match p.model.trigger {
                Trigger::Request => inputs.requests.wait(IDLE_WAIT),
                Trigger::Continuous => inputs.agent.wait(IDLE_WAIT),
            })?;
            continue;
        };
        // A restarted servo numbers its requests from 1 again: a flow of the old numbering
        // would "answer" them with masks of observations long gone.
        if request_seq > 0 && request_seq < last_request_seq {
            renumbered_ns = now_ns();
        }
        last_request_seq = request_seq;
        let Some(mut obs_seq) = newest else {
            inputs.trigger_skips.skip(&"no agent frame has arrived yet");
            continue;
        };
        let start_ns = now_ns();
        last_obs_seq = obs_seq;
        // The images do not depend on the flow: encode them while the predictor runs.
        let encoded = inputs.encode(&mut model, obs_seq, spacing_ns);
        let Some((mut steps, mut t_obs_ns)) = count_failure(encoded, &mut summary.failed).flatten()
        else {
            continue;
        };
        let answered = loop {
            if let Some(f) = &inputs.flow
                && f.header().infer_end_ns >= renumbered_ns
                && flow::answers(f.header(), request_seq, obs_seq)
            {
                break true;
            }
            let now = now_ns();
            if now >= start_ns + deadline_ns || stop.requested() {
                break false;
            }
            let left = Duration::from_nanos(start_ns + deadline_ns - now);
            stop.unless_stopping(inputs.flows.wait(IDLE_WAIT.min(left)))?;
            inputs.drain(&model)?;
        };
        if stop.requested() {
            break;
        }
        if answered {
            summary.flows_matched += 1;
            let flow_obs = inputs.flow.as_ref().map_or(obs_seq, |f| f.header().obs_seq);
            if flow_obs != obs_seq && inputs.agent_window.holds(flow_obs) {
                // A frame arrived between the predictor's pick and ours: use its observation.
                let encoded = inputs.encode(&mut model, flow_obs, spacing_ns);
                let Some(again) = count_failure(encoded, &mut summary.failed).flatten() else {
                    continue;
                };
                (steps, t_obs_ns) = again;
                obs_seq = flow_obs;
                summary.reanchored += 1;
            }
        } else {
            summary.flow_timeouts += 1;
            tracing::warn!(
                obs_seq,
                request_seq,
                deadline_ms = p.flow_deadline_ms,
                "no flow in time"
            );
            if p.on_flow_timeout == FlowTimeout::Skip {
                inputs
                    .trigger_skips
                    .skip(&"its flow missed policy.flow_deadline_ms");
                continue;
            }
        }
        // Proceeding without a flow of this observation uses the newest there is, or none.
        flow_values.clear();
        let flow_hw = match &inputs.flow {
            Some(f) => {
                flow::decode(f.header(), f.payload(), &mut flow_values);
                (f.header().height as usize, f.header().width as usize)
            }
            None => {
                let (h, w) = model.flow_hw();
                flow_values.resize(model.h_f() * h * w, 0.0);
                (h, w)
            }
        };
        let Some(mut rows) = count_failure(
            model.act(&steps, &flow_values, flow_hw),
            &mut summary.failed,
        ) else {
            continue;
        };
        if let Some(pose) = inputs.history.at(t_obs_ns) {
            let moved = workspace.keep_inside(&mut rows, &tcp_pose(&pose));
            summary.kept_inside += u64::from(moved > 0);
        }
        let mut chunk = ActionChunk {
            chunk_id: actions.sent() + 1,
            obs_seq,
            t_obs_ns,
            dt_ns: spacing_ns,
            ..Default::default()
        };
        for row in rows {
            if chunk.push(row).is_err() {
                break;
            }
        }
        let end_ns = now_ns();
        chunk.timing = ProducerTiming {
            request_seq,
            start_ns,
            end_ns,
        };
        actions.send(chunk)?;
        latency.record(end_ns - start_ns);
    }
    summary.chunks = actions.sent();
    summary.requests = inputs.pending.received();
    summary.coalesced = inputs.pending.coalesced();
    summary.requests_lost = inputs.requests.lost();
    summary.skipped = inputs.trigger_skips.count();
    summary.frames_skipped = inputs.frame_skips.count();
    summary.flows_skipped = inputs.flow_skips.count();
    summary.latency = latency.summary();
    Ok(summary)
}

/// The value, or None after logging and counting a failed inference.
fn count_failure<T>(result: Result<T, InferError>, failed: &mut u64) -> Option<T> {
    match result {
        Ok(v) => Some(v),
        Err(e) => {
            *failed += 1;
            tracing::error!("policy inference failed: {e}");
            None
        }
    }
}
