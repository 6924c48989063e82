//! Test levels and the operator's controls of a vibration test: the schedule of level steps
//! (−12, −6, −3, 0 dB by default, each for a configured time), ramps between them, pause
//! and resume, and the abort ramp that brings the drive to zero within a configured time.
//! The output is an amplitude gain applied to the drive every cycle. Real-time safe.

/// One step of the schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelStep {
    /// Level relative to the full test, dB (≤ 0 … a few dB above for margin tests).
    pub db: f64,
    /// Time at this level, s (the last step: the test's run time at full level).
    pub duration: f64,
}

/// The schedule.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// Steps in order.
    pub steps: Vec<LevelStep>,
    /// Ramp between levels (and for pause/resume), s.
    pub ramp_s: f64,
    /// Longest time from an abort to zero drive, s.
    pub abort_ramp_s: f64,
}

impl Schedule {
    /// −12, −6, −3 dB for `step_s` each, then 0 dB for `full_s`.
    #[cfg(test)]
    fn standard(step_s: f64, full_s: f64) -> Self {
        Self {
            steps: vec![
                LevelStep {
                    db: -12.0,
                    duration: step_s,
                },
                LevelStep {
                    db: -6.0,
                    duration: step_s,
                },
                LevelStep {
                    db: -3.0,
                    duration: step_s,
                },
                LevelStep {
                    db: 0.0,
                    duration: full_s,
                },
            ],
            ramp_s: 0.5,
            abort_ramp_s: 1.0,
        }
    }

    /// Total scheduled time, s.
    pub fn duration(&self) -> f64 {
        self.steps.iter().map(|s| s.duration).sum()
    }
}

/// Where the test is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Phase {
    /// At (or ramping to) step `step`.
    Running {
        /// Index into the schedule.
        step: usize,
    },
    /// Ramping down to zero and holding there; resumes at `step`.
    Paused {
        /// Step to resume.
        step: usize,
    },
    /// Ramping to zero after an abort.
    Aborting,
    /// Finished: drive zero. `aborted` when it ended through an abort.
    Done {
        /// True after an abort.
        aborted: bool,
    },
}

/// Where a [`LevelControl`] is ([`LevelControl::view`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelView {
    /// `"running"`, `"paused"`, `"ramping_down"` (abort or end) or `"done"`.
    pub state: &'static str,
    /// The current step (index into the schedule; `None` when ramping down or done).
    pub step: Option<usize>,
    /// Time on the current step so far, s (the step's clock: it ends the step).
    pub time_in_step: f64,
    /// Time the gain has been constant at the step's level, s.
    pub time_at_level: f64,
    /// The amplitude gain now.
    pub gain: f64,
}

/// The level controller: the test that owns it ticks it every cycle; a hook may pause, resume
/// or abort it.
#[derive(Clone, Debug)]
pub struct LevelControl {
    schedule: Schedule,
    phase: Phase,
    gain: f64,
    t_step: f64,
    abort_rate: f64,
    stable_for: f64,
}

impl LevelControl {
    /// At the first step, gain ramping up from zero.
    pub(crate) fn new(schedule: Schedule) -> Self {
        Self {
            schedule,
            phase: Phase::Running { step: 0 },
            gain: 0.0,
            t_step: 0.0,
            abort_rate: 0.0,
            stable_for: 0.0,
        }
    }

    /// The phase.
    pub(crate) fn phase(&self) -> Phase {
        self.phase
    }

    /// The current amplitude gain (the tests read it; a test reads the gain `tick` returns).
    #[cfg(test)]
    pub(crate) fn gain(&self) -> f64 {
        self.gain
    }

    /// Target level of the current step, dB (None when paused, aborting or done).
    pub(crate) fn level_db(&self) -> Option<f64> {
        match self.phase {
            Phase::Running { step } => self.schedule.steps.get(step).map(|s| s.db),
            _ => None,
        }
    }

    /// True on the last step (the full level).
    pub(crate) fn at_last_step(&self) -> bool {
        matches!(self.phase, Phase::Running { step } if step + 1 == self.schedule.steps.len())
    }

    /// Time the gain has been constant at the current step's level, s.
    pub(crate) fn stable_for(&self) -> f64 {
        self.stable_for
    }

    /// Where the controller is, for a live display. Allocation-free.
    pub fn view(&self) -> LevelView {
        let (state, step) = match self.phase {
            Phase::Running { step } => ("running", Some(step)),
            Phase::Paused { step } => ("paused", Some(step)),
            Phase::Aborting => ("ramping_down", None),
            Phase::Done { .. } => ("done", None),
        };
        LevelView {
            state,
            step,
            time_in_step: self.t_step,
            time_at_level: self.stable_for,
            gain: self.gain,
        }
    }

    /// Pauses (ramps to zero). Ignored unless running.
    pub fn pause(&mut self) {
        if let Phase::Running { step } = self.phase {
            self.phase = Phase::Paused { step };
            self.stable_for = 0.0;
        }
    }

    /// Resumes a paused test at its step (the step's clock continues).
    pub fn resume(&mut self) {
        if let Phase::Paused { step } = self.phase {
            self.phase = Phase::Running { step };
            self.stable_for = 0.0;
        }
    }

