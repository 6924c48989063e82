//! Implementations of the offline subcommands (`check`, `workspace`).

use shaketable_kinematics::config::TableConfig;
use shaketable_kinematics::workspace::{self, SweepOptions, AXES, PAPER_TABLE_1};
use shaketable_runtime::deployment::Deployment;
use std::path::Path;

use crate::error::Error;

fn unit(axis: usize, v: f64) -> f64 {
    if axis < 3 {
        v * 1000.0
    } else {
        v.to_degrees()
    }
}

/// `shaketable check`: validate the table and report its home pose.
pub fn check(cfg: &TableConfig) -> Result<(), Error> {
    let t = &cfg.table;
    let legs = t.check_pose(&t.home()).map_err(Error::HomeInfeasible)?;
    let l = legs.lengths();
    println!("table \"{}\": ok", cfg.file.name);
    println!(
        "home lengths S1..T3 [m]: {:.4} {:.4} {:.4} {:.4} {:.4} {:.4}",
        l[0], l[1], l[2], l[3], l[4], l[5]
    );
    println!("home condition number λ = {:.3}", t.condition_number(&legs));
    Ok(())
}

/// `shaketable workspace`: Table 1 beside the paper, optionally JSON and the Fig. 6 CSVs.
pub fn workspace(
    cfg: &TableConfig,
    json: bool,
    maps: Option<&Path>,
    grid: usize,
) -> Result<(), Error> {
    workspace_with(cfg, json, maps, grid, None)
}

/// `shaketable workspace --study FILE`: [`workspace`] plus the study's required-box figures
/// for this table, computed by the function behind `Study.evaluate`
/// ([`shaketable_design::evaluate_table`]).
pub fn workspace_with(
    cfg: &TableConfig,
    json: bool,
    maps: Option<&Path>,
    grid: usize,
    study: Option<&shaketable_design::Study>,
) -> Result<(), Error> {
    let t = &cfg.table;
    // The maps' size comes from the command line: bounded before anything is computed.
    workspace::check_map_grid("grid", grid).map_err(|error| Error::Switch {
        switch: "--grid",
        error,
    })?;
    let opts = SweepOptions::default();
    let reach = workspace::table1(t, &opts);
    let design = study.map(|s| shaketable_design::evaluate_table(s, cfg));
    if json {
        let mut obj = serde_json::Map::new();
        for r in &reach {
            obj.insert(
                r.axis.to_string(),
                serde_json::json!({
                    "min": r.min.value,
                    "max": r.max.value,
                    "min_limited_by": r.min.limited_by,
                    "max_limited_by": r.max.limited_by,
                }),
            );
        }
        if let Some(e) = &design {
            for (k, v) in design_figures(e) {
                obj.insert(k.to_string(), v);
            }
        }
        println!("{}", serde_json::to_string_pretty(&obj)?);
    } else {
        println!("Table 1: extreme reach from home, other coordinates at home");
        println!(
            "{:<6} {:>5} {:>10} {:>10}  {:<22} {:>10} {:>10}  {:<22}",
            "axis", "unit", "min", "paper", "min limited by", "max", "paper", "max limited by"
        );
        for (i, r) in reach.iter().enumerate() {
            let u = if i < 3 { "mm" } else { "deg" };
            println!(
                "{:<6} {:>5} {:>10.2} {:>10.2}  {:<22} {:>10.2} {:>10.2}  {:<22}",
                AXES[i],
                u,
                unit(i, r.min.value),
                unit(i, PAPER_TABLE_1[i][0]),
                r.min.limited_by,
                unit(i, r.max.value),
                unit(i, PAPER_TABLE_1[i][1]),
                r.max.limited_by
            );
        }
    }
    if let (Some(e), false) = (&design, json) {
        print_design(e);
    }
    let pos = workspace::position_map(t, 0.25, grid);
    let ori = workspace::orientation_map(t, 5f64.to_radians(), grid);
    if !json {
        println!(
            "Fig. 6: λ over x, y ∈ ±250 mm at z = +200 mm: max {:.3} over {} feasible of {} points",
            pos.max_feasible(),
            pos.feasible_count(),
            pos.values.len()
        );
        println!(
            "Fig. 6: λ over roll, pitch ∈ ±5° at yaw = 3°: max {:.3} over {} feasible of {} points",
            ori.max_feasible(),
            ori.feasible_count(),
            ori.values.len()
        );
    }
    if let Some(dir) = maps {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        for (name, m) in [("position_map.csv", &pos), ("orientation_map.csv", &ori)] {
            let p = dir.join(name);
            std::fs::write(&p, m.to_csv()).map_err(|e| Error::io(&p, e))?;
            if !json {
                println!("wrote {}", p.display());
            }
        }
    }
    Ok(())
}

