//! The live operator console: a small HTTP/1.1 server on normal-priority threads that serves
//! the page (embedded assets), the run's facts (`/api/info`), its latest state
//! (`/api/snapshot`), a Server-Sent Events stream (`/api/stream`) and token-guarded
//! commands (`/api/command/<name>`). crates/console/SCHEMA.md is the contract with the page;
//! docs/console.md describes the whole.
//!
//! **Data path.** The control cycle hands a fixed-size `Copy` frame every k-th cycle to the
//! runtime's console tap ([`shaketable_runtime::tap`], a fixed-capacity lock-free queue,
//! `try_send` only). One pump thread here drains it every [`PUMP_PERIOD`], turns the newest
//! frame into JSON and offers it to each viewer's bounded queue with `try_send`: a viewer
//! whose queue is full misses that frame, and one that misses [`DROP_AFTER_S`] seconds of
//! frames in a row is disconnected. Nothing here can make the cycle wait.
//!
//! **Why no HTTP framework.** Requests are parsed by `httparse` (the parser under hyper);
//! the sockets are std's, so that every one has read and write time-outs: tiny_http, the
//! small synchronous server, hands a streaming response no write time-out, so one browser
//! that stops reading would pin its thread and make shutdown wait for it. Server-Sent
//! Events rather than WebSocket: the stream is one-way (commands are plain POSTs with the
//! token header), SSE is plain HTTP and the browser reconnects by itself.
//!
//! **Bounds.** At most `max_viewers` streams (one more gets 503) and
//! `max_viewers + `[`EXTRA_CONNECTIONS`] connections in all (more get 503 at once); a request
//! head of at most [`http::MAX_HEAD`] bytes and a body of at most [`http::MAX_BODY`]; read
//! time-out [`READ_TIMEOUT`], write time-out [`WRITE_TIMEOUT`]; per viewer
//! [`VIEWER_QUEUE`] messages queued. Shutdown sets a flag every thread looks at within
//! [`POLL`] and waits at most [`SHUTDOWN_WAIT`] for connection threads.
//!
//! **Authority.** Anyone who reaches the address may watch. Commands need the operator token
//! ([`token`]) in the `X-Shaketable-Token` header (never a URL or a cookie), compared in
//! constant time; a request with an `Origin` other than the console's own is refused with
//! 403 before the token is looked at. There is no start command. `pause`/`resume` go to the
//! loop's request queue (`try_send`, as the operator socket's), `stop`/`abort` raise the
//! controlled stop and `emergency` the emergency stop on the loop's status atomic
//! ([`Status::raise`], as the operator socket and the signals do). Every command, accepted
//! or refused, is logged with its source address and user agent (tracing and the console's
//! event log).
//!
//! Not real-time safe: everything here allocates; none of it runs in the cycle.

pub mod http;
pub mod json;
pub mod token;

use std::collections::VecDeque;
use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use shaketable_motion::cycle::Request;
use shaketable_runtime::driver::Status;
use shaketable_runtime::lifecycle::State;
use shaketable_runtime::queue;
use shaketable_runtime::tap::{TapRx, VibBoard};

pub use token::Token;

/// How often the pump drains the tap.
pub const PUMP_PERIOD: Duration = Duration::from_millis(5);
/// How often every waiting thread looks at the stop flag.
pub const POLL: Duration = Duration::from_millis(100);
/// Read time-out of a connection (the whole request head must come within it).
pub const READ_TIMEOUT: Duration = Duration::from_secs(5);
/// Write time-out of a connection: a viewer whose socket accepts nothing for this long is
/// disconnected.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// Messages queued per viewer; a full queue skips that viewer for the message.
pub const VIEWER_QUEUE: usize = 64;
/// A viewer that missed this many seconds of frames in a row is disconnected.
pub const DROP_AFTER_S: f64 = 2.0;
/// Connections beyond `max_viewers` served at once (page, assets, commands).
pub const EXTRA_CONNECTIONS: usize = 16;
/// Longest a shutdown waits for connection threads before leaving them (each ends within
/// its time-outs on its own).
pub const SHUTDOWN_WAIT: Duration = Duration::from_secs(3);
/// Lines the event log keeps.
pub const LOG_LINES: usize = 512;
/// A stream gets a comment line this often when nothing else is sent (finds dead peers).
const KEEPALIVE: Duration = Duration::from_secs(5);

