//! What the runtime plays in the running state: a motion profile, or a vibration test file
//! run live through [`shaketable_vibration::online`] (`shaketable run --test`, `shaketable
//! simulate --test`).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;

use shaketable_kinematics::Vector6;

use shaketable_motion::cycle::Reference;
use shaketable_motion::cycle::Request;
use shaketable_motion::io::{Measurements, Setpoint};
use shaketable_motion::profile::Trajectory;
use shaketable_motion::safety::Cause;
use shaketable_vibration::frf::Frf;
use shaketable_vibration::online::{Link, LiveSource, StreamRig};
use shaketable_vibration::rig::{RigFault, DRIVE_CORNER_HZ};
use shaketable_vibration::sequence::{self, Ended, NoObserver, Observer, SpecRun, Writer};
use shaketable_vibration::spec::{self, TestKind, TestSpec};

use crate::error::Error;
use crate::tap::VibBoard;
use crate::vibwatch::VibWatch;

/// A profile or a live vibration test.
pub enum Source {
    /// A time-indexed motion profile.
    Profile(Trajectory),
    /// A vibration test (boxed: it is much larger than a profile).
    Test(Box<LiveSource>),
}

impl Reference for Source {
    fn duration(&self) -> f64 {
        match self {
            Source::Profile(t) => t.duration(),
            Source::Test(s) => s.duration(),
        }
    }
    fn sample(&self, t: f64) -> Setpoint {
        match self {
            Source::Profile(p) => p.sample(t),
            Source::Test(s) => s.sample(t),
        }
    }
    fn live(&self) -> bool {
        matches!(self, Source::Test(_))
    }
    fn advance(&mut self, t: f64, dt: f64, m: &Measurements) -> Option<Cause> {
        match self {
            Source::Profile(_) => None,
            Source::Test(s) => s.advance(t, dt, m),
        }
    }
    fn request(&mut self, r: Request) {
        if let Source::Test(s) = self {
            s.request(r);
        }
    }
    fn ready(&self) -> bool {
        match self {
            Source::Profile(_) => true,
            Source::Test(s) => s.ready(),
        }
    }
}

/// Drive in flight between the test controller's thread and the loop, s (covers the
/// longest per-frame update with a wide margin).
const TEST_LAG_S: f64 = 0.032;

/// And at least this many loop periods: at a low loop rate 32 ms are few samples, and the
/// test thread of a 100 Hz loop on an emulated host (the VM stages, TCG) has been held off
/// for more than 40 ms, which ended the test with the controller behind the loop. 10
/// periods: 100 ms at 100 Hz; no change from 312.5 Hz up (1 kHz: 32 samples).
const TEST_LAG_MIN_PERIODS: f64 = 10.0;

/// A vibration test to run live.
#[derive(Debug, Clone)]
pub struct TestOptions {
    /// The test file.
    pub spec: PathBuf,
    /// A stored FRF instead of the identification pre-test.
    pub frf: Option<PathBuf>,
    /// Where its report files go (`<out>/<test name>/`).
    pub out: PathBuf,
    /// What writes them (the binary's report module).
    pub writer: Writer,
}

/// A loaded test, before it starts.
pub struct PreparedTest {
    /// The parsed test.
    pub spec: TestSpec,
    /// The stored FRF, if any.
    frf: Option<Frf>,
    /// Report directory.
    out: PathBuf,
    /// What writes the report files.
    writer: Writer,
    /// The console's board for the live figures, if a console runs.
    board: Option<Arc<VibBoard>>,
}

impl PreparedTest {
    /// Loads `o` for a loop at `rate` Hz whose sensor node carries `channels` specimen
    /// channels; every limit's channel must be one of them.
    pub fn load(o: &TestOptions, rate: f64, channels: u8) -> Result<Self, Error> {
        let spec = spec::load(&o.spec, rate)?;
        let limits: Vec<usize> = match &spec.kind {
            TestKind::Random(c) => c.limits.iter().map(|l| l.channel).collect(),
            TestKind::Sine(c) => c.limits.iter().map(|l| l.channel).collect(),
            TestKind::Replication { .. } => Vec::new(),
        };
        for (limit, &channel) in limits.iter().enumerate() {
            if channel >= usize::from(channels) {
                return Err(Error::LimitChannel {
                    file: o.spec.clone(),
                    limit,
                    channel,
                    channels,
                });
            }
        }
        let frf = match &o.frf {
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
                let f = Frf::from_csv(&text, &p.display().to_string())?;
                if (f.fs - rate).abs() > 1e-9 * rate {
                    return Err(Error::FrfRate {
                        file: p.clone(),
                        measured: f.fs,
                        rate,
                    });
                }
                Some(f)
            }
            None => None,
        };
        Ok(Self {
            spec,
            frf,
            out: o.out.clone(),
            writer: o.writer,
            board: None,
        })
    }

    /// Publishes the test's figures (FRF, PSD against its bands, levels, sine amplitude,
    /// replication errors) on `board` as it runs ([`VibWatch`]); without it nothing is.
    pub fn with_board(mut self, board: Option<Arc<VibBoard>>) -> Self {
        self.board = board;
        self
    }

    /// A generous estimate of the test's length at `rate`, s (progress and the simulated
    /// run's cycle bound; the test ends itself).
    pub fn estimate_s(&self, rate: f64) -> f64 {
        let id = &self.spec.identification;
        let ident = if self.frf.is_some() {
            0.0
        } else {
            (id.averages as f64 + 4.0) * id.frame as f64 / rate
        };
        let test = match &self.spec.kind {
            TestKind::Random(c) => c.schedule.duration() + c.schedule.abort_ramp_s,
            TestKind::Sine(c) => c.schedule.duration() + c.sweep_duration() + 60.0,
            TestKind::Replication {
                config, reference, ..
            } => {
                let n = (config.pre_s + config.post_s) * rate + reference.len() as f64;
                let pass = n.max(1024.0).log2().ceil().exp2() / rate + 2.5;
                config.iterations.max(1) as f64 * pass
            }
        };
        ident + test
    }

    /// Abort ramp of the test, s.
    pub fn abort_ramp_s(&self) -> f64 {
        match &self.spec.kind {
            TestKind::Random(c) => c.schedule.abort_ramp_s,
            TestKind::Sine(c) => c.schedule.abort_ramp_s,
            TestKind::Replication { .. } => 0.5,
        }
    }

    /// Starts the test controller's thread and returns the loop's side (which never waits
    /// for it; a lock-step simulation waits between cycles, [`Reference::ready`]).
    pub fn start(
        self,
        rate: f64,
        channels: u8,
        home: Vector6,
    ) -> Result<(LiveSource, RunningTest), Error> {
        let link = Link::new(
            rate,
            usize::from(channels),
            TEST_LAG_S.max(TEST_LAG_MIN_PERIODS / rate),
        );
        let src = LiveSource::new(
            link.clone(),
            home,
            DRIVE_CORNER_HZ,
            self.abort_ramp_s(),
            self.estimate_s(rate),
        );
        let w = link.clone();
        let handle = std::thread::Builder::new()
            .name("vibration-test".into())
            .spawn(move || {
                worker(
                    &self.spec,
                    self.frf.as_ref(),
                    &self.out,
                    self.writer,
                    &w,
                    self.board,
                )
            })
            .map_err(|e| Error::thread("vibration test", e))?;
        Ok((src, RunningTest { link, handle }))
    }
}

