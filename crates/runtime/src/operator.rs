//! The operator interface: a local Unix-domain socket (mode 0660: owner and group only) that
//! answers `status` and takes `pause`, `resume`, `abort` (alias `stop`: a controlled stop)
//! and `emergency` (an emergency stop), one command per line, each answered with one line.
//! There is no network listener.
//!
//! * **Mode from the start**: the socket is bound in a private directory (mode 0700), set to
//!   0660 there and renamed into place, so it is never reachable with the umask's mode.
//! * **One instance**: a lock file `<socket>.lock` ([`crate::lock`]) refuses a second
//!   instance naming the holder's pid; a socket file already at the path is connect-tested
//!   first, and one that answers (an instance without the lock) is refused, one that does
//!   not (left by a killed process) is replaced.
//! * **Several clients**: one thread polls the listener and up to [`MAX_CLIENTS`]
//!   non-blocking connections; a slow or silent client blocks no other, and when all slots
//!   are taken the client idle the longest makes room for the new one.
//! * **Bounded**: a line longer than [`MAX_LINE`] bytes is refused and its client
//!   disconnected; answers a client does not read past [`MAX_PENDING`] bytes disconnect it.
//!   Memory stays bounded whatever clients send.
//! * **Stops first**: `abort`, `stop` and `emergency` bypass the request queue: they are
//!   raised on the loop's status atomic at once (the most severe request wins, as the
//!   signals' are), which the loop reads before the queue every cycle; they are never
//!   answered `busy`. `pause` and `resume` go through a fixed-capacity lock-free queue
//!   ([`crate::queue`]: `try_send` here, one `try_recv` per cycle there); a full queue answers
//!   `busy`.
//! * **Shutdown cannot hang**: the thread wakes every [`POLL_PERIOD_MS`] ms to look at its
//!   stop flag; dropping the socket joins it and removes the socket file only if it is still
//!   the one this instance bound.
//!
//! Not real-time safe (allocates per connection); nothing here runs in the cycle.

use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use super::driver::Status;
use super::queue;
use crate::error::{Error, SocketProblem};
use crate::lock::InstanceLock;
use shaketable_motion::cycle::Request;

/// Capacity of the operator → cycle queue for `pause` and `resume`; a full queue answers
/// `busy`.
const QUEUE_CAPACITY: usize = 8;

/// Connections served at once; one more evicts the client idle the longest.
pub const MAX_CLIENTS: usize = 8;

/// Longest command line accepted, bytes (without its newline).
pub const MAX_LINE: usize = 256;

/// Answers queued for a client that does not read them, bytes, before it is disconnected.
pub const MAX_PENDING: usize = 4096;

/// Reads of 1 KiB from one client per poll round.
const READS_PER_ROUND: usize = 16;

/// How often the serving thread looks at its stop flag, ms: the bound on a shutdown.
pub const POLL_PERIOD_MS: u16 = 50;

/// The running operator socket; dropping it stops the thread and removes the socket file.
#[derive(Debug)]
pub struct OperatorSocket {
    path: PathBuf,
    /// Device and inode of the socket this instance bound.
    id: (u64, u64),
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _lock: InstanceLock,
}

impl Drop for OperatorSocket {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        // Only our own socket: a file someone put in its place since is left alone.
        if std::fs::symlink_metadata(&self.path).is_ok_and(|m| (m.dev(), m.ino()) == self.id) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// One command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Command {
    Status,
    /// Through the queue.
    Queued(Request),
    /// On the status atomic, ahead of everything queued.
    Stop(Request),
}

/// Parses one command line.
fn parse_command(line: &str) -> Result<Command, Error> {
    match line.trim() {
        "status" => Ok(Command::Status),
        "pause" => Ok(Command::Queued(Request::Pause)),
        "resume" => Ok(Command::Queued(Request::Resume)),
        "abort" | "stop" => Ok(Command::Stop(Request::Abort)),
        "emergency" => Ok(Command::Stop(Request::Emergency)),
        other => Err(Error::UnknownCommand {
            command: other.chars().take(64).collect(),
        }),
    }
}

