//! The `shaketable` binary: command-line entry point of the controller.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

use std::sync::Arc;

use shaketable_controller::cmd;
use shaketable_controller::setup::load_table;
use shaketable_controller::Error;
use shaketable_runtime::driver::Status;
use shaketable_runtime::report::Ending;

/// Control core of a 6-DOF hydraulic bell-crank shaking table.
#[derive(Parser, Debug)]
#[command(name = "shaketable", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Controller + simulated plant on the in-memory bus, deterministic and faster than real
    /// time; with no arguments the embedded reference table runs the default 6-DOF sine.
    Simulate {
        /// Table TOML; default: the embedded reference table.
        #[arg(long)]
        table: Option<PathBuf>,
        /// Deployment TOML; default: the embedded default deployment.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Profile TOML; default: configs/profiles/sine6.toml (embedded).
        #[arg(long)]
        profile: Option<PathBuf>,
        /// Write telemetry (simulate.npy, simulate.json) into this directory.
        #[arg(long, value_name = "DIR")]
        telemetry: Option<PathBuf>,
        /// Inject a fault: `<seconds>@<fault>`, e.g. `5@heartbeat-loss:T2` (repeatable);
        /// the host's own: `stall:SECONDS`, `error-passive:BUS`, `buses-off`.
        #[arg(long, value_name = "T@FAULT")]
        fault: Vec<String>,
        /// Pace the loop on the real clock (loop jitter figures) instead of simulated time.
        #[arg(long)]
        realtime: bool,
        /// The simulated table: `full` (forward dynamics of all 19 bodies with the six
        /// actuators) or `reduced` (the same actuators on the dynamics linearised at home).
        #[arg(long, default_value = "full", value_name = "MODEL")]
        plant: String,
        /// The simulated table's own table file: its masses, inertias, hydraulics (bulk
        /// modulus, valve gains, friction) and flexible modes, while the controller keeps
        /// --table as its model. Its joint geometry must be --table's (within 1e-9 m, rad).
        #[arg(long, value_name = "FILE")]
        plant_table: Option<PathBuf>,
        /// The simulated table's payload: a TOML file whose `[controller.payload]` (mass,
        /// com, size) is the plant's, while the controller keeps the deployment's.
        #[arg(long, value_name = "FILE")]
        plant_payload: Option<PathBuf>,
        /// Serve the live console on this address (e.g. 127.0.0.1:0 for a free port), over
        /// the deployment's `[console] listen`; a lock-step run is then paced to real time.
        /// Prints `console: http://ADDR/ token file PATH` on stderr.
        #[arg(long, value_name = "ADDR")]
        console: Option<std::net::SocketAddr>,
        #[command(flatten)]
        test: TestArgs,
    },
    /// Print the table TOML in use (the embedded reference table unless --table is given).
    Geometry {
        /// Table TOML; default: the embedded reference table.
        #[arg(long)]
        table: Option<PathBuf>,
    },
    /// Validate the configuration files without moving anything; exit status 0 or 1.
    Check {
        /// Table TOML; default: the embedded reference table.
        #[arg(long)]
        table: Option<PathBuf>,
        /// Profile TOML to pre-check (workspace, actuator velocity, acceleration and force,
        /// valve flow) before any motion.
        #[arg(long = "profile", id = "profile_check")]
        profile: Option<PathBuf>,
        /// Vibration test file to check (schema, levels, limits against the deployment's
        /// specimen channels) at the deployment's loop rate.
        #[arg(long = "test", id = "test_check", value_name = "FILE")]
        test: Option<PathBuf>,
        /// Deployment TOML (alias `--config`): validated (every section, calibration against
        /// the table, per-bus CAN load table); its `[controller.payload]` is the pre-check's.
        #[arg(long = "deployment", visible_alias = "config")]
        deployment: Option<PathBuf>,
        /// Design study TOML to validate (configs/studies/*.toml, docs/design.md).
        #[arg(long = "study", id = "study_check", value_name = "FILE")]
        study: Option<PathBuf>,
    },
    /// Drive the hardware on the buses the deployment names (SocketCAN only; never falls
    /// back to simulation): commissioning, the lifecycle, the profile, the final report.
    Run {
        /// Deployment TOML (names the CAN interfaces, RT settings, operator socket).
        #[arg(long)]
        config: PathBuf,
        /// Profile TOML to run (or `--test`).
        #[arg(long, required_unless_present = "test", conflicts_with = "test")]
        profile: Option<PathBuf>,
        /// Table TOML; default: the embedded reference table.
        #[arg(long)]
        table: Option<PathBuf>,
        /// Telemetry directory; default: the deployment's `[telemetry] directory`.
        #[arg(long, value_name = "DIR")]
        telemetry: Option<PathBuf>,
        /// Serve the live console on this address, over the deployment's `[console]
        /// listen`. Prints `console: http://ADDR/ token file PATH` on stderr.
        #[arg(long, value_name = "ADDR")]
        console: Option<std::net::SocketAddr>,
        #[command(flatten)]
        test: TestArgs,
    },
    /// Commission the devices on the buses the deployment names (SocketCAN only), as `run`
    /// does before its loop, and leave them pre-operational: identities compared, modes and
    /// PDO maps written and read back. Nothing moves; exit status 0 or 1 (refused, by name).
    Commission {
        /// Deployment TOML (names the CAN interfaces and the nodes).
        #[arg(long)]
        config: PathBuf,
        /// Table TOML; default: the embedded reference table.
        #[arg(long)]
        table: Option<PathBuf>,
    },
    /// Regenerate a report: `control` (closed-loop verification table → docs/control.md),
    /// `test` (vibration tests in simulation: FRF, PSD, sine and replication plots and CSV
    /// into --out; without --spec the four configs/tests/ files, summary → docs/vibration.md)
    /// or `run DIR` (a run's report.html again from the report.json in its telemetry or test
    /// directory; --out FILE, default DIR/report.html).
    Report {
        /// Which report: `control`, `test` or `run`.
        kind: String,
        /// `run`: the telemetry directory (or a vibration test's report directory).
        #[arg(value_name = "DIR")]
        dir: Option<PathBuf>,
        /// Markdown file whose generated part is replaced; default docs/control.md
        /// (`control`) or docs/vibration.md (`test` on the default test files).
        #[arg(long)]
        doc: Option<PathBuf>,
        /// `test`: a vibration test file to run (repeatable); default the configs/tests/ set.
        #[arg(long, value_name = "FILE")]
        spec: Vec<PathBuf>,
        /// `test`: output directory for the PNG and CSV files; default target/vibration-report.
        /// `run`: the report file to write; default DIR/report.html.
        #[arg(long, value_name = "PATH")]
        out: Option<PathBuf>,
        /// `test`: a stored FRF (an earlier run's frf.csv) instead of the identification
        /// pre-test.
        #[arg(long, value_name = "FILE")]
        frf: Option<PathBuf>,
        /// `test`: the simulated table's payload: `rated` (1 t, the controller's model told
        /// so), `none` (the bare table) or `both` (each test twice; bare-table files under
        /// `--out`/bare/).
        #[arg(long, default_value = "both")]
        payload: String,
    },
    /// Table 1 (extreme reach per axis and the limit that ends it) beside the paper's values,
    /// and the Fig. 6 condition-number maps.
    Workspace {
        /// Table TOML; default: the embedded reference table.
        #[arg(long)]
        table: Option<PathBuf>,
        /// Print Table 1 as JSON: {"x": {"min", "max", "min_limited_by", "max_limited_by"}, …}.
        #[arg(long)]
        json: bool,
        /// Write the Fig. 6 maps as CSV files into this directory.
        #[arg(long, value_name = "DIR")]
        maps: Option<PathBuf>,
        /// Grid points per side of each Fig. 6 map, 2 to 1001.
        #[arg(long, default_value_t = 41)]
        grid: usize,
        /// Design study TOML: add its required-box and envelope figures for this table
        /// (box_scale, box_feasible, worst_lambda, peak_force, peak_flow, footprint, height).
        #[arg(long, value_name = "FILE")]
        study: Option<PathBuf>,
    },
    /// Run a design study (docs/design.md): validate the study file, then hand it to the
    /// Python study runner `python3 -m shaketable.design` (interpreter: $SHAKETABLE_PYTHON).
    Design {
        /// Design study TOML.
        #[arg(long, value_name = "FILE")]
        study: PathBuf,
        /// Dask scheduler address, e.g. tcp://host:8786; default: local processes.
        #[arg(long, value_name = "ADDR")]
        scheduler: Option<String>,
        /// Local worker processes (without --scheduler), 1 to 4096.
        #[arg(long, value_name = "N")]
        workers: Option<usize>,
        /// Output directory (results table, plots, best designs' table TOML).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Continue from the results already in --out.
        #[arg(long)]
        resume: bool,
    },
}

