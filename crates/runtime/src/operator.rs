//! The operator interface: a local Unix-domain socket (mode 0660: owner and group only) that
//! answers `status` and takes `pause`, `resume` and `abort`, one command per line. A non-RT
//! thread serves it and hands requests to the cycle through a fixed-capacity lock-free queue
//! ([`crate::queue`]: `try_send` here, one `try_recv` per cycle there): the cycle never waits
//! on it. There is no network listener.
//!
//! Not real-time safe (allocates per connection); nothing here runs in the cycle.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::driver::Status;
use super::queue;
use crate::error::{Error, SocketProblem};
use shaketable_motion::cycle::Request;

/// Capacity of the operator → cycle queue; a full queue answers `busy`.
const QUEUE_CAPACITY: usize = 8;

/// The running operator socket; dropping it stops the thread and removes the socket file.
#[derive(Debug)]
pub struct OperatorSocket {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for OperatorSocket {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        // Wake the accept loop.
        let _ = UnixStream::connect(&self.path);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Parses one command line into a request (`status` → `Ok(None)`).
fn parse_command(line: &str) -> Result<Option<Request>, Error> {
    match line.trim() {
        "status" => Ok(None),
        "pause" => Ok(Some(Request::Pause)),
        "resume" => Ok(Some(Request::Resume)),
        "abort" | "stop" => Ok(Some(Request::Abort)),
        other => Err(Error::UnknownCommand {
            command: other.to_string(),
        }),
    }
}

fn serve(stream: UnixStream, status: &Status, tx: &mut queue::Tx<Request>) {
    let _ = stream.set_read_timeout(Some(Duration::from_secs(5)));
    let Ok(mut w) = stream.try_clone() else {
        return;
    };
    for line in BufReader::new(stream).lines() {
        let Ok(line) = line else { break };
        if line.trim().is_empty() {
            continue;
        }
        let answer = match parse_command(&line) {
            Ok(None) => status.line(),
            Ok(Some(_)) if tx.is_abandoned() => "error: the loop has ended".into(),
            Ok(Some(r)) => match tx.try_send(r) {
                Ok(()) => {
                    tracing::info!("operator request: {r:?}");
                    format!("ok {}", line.trim())
                }
                Err(_) => "busy: request queue full, try again".into(),
            },
            Err(e) => format!("error: {e}"),
        };
        if writeln!(w, "{answer}").is_err() {
            break;
        }
    }
}

/// Binds `path` (a stale socket file is replaced; any other file is an error), sets mode
/// 0660 and starts the serving thread. Returns the socket and the cycle's end of the queue.
pub fn start(
    path: &Path,
    status: Arc<Status>,
) -> Result<(OperatorSocket, queue::Rx<Request>), Error> {
    use std::os::unix::fs::FileTypeExt;
    let fail = |problem: SocketProblem| Error::OperatorSocket {
        path: path.to_path_buf(),
        problem,
    };
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if m.file_type().is_socket() {
            std::fs::remove_file(path).map_err(|e| fail(SocketProblem::Remove(Arc::new(e))))?;
        } else {
            return Err(fail(SocketProblem::NotASocket));
        }
    }
    let listener = UnixListener::bind(path).map_err(|e| fail(SocketProblem::Bind(Arc::new(e))))?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660))
        .map_err(|e| fail(SocketProblem::Chmod(Arc::new(e))))?;
    let (mut tx, rx) = queue::bounded::<Request>(QUEUE_CAPACITY);
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let thread = std::thread::Builder::new()
        .name("operator".into())
        .spawn(move || {
            for s in listener.incoming() {
                if stop2.load(Ordering::Acquire) {
                    break;
                }
                if let Ok(s) = s {
                    serve(s, &status, &mut tx);
                }
            }
        })
        .map_err(|e| Error::thread("operator", e))?;
    Ok((
        OperatorSocket {
            path: path.to_path_buf(),
            stop,
            thread: Some(thread),
        },
        rx,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn socket_is_owner_and_group_only_and_hands_requests_to_the_queue() {
        let dir = std::env::temp_dir().join(format!("shaketable-op-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("op.sock");
        let status = Status::shared();
        let (sock, mut rx) = start(&path, status).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o660);
        let mut c = UnixStream::connect(&path).unwrap();
        writeln!(c, "pause\nstatus\nbogus").unwrap();
        let mut r = BufReader::new(c.try_clone().unwrap());
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        assert_eq!(l.trim(), "ok pause");
        l.clear();
        r.read_line(&mut l).unwrap();
        assert!(l.starts_with("state="), "{l}");
        l.clear();
        r.read_line(&mut l).unwrap();
        assert!(l.starts_with("error: unknown command"), "{l}");
        assert_eq!(rx.try_recv(), Some(Request::Pause));
        assert_eq!(rx.try_recv(), None);
        drop(c);
        drop(sock);
        assert!(!path.exists());
    }
}
