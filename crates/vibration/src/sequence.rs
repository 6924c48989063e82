//! The identify → run → done sequence of one test file on any [`Rig`]: the identification
//! pre-test (or a stored FRF), the pre-check of the drive that FRF predicts for a random or
//! sine test at its top level ([`TestSpec::drive_check`]), then the file's random, sine or
//! replication test, with the operator hook before every control cycle and `done` as soon
//! as the test itself has ended.
//! The simulated rig (`shaketable report test`, `shaketable simulate --test`) and the running
//! table's test controller thread (the runtime's live source) both call [`run`]; what is
//! written of a run (files, plots, summary) is the caller's [`Writer`].

use std::path::Path;

use crate::frf::{identify, Frf};
use crate::levels::LevelControl;
use crate::random::{run_random_observed, RandomResult};
use crate::rig::{Rig, RigStats};
use crate::sine::{run_sine_observed, SineResult};
use crate::spec::{TestKind, TestSpec};
use crate::twr::{run_twr_observed, TwrResult};

/// The per-test halves of [`Observer`], each beside its test (so no test module imports
/// this one): random frames, sine updates, replication iterations.
pub use crate::random::RandomObserver;
pub use crate::sine::SineObserver;
pub use crate::twr::TwrObserver;
use crate::VibError;

/// Watches a test as it runs (the live console): each method is called at most once per
/// analysis frame, amplitude-loop update or iteration, on the test controller's thread, and
/// never per control cycle. The defaults do nothing ([`NoObserver`]); an implementation
/// must return quickly and never block (it delays the test's next frame, not the loop).
/// The random, sine and replication halves are [`RandomObserver`], [`SineObserver`] and
/// [`TwrObserver`].
pub trait Observer: RandomObserver + SineObserver + TwrObserver {
    /// The FRF the test will run on (identified, or stored), before the test starts.
    fn identified(&mut self, _frf: &Frf) {}
}

/// The observer that watches nothing (`shaketable report test`, runs without a console).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoObserver;

impl Observer for NoObserver {}
impl RandomObserver for NoObserver {}
impl SineObserver for NoObserver {}
impl TwrObserver for NoObserver {}

/// The result of the test proper.
// One per test, built at its end and read by the report: the random result's per-DOF
// statistics make it the largest variant, and boxing it would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum TestResult {
    /// MIMO random.
    Random(RandomResult),
    /// Swept sine.
    Sine(SineResult),
    /// Time-waveform replication.
    Replication(TwrResult),
}

/// How the test proper ended, told to `done` as soon as it has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// It ran to its end.
    Completed,
    /// An abort limit or the operator ended it; `dof` when one DOF was to blame.
    Aborted {
        /// The DOF, 0–5 (x, y, z, roll, pitch, yaw).
        dof: Option<usize>,
    },
}

impl Ended {
    fn of(abort: &Option<(Option<usize>, String)>) -> Ended {
        match abort {
            Some((dof, _)) => Ended::Aborted { dof: *dof },
            None => Ended::Completed,
        }
    }
}

/// Everything a run of [`run`] produced, for its report.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The FRF the test ran on.
    pub frf: Frf,
    /// True when that FRF was stored, not identified.
    pub stored: bool,
    /// The test's own result.
    pub result: TestResult,
    /// The abort that ended it early: DOF (`None`: none in particular) and why.
    pub abort: Option<(Option<usize>, String)>,
    /// The headline figure: random, the largest line deviation of any DOF over the
    /// verification average, dB (NaN without one); sine, the largest amplitude error of any
    /// full-level fit (fraction); replication, the last iteration's worst-DOF RMS error.
    pub figure: f64,
    /// The rig's counters at the end.
    pub stats: RigStats,
    /// The rig's control rate, Hz.
    pub rate: f64,
    /// Wall time of the sequence, s.
    pub elapsed_s: f64,
}

