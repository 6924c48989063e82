//! `shaketable-drive-sim`'s entry: the six drives and the sensor/I/O node of a deployment,
//! emulated over the same simulated plant as `shaketable simulate` and served in real time
//! on the SocketCAN interfaces the deployment names, for `shaketable run` to drive (on vcan
//! in the system stage).
//!
//! Not real-time safe in its set-up; the serving loop answers SYNCs as they come.

use std::path::PathBuf;
use std::time::Instant;

use shaketable_canbus::clock::{Clock, MonotonicClock};
use shaketable_canbus::codec::MASTER_NODE_ID;
use shaketable_runtime::timing::Histogram;
use shaketable_sim::nodes::FaultAt;
use shaketable_sim::PlantModel;

use crate::error::Error;
use crate::setup::{open_buses, Base};

/// What `shaketable-drive-sim` serves.
#[derive(Debug, Clone, Default)]
pub struct DriveSimOptions {
    /// Deployment TOML (default: the embedded default deployment, buses can0/can1).
    pub deployment: Option<PathBuf>,
    /// Table TOML (default: the embedded reference table).
    pub table: Option<PathBuf>,
    /// Faults, timed from the simulator's start.
    pub faults: Vec<FaultAt>,
    /// Exit after this many seconds without a received frame once traffic has started
    /// (0 = never).
    pub idle_exit_s: f64,
    /// Exit after this many seconds whatever happens (0 = never).
    pub max_s: f64,
    /// The simulated table (default: the full plant; `reduced` where the full one cannot
    /// keep real time, see `sim::reduced`).
    pub plant: PlantModel,
    /// Which devices to serve: the project's own drives (default) or the standard CiA 408 /
    /// 406 / 401 devices of a standard deployment.
    pub profile: SimProfile,
    /// `--fault` switches of the standard devices (`T@FAULT`), parsed against the plan.
    pub std_faults: Vec<String>,
}

/// `--profile` of the drive simulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimProfile {
    /// The project's own drive profile and sensor/I/O node (`own`).
    #[default]
    Own,
    /// The standard devices of a standard deployment (`cia408`: CiA 408 valves, CiA 406
    /// position sensors, CiA 401 I/O modules), each a CiA 301 slave on its EDS.
    Cia408,
}

impl SimProfile {
    /// From the switch's value.
    pub fn parse(s: &str) -> Option<SimProfile> {
        match s {
            "own" => Some(SimProfile::Own),
            "cia408" => Some(SimProfile::Cia408),
            _ => None,
        }
    }
}

/// Transport errors printed before the rest are only counted (a broken bus would flood
/// the terminal).
const ERRORS_PRINTED: u64 = 10;

/// `shaketable-drive-sim`: every node of the deployment on its bus, over the simulated
/// plant, until idle or `max_s`. Returns a summary.
pub fn drive_sim(o: &DriveSimOptions) -> Result<String, Error> {
    if o.profile == SimProfile::Cia408 {
        return drive_sim_standard(o);
    }
    let base = Base::load(o.table.as_deref(), o.deployment.as_deref())?;
    let plant = base.plant(o.plant)?;
    let plan = &base.plan;
    let clock = MonotonicClock::new();
    // Only what a node listens to: NMT, SYNC, the master heartbeat, its RPDOs and SDO.
    let transports = open_buses(plan, clock, |b| {
        let mut a = vec![0x000, plan.sync_cob_id, 0x700 + u16::from(MASTER_NODE_ID)];
        for n in &b.nodes {
            a.extend([n.cobs.rpdo[0], n.cobs.rpdo[1], n.cobs.sdo_rx]);
        }
        a
    })?;
    let cfg = base.runtime_config();
    let mut sim = base.sim_nodes(&cfg, transports, plant, &o.faults);
    for b in &plan.buses {
        let names: Vec<String> = b.nodes.iter().map(|n| n.role.to_string()).collect();
        println!(
            "drive-sim: serving {} on {} ({})",
            names.join(" "),
            b.config.interface,
            if b.is_fd() { "CAN FD" } else { "classic" }
        );
    }
    println!("drive-sim: {} plant", o.plant.name());
    for f in &o.faults {
        println!("drive-sim: fault {:?} at {:.3} s", f.kind, f.at);
    }
    sim.boot()?;
    let ms = 1_000_000u64;
    let t0 = clock.now();
    let mut last_rx = None::<u64>;
    let mut errors = 0u64;
    let mut sync_service = Histogram::new();
    loop {
        let now = clock.now();
        match sim.wait(now + ms) {
            Ok(true) => last_rx = Some(clock.now()),
            Ok(false) => {}
            Err(e) => {
                errors += 1;
                if errors < ERRORS_PRINTED {
                    eprintln!("drive-sim: {e}");
                }
            }
        }
        let steps = sim.steps;
        let t_pump = Instant::now();
        if let Err(e) = sim.pump() {
            errors += 1;
            if errors < ERRORS_PRINTED {
                eprintln!("drive-sim: {e}");
            }
        }
        if sim.steps != steps {
            // A SYNC was served: plant step, TPDOs encoded and sent.
            sync_service.record(t_pump.elapsed().as_nanos() as u64);
        }
        let now = clock.now();
        if o.max_s > 0.0 && now - t0 > (o.max_s * 1e9) as u64 {
            break;
        }
        if let Some(l) = last_rx {
            if o.idle_exit_s > 0.0 && now - l > (o.idle_exit_s * 1e9) as u64 {
                break;
            }
        }
    }
    let q = sync_service.summary_us();
    let mut text = format!(
        "drive-sim: {:.1} s, {} plant steps ({} plant), {} transport errors\n\
         drive-sim: SYNC service time (plant step + TPDOs) p50/p99/p99.9/max {:.1}/{:.1}/{:.1}/{:.1} µs\n",
        (clock.now() - t0) as f64 * 1e-9,
        sim.steps,
        o.plant.name(),
        errors,
        q[0],
        q[1],
        q[2],
        q[3]
    );
    if let Some(f) = sim.plant().fault() {
        text.push_str(&format!("drive-sim: plant fault: {f}\n"));
    }
    Ok(text)
}

