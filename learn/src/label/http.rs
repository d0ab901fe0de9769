//! The little HTTP/1.1 the label page needs: one request per connection (`Connection: close`),
//! GET and POST with a `Content-Length` body, bounded sizes. A local page with a dozen routes
//! does not need a server crate; this keeps `flowrt label` to std and the workspace's crates.

use std::io::{BufRead, Read, Write};

/// Longest request line or header line, bytes.
const MAX_LINE: usize = 8 * 1024;
/// Most header lines.
const MAX_HEADERS: usize = 100;
/// Largest body (the page posts clicks of a few dozen bytes).
const MAX_BODY: usize = 64 * 1024;

/// One request.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub method: String,
    /// The target without its query string.
    pub path: String,
    /// Header names lower-cased.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Request {
    pub fn header(&self, name: &str) -> Option<&str> {
        (self.headers.iter())
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// A request that cannot be read; answered 400 where the connection still works.
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    #[error("malformed request: {0}")]
    Malformed(String),
    #[error("connection: {0}")]
    Io(#[from] std::io::Error),
}

/// Reads one request from `r`.
pub fn read_request(r: &mut impl BufRead) -> Result<Request, HttpError> {
    let bad = |s: &str| HttpError::Malformed(s.to_owned());
    let line = read_line(r)?;
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version)) = (parts.next(), parts.next(), parts.next())
    else {
        return Err(bad("the request line is not `METHOD TARGET HTTP/1.1`"));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(bad("only HTTP/1.x is served"));
    }
    let path = target.split('?').next().unwrap_or_default().to_owned();
    let mut headers = Vec::new();
    loop {
        let line = read_line(r)?;
        if line.is_empty() {
            break;
        }
        if headers.len() == MAX_HEADERS {
            return Err(bad("too many headers"));
        }
        let (name, value) = line
            .split_once(':')
            .ok_or_else(|| bad("a header without `:`"))?;
        headers.push((name.trim().to_ascii_lowercase(), value.trim().to_owned()));
    }
    let mut request = Request {
        method: method.to_owned(),
        path,
        headers,
        body: Vec::new(),
    };
    if request.header("transfer-encoding").is_some() {
        return Err(bad("chunked bodies are not served; send Content-Length"));
    }
    let length = match request.header("content-length") {
        Some(v) => v
            .parse::<usize>()
            .map_err(|_| bad("Content-Length is not a number"))?,
        None => 0,
    };
    if length > MAX_BODY {
        return Err(bad("the body is larger than 64 KiB"));
    }
    request.body.resize(length, 0);
    r.read_exact(&mut request.body)?;
    Ok(request)
}

/// One line without its CRLF, at most [`MAX_LINE`] bytes.
fn read_line(r: &mut impl BufRead) -> Result<String, HttpError> {
    let mut line = Vec::new();
    r.by_ref()
        .take(MAX_LINE as u64 + 1)
        .read_until(b'\n', &mut line)?;
    if line.last() != Some(&b'\n') {
        return Err(HttpError::Malformed(if line.len() > MAX_LINE {
            "a line longer than 8 KiB".to_owned()
        } else {
            "the connection closed mid-request".to_owned()
        }));
    }
    while matches!(line.last(), Some(b'\n' | b'\r')) {
        line.pop();
    }
    String::from_utf8(line).map_err(|_| HttpError::Malformed("a line that is not UTF-8".into()))
}

/// One response.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
}

impl Response {
    pub fn new(status: u16, content_type: &'static str, body: impl Into<Vec<u8>>) -> Self {
        Self {
            status,
            content_type,
            body: body.into(),
        }
    }

    /// A plain-text message, for errors (the page shows it as is).
    pub fn text(status: u16, message: impl Into<String>) -> Self {
        let mut body = message.into();
        body.push('\n');
        Self::new(status, "text/plain; charset=utf-8", body)
    }

    /// Writes the response and asks the client to close the connection.
    pub fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        let reason = match self.status {
            200 => "OK",
            400 => "Bad Request",
            403 => "Forbidden",
            404 => "Not Found",
            405 => "Method Not Allowed",
            _ => "Internal Server Error",
        };
        // Nothing from elsewhere: the page is self-contained, and the policy keeps it so.
        write!(
            w,
            "HTTP/1.1 {} {reason}\r\nContent-Type: {}\r\nContent-Length: {}\r\n\
             Cache-Control: no-store\r\nConnection: close\r\nX-Content-Type-Options: nosniff\r\n\
             Content-Security-Policy: default-src 'self'; script-src 'unsafe-inline'; \
             style-src 'unsafe-inline'; img-src 'self'\r\n\r\n",
            self.status,
            self.content_type,
            self.body.len()
        )?;
        w.write_all(&self.body)?;
        w.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_post_with_a_body_is_read_whole() {
        let raw =
            b"POST /api/ep/0/click?x=1 HTTP/1.1\r\nHost: a\r\nContent-Length: 4\r\n\r\n{\"a\"";
        let request = read_request(&mut &raw[..]).unwrap();
        assert_eq!(
            (request.method.as_str(), request.path.as_str()),
            ("POST", "/api/ep/0/click")
        );
        assert_eq!(request.header("host"), Some("a"));
        assert_eq!(request.body, b"{\"a\"");
    }

    #[test]
    fn oversized_or_truncated_requests_are_refused() {
        let long = format!("GET /{} HTTP/1.1\r\n\r\n", "a".repeat(MAX_LINE));
        let err = read_request(&mut long.as_bytes()).unwrap_err().to_string();
        assert!(err.contains("longer than 8 KiB"), "{err}");
        let big = "POST / HTTP/1.1\r\nContent-Length: 999999\r\n\r\n";
        let err = read_request(&mut big.as_bytes()).unwrap_err().to_string();
        assert!(err.contains("64 KiB"), "{err}");
        let cut = "GET / HTTP/1.1\r\nHost: a";
        let err = read_request(&mut cut.as_bytes()).unwrap_err().to_string();
        assert!(err.contains("closed mid-request"), "{err}");
    }
}