/// The embedded page: (name under `/assets/`, content type, bytes).
pub const ASSETS: [(&str, &str, &[u8]); 5] = [
    (
        "index.html",
        "text/html; charset=utf-8",
        include_bytes!("../web/index.html"),
    ),
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../web/app.js"),
    ),
    (
        "app.css",
        "text/css; charset=utf-8",
        include_bytes!("../web/app.css"),
    ),
    (
        "uPlot.iife.min.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../web/vendor/uPlot.iife.min.js"),
    ),
    (
        "uPlot.min.css",
        "text/css; charset=utf-8",
        include_bytes!("../web/vendor/uPlot.min.css"),
    ),
];

/// What the console serves and where.
#[derive(Debug, Clone)]
pub struct ConsoleOptions {
    /// Address to listen on (port 0: a free one).
    pub listen: SocketAddr,
    /// Frames per second the page gets (the tap's decimation gives at least this).
    pub update_hz: f64,
    /// The loop rate, Hz.
    pub rate_hz: f64,
    /// Streams at once.
    pub max_viewers: usize,
    /// Where the token goes (mode 0600).
    pub token_file: PathBuf,
    /// `/api/info`'s object (SCHEMA.md `info`).
    pub info: Value,
}

/// Why the console did not start.
#[derive(Debug)]
pub enum Error {
    /// The address cannot be bound.
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The token cannot be made or written.
    Token {
        /// The token file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A thread cannot be started.
    Thread(std::io::Error),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Bind { addr, source } => write!(f, "console: cannot listen on {addr}: {source}"),
            Error::Token { path, source } => write!(
                f,
                "console: cannot write the operator token to {}: {source}",
                path.display()
            ),
            Error::Thread(e) => write!(f, "console: cannot start a thread: {e}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Bind { source, .. } | Error::Token { source, .. } | Error::Thread(source) => {
                Some(source)
            }
        }
    }
}

/// One line of the event log.
#[derive(Debug, Clone)]
struct LogLine {
    seq: u64,
    json: Arc<str>,
}

/// The console's event log: the runtime's events (fed by the thread that drains the event
/// queue), the commands and the console's own notes; the last [`LOG_LINES`] kept. Not
/// real-time safe (locks, allocates); never touched by the cycle.
#[derive(Debug)]
pub struct LogBook {
    start: Instant,
    lines: Mutex<(VecDeque<LogLine>, u64)>,
}

impl LogBook {
    fn new() -> LogBook {
        LogBook {
            start: Instant::now(),
            lines: Mutex::new((VecDeque::with_capacity(LOG_LINES), 0)),
        }
    }

    /// Adds a line; `t` is seconds since the console started.
    pub fn push(&self, level: &str, source: &str, text: &str) {
        let t = self.start.elapsed().as_secs_f64();
        let Ok(mut g) = self.lines.lock() else {
            return;
        };
        let seq = g.1 + 1;
        g.1 = seq;
        let v = json!({"seq": seq, "t": t, "level": level, "source": source, "text": text});
        if g.0.len() >= LOG_LINES {
            g.0.pop_front();
        }
        g.0.push_back(LogLine {
            seq,
            json: v.to_string().into(),
        });
    }

    /// A runtime event's line (as `runtime::report::log_event` words it).
    pub fn push_event(&self, e: &shaketable_runtime::engine::Event, line: &str) {
        let level = match e {
            shaketable_runtime::engine::Event::Stop { cause, .. } if !cause.is_normal() => "warn",
            _ => "info",
        };
        self.push(level, "runtime", line);
    }

