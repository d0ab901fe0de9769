//! `flowrt label`'s web server: the page ([`PAGE`], self-contained) and its JSON/PNG API over
//! a [`Labelling`], on 127.0.0.1 only.
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! use flowrt_learn::label::queue::Queue;
//! use flowrt_learn::label::server::Server;
//! use flowrt_learn::label::session::{Labelling, Named};
//! use flowrt_learn::label::{segment::ClickSegmenter, track::FlowTracker};
//!
//! let labelling = Labelling::new(
//!     Queue::open(&["demos/episode-0007.mcap".into()])?,
//!     Named { name: "click".into(), inner: Box::new(ClickSegmenter::default()) },
//!     Named { name: "flow".into(), inner: Box::new(FlowTracker::default()) },
//! );
//! let server = Server::bind("127.0.0.1:0".parse()?, labelling)?;
//! println!("{}", server.url());
//! server.run();
//! # Ok(())
//! # }
//! ```
//!
//! The page's files are written next to the episodes, so nothing but this machine may reach
//! it: the listener binds 127.0.0.1 (any other address is refused), a request naming another
//! `Host` is refused (a DNS-rebinding page), and a POST must be JSON from this origin (a form on
//! another site cannot make one without a CORS preflight, which is never granted).
//!
//! API, `E` an episode's index in the queue and `I` a frame's:
//! `GET /api/queue`, `GET /api/ep/E/state`, `GET /api/ep/E/frame/I` (PNG),
//! `GET /api/ep/E/mask/I` (PNG overlay, 404 before there is one), and `POST /api/ep/E/click`
//! (`{"frame", "x", "y", "positive"}`: the frame becomes a keyframe), `.../undo` and
//! `.../clear` (`{"frame"}`: that keyframe's last click, or all its clicks), `.../propagate`,
//! `.../save`, each answering the episode's state. Errors are a text message with a 4xx or 5xx
//! status.

use std::io::BufReader;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::http::{Request, Response, read_request};
use super::session::{Labelling, RequestError};

/// The page, with its script and styles inline: nothing is fetched from elsewhere.
pub const PAGE: &str = include_str!("page.html");

/// What `POST /api/ep/E/click` takes.
const CLICK_BODY: &str =
    r#"a click is {"frame": N, "x": PX, "y": PX, "positive": BOOL}, pixels of frame N"#;

/// What `POST /api/ep/E/undo` and `.../clear` take.
const FRAME_BODY: &str = r#"undo and clear take {"frame": N}, the keyframe they act on"#;

/// How long a connection may take to send its request, or to take the answer.
const IO_TIMEOUT: Duration = Duration::from_secs(10);

/// The server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(
        "refusing to serve on {addr}: the label page serves 127.0.0.1 only (it writes files \
         next to the episodes); from another machine, forward the port: \
         `ssh -L PORT:127.0.0.1:PORT HOST`"
    )]
    NotLoopback { addr: SocketAddr },
    #[error("cannot listen on {addr}: {source}; pick another --port (0 takes any free one)")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
}

/// A bound server; [`Server::run`] serves it.
pub struct Server {
    listener: TcpListener,
    port: u16,
    labelling: Arc<Mutex<Labelling>>,
}

impl Server {
    /// Listens on `addr`, which must be 127.0.0.1 (port 0: any free one).
    pub fn bind(addr: SocketAddr, labelling: Labelling) -> Result<Self, ServeError> {
        if addr.ip() != IpAddr::V4(Ipv4Addr::LOCALHOST) {
            return Err(ServeError::NotLoopback { addr });
        }
        let bind_err = |source| ServeError::Bind { addr, source };
        let listener = TcpListener::bind(addr).map_err(bind_err)?;
        let port = listener.local_addr().map_err(bind_err)?.port();
        Ok(Self {
            listener,
            port,
            labelling: Arc::new(Mutex::new(labelling)),
        })
    }

