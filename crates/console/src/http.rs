//! The HTTP/1.1 subset the console speaks: one request per connection (`Connection:
//! close`), its head parsed by `httparse` within [`MAX_HEAD`] bytes, a body of at most
//! [`MAX_BODY`] bytes (read and ignored), and plain responses.

use std::io::{Read, Write};
use std::net::TcpStream;

/// Longest request head accepted, bytes; a longer one gets 431.
pub const MAX_HEAD: usize = 8 * 1024;

/// Longest request body accepted, bytes (commands carry none); a longer one gets 413.
pub const MAX_BODY: usize = 1024;

/// Headers parsed at most; more gets 431.
const MAX_HEADERS: usize = 32;

/// One parsed request.
#[derive(Debug, Clone)]
pub struct Request {
    /// `GET`, `POST`, ...
    pub method: String,
    /// The path without the query.
    pub path: String,
    /// Headers, names lower-cased, values as text (lossy).
    pub headers: Vec<(String, Vec<u8>)>,
}

impl Request {
    /// The first header named `name` (lower-case).
    pub fn header(&self, name: &str) -> Option<&[u8]> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// The header as text (lossy), empty when absent.
    pub fn header_text(&self, name: &str) -> String {
        self.header(name)
            .map(|v| String::from_utf8_lossy(v).into_owned())
            .unwrap_or_default()
    }
}

/// Why a request was not read.
#[derive(Debug)]
pub enum ReadError {
    /// Answer with this status and close.
    Status(u16, &'static str),
    /// The peer went away or timed out: close without answering.
    Gone,
}

/// Reads one request head (and its body, when it is small) from `s`. Bounded: at most
/// [`MAX_HEAD`] + [`MAX_BODY`] bytes are read; the socket's read time-out bounds the wait.
pub fn read_request(s: &mut TcpStream) -> Result<Request, ReadError> {
    let mut buf = vec![0u8; MAX_HEAD];
    let mut n = 0usize;
    loop {
        if n >= buf.len() {
            return Err(ReadError::Status(431, "request head too large"));
        }
        let got = match s.read(buf.get_mut(n..).unwrap_or_default()) {
            Ok(0) => return Err(ReadError::Gone),
            Ok(k) => k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(_) => return Err(ReadError::Gone),
        };
        n += got;
        let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(buf.get(..n).unwrap_or_default()) {
            Ok(httparse::Status::Partial) => continue,
            Ok(httparse::Status::Complete(head_len)) => {
                let method = req.method.unwrap_or("").to_string();
                let target = req.path.unwrap_or("/");
                let path = target.split(['?', '#']).next().unwrap_or("/").to_string();
                let headers: Vec<(String, Vec<u8>)> = req
                    .headers
                    .iter()
                    .map(|h| (h.name.to_ascii_lowercase(), h.value.to_vec()))
                    .collect();
                let r = Request {
                    method,
                    path,
                    headers,
                };
                if r.header("transfer-encoding").is_some() {
                    return Err(ReadError::Status(411, "chunked bodies are not accepted"));
                }
                let len = match r.header("content-length") {
                    None => 0,
                    Some(v) => std::str::from_utf8(v)
                        .ok()
                        .and_then(|t| t.trim().parse::<usize>().ok())
                        .ok_or(ReadError::Status(400, "bad content-length"))?,
                };
                if len > MAX_BODY {
                    return Err(ReadError::Status(413, "request body too large"));
                }
                // The body is read (so the peer sees its answer, not a reset) and ignored.
                let mut have = n - head_len;
                let mut sink = [0u8; 256];
                while have < len {
                    match s.read(&mut sink) {
                        Ok(0) => return Err(ReadError::Gone),
                        Ok(k) => have += k,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(_) => return Err(ReadError::Gone),
                    }
                }
                return Ok(r);
            }
            Err(httparse::Error::TooManyHeaders) => {
                return Err(ReadError::Status(431, "too many headers"))
            }
            Err(_) => return Err(ReadError::Status(400, "malformed request")),
        }
    }
}

/// The reason phrase of `code`.
pub fn reason(code: u16) -> &'static str {
    match code {
        200 => "OK",
        400 => "Bad Request",
        401 => "Unauthorized",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        409 => "Conflict",
        411 => "Length Required",
        413 => "Content Too Large",
        429 => "Too Many Requests",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        _ => "Error",
    }
}

/// The strict content security policy every answer carries: only this origin's own
/// scripts, styles and connections.
pub const CSP: &str = "default-src 'self'; img-src 'self' data:; frame-ancestors 'none'";

/// Writes a whole response and flushes it; errors mean the peer is gone (ignored by the
/// callers, which close the connection anyway).
pub fn respond(s: &mut TcpStream, code: u16, content_type: &str, body: &[u8]) {
    let head = format!(
        "HTTP/1.1 {code} {}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nContent-Security-Policy: {CSP}\r\n\
         X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        reason(code),
        body.len()
    );
    let _ = s.write_all(head.as_bytes());
    let _ = s.write_all(body);
    let _ = s.flush();
}

/// A JSON answer.
pub fn respond_json(s: &mut TcpStream, code: u16, v: &serde_json::Value) {
    respond(s, code, "application/json", v.to_string().as_bytes());
}

/// A JSON error answer `{"ok":false,"error":...}`.
pub fn respond_error(s: &mut TcpStream, code: u16, why: &str) {
    respond_json(s, code, &serde_json::json!({"ok": false, "error": why}));
}