/// Settling rest before each replication pass, s.
const PASS_REST_S: f64 = 2.0;

fn worker(
    spec: &TestSpec,
    frf: Option<&Frf>,
    out: &Path,
    writer: Writer,
    link: &Arc<Link>,
    board: Option<Arc<VibBoard>>,
) -> Result<SpecRun, Error> {
    let mut rig = StreamRig::new(link.clone());
    let l2 = link.clone();
    let mut make = move || -> Result<StreamRig, RigFault> {
        let mut r = StreamRig::new(l2.clone());
        r.settle(PASS_REST_S)?;
        Ok(r)
    };
    let l3 = link.clone();
    let mut hook =
        move |_t: f64,
              _r: &mut StreamRig,
              level: &mut shaketable_vibration::levels::LevelControl| {
            match l3.take_request() {
                Request::Pause => level.pause(),
                Request::Resume => level.resume(),
                Request::Abort => level.abort(),
                _ => {}
            }
        };
    let l4 = link.clone();
    let mut done = move |ended: Ended| l4.finish(ended);
    let mut watch = board.map(|b| VibWatch::new(spec, b));
    let mut none = NoObserver;
    let observer: &mut dyn Observer = match watch.as_mut() {
        Some(w) => w,
        None => &mut none,
    };
    let r = sequence::run(
        spec, frf, &mut rig, &mut make, &mut hook, &mut done, observer,
    );
    if let Some(w) = watch.as_mut() {
        w.flush();
    }
    let r = r.map_err(Error::from).and_then(|s| {
        Ok(SpecRun {
            summary: writer(spec, out, &s)?,
            abort: s.abort,
            figure: s.figure,
        })
    });
    // A failure after the test itself ended (its report files) leaves the run's outcome as
    // the test left it; the error still reaches the run report.
    if r.is_err() && !link.phase().finished() {
        link.fail();
    }
    r
}

/// The test controller's thread while the loop runs.
pub struct RunningTest {
    link: Arc<Link>,
    handle: JoinHandle<Result<SpecRun, Error>>,
}

/// How a live test ended, for the run report.
#[derive(Debug, Clone)]
pub struct TestOutcome {
    /// The test controller's result (its summary, abort and headline figure), or why it
    /// failed.
    pub result: Result<SpecRun, Error>,
    /// Drive samples the loop played.
    pub streamed: u64,
    /// Cycles the loop rested the table waiting for the test controller between passes.
    rest_cycles: u64,
    /// Drive samples that were due and missing.
    pub late: u64,
}

impl TestOutcome {
    /// Text for the run report.
    pub fn text(&self) -> String {
        let mut t = match &self.result {
            Ok(r) => {
                let mut t = r.summary.clone();
                if let Some((_, why)) = &r.abort {
                    t.push_str(&format!("test aborted: {why}\n"));
                }
                t
            }
            Err(e) => format!("vibration test: {e}\n"),
        };
        t.push_str(&format!(
            "test stream: {} drive samples played, {} cycles at rest between passes, {} late\n",
            self.streamed, self.rest_cycles, self.late
        ));
        t
    }
}

impl RunningTest {
    /// After the run: stops the worker (if the run ended first) and waits for its report.
    pub fn finish(self) -> TestOutcome {
        self.link.stop();
        let (streamed, rest_cycles, late) = self.link.counters();
        let result = match self.handle.join() {
            Ok(r) => r,
            Err(_) => Err(Error::TestPanicked),
        };
        TestOutcome {
            result,
            streamed,
            rest_cycles,
            late,
        }
    }
}