    /// Lines after `seq`.
    fn since(&self, seq: u64) -> Vec<LogLine> {
        self.lines.lock().map_or_else(
            |_| Vec::new(),
            |g| g.0.iter().filter(|l| l.seq > seq).cloned().collect(),
        )
    }

    /// The last `n` lines as a JSON array text.
    fn last(&self, n: usize) -> String {
        let g = match self.lines.lock() {
            Ok(g) => g,
            Err(_) => return "[]".into(),
        };
        let skip = g.0.len().saturating_sub(n);
        let parts: Vec<&str> = g.0.iter().skip(skip).map(|l| &*l.json).collect();
        format!("[{}]", parts.join(","))
    }
}

/// Counters of a running console (for tests and the closing report).
#[derive(Debug, Default)]
pub struct Stats {
    /// Frames turned into JSON and offered to the viewers.
    pub frames: AtomicU64,
    /// Messages a viewer missed because its queue was full.
    pub skipped: AtomicU64,
    /// Viewers disconnected for not reading.
    pub dropped_viewers: AtomicU64,
    /// Connections or streams refused because the console was full.
    pub refused: AtomicU64,
    /// Commands accepted.
    pub commands: AtomicU64,
}

struct Viewer {
    tx: SyncSender<Arc<str>>,
    missed: u32,
}

struct Shared {
    rate_hz: f64,
    update_hz: f64,
    max_viewers: usize,
    info: Arc<str>,
    token: Token,
    own_origins: Vec<String>,
    port: u16,
    status: Arc<Status>,
    requests: Mutex<queue::Tx<Request>>,
    frame: Mutex<Option<Arc<str>>>,
    log: Arc<LogBook>,
    vib: Arc<VibBoard>,
    viewers: Mutex<Vec<Viewer>>,
    connections: AtomicUsize,
    stop: AtomicBool,
    stats: Stats,
}

/// The running console; dropping it stops its threads (bounded, see [`SHUTDOWN_WAIT`]).
pub struct Console {
    addr: SocketAddr,
    token_file: PathBuf,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Console {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Console")
            .field("addr", &self.addr)
            .field("token_file", &self.token_file)
            .finish_non_exhaustive()
    }
}

