//! RTDE round trip on the deployment's controller: a second RTDE client writes a counter into an
//! input register the servo leaves alone and times until the controller's output stream carries
//! it back. Same controller, same loopback link and load as the servo's own client, without
//! touching the servo: write -> next controller cycle -> state package read.

use std::io::{ErrorKind, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use flowrt_runtime::rtde::{
    Framer, MAX_PACKAGE_LEN, Message, PROTOCOL_VERSION, Recipe, Sender, Value, decode, encode,
};
use flowrt_runtime::time::now_ns;

/// An integer input register in UR's external range that the servo program does not use.
const REGISTER: &str = "input_int_register_40";
/// Writes per second: each waits for its echo, so this only spaces them.
const WRITE_PERIOD: Duration = Duration::from_millis(20);
/// An echo later than this counts as lost (and the next write goes out).
const ECHO_TIMEOUT: Duration = Duration::from_millis(500);

/// Round trips measured until `stop`, ns; lost echoes counted.
pub struct RoundTrips {
    pub samples_ns: Vec<u64>,
    pub lost: u64,
}

struct Link {
    stream: TcpStream,
    framer: Framer,
    buf: Vec<u8>,
}

impl Link {
    fn send(&mut self, msg: &Message<'_>) -> Result<()> {
        let n = encode(msg, &mut self.buf)?;
        self.stream.write_all(&self.buf[..n])?;
        Ok(())
    }

    /// Hands each whole package read without blocking to `each`.
    fn drain(&mut self, mut each: impl FnMut(Message<'_>)) -> Result<()> {
        loop {
            match self.framer.fill(&mut self.stream) {
                Ok(0) => bail!("the controller closed the RTDE link"),
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
            while let Some(p) = self.framer.next_package()? {
                each(decode(p, Sender::Controller)?);
            }
        }
        while let Some(p) = self.framer.next_package()? {
            each(decode(p, Sender::Controller)?);
        }
        Ok(())
    }

    /// Sends a setup request and waits for the reply `pick` accepts.
    fn request<T>(
        &mut self,
        msg: &Message<'_>,
        mut pick: impl FnMut(Message<'_>) -> Option<T>,
    ) -> Result<T> {
        self.send(msg)?;
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let mut got = None;
            self.drain(|m| {
                if got.is_none() {
                    got = pick(m);
                }
            })?;
            if let Some(v) = got {
                return Ok(v);
            }
            if Instant::now() > deadline {
                bail!("no reply to {:?} from the controller", msg.package_type());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// Connects to the controller at `addr` and measures round trips until `stop` is set.
pub fn measure(addr: SocketAddr, stop: Arc<AtomicBool>) -> Result<RoundTrips> {
    let stream = TcpStream::connect_timeout(&addr, Duration::from_secs(5))
        .with_context(|| format!("connecting to the RTDE port {addr}"))?;
    stream.set_nodelay(true)?;
    stream.set_nonblocking(true)?;
    let mut link = Link {
        stream,
        framer: Framer::new(),
        buf: vec![0; MAX_PACKAGE_LEN],
    };
    let accepted = link.request(
        &Message::RequestProtocolVersion {
            version: PROTOCOL_VERSION,
        },
        |m| match m {
            Message::ProtocolVersionReply { accepted } => Some(accepted),
            _ => None,
        },
    )?;
    if !accepted {
        bail!("the controller refused RTDE protocol {PROTOCOL_VERSION}");
    }
    let names = ["timestamp", REGISTER];
    let outputs = link.request(
        &Message::SetupOutputs {
            frequency_hz: 500.0,
            names: &names.join(","),
        },
        |m| match m {
            Message::SetupOutputsReply { recipe_id, types } => {
                Some(Recipe::from_reply(recipe_id, &names, types))
            }
            _ => None,
        },
    )??;
    let inputs = link.request(&Message::SetupInputs { names: REGISTER }, |m| match m {
        Message::SetupInputsReply { recipe_id, types } => {
            Some(Recipe::from_reply(recipe_id, &[REGISTER], types))
        }
        _ => None,
    })??;
    let started = link.request(&Message::Start, |m| match m {
        Message::StartReply { accepted } => Some(accepted),
        _ => None,
    })?;
    if !started {
        bail!("the controller refused to start the RTDE stream");
    }

    let mut out = RoundTrips {
        samples_ns: Vec::new(),
        lost: 0,
    };
    let mut tx = vec![0; MAX_PACKAGE_LEN];
    let mut counter = 0i32;
    let mut sent_ns: Option<u64> = None;
    let mut next_write = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if sent_ns.is_none() && now >= next_write {
            counter = counter.wrapping_add(1);
            let n = inputs.encode(&mut tx, |_, _| Value::Int32(counter))?;
            link.stream.write_all(&tx[..n])?;
            sent_ns = Some(now_ns());
            next_write = now + WRITE_PERIOD;
        }
        let mut echoed = false;
        link.drain(|m| {
            if let Message::Data { recipe_id, payload } = m {
                let _ = outputs.decode(recipe_id, payload, |field, v| {
                    echoed |= field == 1 && v == Value::Int32(counter);
                });
            }
        })?;
        if let Some(t0) = sent_ns {
            if echoed {
                out.samples_ns.push(now_ns().saturating_sub(t0));
                sent_ns = None;
            } else if now_ns().saturating_sub(t0) > ECHO_TIMEOUT.as_nanos() as u64 {
                out.lost += 1;
                sent_ns = None;
            }
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    Ok(out)
}
