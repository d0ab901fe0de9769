//! A Foxglove WebSocket viewer written from the protocol's description (foxglove/ws-protocol:
//! `serverInfo` and `advertise` as JSON text, `subscribe` back, then binary `messageData`
//! frames: opcode 0x01, u32 subscription id, u64 log time, payload), not from the SDK that
//! flowrt-live serves it with.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::{Message, WebSocket};

/// The subprotocol the Foxglove SDK's server speaks (formerly `foxglove.websocket.v1`).
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// One advertised channel.
#[derive(Debug, Clone)]
pub struct Advertised {
    pub id: u64,
    pub topic: String,
    pub encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
}

/// One received message.
#[derive(Debug, Clone)]
pub struct Received {
    pub topic: String,
    pub log_time_ns: u64,
    pub payload: Vec<u8>,
}

/// A connected viewer.
pub struct Viewer {
    socket: WebSocket<TcpStream>,
    /// Channels by topic, as advertised so far.
    pub channels: BTreeMap<String, Advertised>,
    /// The server's `serverInfo`.
    pub server_info: serde_json::Value,
    subscriptions: BTreeMap<u32, String>,
}

impl Viewer {
    /// Connects to `ws://127.0.0.1:port`, retrying until `patience` runs out (the server may
    /// still be starting), and reads the server's greeting.
    pub fn connect(port: u16, patience: Duration) -> Viewer {
        let started = Instant::now();
        let stream = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(e) if started.elapsed() < patience => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(200));
                }
                Err(e) => panic!("no live view on port {port} after {patience:?}: {e}"),
            }
        };
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        let mut request = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        request.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static(SUBPROTOCOL),
        );
        let (socket, response) = tungstenite::client(request, stream)
            .unwrap_or_else(|e| panic!("the WebSocket handshake failed: {e}"));
        assert_eq!(
            response
                .headers()
                .get("sec-websocket-protocol")
                .and_then(|v| v.to_str().ok()),
            Some(SUBPROTOCOL),
            "the server did not take the subprotocol"
        );
        let mut viewer = Viewer {
            socket,
            channels: BTreeMap::new(),
            server_info: serde_json::Value::Null,
            subscriptions: BTreeMap::new(),
        };
        while viewer.server_info.is_null() {
            viewer.next();
        }
        viewer
    }

    /// Reads until every one of `topics` has been advertised.
    pub fn wait_advertised(&mut self, topics: &[&str]) {
        let started = Instant::now();
        while !topics.iter().all(|t| self.channels.contains_key(*t)) {
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "not advertised within 30 s: {topics:?}; advertised: {:?}",
                self.channels.keys().collect::<Vec<_>>()
            );
            self.next();
        }
    }

    /// Subscribes to `topics` (advertised already).
    pub fn subscribe(&mut self, topics: &[&str]) {
        let mut subs = Vec::new();
        for topic in topics {
            let id = self.subscriptions.len() as u32 + 1;
            let channel = &self.channels[*topic];
            subs.push(serde_json::json!({"id": id, "channelId": channel.id}));
            self.subscriptions.insert(id, (*topic).to_owned());
        }
        let text = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
        self.socket.send(Message::text(text)).unwrap();
    }

    /// The next message on a subscribed channel (control messages are handled on the way).
    pub fn receive(&mut self) -> Received {
        loop {
            if let Some(m) = self.next() {
                return m;
            }
        }
    }

    /// Reads one WebSocket message: a `messageData` is returned, JSON ones are taken in.
    fn next(&mut self) -> Option<Received> {
        match self.socket.read().expect("reading from the live view") {
            Message::Text(text) => {
                let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => self.server_info = v,
                    Some("advertise") => {
                        for c in v["channels"].as_array().unwrap() {
                            let a = Advertised {
                                id: c["id"].as_u64().unwrap(),
                                topic: c["topic"].as_str().unwrap().to_owned(),
                                encoding: c["encoding"].as_str().unwrap().to_owned(),
                                schema_name: c["schemaName"].as_str().unwrap_or("").to_owned(),
                                schema_encoding: c["schemaEncoding"]
                                    .as_str()
                                    .unwrap_or("")
                                    .to_owned(),
                            };
                            self.channels.insert(a.topic.clone(), a);
                        }
                    }
                    _ => {}
                }
                None
            }
            Message::Binary(bytes) => {
                assert!(
                    bytes.len() >= 13,
                    "a binary message of {} bytes",
                    bytes.len()
                );
                if bytes[0] != 0x01 {
                    return None;
                }
                let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
                let log_time_ns = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
                let topic = self.subscriptions.get(&sub).cloned()?;
                Some(Received {
                    topic,
                    log_time_ns,
                    payload: bytes[13..].to_vec(),
                })
            }
            _ => None,
        }
    }
}