/// A study's figures of one table as JSON members (non-finite values are `null`).
fn design_figures(e: &shaketable_design::Evaluation) -> Vec<(&'static str, serde_json::Value)> {
    use shaketable_design::Column;
    let mut v = vec![
        ("valid", serde_json::Value::Bool(e.valid)),
        ("reason", serde_json::Value::String(e.reason.clone())),
        ("box_feasible", serde_json::Value::Bool(e.box_feasible)),
    ];
    for c in [
        Column::BoxScale,
        Column::WorstLambda,
        Column::PeakForce,
        Column::PeakFlow,
        Column::Footprint,
        Column::Height,
    ] {
        v.push((c.name(), serde_json::json!(e.column(c))));
    }
    v
}

fn print_design(e: &shaketable_design::Evaluation) {
    if !e.valid {
        println!("design study: not a valid table: {}", e.reason);
        return;
    }
    println!(
        "required box: largest feasible scale {:.4} (required box {}), worst λ {:.3}",
        e.box_scale,
        if e.box_feasible {
            "feasible"
        } else {
            "not feasible"
        },
        e.worst_lambda
    );
    println!(
        "envelope: peak actuator force {:.1} kN, peak valve flow {:.1} L/min; footprint {:.3} m², height {:.3} m",
        e.peak_force / 1e3,
        e.peak_flow * 60_000.0,
        e.footprint,
        e.height
    );
}