/// A vibration test run live (`simulate` and `run`).
#[derive(clap::Args, Debug)]
struct TestArgs {
    /// Vibration test file (configs/tests/*.toml) to run instead of a profile: identification,
    /// then the random, sine or replication test, its report files into --out.
    #[arg(long, value_name = "FILE")]
    test: Option<PathBuf>,
    /// With --test: a stored FRF (an earlier run's frf.csv) instead of the identification.
    #[arg(long, value_name = "FILE", requires = "test")]
    frf: Option<PathBuf>,
    /// With --test: directory for the test's PNG and CSV files; default vibration-test.
    #[arg(long, value_name = "DIR", requires = "test")]
    out: Option<PathBuf>,
}

impl TestArgs {
    fn options(&self) -> Option<shaketable_runtime::source::TestOptions> {
        self.test
            .as_ref()
            .map(|spec| shaketable_runtime::source::TestOptions {
                writer: shaketable_controller::report::test::write_spec,
                spec: spec.clone(),
                frf: self.frf.clone(),
                out: self
                    .out
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("vibration-test")),
            })
    }
}

/// SIGINT/SIGTERM blocked and the signal thread started on a status block the loop will
/// take stop requests from: first thing, before any other thread exists (a thread started
/// before keeps the default action, which ends the process without a report).
fn signals() -> Result<Option<Arc<Status>>, Error> {
    #[cfg(target_os = "linux")]
    {
        let status = Status::shared();
        shaketable_runtime::driver::install_signals(status.clone())?;
        Ok(Some(status))
    }
    #[cfg(not(target_os = "linux"))]
    Ok(None)
}