impl Console {
    /// Binds `o.listen`, writes a fresh token to `o.token_file` (mode 0600) and starts the
    /// accepting and pumping threads. `tap` is the cycle's frames, `status` and `requests`
    /// the loop's command paths, `vib` the live test's figures. Not real-time safe.
    pub fn start(
        o: ConsoleOptions,
        tap: TapRx,
        status: Arc<Status>,
        requests: queue::Tx<Request>,
        vib: Arc<VibBoard>,
    ) -> Result<Console, Error> {
        let listener = TcpListener::bind(o.listen).map_err(|source| Error::Bind {
            addr: o.listen,
            source,
        })?;
        let addr = listener.local_addr().map_err(|source| Error::Bind {
            addr: o.listen,
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| Error::Bind {
                addr: o.listen,
                source,
            })?;
        if !addr.ip().is_loopback() {
            tracing::warn!(
                "console: listening on {addr}, which is not a loopback address: anyone who \
                 can reach it can watch the table (commands still need the token)"
            );
        }
        let token = Token::generate().map_err(|source| Error::Token {
            path: o.token_file.clone(),
            source,
        })?;
        token
            .write_to(&o.token_file)
            .map_err(|source| Error::Token {
                path: o.token_file.clone(),
                source,
            })?;
        let mut own_origins = vec![format!("http://{addr}")];
        if addr.ip().is_loopback() {
            own_origins.push(format!("http://localhost:{}", addr.port()));
        }
        let shared = Arc::new(Shared {
            rate_hz: o.rate_hz,
            update_hz: o.update_hz,
            max_viewers: o.max_viewers.max(1),
            info: o.info.to_string().into(),
            token,
            own_origins,
            port: addr.port(),
            status,
            requests: Mutex::new(requests),
            frame: Mutex::new(None),
            log: Arc::new(LogBook::new()),
            vib,
            viewers: Mutex::new(Vec::new()),
            connections: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            stats: Stats::default(),
        });
        shared.log.push(
            "info",
            "console",
            &format!("console listening on http://{addr}/"),
        );
        let mut threads = Vec::new();
        let s2 = shared.clone();
        threads.push(
            std::thread::Builder::new()
                .name("console-pump".into())
                .spawn(move || pump(&s2, tap))
                .map_err(Error::Thread)?,
        );
        let s3 = shared.clone();
        let accept = std::thread::Builder::new()
            .name("console-accept".into())
            .spawn(move || accept_loop(&s3, &listener));
        match accept {
            Ok(t) => threads.push(t),
            Err(e) => {
                shared.stop.store(true, Ordering::Release);
                for t in threads {
                    let _ = t.join();
                }
                return Err(Error::Thread(e));
            }
        }
        Ok(Console {
            addr,
            token_file: o.token_file,
            shared,
            threads,
        })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The token file.
    pub fn token_file(&self) -> &Path {
        &self.token_file
    }

    /// The event log (the events thread feeds it).
    pub fn log(&self) -> Arc<LogBook> {
        self.shared.log.clone()
    }

    /// The counters.
    pub fn stats(&self) -> &Stats {
        &self.shared.stats
    }

    /// Viewers streaming now.
    pub fn viewers(&self) -> usize {
        self.shared.viewers.lock().map_or(0, |v| v.len())
    }

    /// The one stable line `shaketable` prints on stderr at start.
    pub fn banner(&self) -> String {
        format!(
            "console: http://{}/ token file {}",
            self.addr,
            self.token_file.display()
        )
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        let t0 = Instant::now();
        while self.shared.connections.load(Ordering::Acquire) > 0 && t0.elapsed() < SHUTDOWN_WAIT {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// One SSE message.
fn sse(event: &str, data: &str) -> Arc<str> {
    format!("event: {event}\ndata: {data}\n\n").into()
}

/// Offers `msg` to every viewer without waiting; a viewer that misses
/// [`DROP_AFTER_S`] seconds of messages in a row, or has gone, is removed.
fn broadcast(sh: &Shared, msg: &Arc<str>) {
    let drop_after = (DROP_AFTER_S * sh.update_hz).ceil().max(1.0) as u32;
    let Ok(mut vs) = sh.viewers.lock() else {
        return;
    };
    vs.retain_mut(|v| match v.tx.try_send(msg.clone()) {
        Ok(()) => {
            v.missed = 0;
            true
        }
        Err(TrySendError::Full(_)) => {
            sh.stats.skipped.fetch_add(1, Ordering::Relaxed);
            v.missed += 1;
            if v.missed > drop_after {
                sh.stats.dropped_viewers.fetch_add(1, Ordering::Relaxed);
                false
            } else {
                true
            }
        }
        Err(TrySendError::Disconnected(_)) => false,
    });
}

/// The pump: tap → JSON → viewers; the log's new lines; the vibration board's changes.
fn pump(sh: &Shared, mut tap: TapRx) {
    let mut seq = 0u64;
    let mut log_seq = 0u64;
    let mut vib_version = 0u64;
    while !sh.stop.load(Ordering::Acquire) {
        let mut newest = None;
        while let Some(f) = tap.rx.try_recv() {
            newest = Some(f);
        }
        if let Some(f) = newest {
            seq += 1;
            let dropped = tap.stats.dropped.load(Ordering::Relaxed);
            let text: Arc<str> = json::frame(&f, seq, sh.rate_hz, dropped).to_string().into();
            if let Ok(mut g) = sh.frame.lock() {
                *g = Some(text.clone());
            }
            sh.stats.frames.fetch_add(1, Ordering::Relaxed);
            broadcast(sh, &sse("frame", &text));
        }
        for l in sh.log.since(log_seq) {
            log_seq = l.seq;
            broadcast(sh, &sse("log", &l.json));
        }
        let v = sh.vib.version();
        if v != vib_version {
            vib_version = v;
            if let Some(snap) = sh.vib.latest() {
                broadcast(sh, &sse("vib", &snap.to_string()));
            }
        }
        std::thread::sleep(PUMP_PERIOD);
    }
}

/// Takes connections until the stop flag; each gets its own thread, within the bound.
fn accept_loop(sh: &Arc<Shared>, listener: &TcpListener) {
    let cap = sh.max_viewers + EXTRA_CONNECTIONS;
    while !sh.stop.load(Ordering::Acquire) {
        match listener.accept() {
            Ok((mut s, peer)) => {
                if s.set_nonblocking(false).is_err() {
                    continue;
                }
                let _ = s.set_read_timeout(Some(READ_TIMEOUT));
                let _ = s.set_write_timeout(Some(WRITE_TIMEOUT));
                let _ = s.set_nodelay(true);
                if sh.connections.load(Ordering::Acquire) >= cap {
                    sh.stats.refused.fetch_add(1, Ordering::Relaxed);
                    let _ = s.set_write_timeout(Some(Duration::from_millis(200)));
                    http::respond_error(&mut s, 503, "console busy: too many connections");
                    continue;
                }
                sh.connections.fetch_add(1, Ordering::AcqRel);
                let s2 = sh.clone();
                let spawned = std::thread::Builder::new()
                    .name("console-conn".into())
                    .spawn(move || {
                        handle(&s2, s, peer);
                        s2.connections.fetch_sub(1, Ordering::AcqRel);
                    });
                if spawned.is_err() {
                    sh.connections.fetch_sub(1, Ordering::AcqRel);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// One connection: one request, one answer (or a stream until the viewer or the console
/// goes).
fn handle(sh: &Shared, mut s: TcpStream, peer: SocketAddr) {
    let req = match http::read_request(&mut s) {
        Ok(r) => r,
        Err(http::ReadError::Status(code, why)) => {
            http::respond_error(&mut s, code, why);
            linger(&mut s);
            return;
        }
        Err(http::ReadError::Gone) => return,
    };
    let path = req.path.as_str();
    match (req.method.as_str(), path) {
        ("GET", "/") | ("GET", "/index.html") => asset(&mut s, "index.html"),
        ("GET", p) if p.starts_with("/assets/") => asset(&mut s, &p["/assets/".len()..]),
        ("GET", "/api/info") => http::respond(&mut s, 200, "application/json", sh.info.as_bytes()),
        ("GET", "/api/snapshot") => {
            let body = snapshot(sh);
            http::respond(&mut s, 200, "application/json", body.as_bytes());
        }
        ("GET", "/api/stream") => stream(sh, s),
        ("POST", p) if p.starts_with("/api/command/") => {
            command(sh, &mut s, &req, peer, &p["/api/command/".len()..]);
        }
        (_, "/" | "/index.html" | "/api/info" | "/api/snapshot" | "/api/stream") => {
            http::respond_error(&mut s, 405, "method not allowed");
        }
        (_, p) if p.starts_with("/api/command/") || p.starts_with("/assets/") => {
            http::respond_error(&mut s, 405, "method not allowed");
        }
        _ => http::respond_error(&mut s, 404, "not found"),
    }
}

/// A lingering close after a refused request: the answer is sent, the write side shut, and
/// what the client still sends is read and dropped (at most 64 KiB, at most 200 ms), so its
/// unread bytes do not turn the close into a reset that loses the answer.
fn linger(s: &mut TcpStream) {
    use std::io::Read;
    let _ = s.shutdown(std::net::Shutdown::Write);
    let _ = s.set_read_timeout(Some(Duration::from_millis(200)));
    let t0 = Instant::now();
    let mut buf = [0u8; 4096];
    let mut n = 0usize;
    while n < 64 * 1024 && t0.elapsed() < Duration::from_millis(200) {
        match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(k) => n += k,
        }
    }
}

fn asset(s: &mut TcpStream, name: &str) {
    match ASSETS.iter().find(|(n, _, _)| *n == name) {
        Some((_, ct, body)) => http::respond(s, 200, ct, body),
        None => http::respond_error(s, 404, "no such asset"),
    }
}

/// `/api/snapshot`: the latest frame, the vibration figures and the last 100 log lines.
fn snapshot(sh: &Shared) -> String {
    let frame = sh
        .frame
        .lock()
        .ok()
        .and_then(|g| g.clone())
        .map_or_else(|| "null".to_string(), |f| f.to_string());
    let vib = sh
        .vib
        .latest()
        .map_or_else(|| "null".to_string(), |v| v.to_string());
    format!(
        "{{\"frame\":{frame},\"vib\":{vib},\"log\":{}}}",
        sh.log.last(100)
    )
}

/// `/api/stream`: registers a viewer (or refuses with 503 when `max_viewers` stream
/// already), then writes what the pump queues for it until it or the console goes.
fn stream(sh: &Shared, mut s: TcpStream) {
    let (tx, rx) = mpsc::sync_channel::<Arc<str>>(VIEWER_QUEUE);
    {
        let Ok(mut vs) = sh.viewers.lock() else {
            return;
        };
        if vs.len() >= sh.max_viewers {
            drop(vs);
            sh.stats.refused.fetch_add(1, Ordering::Relaxed);
            http::respond_error(
                &mut s,
                503,
                &format!("{} viewers are connected already", sh.max_viewers),
            );
            return;
        }
        vs.push(Viewer { tx, missed: 0 });
    }
    let head = format!(
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
         Content-Security-Policy: {}\r\nX-Content-Type-Options: nosniff\r\n\
         Connection: close\r\n\r\nretry: 1000\n\n",
        http::CSP
    );
    let mut first = head;
    first.push_str(&sse("info", &sh.info));
    if let Some(f) = sh.frame.lock().ok().and_then(|g| g.clone()) {
        first.push_str(&sse("frame", &f));
    }
    if let Some(v) = sh.vib.latest() {
        first.push_str(&sse("vib", &v.to_string()));
    }
    if s.write_all(first.as_bytes()).is_err() {
        return;
    }
    let mut last = Instant::now();
    loop {
        match rx.recv_timeout(POLL) {
            Ok(m) => {
                if s.write_all(m.as_bytes()).is_err() {
                    return;
                }
                last = Instant::now();
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if sh.stop.load(Ordering::Acquire) {
                    return;
                }
                if last.elapsed() >= KEEPALIVE {
                    if s.write_all(b": keep-alive\n\n").is_err() {
                        return;
                    }
                    last = Instant::now();
                }
            }
            // Dropped by the pump (it did not read) or the console ends.
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        }
    }
}

/// What a command does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Command {
    /// Through the loop's request queue.
    Queued(Request),
    /// On the status atomic.
    Stop(Request),
}

fn parse_command(name: &str) -> Option<Command> {
    match name {
        "pause" => Some(Command::Queued(Request::Pause)),
        "resume" => Some(Command::Queued(Request::Resume)),
        "stop" | "abort" => Some(Command::Stop(Request::Abort)),
        "emergency" => Some(Command::Stop(Request::Emergency)),
        _ => None,
    }
}

/// True when `origin` is this console's own (or an IP-literal `Host` of this port: a page
/// opened by the address the operator typed; a host *name* is never taken from `Host`, so
/// a DNS-rebinding page cannot pass).
fn own_origin(sh: &Shared, origin: &str, host: &str) -> bool {
    if sh.own_origins.iter().any(|o| o == origin) {
        return true;
    }
    host.parse::<SocketAddr>()
        .is_ok_and(|a| a.port() == sh.port && origin == format!("http://{a}"))
}

/// Decides a command: (status, what it did or why not).
fn decide(sh: &Shared, req: &http::Request, name: &str) -> (u16, String) {
    if let Some(origin) = req.header("origin") {
        let origin = String::from_utf8_lossy(origin);
        if !own_origin(sh, &origin, &req.header_text("host")) {
            return (403, format!("foreign origin {origin}"));
        }
    }
    match req.header("x-shaketable-token") {
        None => return (401, "missing operator token".into()),
        Some(t) if !sh.token.matches(t.trim_ascii()) => {
            return (401, "wrong operator token".into())
        }
        Some(_) => {}
    }
    let Some(cmd) = parse_command(name) else {
        return (
            404,
            "no such command (the console cannot start motion)".into(),
        );
    };
    let Ok(mut tx) = sh.requests.lock() else {
        return (503, "request path unavailable".into());
    };
    let state = sh.status.state();
    if tx.is_abandoned() || state == Some(State::Finalized) {
        return (409, "the loop has ended".into());
    }
    match cmd {
        Command::Queued(r) => {
            if state != Some(State::Running) {
                return (
                    409,
                    format!(
                        "{name} applies while running (state {})",
                        state.map_or("?", State::name)
                    ),
                );
            }
            match tx.try_send(r) {
                Ok(()) => (200, format!("{name} queued")),
                Err(_) => (429, "request queue full, try again".into()),
            }
        }
        Command::Stop(r) => {
            if r == Request::Abort && matches!(state, Some(State::Fault | State::Depressurised)) {
                return (
                    409,
                    format!("already stopped (state {})", state.map_or("?", State::name)),
                );
            }
            sh.status.raise(r);
            (
                200,
                match r {
                    Request::Emergency => "emergency stop requested".into(),
                    _ => "controlled stop requested".into(),
                },
            )
        }
    }
}

/// `POST /api/command/<name>`: decided, logged with its source, answered.
fn command(sh: &Shared, s: &mut TcpStream, req: &http::Request, peer: SocketAddr, name: &str) {
    let name: String = name.chars().take(32).collect();
    let (code, what) = decide(sh, req, &name);
    let ua: String = req.header_text("user-agent").chars().take(120).collect();
    let line = format!("command {name} from {peer} ({ua}): {code} {what}");
    if code == 200 {
        sh.stats.commands.fetch_add(1, Ordering::Relaxed);
        tracing::warn!("console {line}");
        sh.log.push("warn", "console", &line);
    } else {
        tracing::info!("console {line}");
        sh.log.push("info", "console", &line);
    }
    if code == 200 {
        http::respond_json(
            s,
            200,
            &json!({"ok": true, "command": name, "result": what}),
        );
    } else {
        http::respond_json(
            s,
            code,
            &json!({"ok": false, "command": name, "error": what}),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_the_four_of_the_operator_socket_and_no_start() {
        assert_eq!(
            parse_command("pause"),
            Some(Command::Queued(Request::Pause))
        );
        assert_eq!(
            parse_command("resume"),
            Some(Command::Queued(Request::Resume))
        );
        assert_eq!(parse_command("stop"), Some(Command::Stop(Request::Abort)));
        assert_eq!(parse_command("abort"), Some(Command::Stop(Request::Abort)));
        assert_eq!(
            parse_command("emergency"),
            Some(Command::Stop(Request::Emergency))
        );
        for n in ["start", "run", "", "PAUSE", "pause "] {
            assert_eq!(parse_command(n), None, "{n:?}");
        }
    }
}