    /// Aborts: the gain falls linearly to zero within the schedule's abort ramp.
    pub fn abort(&mut self) {
        if matches!(self.phase, Phase::Done { .. } | Phase::Aborting) {
            return;
        }
        self.phase = Phase::Aborting;
        self.stable_for = 0.0;
        let t = self.schedule.abort_ramp_s.max(1e-6);
        self.abort_rate = self.gain / t;
    }

    /// True while an abort (the operator's or a limit's) ramps the gain down; false for the
    /// ramp-down at the schedule's normal end, which also runs as `Aborting` but with no
    /// abort ramp.
    pub(crate) fn aborting(&self) -> bool {
        matches!(self.phase, Phase::Aborting) && self.schedule.abort_ramp_s.is_finite()
    }

    /// Ends the test normally: the gain ramps down at the level ramp's rate, then `Done`
    /// (not aborted). For tests whose end is not a time (a sweep reaching its end frequency).
    pub(crate) fn finish(&mut self) {
        if matches!(self.phase, Phase::Done { .. } | Phase::Aborting) {
            return;
        }
        self.phase = Phase::Aborting;
        self.stable_for = 0.0;
        self.abort_rate = self.gain / self.schedule.ramp_s.max(1e-6);
        self.schedule.abort_ramp_s = f64::INFINITY;
    }

    /// Advances by `dt`; returns the gain for this cycle.
    pub(crate) fn tick(&mut self, dt: f64) -> f64 {
        let ramp_rate = 1.0 / self.schedule.ramp_s.max(1e-6);
        match self.phase {
            Phase::Running { step } => {
                let Some(s) = self.schedule.steps.get(step).copied() else {
                    self.phase = Phase::Done { aborted: false };
                    self.gain = 0.0;
                    return 0.0;
                };
                let target = 10f64.powf(s.db / 20.0);
                let before = self.gain;
                self.gain = approach(self.gain, target, ramp_rate * target.max(self.gain) * dt);
                if self.gain == target && before == target {
                    self.stable_for += dt;
                } else {
                    self.stable_for = 0.0;
                }
                self.t_step += dt;
                if self.t_step >= s.duration {
                    self.t_step = 0.0;
                    self.stable_for = 0.0;
                    if step + 1 < self.schedule.steps.len() {
                        self.phase = Phase::Running { step: step + 1 };
                    } else {
                        // The end of the test ramps down like a pause, then finishes.
                        self.phase = Phase::Aborting;
                        self.abort_rate = self.gain * ramp_rate;
                        self.schedule.abort_ramp_s = f64::INFINITY;
                    }
                }
            }
            Phase::Paused { .. } => {
                self.gain = approach(self.gain, 0.0, ramp_rate * dt);
            }
            Phase::Aborting => {
                self.gain = approach(self.gain, 0.0, self.abort_rate.max(1e-9) * dt);
                if self.gain == 0.0 {
                    let aborted = self.schedule.abort_ramp_s.is_finite();
                    self.phase = Phase::Done { aborted };
                }
            }
            Phase::Done { .. } => self.gain = 0.0,
        }
        self.gain
    }
}

fn approach(x: f64, target: f64, step: f64) -> f64 {
    if (target - x).abs() <= step {
        target
    } else if target > x {
        x + step
    } else {
        x - step
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn steps_ramp_and_finish() {
        let mut l = LevelControl::new(Schedule::standard(1.0, 2.0));
        let dt = 1e-3;
        let mut t = 0.0;
        let mut seen = Vec::new();
        while !matches!(l.phase(), Phase::Done { .. }) && t < 10.0 {
            let g = l.tick(dt);
            t += dt;
            if (t - 0.9f64).abs() < 0.5e-3 || (t - 4.9f64).abs() < 0.5e-3 {
                seen.push(g);
            }
            // The ramp-down at the schedule's end is not an abort.
            assert!(!l.aborting(), "at {t} s");
        }
        assert!((seen[0] - 10f64.powf(-12.0 / 20.0)).abs() < 1e-12);
        assert!((seen[1] - 1.0).abs() < 1e-12);
        assert_eq!(l.phase(), Phase::Done { aborted: false });
        assert!(t > 5.0 && t < 5.6, "{t}");
    }

    #[test]
    fn abort_reaches_zero_within_the_abort_ramp() {
        let mut s = Schedule::standard(0.1, 100.0);
        s.abort_ramp_s = 0.4;
        let mut l = LevelControl::new(s);
        for _ in 0..2000 {
            l.tick(1e-3);
        }
        assert!((l.gain() - 1.0).abs() < 1e-12);
        assert!(!l.aborting());
        l.abort();
        assert!(l.aborting());
        let mut n = 0;
        while l.phase() != (Phase::Done { aborted: true }) {
            l.tick(1e-3);
            n += 1;
            assert!(n <= 401, "still {} after {n} ms", l.gain());
        }
        assert_eq!(l.gain(), 0.0);
    }

    #[test]
    fn pause_and_resume() {
        let mut l = LevelControl::new(Schedule::standard(10.0, 10.0));
        for _ in 0..1000 {
            l.tick(1e-3);
        }
        l.pause();
        for _ in 0..1000 {
            l.tick(1e-3);
        }
        assert_eq!(l.gain(), 0.0);
        l.resume();
        for _ in 0..1000 {
            l.tick(1e-3);
        }
        assert!((l.gain() - 10f64.powf(-0.6)).abs() < 1e-12);
    }
}