/// The answer to one line (without its newline).
fn answer(line: &str, status: &Status, tx: &mut queue::Tx<Request>) -> String {
    let cmd = match parse_command(line) {
        Ok(c) => c,
        Err(e) => return format!("error: {e}"),
    };
    match cmd {
        Command::Status => status.line(),
        _ if tx.is_abandoned() => "error: the loop has ended".into(),
        Command::Stop(r) => {
            status.raise(r);
            tracing::warn!("operator request: {r:?}");
            match r {
                Request::Emergency => "ok emergency: emergency stop requested".into(),
                _ => format!("ok {}: controlled stop requested", line.trim()),
            }
        }
        Command::Queued(r) => match tx.try_send(r) {
            Ok(()) => {
                tracing::info!("operator request: {r:?}");
                format!("ok {}", line.trim())
            }
            Err(_) => "busy: request queue full, try again".into(),
        },
    }
}

/// One connection: its partial line, its unsent answers, when it last sent anything.
struct Client {
    stream: UnixStream,
    line: Vec<u8>,
    out: Vec<u8>,
    last: Instant,
    /// Answer what is pending, then close.
    closing: bool,
}

impl Client {
    fn new(stream: UnixStream) -> Client {
        Client {
            stream,
            line: Vec::with_capacity(MAX_LINE + 1),
            out: Vec::new(),
            last: Instant::now(),
            closing: false,
        }
    }

    fn say(&mut self, text: &str) {
        self.out.extend_from_slice(text.as_bytes());
        self.out.push(b'\n');
        if self.out.len() > MAX_PENDING {
            // It does not read its answers: nothing more is kept for it.
            self.out.clear();
            self.closing = true;
        }
    }