/// Prints a run's report and says how it ended: its exit status (docs/runtime.md, "Exit
/// status and records").
fn ended(text: &str, ending: Ending) -> u8 {
    print!("{text}");
    let code = ending.exit_code();
    if ending != Ending::Completed {
        eprintln!("shaketable: {} (exit status {code})", ending.describe());
    }
    code
}

#[cfg(target_os = "linux")]
fn run(
    config: &std::path::Path,
    profile: Option<&PathBuf>,
    table: Option<&PathBuf>,
    telemetry: Option<&PathBuf>,
    console: Option<std::net::SocketAddr>,
    test: &TestArgs,
) -> Result<u8, Error> {
    let status = signals()?;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
    let o = shaketable_controller::run::RunOptions {
        deployment: config.to_path_buf(),
        profile: profile.cloned(),
        test: test.options(),
        table: table.cloned(),
        telemetry: telemetry.cloned(),
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        status,
        console,
    };
    let (text, ending) = shaketable_controller::run::run(&o)?;
    Ok(ended(&text, ending))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Simulate {
            table,
            config,
            profile,
            telemetry,
            fault,
            realtime,
            plant,
            plant_table,
            plant_payload,
            console,
            test,
        } => signals().and_then(|status| {
            // Warnings and errors only (a fault's stop, a telemetry write failure): the
            // report on stdout says the rest.
            let _ = tracing_subscriber::fmt()
                .with_writer(std::io::stderr)
                .with_ansi(false)
                .with_max_level(tracing::Level::WARN)
                .try_init();
            let faults = shaketable_controller::simulate::parse_faults(fault)?;
            let plant = shaketable_sim::PlantModel::parse(plant)
                .map_err(|e| Error::PlantSwitch(Box::new(e)))?;
            let o = shaketable_controller::simulate::SimOptions {
                plant,
                plant_table: plant_table.clone(),
                plant_payload: plant_payload.clone(),
                table: table.clone(),
                deployment: config.clone(),
                profile: profile.clone(),
                telemetry: telemetry.clone(),
                faults,
                realtime: *realtime,
                progress: true,
                test: test.options(),
                status,
                console: *console,
            };
            shaketable_controller::simulate::simulate(&o).map(|r| ended(&r.text, r.ending))
        }),
        Command::Geometry { table } => load_table(table.as_deref()).map(|t| {
            print!("{}", t.to_toml());
            0
        }),
        Command::Check {
            table,
            profile,
            test,
            deployment,
            study,
        } => load_table(table.as_deref()).and_then(|t| {
            cmd::check(&t)?;
            if let Some(s) = study {
                cmd::check_study(s)?;
            }
            if let Some(d) = deployment {
                cmd::check_deployment(&t, d)?;
            }
            if let Some(f) = test {
                cmd::check_test(&t, f, deployment.as_deref())?;
            }
            if let Some(p) = profile {
                cmd::check_profile(&t, p, deployment.as_deref())?;
            }
            Ok(0)
        }),
        Command::Run {
            config,
            profile,
            table,
            telemetry,
            console,
            test,
        } => run(
            config,
            profile.as_ref(),
            table.as_ref(),
            telemetry.as_ref(),
            *console,
            test,
        ),
        Command::Commission { config, table } => {
            let _ = tracing_subscriber::fmt()
                .with_writer(std::io::stderr)
                .with_ansi(false)
                .try_init();
            shaketable_controller::run::commission(config, table.as_deref()).map(|t| {
                print!("{t}");
                0
            })
        }
        Command::Report {
            kind,
            dir,
            doc,
            spec,
            out,
            frf,
            payload,
        } => match kind.as_str() {
            "control" => shaketable_controller::report::control::run(doc.as_deref()),
            "test" => shaketable_controller::report::test::Plant::parse(payload).and_then(|p| {
                shaketable_controller::report::test::run(
                    spec,
                    out.as_deref(),
                    doc.as_deref(),
                    frf.as_deref(),
                    &p,
                )
            }),
            "run" => dir
                .as_deref()
                .ok_or(Error::RunReportDir)
                .and_then(|d| shaketable_controller::report::run::regenerate(d, out.as_deref()))
                .map(|p| eprintln!("wrote {}", p.display())),
            other => Err(Error::UnknownReport { name: other.into() }),
        }
        .map(|()| 0),
        Command::Workspace {
            table,
            json,
            maps,
            grid,
            study,
        } => load_table(table.as_deref())
            .and_then(|t| match study {
                None => cmd::workspace(&t, *json, maps.as_deref(), *grid),
                Some(p) => {
                    let s = shaketable_design::Study::from_path(p)
                        .map_err(|e| Error::Study(Box::new(e)))?;
                    cmd::workspace_with(&t, *json, maps.as_deref(), *grid, Some(&s))
                }
            })
            .map(|()| 0),
        Command::Design {
            study,
            scheduler,
            workers,
            out,
            resume,
        } => cmd::design(&cmd::DesignOptions {
            study: study.clone(),
            scheduler: scheduler.clone(),
            workers: *workers,
            out: out.clone(),
            resume: *resume,
        }),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("shaketable: error: {e}");
            ExitCode::FAILURE
        }
    }
}
