//! The WebSocket side: a Foxglove server on its own one-thread tokio runtime, one raw channel per
//! recorded channel.
//!
//! Logging never waits: the SDK queues each message for each viewer that subscribed to its
//! channel (`[live] backlog` messages at most) and drops that viewer's oldest when the queue is
//! full, so a stalled viewer costs flowrt-live a bounded queue and nothing upstream.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use flowrt_episode::Channel;
use flowrt_episode::encode::{ChannelSpec, Message};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};

/// Raised by the server's thread when a viewer subscribes: its video must start on a keyframe.
#[derive(Default)]
struct Subscribed(AtomicBool);

impl ServerListener for Subscribed {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// The server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("cannot start the live view's runtime: {0}")]
    Runtime(#[source] std::io::Error),
    #[error(
        "cannot serve the live view on {host}:{port}: {source}; is another flowrt-live (or Foxglove bridge) on that port? set [live] port (0 picks a free one)"
    )]
    Bind {
        host: String,
        port: u16,
        source: foxglove::FoxgloveError,
    },
    #[error("cannot declare live channel {topic}: {source}")]
    Channel {
        topic: String,
        source: foxglove::FoxgloveError,
    },
}

/// A running live view.
pub struct Viewer {
    // Dropped last: the server's tasks run on it.
    _runtime: tokio::runtime::Runtime,
    server: WebSocketServerHandle,
    // Owns the channels: they close when it is dropped.
    _context: Arc<Context>,
    channels: BTreeMap<Channel, Arc<RawChannel>>,
    subscribed: Arc<Subscribed>,
    logged: u64,
}

impl Viewer {
    /// Starts serving `channels` on `cfg.host:cfg.port`.
    pub fn start(
        cfg: &rt_config::Live,
        channels: Vec<(Channel, ChannelSpec)>,
    ) -> Result<Self, ServeError> {
        // One worker: the live view shares the control PC with the servo.
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("flowrt-live-ws")
            .enable_all()
            .build()
            .map_err(ServeError::Runtime)?;
        let context = Context::new();
        let mut raw = BTreeMap::new();
        for (channel, spec) in channels {
            let schema = Schema::new(spec.schema_name, spec.schema_encoding, spec.schema_data);
            let raw_channel = ChannelBuilder::new(spec.topic)
                .schema(schema)
                .message_encoding(spec.message_encoding)
                .context(&context)
                .build_raw()
                .map_err(|source| ServeError::Channel {
                    topic: spec.topic.to_owned(),
                    source,
                })?;
            raw.insert(channel, raw_channel);
        }
        let subscribed = Arc::new(Subscribed::default());
        let server = WebSocketServer::new()
            .name("flowrt")
            .bind(&cfg.host, cfg.port)
            .message_backlog_size(cfg.backlog as usize)
            .listener(Arc::clone(&subscribed) as Arc<dyn ServerListener>)
            .context(&context)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| ServeError::Bind {
                host: cfg.host.clone(),
                port: cfg.port,
                source,
            })?;
        Ok(Self {
            _runtime: runtime,
            server,
            _context: context,
            channels: raw,
            subscribed,
            logged: 0,
        })
    }

    /// The port it listens on (the chosen one when `[live] port = 0`).
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Viewers connected now.
    pub fn viewers(&self) -> usize {
        self.server.client_count()
    }

    /// Messages handed to the server since the start.
    pub fn logged(&self) -> u64 {
        self.logged
    }

    /// Whether a viewer subscribed since the last call.
    pub fn take_subscribed(&self) -> bool {
        self.subscribed.0.swap(false, Ordering::Relaxed)
    }

    /// Hands one encoded message to every viewer subscribed to its channel (a no-op for a
    /// channel no one watches), stamped with its publish (capture) time, as the episode's
    /// `publish_time`.
    pub fn log(&mut self, message: &Message<'_>) {
        if let Some(raw) = self.channels.get(&message.channel) {
            let time = PartialMetadata::with_log_time(message.publish_unix_ns);
            raw.log_with_meta(message.data, time);
            self.logged += 1;
        }
    }

    /// Closes every viewer's connection.
    pub fn stop(self) {
        drop(self.server.stop());
    }
}