/// `shaketable check --study FILE`: validate a design study (the one validator) and print
/// its parameters and the base table's figures.
pub fn check_study(path: &Path) -> Result<(), Error> {
    let s = shaketable_design::Study::from_path(path).map_err(|e| Error::Study(Box::new(e)))?;
    println!(
        "study \"{}\": ok, {} parameters, {} constraints, objectives {}",
        s.name,
        s.parameters.len(),
        s.constraints.len(),
        s.objectives
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    for p in &s.parameters {
        println!(
            "  {} sets {} in [{}, {}]",
            p.name,
            p.knob.name(),
            p.lower,
            p.upper
        );
    }
    println!(
        "search: {} population {} generations {} seed {}",
        s.search.algorithm, s.search.population, s.search.generations, s.search.seed
    );
    print!("base table \"{}\": ", s.base.file.name);
    print_design(&shaketable_design::evaluate_table(&s, &s.base));
    Ok(())
}

/// Options of `shaketable design`.
#[derive(Clone, Debug)]
pub struct DesignOptions {
    /// The study file.
    pub study: std::path::PathBuf,
    /// Dask scheduler address.
    pub scheduler: Option<String>,
    /// Local worker processes.
    pub workers: Option<usize>,
    /// Output directory.
    pub out: std::path::PathBuf,
    /// Resume from what `out` holds.
    pub resume: bool,
}

/// Most local workers `--workers` starts.
pub const MAX_WORKERS: usize = 4096;

/// `shaketable design`: validate the study with the one validator, then run the Python
/// study runner `python3 -m shaketable.design` (interpreter from `SHAKETABLE_PYTHON`) with
/// the same arguments; its exit status is the command's.
pub fn design(o: &DesignOptions) -> Result<u8, Error> {
    shaketable_design::Study::from_path(&o.study).map_err(|e| Error::Study(Box::new(e)))?;
    if let Some(w) = o.workers {
        if !(1..=MAX_WORKERS).contains(&w) {
            return Err(Error::Switch {
                switch: "--workers",
                error: workspace::SizeError {
                    field: "workers",
                    value: w as f64,
                    min: 1.0,
                    max: MAX_WORKERS as f64,
                },
            });
        }
    }
    let python = std::env::var("SHAKETABLE_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = std::process::Command::new(&python)
        .args(["-c", "import shaketable.design"])
        .output()
        .map_err(|source| Error::DesignRunner {
            python: python.clone(),
            source,
        })?;
    if !probe.status.success() {
        let err = String::from_utf8_lossy(&probe.stderr);
        let detail = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("no output")
            .trim()
            .to_string();
        return Err(Error::DesignPackage { python, detail });
    }
    let mut cmd = std::process::Command::new(&python);
    cmd.args(["-m", "shaketable.design", "--study"])
        .arg(&o.study)
        .arg("--out")
        .arg(&o.out);
    if let Some(s) = &o.scheduler {
        cmd.args(["--scheduler", s]);
    }
    if let Some(w) = o.workers {
        cmd.args(["--workers", &w.to_string()]);
    }
    if o.resume {
        cmd.arg("--resume");
    }
    let status = cmd.status().map_err(|source| Error::DesignRunner {
        python: python.clone(),
        source,
    })?;
    Ok(status.code().map_or(1, |c| u8::try_from(c).unwrap_or(1)))
}

/// `shaketable check --profile P`: parse the profile (file, line and field on error) and run
/// the full pre-check (workspace, actuator velocity/acceleration/force, valve flow) with the
/// payload of the deployment's `[controller.payload]` (none when no deployment is given).
pub fn check_profile(
    cfg: &TableConfig,
    profile: &Path,
    deployment: Option<&Path>,
) -> Result<(), Error> {
    use shaketable_dynamics::hydraulics::Hydraulics;
    use shaketable_dynamics::Dynamics;
    use shaketable_motion::control::ControllerConfig;
    // Only the deployment's `[controller]` (its payload) matters here; `check --deployment`
    // validates the rest on its own.
    let controller = match deployment {
        Some(p) => shaketable_runtime::deployment::controller_section(p)?,
        None => ControllerConfig::default(),
    };
    let t = &cfg.table;
    let traj = shaketable_motion::profile::load(profile, t.home().to_vector())?;
    let dynamics = Dynamics::with_payload(t, controller.payload.payload())?;
    let hydraulics = Hydraulics::from_config(cfg).map_err(Error::Hydraulics)?;
    let file = profile.file_name().map_or_else(
        || profile.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    );
    let peaks = crate::setup::precheck_profile(&traj, &dynamics, &hydraulics, &file)?;
    println!(
        "profile \"{}\" ({file}): ok, {:.2} s, {} samples checked, payload {:.0} kg",
        traj.name(),
        traj.duration(),
        peaks.samples,
        controller.payload.mass
    );
    println!("actuator  |l̇| m/s (limit)   |l̈| m/s² (limit)   |F| kN (limit)   flow/available");
    for (i, a) in shaketable_kinematics::ACTUATORS.iter().enumerate() {
        let lim = if i < 3 {
            t.straight[i].rates
        } else {
            t.bell_crank[i - 3].rates
        };
        println!(
            "{:<8}  {:>6.3} ({:>4.2})   {:>7.2} ({:>5.1})   {:>6.1} ({:>5.1})   {:>5.1} %",
            a.name(),
            peaks.velocity[i].0,
            lim.velocity,
            peaks.acceleration[i].0,
            lim.acceleration,
            peaks.force[i].0 / 1e3,
            lim.force / 1e3,
            peaks.flow_ratio[i].0 * 100.0
        );
    }
    Ok(())
}

/// `shaketable check --config DEPLOYMENT`: the deployment parsed strictly (every error names
/// its field), checked against the table, its CAN network planned and the per-bus worst-case
/// load table printed; a bus over its limit is an error naming it.
pub fn check_deployment(cfg: &TableConfig, path: &Path) -> Result<(), Error> {
    let dep = Deployment::from_path(path)?;
    dep.check_against_table(&cfg.table).map_err(|e| {
        shaketable_runtime::deployment::DeploymentError {
            file: Some(path.to_path_buf()),
            ..e
        }
    })?;
    let plan = dep.plan().map_err(|error| Error::Can {
        file: Some(path.to_path_buf()),
        error,
    })?;
    let load = plan.load_report();
    print!("{load}");
    if let shaketable_runtime::deployment::Plan::Standard(p) = &plan {
        print_standard(p);
    }
    let over: Vec<String> = load
        .buses
        .iter()
        .filter(|b| !b.ok())
        .map(|b| b.name.clone())
        .collect();
    if !over.is_empty() {
        return Err(Error::BusLoad {
            file: path.to_path_buf(),
            buses: over,
            rate_hz: load.rate_hz,
        });
    }
    if let Some(w) = rate_warning(&dep)? {
        println!("deployment {}: warning: {w}", path.display());
    }
    let buses = plan.bus_names();
    println!(
        "deployment {}: ok ({} Hz, {} buses: {})",
        path.display(),
        dep.loop_.rate_hz,
        buses.len(),
        buses
            .iter()
            .map(|(n, i)| format!("{n}={i}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// The standard plan's nodes and PDO maps, as `check` prints them.
fn print_standard(p: &shaketable_canbus::standard::plan::StdPlan) {
    println!("standard devices (PDO maps the master writes at commissioning):");
    for n in &p.nodes {
        let bus = p.buses.get(n.bus).map_or("?", |b| b.name.as_str());
        println!(
            "  {:<9} {} id {:>3} on {bus}: vendor 0x{:08X} product 0x{:08X}, device type \
             0x{:08X}, EDS {}",
            n.name,
            n.profile.name(),
            n.node_id,
            n.vendor_id,
            n.product_code,
            n.device_type,
            n.eds_path.display()
        );
        for (what, pdos) in [("RPDO", &n.rpdos), ("TPDO", &n.tpdos)] {
            for pdo in pdos {
                let entries: Vec<String> = pdo
                    .entries
                    .iter()
                    .map(|(i, s, t)| format!("0x{i:04X}:{s:02X} {}", t.name()))
                    .collect();
                println!(
                    "            {what}{} 0x{:03X} {} B: {}",
                    pdo.num + 1,
                    pdo.cob_id,
                    pdo.len(),
                    entries.join(", ")
                );
            }
        }
    }
}

/// Below this loop rate the default gains (tuned at 1 kHz) are not trusted.
const DEFAULT_GAINS_MIN_RATE_HZ: f64 = 500.0;

/// A warning when the deployment runs the active law's default gains (tuned at 1 kHz, with
/// one period of loop delay) at a rate where the loop delay makes them unreliable: at
/// 100 Hz the defaults excite the oil column, docs/runtime.md.
fn rate_warning(dep: &Deployment) -> Result<Option<String>, Error> {
    use shaketable_motion::control::{ControllerConfig, Law};
    let c = dep.controller_config()?;
    let d = ControllerConfig::default();
    let defaults = match c.law {
        Law::ThreeVariable => c.three_variable == d.three_variable,
        Law::ComputedTorque => c.computed_torque == d.computed_torque && c.inner == d.inner,
        Law::SlidingMode => c.sliding_mode == d.sliding_mode && c.inner == d.inner,
    };
    let rate = dep.loop_.rate_hz;
    Ok((defaults && rate < DEFAULT_GAINS_MIN_RATE_HZ).then(|| {
        format!(
            "controller.{} runs its default gains, tuned at 1 kHz, at {rate} Hz: the loop \
             delay grows with the period and may destabilise them; retune for this rate \
             (docs/control.md) and try it with `shaketable simulate --config` first",
            c.law.name()
        )
    }))
}

/// `shaketable check --test T [--deployment D]`: parse the vibration test file (file, line
/// and field on error) at the deployment's loop rate and check its response-limit channels
/// against the sensor node's `specimen_channels`, then pre-check its drive as the run would
/// before anything moves (a replication's record; a random or sine test's drive at its top
/// level, nominal; with the deployment's payload, on the table `cfg`); prints what would run
/// and the drive's margin.
pub fn check_test(cfg: &TableConfig, test: &Path, deployment: Option<&Path>) -> Result<(), Error> {
    let dep = match deployment {
        Some(p) => Deployment::from_path(p)?,
        None => Deployment::default_deployment()?,
    };
    let plan = dep.plan().map_err(|error| Error::Can {
        file: deployment.map(Path::to_path_buf),
        error,
    })?;
    // The standard profile has no platform sensor: a vibration test cannot run on it.
    let channels = match &plan {
        shaketable_runtime::deployment::Plan::Own(p) => crate::setup::specimen_channels(p),
        shaketable_runtime::deployment::Plan::Standard(_) => {
            return Err(Error::TestNeedsPlatformSensor)
        }
    };
    let rate = dep.loop_.rate_hz;
    let mut t = shaketable_runtime::source::PreparedTest::load(
        &shaketable_runtime::source::TestOptions {
            spec: test.to_path_buf(),
            frf: None,
            out: std::path::PathBuf::new(),
            writer: crate::report::test::write_spec,
        },
        rate,
        channels,
    )?;
    let controller = dep.controller_config()?;
    let dynamics =
        shaketable_dynamics::Dynamics::with_payload(&cfg.table, controller.payload.payload())?;
    let hydraulics =
        shaketable_dynamics::hydraulics::Hydraulics::from_config(cfg).map_err(Error::Hydraulics)?;
    let drive =
        crate::setup::precheck_test(&mut t.spec, test, rate, &dynamics, &hydraulics, false)?;
    let kind = match &t.spec.kind {
        shaketable_vibration::spec::TestKind::Random(_) => "random",
        shaketable_vibration::spec::TestKind::Sine(_) => "sine",
        shaketable_vibration::spec::TestKind::Replication { .. } => "replication",
    };
    println!(
        "test {}: {kind}, about {:.0} s at {rate} Hz including identification; {} specimen \
         channel(s) on the sensor node, abort ramp {:.2} s: ok",
        t.spec.name,
        t.estimate_s(rate),
        channels,
        t.abort_ramp_s()
    );
    if !drive.is_empty() {
        println!("drive pre-check: {drive}");
    }
    Ok(())
}

#[cfg(test)]
mod rate_tests {
    use super::*;

    const DEP: &str = include_str!("../../../configs/deployment.toml");

    #[test]
    fn default_gains_at_a_low_rate_are_warned_about_and_retuned_ones_are_not() {
        let dep = Deployment::from_toml(DEP).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rate_warning(&dep).ok(), Some(None));
        let slow = DEP.replace("rate_hz = 1000", "rate_hz = 100");
        let dep = Deployment::from_toml(&slow).unwrap_or_else(|e| panic!("{e}"));
        let w = rate_warning(&dep).unwrap_or_default().unwrap_or_default();
        assert!(w.contains("computed_torque") && w.contains("100 Hz"), "{w}");
        let mut cfg = dep.clone();
        cfg.controller.computed_torque.kp *= 0.25;
        assert_eq!(rate_warning(&cfg).ok(), Some(None));
    }
}
