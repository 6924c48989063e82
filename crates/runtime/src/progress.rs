//! A progress bar on stderr for runs longer than a few seconds (only when stderr is a
//! terminal), drawn ten times a second by a normal-priority thread of its own from the loop's
//! status atomics ([`Status`]): the loop thread never formats, allocates or writes for it.
//! Not real-time, and nothing here runs on the loop thread.

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use super::driver::Status;
use super::lifecycle::State;

/// The bar's thread; [`Progress::finish`] (or dropping it) stops it and ends the line.
#[derive(Debug)]
pub struct Progress {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Progress {
    /// Starts drawing `status` if `wanted` and stderr is a terminal (else does nothing).
    pub fn start(wanted: bool, status: Arc<Status>) -> Progress {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = (wanted && std::io::stderr().is_terminal())
            .then(|| {
                let stop = stop.clone();
                std::thread::Builder::new()
                    .name("progress".into())
                    .spawn(move || {
                        while !stop.load(Ordering::Acquire) {
                            draw(&status);
                            std::thread::sleep(Duration::from_millis(100));
                        }
                        draw(&status);
                        let _ = writeln!(std::io::stderr());
                    })
                    .ok()
            })
            .flatten();
        Progress { stop, thread }
    }

    /// Stops the bar and ends its line.
    pub fn finish(mut self) {
        self.end();
    }

    fn end(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.end();
    }
}

/// One line: `[####      ]  12.3/30.0 s running`.
fn line(status: &Status) -> String {
    let t = f64::from_bits(status.profile_t.load(Ordering::Relaxed));
    let duration = f64::from_bits(status.duration.load(Ordering::Relaxed));
    let state = State::from_code(status.state.load(Ordering::Relaxed)).map_or("?", |s| s.name());
    let frac = if duration > 0.0 {
        (t / duration).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let w = 30;
    let n = (frac * w as f64) as usize;
    format!(
        "[{}{}] {:5.1}/{:.1} s {:<14}",
        "#".repeat(n),
        " ".repeat(w - n),
        t,
        duration,
        state
    )
}

fn draw(status: &Status) {
    let _ = write!(std::io::stderr(), "\r{}", line(status));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_reads_the_status_atomics() {
        let s = Status::default();
        s.profile_t.store(15.0f64.to_bits(), Ordering::Relaxed);
        s.duration.store(30.0f64.to_bits(), Ordering::Relaxed);
        s.state.store(State::Running as u8, Ordering::Relaxed);
        let l = line(&s);
        assert!(
            l.starts_with(&format!("[{}{}]", "#".repeat(15), " ".repeat(15))),
            "{l}"
        );
        assert!(l.contains("15.0/30.0 s running"), "{l}");
    }
}
