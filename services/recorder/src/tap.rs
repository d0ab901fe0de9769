//! Every topic of a deployment, tapped off the bus and encoded into the messages the recorder
//! writes: the recorder's episodes and flowrt-live's viewers are two sinks of one tap, so what a
//! viewer sees live is byte for byte what the episode keeps.
//!
//! A tap never holds a publisher up: it drains bounded subscriber queues, and what it cannot keep
//! up with the bus drops and counts ([`Tap::lost`]). Cameras are encoded (JPEG, H.264) on the
//! tap's thread between drains of the small topics, so a slow encoder loses frames, never robot
//! states.

use flowrt_episode::Channel;
use flowrt_episode::encode::{ChannelSpec, EncodeError, Encoder, Messages, Settings, channels};
use flowrt_runtime::bus::{Bus, BusError, SliceSubscriber, Subscriber};
use flowrt_runtime::msg::{self, FlowHeader, FrameHeader, topic};
use flowrt_runtime::time::now_ns;
use rt_config::Config;

/// The tap could not open.
#[derive(Debug, thiserror::Error)]
pub enum TapError {
    /// The bus.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The encoders of `[recorder]`.
    #[error(transparent)]
    Encode(#[from] EncodeError),
}

struct Subscriptions {
    agent: SliceSubscriber<FrameHeader>,
    hand: SliceSubscriber<FrameHeader>,
    masks: SliceSubscriber<FrameHeader>,
    flow: SliceSubscriber<FlowHeader>,
    actions: Subscriber<msg::ActionChunk>,
    state: Subscriber<msg::RobotState>,
    events: Subscriber<msg::ServoEvent>,
    requests: Subscriber<msg::InferRequest>,
}

impl Subscriptions {
    fn open(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self {
            agent: bus.slice_subscriber(topic::FRAMES_AGENT).create()?,
            hand: bus.slice_subscriber(topic::FRAMES_HAND).create()?,
            masks: bus.slice_subscriber(topic::WORLD_MASKS).create()?,
            flow: bus.slice_subscriber(topic::FLOW).create()?,
            actions: bus.subscriber(topic::ACTIONS).create()?,
            state: bus.subscriber(topic::ROBOT_STATE).create()?,
            events: bus.subscriber(topic::SERVO_EVENTS).create()?,
            requests: bus.subscriber(topic::INFER_REQUEST).create()?,
        })
    }
}

/// The subscriptions, the encoder and the tap's counters.
pub struct Tap {
    ports: Subscriptions,
    encoder: Encoder,
    frames_seen: u64,
    skipped_frames: u64,
    encode_errors: u64,
}

impl Tap {
    /// Subscribes to every topic on `bus` and sets the encoder up from `cfg`'s `[recorder]`.
    pub fn open(bus: &Bus, cfg: &Config) -> Result<Self, TapError> {
        Ok(Self {
            ports: Subscriptions::open(bus)?,
            encoder: Encoder::new(&Settings::from_config(cfg))?,
            frames_seen: 0,
            skipped_frames: 0,
            encode_errors: 0,
        })
    }

    /// The channels its messages go on: a sink declares these once.
    pub fn channels(&self) -> Vec<(Channel, ChannelSpec)> {
        channels(self.encoder.settings())
    }

    /// The next H.264 frames are keyframes and the next state brings `/tf`: for a new file or a
    /// new viewer.
    pub fn restart(&mut self) {
        self.encoder.restart();
    }