    /// Reads what is there (at most [`READS_PER_ROUND`] reads, so a client that never
    /// stops sending shares the thread with the others) and answers every complete line.
    /// False: the client is gone.
    fn read(&mut self, status: &Status, tx: &mut queue::Tx<Request>) -> bool {
        let mut buf = [0u8; 1024];
        for _ in 0..READS_PER_ROUND {
            match self.stream.read(&mut buf) {
                Ok(0) => return false,
                Ok(n) => {
                    self.last = Instant::now();
                    for &b in buf.iter().take(n) {
                        if self.closing {
                            break;
                        }
                        if b == b'\n' {
                            let text = String::from_utf8_lossy(&self.line).into_owned();
                            self.line.clear();
                            if !text.trim().is_empty() {
                                let a = answer(&text, status, tx);
                                self.say(&a);
                            }
                        } else if self.line.len() >= MAX_LINE {
                            self.line.clear();
                            self.say(&format!(
                                "error: line longer than {MAX_LINE} bytes; disconnecting"
                            ));
                            self.closing = true;
                        } else {
                            self.line.push(b);
                        }
                    }
                    if self.closing {
                        return true;
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return true,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => return false,
            }
        }
        true
    }

    /// Sends what it can of the pending answers. False: the client is gone.
    fn flush(&mut self) -> bool {
        while !self.out.is_empty() {
            match self.stream.write(&self.out) {
                Ok(0) => return false,
                Ok(n) => {
                    self.out.drain(..n);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return true,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => return false,
            }
        }
        true
    }
}

/// The serving thread's loop: the listener and the clients in one `poll`.
fn serve(listener: &UnixListener, status: &Status, tx: &mut queue::Tx<Request>, stop: &AtomicBool) {
    use nix::poll::{poll, PollFd, PollFlags};
    let mut clients: Vec<Client> = Vec::with_capacity(MAX_CLIENTS);
    while !stop.load(Ordering::Acquire) {
        let (listen_ready, ready): (bool, Vec<(bool, bool)>) = {
            let mut fds = Vec::with_capacity(clients.len() + 1);
            fds.push(PollFd::new(listener.as_fd(), PollFlags::POLLIN));
            for c in &clients {
                let mut ev = PollFlags::POLLIN;
                if !c.out.is_empty() {
                    ev |= PollFlags::POLLOUT;
                }
                fds.push(PollFd::new(c.stream.as_fd(), ev));
            }
            match poll(&mut fds, POLL_PERIOD_MS) {
                Ok(_) => {}
                Err(nix::errno::Errno::EINTR) => continue,
                Err(e) => {
                    tracing::error!("operator socket: poll: {e}; the socket stops serving");
                    return;
                }
            }
            let flags = |f: &PollFd| f.revents().unwrap_or(PollFlags::empty());
            let mut it = fds.iter();
            let l = it.next().is_some_and(|f| !flags(f).is_empty());
            let r = it
                .map(|f| {
                    let x = flags(f);
                    (
                        x.intersects(PollFlags::POLLIN | PollFlags::POLLHUP | PollFlags::POLLERR),
                        x.contains(PollFlags::POLLOUT),
                    )
                })
                .collect();
            (l, r)
        };
        let mut keep = vec![true; clients.len()];
        for ((c, (readable, writable)), k) in clients.iter_mut().zip(ready).zip(keep.iter_mut()) {
            if readable && !c.closing {
                *k = c.read(status, tx);
            }
            if *k && (writable || !c.out.is_empty()) {
                *k = c.flush();
            }
            if *k && c.closing && c.out.is_empty() {
                *k = false;
            }
        }
        let mut keep = keep.into_iter();
        clients.retain(|_| keep.next().unwrap_or(false));
        if listen_ready {
            accept(listener, &mut clients);
        }
    }
}

/// Takes every pending connection; when all slots are taken the client idle the longest is
/// told and disconnected.
fn accept(listener: &UnixListener, clients: &mut Vec<Client>) {
    loop {
        match listener.accept() {
            Ok((s, _)) => {
                if s.set_nonblocking(true).is_err() {
                    continue;
                }
                if clients.len() >= MAX_CLIENTS {
                    if let Some(i) = clients
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, c)| c.last)
                        .map(|(i, _)| i)
                    {
                        let mut old = clients.swap_remove(i);
                        old.say(&format!(
                            "error: {MAX_CLIENTS} clients connected; the one idle the longest \
                             (this one) is disconnected"
                        ));
                        let _ = old.flush();
                    }
                }
                clients.push(Client::new(s));
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
}

/// Refuses a live socket at `path` and removes a stale one (any other file is an error).
fn clear_path(path: &Path, fail: &dyn Fn(SocketProblem) -> Error) -> Result<(), Error> {
    use std::os::unix::fs::FileTypeExt;
    let Ok(m) = std::fs::symlink_metadata(path) else {
        return Ok(());
    };
    if !m.file_type().is_socket() {
        return Err(fail(SocketProblem::NotASocket));
    }
    if let Ok(s) = UnixStream::connect(path) {
        let pid = nix::sys::socket::getsockopt(&s, nix::sys::socket::sockopt::PeerCredentials)
            .ok()
            .and_then(|c| u32::try_from(c.pid()).ok());
        return Err(fail(SocketProblem::Live { pid }));
    }
    std::fs::remove_file(path).map_err(|e| fail(SocketProblem::Remove(Arc::new(e))))
}

/// Binds `path` in a private directory beside it, sets mode 0660 there and renames it into
/// place; returns the listener and the bound socket's device and inode.
fn bind_private(
    path: &Path,
    fail: &dyn Fn(SocketProblem) -> Error,
) -> Result<(UnixListener, (u64, u64)), Error> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map_or_else(|| "operator".into(), |n| n.to_string_lossy().into_owned());
    let private = parent.join(format!(".{name}.{}.bind", std::process::id()));
    // A directory left by a killed process with this pid (pids are reused) goes first.
    let _ = std::fs::remove_dir_all(&private);
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&private)
        .map_err(|e| fail(SocketProblem::PrivateDir(Arc::new(e))))?;
    let inner = private.join("s");
    let bound = (|| {
        let l = UnixListener::bind(&inner).map_err(|e| fail(SocketProblem::Bind(Arc::new(e))))?;
        std::fs::set_permissions(&inner, std::fs::Permissions::from_mode(0o660))
            .map_err(|e| fail(SocketProblem::Chmod(Arc::new(e))))?;
        let m = std::fs::symlink_metadata(&inner)
            .map_err(|e| fail(SocketProblem::Bind(Arc::new(e))))?;
        std::fs::rename(&inner, path).map_err(|e| fail(SocketProblem::Rename(Arc::new(e))))?;
        Ok((l, (m.dev(), m.ino())))
    })();
    let _ = std::fs::remove_dir_all(&private);
    bound
}

/// Takes the instance lock `<path>.lock`, refuses a live socket at `path` and replaces a
/// stale one, binds with mode 0660 from the start and starts the serving thread. Returns
/// the socket and the cycle's end of the pause/resume queue.
pub fn start(
    path: &Path,
    status: Arc<Status>,
) -> Result<(OperatorSocket, queue::Rx<Request>), Error> {
    let fail = |problem: SocketProblem| Error::OperatorSocket {
        path: path.to_path_buf(),
        problem,
    };
    let mut lock_path = path.as_os_str().to_owned();
    lock_path.push(".lock");
    let lock = InstanceLock::acquire(Path::new(&lock_path), path)?;
    clear_path(path, &fail)?;
    let (listener, id) = bind_private(path, &fail)?;
    listener
        .set_nonblocking(true)
        .map_err(|e| fail(SocketProblem::Bind(Arc::new(e))))?;
    let (mut tx, rx) = queue::bounded::<Request>(QUEUE_CAPACITY);
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let thread = std::thread::Builder::new()
        .name("operator".into())
        .spawn(move || serve(&listener, &status, &mut tx, &stop2))
        .map_err(|e| Error::thread("operator", e))?;
    Ok((
        OperatorSocket {
            path: path.to_path_buf(),
            id,
            stop,
            thread: Some(thread),
            _lock: lock,
        },
        rx,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader};
    use std::sync::atomic::AtomicUsize;
    use std::time::Duration;

    /// A fresh directory per test (the tests run in parallel).
    fn dir() -> PathBuf {
        static N: AtomicUsize = AtomicUsize::new(0);
        let d = std::env::temp_dir().join(format!(
            "st-op-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn client(path: &Path) -> (UnixStream, BufReader<UnixStream>) {
        let c = UnixStream::connect(path).unwrap();
        c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let r = BufReader::new(c.try_clone().unwrap());
        (c, r)
    }

    fn line(r: &mut BufReader<UnixStream>) -> String {
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        l.trim_end().to_string()
    }

    #[test]
    fn socket_is_owner_and_group_only_and_hands_requests_to_the_queue() {
        let d = dir();
        let path = d.join("op.sock");
        let status = Status::shared();
        let (sock, mut rx) = start(&path, status).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o660);
        let (mut c, mut r) = client(&path);
        writeln!(c, "pause\nstatus\nbogus").unwrap();
        assert_eq!(line(&mut r), "ok pause");
        assert!(line(&mut r).starts_with("state="));
        assert!(line(&mut r).starts_with("error: unknown command"));
        assert_eq!(rx.try_recv(), Some(Request::Pause));
        assert_eq!(rx.try_recv(), None);
        drop(c);
        drop(sock);
        assert!(!path.exists());
        // Nothing of the private bind directory is left beside it.
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".bind"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn the_socket_never_appears_with_another_mode_than_0660() {
        // A watcher stats the path as fast as it can while the socket is created: bound in
        // place and chmod-ed after, it would see the umask's mode (0755 under umask 022).
        let d = dir();
        let path = d.join("op.sock");
        let seen = Arc::new(std::sync::Mutex::new(Vec::new()));
        let done = Arc::new(AtomicBool::new(false));
        let (p2, s2, d2) = (path.clone(), seen.clone(), done.clone());
        let watcher = std::thread::spawn(move || {
            while !d2.load(Ordering::Acquire) {
                if let Ok(m) = std::fs::symlink_metadata(&p2) {
                    s2.lock().unwrap().push(m.permissions().mode() & 0o777);
                }
            }
        });
        for _ in 0..20 {
            let (sock, _rx) = start(&path, Status::shared()).unwrap();
            drop(sock);
        }
        done.store(true, Ordering::Release);
        watcher.join().unwrap();
        let seen = seen.lock().unwrap();
        assert!(seen.iter().all(|m| *m == 0o660), "modes seen: {seen:?}");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_slow_client_blocks_no_other_and_an_abort_is_acknowledged_at_once() {
        let d = dir();
        let path = d.join("op.sock");
        let status = Status::shared();
        let (sock, _rx) = start(&path, status.clone()).unwrap();
        // One connected and silent, one halfway through a line: neither holds the thread.
        let (_silent, _) = client(&path);
        let (mut half, _) = client(&path);
        half.write_all(b"stat").unwrap();
        let (mut c, mut r) = client(&path);
        let t0 = Instant::now();
        writeln!(c, "abort").unwrap();
        assert_eq!(line(&mut r), "ok abort: controlled stop requested");
        // Generous: it is a bound on a hang (the old server waited for the first client's
        // 5 s read time-out), not a speed figure.
        assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
        assert_eq!(
            Request::from_code(status.request.load(Ordering::Acquire)),
            Request::Abort
        );
        // The half line still completes for its own client.
        half.write_all(b"us\n").unwrap();
        let mut r2 = BufReader::new(half.try_clone().unwrap());
        half.set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        assert!(line(&mut r2).starts_with("state="));
        drop(sock);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn an_abort_behind_a_burst_of_commands_is_never_busy_and_an_emergency_outranks_it() {
        let d = dir();
        let path = d.join("op.sock");
        let status = Status::shared();
        let (sock, mut rx) = start(&path, status.clone()).unwrap();
        let (mut c, mut r) = client(&path);
        let mut burst = "pause\n".repeat(50);
        burst.push_str("abort\n");
        c.write_all(burst.as_bytes()).unwrap();
        let answers: Vec<String> = (0..51).map(|_| line(&mut r)).collect();
        assert_eq!(
            answers.iter().filter(|a| *a == "ok pause").count(),
            QUEUE_CAPACITY
        );
        assert!(answers[..50]
            .iter()
            .skip(QUEUE_CAPACITY)
            .all(|a| a.starts_with("busy")));
        assert_eq!(answers[50], "ok abort: controlled stop requested");
        assert_eq!(
            Request::from_code(status.request.load(Ordering::Acquire)),
            Request::Abort
        );
        // An emergency replaces a pending abort; an abort never replaces an emergency.
        writeln!(c, "emergency\nstop").unwrap();
        assert_eq!(line(&mut r), "ok emergency: emergency stop requested");
        assert_eq!(line(&mut r), "ok stop: controlled stop requested");
        assert_eq!(
            Request::from_code(status.request.load(Ordering::Acquire)),
            Request::Emergency
        );
        assert_eq!(rx.try_recv(), Some(Request::Pause));
        drop(sock);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_line_over_the_bound_is_refused_and_its_client_disconnected() {
        let d = dir();
        let path = d.join("op.sock");
        let (sock, _rx) = start(&path, Status::shared()).unwrap();
        let (mut c, mut r) = client(&path);
        // 1 MiB without a newline: the server must not keep it (it disconnects after
        // MAX_LINE bytes; the rest of the write may then fail with a broken pipe).
        let big = vec![b'x'; 1 << 20];
        let _ = c.write_all(&big);
        assert_eq!(
            line(&mut r),
            format!("error: line longer than {MAX_LINE} bytes; disconnecting")
        );
        let mut rest = String::new();
        assert_eq!(r.read_line(&mut rest).unwrap_or(0), 0, "then EOF: {rest}");
        // The server goes on serving others.
        let (mut c2, mut r2) = client(&path);
        writeln!(c2, "status").unwrap();
        assert!(line(&mut r2).starts_with("state="));
        drop(sock);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_client_that_never_stops_sending_does_not_starve_an_abort() {
        let d = dir();
        let path = d.join("op.sock");
        let status = Status::shared();
        let (sock, _rx) = start(&path, status.clone()).unwrap();
        let (mut flood, _) = client(&path);
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = stop.clone();
        // Empty lines get no answer, so nothing bounds them but the read budget.
        let t = std::thread::spawn(move || {
            let chunk = vec![b'\n'; 64 * 1024];
            while !s2.load(Ordering::Acquire) && flood.write_all(&chunk).is_ok() {}
        });
        std::thread::sleep(Duration::from_millis(100));
        let (mut c, mut r) = client(&path);
        writeln!(c, "abort").unwrap();
        assert_eq!(line(&mut r), "ok abort: controlled stop requested");
        stop.store(true, Ordering::Release);
        drop(sock);
        t.join().unwrap();
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_client_beyond_the_bound_evicts_the_one_idle_the_longest() {
        let d = dir();
        let path = d.join("op.sock");
        let (sock, _rx) = start(&path, Status::shared()).unwrap();
        let mut idle: Vec<_> = (0..MAX_CLIENTS).map(|_| client(&path)).collect();
        // Every one of them served once, the first the longest ago.
        for (c, r) in idle.iter_mut() {
            writeln!(c, "status").unwrap();
            assert!(line(r).starts_with("state="));
            std::thread::sleep(Duration::from_millis(5));
        }
        let (mut c, mut r) = client(&path);
        writeln!(c, "status").unwrap();
        assert!(line(&mut r).starts_with("state="));
        let (_, r0) = &mut idle[0];
        assert!(line(r0).starts_with(&format!("error: {MAX_CLIENTS} clients connected")));
        drop(sock);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_second_instance_is_refused_while_the_first_is_alive_and_a_stale_socket_replaced() {
        let d = dir();
        let path = d.join("op.sock");
        let (first, _rx) = start(&path, Status::shared()).unwrap();
        match start(&path, Status::shared()) {
            Err(Error::InUse { path: p, pid, .. }) => {
                assert_eq!(p, path);
                assert_eq!(pid, Some(std::process::id()));
            }
            other => panic!("expected InUse, got {other:?}"),
        }
        // The first still serves.
        let (mut c, mut r) = client(&path);
        writeln!(c, "status").unwrap();
        assert!(line(&mut r).starts_with("state="));
        drop(c);
        drop(first);

        // A live listener without the lock (another program, an older instance) is
        // connect-tested and refused, naming its pid.
        let other = d.join("other.sock");
        let l = UnixListener::bind(&other).unwrap();
        match start(&other, Status::shared()) {
            Err(Error::OperatorSocket {
                problem: SocketProblem::Live { pid },
                ..
            }) => assert_eq!(pid, Some(std::process::id())),
            r => panic!("expected Live, got {r:?}"),
        }
        // Left by a process that is gone: replaced.
        drop(l);
        assert!(other.exists());
        let (s, _rx) = start(&other, Status::shared()).unwrap();
        drop(s);
        // Any other file is not touched.
        std::fs::write(&path, b"x").unwrap();
        assert!(matches!(
            start(&path, Status::shared()),
            Err(Error::OperatorSocket {
                problem: SocketProblem::NotASocket,
                ..
            })
        ));
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn shutdown_returns_with_clients_connected_and_leaves_a_socket_that_is_not_its_own() {
        let d = dir();
        let path = d.join("op.sock");
        let (sock, _rx) = start(&path, Status::shared()).unwrap();
        let (_a, _) = client(&path);
        let (mut b, _) = client(&path);
        b.write_all(b"paus").unwrap();
        // Someone replaces the file meanwhile (the old server's drop connected to the path
        // to wake itself, and hung for ever when another process answered there).
        std::fs::remove_file(&path).unwrap();
        let theirs = UnixListener::bind(&path).unwrap();
        let t0 = Instant::now();
        drop(sock);
        assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
        assert!(path.exists(), "another's socket is not removed");
        drop(theirs);
        let _ = std::fs::remove_dir_all(d);
    }
}