/// How a test run ended, as the run report and `shaketable report test` say it.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecRun {
    /// Markdown summary.
    pub summary: String,
    /// The abort that ended it early: DOF (`None`: none in particular) and why.
    pub abort: Option<(Option<usize>, String)>,
    /// [`Sequence::figure`].
    pub figure: f64,
}

/// Why a [`Writer`] failed.
///
/// Boxed rather than an enum of this crate: the one writer is the binary's report module,
/// whose failures (a file that cannot be written, a figure plotters cannot draw) are of
/// crates above this one that it cannot name. A `ReportError` enum here would have to make
/// [`Writer`] generic over the error, and with it the runtime's live test that carries a
/// writer, or flatten the error to text; the box keeps the writer's own typed error (a
/// caller can downcast it) and its `source` chain.
pub type ReportError = Box<dyn std::error::Error + Send + Sync>;

/// Writes what a run produced into `out/<test name>/` and returns its Markdown summary (the
/// binary's report module is the one implementation: CSV, PNG and the summary).
pub type Writer = fn(&TestSpec, &Path, &Sequence) -> Result<String, ReportError>;

/// Runs `spec` on `rig`: identification unless `stored` is given, then the test. `make`
/// gives a rig at rest for each replication pass (or its own error, kept as text);
/// `hook(t, rig, level)` runs before every random or sine cycle (operator requests);
/// `done(abort DOF)` runs as soon as the test itself has ended, with how; `observer` is
/// told of the FRF and of every frame, update or iteration ([`Observer`]). Not real-time safe (it allocates); on a running table it runs on the
/// test controller's own thread.
pub fn run<R: Rig, E: core::fmt::Display>(
    spec: &TestSpec,
    stored: Option<&Frf>,
    rig: &mut R,
    make: &mut dyn FnMut() -> Result<R, E>,
    hook: &mut dyn FnMut(f64, &mut R, &mut LevelControl),
    done: &mut dyn FnMut(Ended),
    observer: &mut dyn Observer,
) -> Result<Sequence, VibError> {
    let t0 = std::time::Instant::now();
    let frf = match stored {
        Some(f) => f.clone(),
        None => identify(rig, &spec.identification)?,
    };
    observer.identified(&frf);
    // The drive this FRF predicts at the top level, pre-checked before the schedule starts:
    // a table that needs more drive than it can take is refused here, at rest.
    if let Some(c) = &spec.drive_check {
        match &spec.kind {
            TestKind::Random(rc) => {
                c.random(rc, Some(&frf), rig.rate())?;
            }
            TestKind::Sine(sc) => {
                c.sine(sc, Some(&frf), rig.rate(), rig.latency())?;
            }
            TestKind::Replication { .. } => {}
        }
    }
    let (result, abort, figure) = match &spec.kind {
        TestKind::Random(rc) => {
            let r = run_random_observed(rig, &frf, rc, hook, observer)?;
            let abort = r.abort.as_ref().map(|(_, c)| (c.dof(), c.to_string()));
            done(Ended::of(&abort));
            let figure = if r.verification_frames == 0 {
                f64::NAN
            } else {
                r.max_deviation_db().into_iter().fold(0.0, f64::max)
            };
            (TestResult::Random(r), abort, figure)
        }
        TestKind::Sine(sc) => {
            let r = run_sine_observed(rig, &frf, sc, hook, observer)?;
            let abort = r.abort.as_ref().map(|(_, c)| (c.dof(), c.to_string()));
            done(Ended::of(&abort));
            let figure = r.max_amplitude_error().into_iter().fold(0.0, f64::max);
            (TestResult::Sine(r), abort, figure)
        }
        TestKind::Replication {
            config, reference, ..
        } => {
            let r = run_twr_observed(make, &frf, reference, config, observer)?;
            done(Ended::Completed);
            let figure = r.iterations.last().map_or(f64::NAN, |i| i.worst());
            (TestResult::Replication(r), None, figure)
        }
    };
    Ok(Sequence {
        frf,
        stored: stored.is_some(),
        result,
        abort,
        figure,
        stats: rig.stats(),
        rate: rig.rate(),
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}