    /// Reads everything that arrived since the last drain and hands each sample's messages to
    /// `sink`. The fixed-size topics are drained again after every frame.
    pub fn drain(&mut self, sink: &mut impl FnMut(Messages<'_>)) {
        self.drain_small(sink);
        for channel in [
            Channel::FramesAgent,
            Channel::FramesHand,
            Channel::WorldMasks,
        ] {
            loop {
                let port = match channel {
                    Channel::FramesAgent => &self.ports.agent,
                    Channel::FramesHand => &self.ports.hand,
                    _ => &self.ports.masks,
                };
                let Ok(Some(frame)) = port.receive() else {
                    break;
                };
                let h = *frame.header();
                if channel != Channel::WorldMasks {
                    self.frames_seen += 1;
                }
                if !self.encoder.keeps(&h) {
                    self.skipped_frames += 1;
                    continue;
                }
                match self.encoder.frame(channel, &h, frame.payload(), now_ns()) {
                    Ok(messages) => sink(messages),
                    Err(e) => {
                        if self.encode_errors == 0 {
                            tracing::error!(
                                "{e}; the sample is not recorded (further ones are counted as encode_errors)"
                            );
                        }
                        self.encode_errors += 1;
                    }
                }
                self.drain_small(sink);
            }
        }
        while let Ok(Some(flow)) = self.ports.flow.receive() {
            let h: FlowHeader = *flow.header();
            sink(self.encoder.flow(&h, flow.payload(), now_ns()));
        }
        self.drain_small(sink);
    }

    /// Reads everything that arrived since the last drain and encodes nothing: a sink no one
    /// reads (flowrt-live without viewers) spends no encoder time, and the queues stay short.
    pub fn discard(&mut self) {
        let p = &self.ports;
        while let Ok(Some(_)) = p.agent.receive() {
            self.frames_seen += 1;
        }
        while let Ok(Some(_)) = p.hand.receive() {
            self.frames_seen += 1;
        }
        while let Ok(Some(_)) = p.masks.receive() {}
        while let Ok(Some(_)) = p.flow.receive() {}
        while let Ok(Some(_)) = p.actions.receive() {}
        while let Ok(Some(_)) = p.state.receive() {}
        while let Ok(Some(_)) = p.events.receive() {}
        while let Ok(Some(_)) = p.requests.receive() {}
    }

    fn drain_small(&mut self, sink: &mut impl FnMut(Messages<'_>)) {
        let (ports, encoder) = (&self.ports, &mut self.encoder);
        while let Ok(Some(s)) = ports.actions.receive() {
            sink(encoder.chunk(&s, s.stamp().publish_ns, now_ns()));
        }
        while let Ok(Some(s)) = ports.state.receive() {
            sink(encoder.state(&s, s.stamp().publish_ns, now_ns()));
        }
        while let Ok(Some(s)) = ports.events.receive() {
            sink(encoder.event(&s, s.stamp().publish_ns, now_ns()));
        }
        while let Ok(Some(s)) = ports.requests.receive() {
            sink(encoder.request(&s, s.stamp().publish_ns, now_ns()));
        }
    }

    /// Camera frames received (agent and hand).
    pub fn frames_seen(&self) -> u64 {
        self.frames_seen
    }

    /// Frames `[recorder] frame_every` left out (cameras and the world's labels).
    pub fn skipped_frames(&self) -> u64 {
        self.skipped_frames
    }

    /// Samples that could not be encoded (the first is logged).
    pub fn encode_errors(&self) -> u64 {
        self.encode_errors
    }

    /// Samples per channel published before the tap received their publisher's first one: a
    /// restarted recorder's gap.
    pub fn missed_before_start(&self) -> [(Channel, u64); 8] {
        let p = &self.ports;
        [
            (Channel::FramesAgent, p.agent.missed_before_join()),
            (Channel::FramesHand, p.hand.missed_before_join()),
            (Channel::WorldMasks, p.masks.missed_before_join()),
            (Channel::Flow, p.flow.missed_before_join()),
            (Channel::Actions, p.actions.missed_before_join()),
            (Channel::RobotState, p.state.missed_before_join()),
            (Channel::ServoEvents, p.events.missed_before_join()),
            (Channel::InferRequest, p.requests.missed_before_join()),
        ]
    }

    /// Samples lost on the bus per channel (the tap fell behind a publisher).
    pub fn lost(&self) -> [(Channel, u64); 8] {
        let p = &self.ports;
        [
            (Channel::FramesAgent, p.agent.lost()),
            (Channel::FramesHand, p.hand.lost()),
            (Channel::WorldMasks, p.masks.lost()),
            (Channel::Flow, p.flow.lost()),
            (Channel::Actions, p.actions.lost()),
            (Channel::RobotState, p.state.lost()),
            (Channel::ServoEvents, p.events.lost()),
            (Channel::InferRequest, p.requests.lost()),
        ]
    }

    /// All of [`Tap::lost`].
    pub fn lost_total(&self) -> u64 {
        self.lost().iter().map(|(_, n)| n).sum()
    }
}
