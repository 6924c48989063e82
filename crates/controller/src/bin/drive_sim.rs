//! `shaketable-drive-sim`: the six valve drives and the sensor/I/O node of a deployment,
//! served in real time on its SocketCAN interfaces over the simulated plant of `shaketable
//! simulate`, with fault-injection switches. Run it against `shaketable run` on vcan.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulated drives and sensor/I/O node on real CAN interfaces (the deployment names them).
#[derive(Parser, Debug)]
#[command(name = "shaketable-drive-sim", version, about)]
struct Cli {
    /// Deployment TOML; default: the embedded default deployment (buses can0, can1).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Table TOML; default: the embedded reference table.
    #[arg(long)]
    table: Option<PathBuf>,
    /// Inject a fault `<seconds>@<fault>`, timed from the simulator's start (repeatable):
    /// drop:N, delay:N:SECONDS, stale:N, emcy:N, heartbeat-loss:N, stuck:N, estop, hpu-fault,
    /// sensor-nan, sensor-offset:METRES, reboot:N, stuck-inputs, duplicate:N (N = S1…T3 or
    /// IO). The host's faults (stall, error-passive, buses-off) are `shaketable simulate`'s.
    #[arg(long, value_name = "T@FAULT")]
    fault: Vec<String>,
    /// Exit after this many seconds without a received frame once traffic has started
    /// (0 = never).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    idle_exit: f64,
    /// Exit after this many seconds (0 = never).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    max_time: f64,
    /// The simulated table: `full` (forward dynamics of all 19 bodies with the six
    /// actuators) or `reduced` (the same actuators on the rigid-body dynamics linearised at
    /// home, for machines too slow to run the full one in real time, e.g. an emulated VM).
    #[arg(long, default_value = "full", value_name = "MODEL")]
    plant: String,
    /// The devices served: `own` (the project's own drive profile and sensor/I/O node) or
    /// `cia408` (the standard CiA 408 valves, CiA 406 position sensors and CiA 401 I/O
    /// modules of a standard deployment, e.g. configs/deployment-cia408.toml, each a CiA 301
    /// slave on its EDS). With `cia408` the faults are valve-fault:S1, valve-glitch:S1,
    /// heartbeat-loss:NODE, silent:NODE, drop:NODE, local:S1, vendor:NODE, estop, hpu-fault
    /// (NODE = a node's name in the deployment, or S1…T3 for its valve).
    #[arg(long, default_value = "own", value_name = "PROFILE")]
    profile: String,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
    let Some(profile) = shaketable_controller::drive_sim::SimProfile::parse(&cli.profile) else {
        eprintln!(
            "shaketable-drive-sim: error: --profile {}: expected `own` or `cia408`",
            cli.profile
        );
        return ExitCode::FAILURE;
    };
    let own = profile == shaketable_controller::drive_sim::SimProfile::Own;
    // The standard devices' faults are parsed against the deployment's plan (node names).
    let own_faults = if own { cli.fault.clone() } else { Vec::new() };
    let std_faults = if own { Vec::new() } else { cli.fault.clone() };
    let r = shaketable_controller::simulate::parse_faults(&own_faults).and_then(|faults| {
        // The host's and its controllers' faults are `shaketable simulate`'s to apply.
        if let Some((text, _)) = cli
            .fault
            .iter()
            .filter(|_| own)
            .zip(&faults)
            .find(|(_, f)| f.kind.on_host())
        {
            return Err(shaketable_controller::Error::Fault {
                switch: text.clone(),
                problem: shaketable_controller::error::FaultProblem::HostFault,
            });
        }
        let plant = shaketable_sim::PlantModel::parse(&cli.plant)
            .map_err(|e| shaketable_controller::Error::PlantSwitch(Box::new(e)))?;
        run(&shaketable_controller::drive_sim::DriveSimOptions {
            plant,
            deployment: cli.config.clone(),
            table: cli.table.clone(),
            faults,
            idle_exit_s: cli.idle_exit,
            max_s: cli.max_time,
            profile,
            std_faults: std_faults.clone(),
        })
    });
    match r {
        Ok(s) => {
            print!("{s}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("shaketable-drive-sim: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(target_os = "linux")]
fn run(
    o: &shaketable_controller::drive_sim::DriveSimOptions,
) -> Result<String, shaketable_controller::Error> {
    shaketable_controller::drive_sim::drive_sim(o)
}