/// `--profile cia408`: the standard devices of a standard deployment on its classic buses,
/// over the simulated plant, until idle or `max_s`. Returns a summary.
fn drive_sim_standard(o: &DriveSimOptions) -> Result<String, Error> {
    use shaketable_canbus::transport::socketcan::SocketCanTransport;
    use shaketable_sim::std_nodes::StdNodes;

    let (plan, plant) =
        crate::simulate::standard_setup(o.table.as_deref(), o.deployment.as_deref(), o.plant)?;
    let faults = crate::simulate::parse_std_faults(&o.std_faults, &plan)?;
    let clock = MonotonicClock::new();
    let mut transports = Vec::new();
    for (bi, b) in plan.buses.iter().enumerate() {
        // What a standard node listens to: NMT, SYNC, the master's heartbeat, its SDO
        // requests and the RPDOs of the predefined connection set.
        let mut accept = vec![0x000, plan.sync_cob_id, 0x700 + u16::from(MASTER_NODE_ID)];
        for n in plan.nodes.iter().filter(|n| n.bus == bi) {
            let id = u16::from(n.node_id);
            accept.extend([0x600 + id, 0x200 + id, 0x300 + id, 0x400 + id, 0x500 + id]);
        }
        let t = SocketCanTransport::open(&b.interface, false, &accept, bi, clock).map_err(
            |source| Error::OpenBus {
                bus: b.name.clone(),
                interface: b.interface.clone(),
                fd: false,
                source,
            },
        )?;
        transports.push(t);
    }
    let mut sim = StdNodes::new(&plan, transports, plant)
        .map_err(|e| Error::Standard(crate::error::StandardSetup::Devices(e)))?
        .with_faults(&faults);
    for (bi, b) in plan.buses.iter().enumerate() {
        let names: Vec<String> = plan
            .nodes
            .iter()
            .filter(|n| n.bus == bi)
            .map(|n| format!("{} ({}, id {})", n.name, n.profile.name(), n.node_id))
            .collect();
        println!(
            "drive-sim: serving {} on {} (classic)",
            names.join(", "),
            b.interface
        );
    }
    println!("drive-sim: {} plant, standard devices", o.plant.name());
    for f in &faults {
        println!("drive-sim: fault {:?} at {:.3} s", f.kind, f.at);
    }
    sim.boot()?;
    let ms = 1_000_000u64;
    let t0 = clock.now();
    let mut last_rx = None::<u64>;
    let mut errors = 0u64;
    loop {
        let now = clock.now();
        match sim.wait(now + ms) {
            Ok(true) => last_rx = Some(clock.now()),
            Ok(false) => {}
            Err(e) => {
                errors += 1;
                if errors < ERRORS_PRINTED {
                    eprintln!("drive-sim: {e}");
                }
            }
        }
        if let Err(e) = sim.pump() {
            errors += 1;
            if errors < ERRORS_PRINTED {
                eprintln!("drive-sim: {e}");
            }
        }
        let now = clock.now();
        if o.max_s > 0.0 && now - t0 > (o.max_s * 1e9) as u64 {
            break;
        }
        if let Some(l) = last_rx {
            if o.idle_exit_s > 0.0 && now - l > (o.idle_exit_s * 1e9) as u64 {
                break;
            }
        }
    }
    Ok(format!(
        "drive-sim: {:.1} s, {} plant steps ({} plant, standard devices), {} transport errors\n",
        (clock.now() - t0) as f64 * 1e-9,
        sim.steps,
        o.plant.name(),
        errors
    ))
}