    /// The page's address.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    /// Serves until the process ends: a thread per connection, so a browser's idle
    /// pre-connection never holds up the others; requests take turns on the labelling.
    pub fn run(self) {
        for stream in self.listener.incoming() {
            match stream {
                Ok(stream) => {
                    let (labelling, port) = (Arc::clone(&self.labelling), self.port);
                    std::thread::spawn(move || serve_connection(stream, &labelling, port));
                }
                Err(e) => {
                    // Out of file descriptors, most likely: wait for connections to close.
                    tracing::warn!("label server: accept failed: {e}");
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
    }
}

fn serve_connection(stream: TcpStream, labelling: &Mutex<Labelling>, port: u16) {
    let _ = stream.set_read_timeout(Some(IO_TIMEOUT));
    let _ = stream.set_write_timeout(Some(IO_TIMEOUT));
    let Ok(read_half) = stream.try_clone() else {
        return;
    };
    let response = match read_request(&mut BufReader::new(read_half)) {
        Ok(request) => respond(labelling, &request, port),
        Err(super::http::HttpError::Malformed(m)) => Response::text(400, m),
        // The client went away or stalled: nobody to answer.
        Err(super::http::HttpError::Io(_)) => return,
    };
    let mut stream = stream;
    let _ = response.write_to(&mut stream);
}

/// The response to `request` on a server listening on `port`.
pub fn respond(labelling: &Mutex<Labelling>, request: &Request, port: u16) -> Response {
    let ours = [format!("127.0.0.1:{port}"), format!("localhost:{port}")];
    let host = request.header("host").unwrap_or_default();
    if !ours.iter().any(|h| h == host) {
        return Response::text(
            403,
            format!("Host {host:?} is not this server: open http://127.0.0.1:{port}/"),
        );
    }
    if request.method == "POST" {
        if let Some(origin) = request.header("origin")
            && !ours.iter().any(|h| origin == format!("http://{h}"))
        {
            return Response::text(403, format!("requests from {origin} are not served"));
        }
        if !request
            .header("content-type")
            .is_some_and(|t| t.starts_with("application/json"))
        {
            return Response::text(400, "POST a JSON body (Content-Type: application/json)");
        }
    }
    // A panic in a segmenter elsewhere must not lock the page out for good.
    let mut labelling = labelling.lock().unwrap_or_else(|e| e.into_inner());
    match route(&mut labelling, request) {
        Ok(response) => response,
        Err(e) => {
            let status = match e {
                RequestError::Bad(_) => 400,
                RequestError::NotFound(_) => 404,
                RequestError::Failed(_) => 500,
            };
            Response::text(status, e.to_string())
        }
    }
}

fn route(labelling: &mut Labelling, request: &Request) -> Result<Response, RequestError> {
    let segments: Vec<&str> = request.path.split('/').filter(|s| !s.is_empty()).collect();
    let get = request.method == "GET";
    let post = request.method == "POST";
    Ok(match segments.as_slice() {
        [] if get => Response::new(200, "text/html; charset=utf-8", PAGE),
        ["api", "queue"] if get => json(&labelling.queue()),
        ["api", "ep", e, rest @ ..] => {
            let e = index("episode", e)?;
            match rest {
                ["state"] if get => json(&labelling.state(e)?),
                ["frame", i] if get => Response::new(
                    200,
                    "image/png",
                    labelling.frame_png(e, index("frame", i)?)?,
                ),
                ["mask", i] if get => {
                    Response::new(200, "image/png", labelling.mask_png(e, index("frame", i)?)?)
                }
                ["click"] if post => json(&labelling.click(e, body(request, CLICK_BODY)?)?),
                ["undo"] if post => json(&labelling.undo(e, body(request, FRAME_BODY)?)?),
                ["clear"] if post => json(&labelling.clear(e, body(request, FRAME_BODY)?)?),
                ["propagate"] if post => json(&labelling.propagate(e)?),
                ["save"] if post => json(&labelling.save(e)?),
                _ => return Ok(not_found(request)),
            }
        }
        _ => not_found(request),
    })
}

fn not_found(request: &Request) -> Response {
    Response::text(
        404,
        format!(
            "no {} {} here (see `flowrt label --help`)",
            request.method, request.path
        ),
    )
}

/// The request's JSON body, or a 400 saying what it should be (`shape`).
fn body<T: serde::de::DeserializeOwned>(request: &Request, shape: &str) -> Result<T, RequestError> {
    serde_json::from_slice(&request.body)
        .map_err(|err| RequestError::Bad(format!("{shape}: {err}")))
}

/// A path segment as an index, or a 400 naming `what`.
fn index(what: &str, segment: &str) -> Result<usize, RequestError> {
    segment
        .parse()
        .map_err(|_| RequestError::Bad(format!("{what} index {segment:?} is not a number")))
}

fn json(value: &impl serde::Serialize) -> Response {
    // The state structs are strings, numbers and bools: they always serialise.
    Response::new(
        200,
        "application/json",
        serde_json::to_vec(value).unwrap_or_default(),
    )
}

#[cfg(test)]
mod tests;
