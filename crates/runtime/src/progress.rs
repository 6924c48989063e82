//! A progress bar on stderr for runs longer than a few seconds (only when stderr is a
//! terminal; redrawn at most ten times a second). Not real-time: the loop calls `update`
//! with plain numbers and it returns at once between redraws.

use std::io::{IsTerminal, Write};
use std::time::Instant;

/// The bar.
#[derive(Debug)]
pub struct Progress {
    on: bool,
    last: Option<Instant>,
}

impl Progress {
    /// A bar that draws only if `wanted` and stderr is a terminal.
    pub fn new(wanted: bool) -> Progress {
        Progress {
            on: wanted && std::io::stderr().is_terminal(),
            last: None,
        }
    }

    /// Redraws if 100 ms have passed.
    pub fn update(&mut self, state: &str, t: f64, duration: f64) {
        if !self.on {
            return;
        }
        if self.last.is_some_and(|l| l.elapsed().as_millis() < 100) {
            return;
        }
        self.last = Some(Instant::now());
        let frac = if duration > 0.0 {
            (t / duration).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let w = 30;
        let n = (frac * w as f64) as usize;
        let _ = write!(
            std::io::stderr(),
            "\r[{}{}] {:5.1}/{:.1} s {:<14}",
            "#".repeat(n),
            " ".repeat(w - n),
            t,
            duration,
            state
        );
    }

    /// Clears the line.
    pub fn finish(&mut self) {
        if self.on {
            let _ = writeln!(std::io::stderr());
        }
    }
}
