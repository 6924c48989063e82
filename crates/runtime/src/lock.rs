//! One instance per output path: an advisory `flock(2)` on a lock file next to the path
//! (`<stem>.lock` beside the telemetry files, `<socket>.lock` beside the operator socket),
//! held for as long as the [`InstanceLock`] lives and released by the kernel when the
//! process ends however it ends (SIGKILL included). The lock file holds the holder's pid, so
//! a second instance is refused naming the path and the pid that holds it.
//!
//! The lock file is left in place when the lock is released: unlinking a lock file races
//! with a process that has just opened it (it would lock an unlinked inode while a third
//! creates and locks a new file), and a left-over file without a holder locks nothing.
//!
//! Not real-time safe; nothing here runs in the cycle.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::Error;

/// An exclusive advisory lock on a lock file, released on drop (and by the kernel when the
/// process ends).
#[derive(Debug)]
pub struct InstanceLock {
    path: PathBuf,
    /// The locked file (`File::try_lock`: `flock(LOCK_EX | LOCK_NB)` on Linux).
    _file: File,
}

impl InstanceLock {
    /// Takes the lock on `path` (created if missing) without waiting and writes this
    /// process's pid into it. Another live holder is [`Error::InUse`], naming `what` (the path
    /// it guards), the lock file and the holder's pid as its lock file records it.
    pub fn acquire(path: &Path, what: &Path) -> Result<InstanceLock, Error> {
        let mut f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        match f.try_lock() {
            Ok(()) => {
                let pid = std::process::id();
                let wrote = f
                    .set_len(0)
                    .and_then(|()| f.seek(SeekFrom::Start(0)))
                    .and_then(|_| writeln!(f, "{pid}"))
                    .and_then(|()| f.flush());
                // The pid is a courtesy to the next instance's message; the lock is the flock.
                if let Err(e) = wrote {
                    tracing::warn!("{}: pid not recorded: {e}", path.display());
                }
                Ok(InstanceLock {
                    path: path.to_path_buf(),
                    _file: f,
                })
            }
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut s = String::new();
                let pid = f
                    .read_to_string(&mut s)
                    .ok()
                    .and_then(|_| s.trim().parse::<u32>().ok());
                Err(Error::InUse {
                    path: what.to_path_buf(),
                    lock: path.to_path_buf(),
                    pid,
                })
            }
            Err(std::fs::TryLockError::Error(e)) => Err(Error::io(path, e)),
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_naming_the_path_and_the_pid_until_the_first_goes() {
        let dir = std::env::temp_dir().join(format!("st-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.lock");
        let guarded = dir.join("x.npy");
        let first = InstanceLock::acquire(&p, &guarded).unwrap();
        assert_eq!(first.path(), p.as_path());
        // flock locks belong to the open file description: a second open is a second
        // holder, as another process would be.
        match InstanceLock::acquire(&p, &guarded) {
            Err(Error::InUse { path, lock, pid }) => {
                assert_eq!(path, guarded);
                assert_eq!(lock, p);
                assert_eq!(pid, Some(std::process::id()));
                let m = Error::InUse { path, lock, pid }.to_string();
                assert!(m.contains("x.npy") && m.contains(&std::process::id().to_string()));
            }
            other => panic!("expected InUse, got {other:?}"),
        }
        drop(first);
        let again = InstanceLock::acquire(&p, &guarded);
        assert!(again.is_ok(), "{again:?}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
