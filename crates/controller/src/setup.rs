//! The one set-up path of `shaketable run`, `shaketable simulate` and
//! `shaketable-drive-sim`: the table, the deployment checked against it, the network plan,
//! the controller configuration and the hydraulics ([`Base`], all three), then the
//! controller, what to play (a profile with its pre-check, or a vibration test) and the
//! telemetry metadata ([`Setup`], the two that run the controller), the runtime's
//! configuration and decode, the simulated plant and nodes, the telemetry files and the
//! final report. Each entry point keeps only what differs: its transport, its clock and its
//! loop.
//!
//! Not real-time safe: everything here runs before the loop starts or after it ends.

use std::path::{Path, PathBuf};

use shaketable_canbus::config::NetworkPlan;
use shaketable_canbus::transport::Transport;
use shaketable_canbus::NodeRole;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::config::{TableConfig, REFERENCE_TABLE_TOML};
use shaketable_kinematics::{Pose, Table, Vector6};
use shaketable_motion::control::{build_controller, Controller, ControllerConfig};
use shaketable_motion::cycle::Reference;
use shaketable_motion::io::MotionController;
use shaketable_motion::profile::Trajectory;
use shaketable_runtime::deployment::{Deployment, DeploymentError, Plan, DEFAULT_DEPLOYMENT};
use shaketable_runtime::engine::{Outcome, Runtime, RuntimeConfig};
use shaketable_runtime::link::Decode;
use shaketable_runtime::source::{PreparedTest, RunningTest, Source, TestOptions, TestOutcome};
use shaketable_runtime::telemetry::{TelemetryTx, TelemetryWriter};
use shaketable_sim::nodes::{FaultAt, SimNodes};
use shaketable_sim::{PlantModel, SensorModel, TablePlant};

use crate::error::Error;

/// Where the simulated table rests before homing: 20 mm below home, m (homing lifts it).
const REST_BELOW_HOME_M: f64 = 0.02;

/// Specimen channels the sensor/I/O node of `plan` carries.
pub(crate) fn specimen_channels(plan: &NetworkPlan) -> u8 {
    plan.buses
        .iter()
        .flat_map(|b| b.nodes.iter())
        .find(|n| n.role == NodeRole::SensorIo)
        .map_or(0, |n| n.specimen_channels)
}

/// SHA-256 of the file at `p`, or of `embedded` when no file is named. A file that cannot be
/// read is recorded as such rather than failing the run: the hash is a record, not a check.
fn file_hash(p: Option<&Path>, embedded: &str) -> String {
    match p {
        Some(p) => std::fs::read(p)
            .map(|b| shaketable_runtime::telemetry::sha256_hex(&b))
            .unwrap_or_else(|e| format!("unreadable: {e}")),
        None => shaketable_runtime::telemetry::sha256_hex(embedded.as_bytes()),
    }
}

/// The table file at `p`, or the embedded reference table: the one validator of the table
/// file every command uses (`check`, `geometry`, `workspace`, `simulate`, `run`), its
/// `[hydraulics]` included (required, every field within its physical range), so that a
/// table `check` passes is one every command can use.
pub fn load_table(p: Option<&Path>) -> Result<TableConfig, Error> {
    let Some(p) = p else {
        return Ok(TableConfig::reference());
    };
    let cfg = TableConfig::from_path(p)?;
    let at_file = |mut e: shaketable_kinematics::config::GeometryError| {
        e.message = format!("{}: {}", p.display(), e.message);
        Error::Table(e)
    };
    // Its own parse of the section (lines and values of type errors), then the same
    // validation every user of the hydraulics runs.
    let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
    shaketable_dynamics::hydraulics::config::HydraulicsFile::from_table_text(&text)
        .map_err(at_file)?;
    Hydraulics::from_config(&cfg).map_err(at_file)?;
    // The platform's flexible modes (the simulated plant's), with their lines.
    shaketable_dynamics::flex::FlexModes::check_table_text(&text, &cfg).map_err(at_file)?;
    Ok(cfg)
}

/// What every entry point loads: the table, the deployment (checked against the table),
/// its network plan, its controller configuration and the table's hydraulics.
pub(crate) struct Base {
    /// The validated table.
    pub(crate) table: Table,
    /// The deployment.
    pub(crate) deployment: Deployment,
    /// Its CAN network, planned at its loop rate (own profile; a standard deployment has an
    /// empty one here and its plan in `standard`).
    pub(crate) plan: NetworkPlan,
    /// A standard deployment's plan, validated against its EDS files.
    pub(crate) standard: Option<Box<shaketable_canbus::standard::plan::StdPlan>>,
    /// Its validated `[controller]`.
    controller: ControllerConfig,
    /// The table's hydraulics.
    hydraulics: Hydraulics,
    /// The platform's flexible modes (the simulated plant's).
    flex: shaketable_dynamics::flex::FlexModes,
    table_file: Option<PathBuf>,
    deployment_file: Option<PathBuf>,
}

impl Base {
    /// Loads the table at `table` (default: the embedded reference table) and the
    /// deployment at `deployment` (default: the embedded default deployment).
    pub(crate) fn load(table: Option<&Path>, deployment: Option<&Path>) -> Result<Base, Error> {
        let table_config = load_table(table)?;
        let t = table_config.table;
        let dep = match deployment {
            Some(p) => Deployment::from_path(p)?,
            None => Deployment::default_deployment()?,
        };
        // The calibration check is the deployment's, so its error names the file.
        dep.check_against_table(&t).map_err(|e| DeploymentError {
            file: deployment.map(Path::to_path_buf),
            ..e
        })?;
        let (plan, standard) = match dep.plan().map_err(|error| Error::Can {
            file: deployment.map(Path::to_path_buf),
            error,
        })? {
            Plan::Own(p) => (p, None),
            Plan::Standard(s) => (
                NetworkPlan {
                    rate_hz: s.rate_hz,
                    mode: dep.can.command_mode,
                    sync_cob_id: s.sync_cob_id,
                    heartbeat_period_ms: s.heartbeat_period_ms,
                    heartbeat_timeout_ms: s.heartbeat_timeout_ms,
                    buses: Vec::new(),
                },
                Some(s),
            ),
        };
        let controller = dep.controller_config()?;
        let hydraulics = Hydraulics::from_config(&table_config).map_err(Error::Hydraulics)?;
        let flex = shaketable_dynamics::flex::FlexModes::from_config(&table_config)
            .map_err(Error::Table)?;
        Ok(Base {
            table: t,
            deployment: dep,
            plan,
            standard,
            controller,
            hydraulics,
            flex,
            table_file: table.map(Path::to_path_buf),
            deployment_file: deployment.map(Path::to_path_buf),
        })
    }

    /// The controller's model payload (`[controller.payload] mass`), kg.
    pub(crate) fn model_payload_kg(&self) -> f64 {
        self.controller.payload.mass
    }

    /// The loop rate, Hz.
    fn rate_hz(&self) -> f64 {
        self.deployment.loop_.rate_hz
    }

    /// The home pose as a vector.
    fn home(&self) -> Vector6 {
        self.table.home().to_vector()
    }

    /// The home pose as the array the decode and the simulated nodes take.
    fn home_array(&self) -> [f64; 6] {
        let h = self.home();
        [h[0], h[1], h[2], h[3], h[4], h[5]]
    }

    /// Specimen channels of the deployment's sensor/I/O node.
    fn specimen_channels(&self) -> u8 {
        specimen_channels(&self.plan)
    }

    /// The runtime's configuration, derived from the deployment and the table.
    pub(crate) fn runtime_config(&self) -> RuntimeConfig {
        RuntimeConfig::new(&self.deployment, &self.table).with_hydraulics(&self.hydraulics)
    }

    /// The calibration and sensor frame the master applies to what it decodes.
    pub(crate) fn decode(&self, cfg: &RuntimeConfig) -> Decode {
        let d = Decode::new(cfg.calibration(), cfg.sensor_frame(), &self.home_array());
        // The array was validated with the deployment (`Deployment::validate`); its raw
        // channels arrive on the sensor node's TPDO3 (`array_channels`, checked equal to
        // the `[[accelerometer]]` count) and the runtime reconstructs the control point.
        match self.deployment.accelerometer_array() {
            Ok(Some(a)) => d.with_array(a, self.table.gravity, self.deployment.loop_.rate_hz),
            _ => d,
        }
    }

    /// The simulated table of `model`: the table with the deployment's payload on its
    /// hydraulics, at rest below home as a real table starts.
    pub(crate) fn plant(&self, model: PlantModel) -> Result<TablePlant, Error> {
        self.plant_of(model, None)
    }

    /// [`Base::plant`] with the simulated table's inertia, hydraulics, friction, flexible
    /// modes and payload taken from `apart` (`simulate --plant-table`, `--plant-payload`)
    /// instead of the controller's table and `[controller.payload]`; `None`: the same plant
    /// as [`Base::plant`]. The geometry is the controller's table's ([`PlantApart::load`]
    /// refused any other).
    pub(crate) fn plant_of(
        &self,
        model: PlantModel,
        apart: Option<&PlantApart>,
    ) -> Result<TablePlant, Error> {
        let (table, payload, hydraulics, flex) = match apart {
            Some(a) => (&a.table, a.payload.payload(), a.hydraulics, a.flex),
            None => (
                &self.table,
                self.controller.payload.payload(),
                self.hydraulics,
                self.flex,
            ),
        };
        let truth = Dynamics::with_payload(table, payload)?;
        let rest = Pose::from_vector(
            &(self.home() + Vector6::new(0.0, 0.0, -REST_BELOW_HOME_M, 0.0, 0.0, 0.0)),
        );
        let sensors = SensorModel::default();
        let mut plant = model.build(truth, hydraulics, &rest, sensors)?;
        // The deployment's accelerometer array on the table's flexible platform.
        plant.set_control_sensor(
            self.deployment.accelerometer_array()?,
            flex,
            &shaketable_sim::ArrayNoise {
                density: shaketable_sim::CHANNEL_NOISE_DENSITY,
                misalignment_rad: shaketable_sim::MISALIGNMENT_RAD,
                seed: sensors.seed,
            },
            self.deployment.loop_.rate_hz,
            self.table.gravity,
        );
        Ok(plant)
    }

    /// The deployment's drives and sensor/I/O node, simulated over `plant` on `transports`
    /// (one per bus), with the deployment's calibration and `faults`.
    pub(crate) fn sim_nodes<T: Transport>(
        &self,
        cfg: &RuntimeConfig,
        transports: Vec<T>,
        plant: TablePlant,
        faults: &[FaultAt],
    ) -> SimNodes<TablePlant, T> {
        SimNodes::new(
            &self.plan,
            transports,
            plant,
            cfg.calibration(),
            cfg.sensor_frame(),
            self.home_array(),
        )
        .with_faults(faults)
    }

    /// The final report's common part: the headline (what ran, with which law and mode, at
    /// what rate, `place`: the buses or the plant), the runtime's report and a live test's
    /// outcome. `times` are the simulated and the wall-clock seconds.
    pub(crate) fn report<C: MotionController, R: Reference>(
        &self,
        head: &Headline<'_>,
        rt: &Runtime<C, R>,
        outcome: Outcome,
        times: (f64, f64),
        test: Option<&TestOutcome>,
    ) -> String {
        let mut text = format!(
            "shaketable {}: {} ({:.1} s), {} control, {} mode, {} Hz, {}\n",
            head.mode,
            head.name,
            rt.profile_duration(),
            self.controller.law.name(),
            self.deployment.can.command_mode.name(),
            self.rate_hz(),
            head.place
        );
        text.push_str(&shaketable_runtime::report::final_report(
            rt, outcome, times.0, times.1,
        ));
        if let Some(t) = test {
            text.push_str(&t.text());
        }
        text
    }
}

/// How far the plant table's joint geometry may lie from the controller's table's
/// (`simulate --plant-table`), in each field's own unit (m, rad, or a unit axis's
/// component): identical up to the last digits of a decimal rewrite of the same number,
/// far below any transducer's resolution (a length transducer resolves 1 µm). The
/// controller's inverse and forward kinematics, the transducers' calibration checked
/// against the table's strokes and the home pose the sensor decode uses all assume the
/// controller's geometry; a plant built on other joint positions is a kinematic
/// calibration error, a different study from the model/plant mismatch of payload,
/// inertia, hydraulics and friction the plant switches are for.
pub const PLANT_GEOMETRY_TOLERANCE: f64 = 1e-9;

/// The simulated table apart from the controller's model: `simulate --plant-table` (its
/// masses and inertias, hydraulics with valve gains and friction, flexible modes; its joint
/// geometry must be the controller's table's) and `--plant-payload` (a TOML file whose
/// `[controller.payload]` is the plant's payload, read by the deployment's own
/// `[controller]` validator). The controller keeps `--table` and the deployment's
/// `[controller.payload]`.
pub(crate) struct PlantApart {
    /// The plant's table (the controller's own when no `--plant-table`).
    table: Table,
    /// Its hydraulics.
    hydraulics: Hydraulics,
    /// Its flexible modes.
    flex: shaketable_dynamics::flex::FlexModes,
    /// The plant's payload (the deployment's when no `--plant-payload`).
    payload: shaketable_motion::control::PayloadConfig,
    /// `--plant-table`, for the record.
    table_file: Option<PathBuf>,
    /// `--plant-payload`, for the record.
    payload_file: Option<PathBuf>,
}

impl PlantApart {
    /// Loads `--plant-table` (the one table validator, [`load_table`], then its joint
    /// geometry against `base`'s table within [`PLANT_GEOMETRY_TOLERANCE`]) and
    /// `--plant-payload`; `None` when neither is given (the plant is the model's).
    pub(crate) fn load(
        base: &Base,
        table: Option<&Path>,
        payload_file: Option<&Path>,
    ) -> Result<Option<PlantApart>, Error> {
        if table.is_none() && payload_file.is_none() {
            return Ok(None);
        }
        let (t, hydraulics, flex) = match table {
            Some(p) => {
                let cfg = load_table(Some(p))?;
                let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
                check_plant_geometry(
                    &base.table,
                    base.table_file.as_deref(),
                    &cfg.table,
                    p,
                    &text,
                )?;
                let hydraulics = Hydraulics::from_config(&cfg).map_err(Error::Hydraulics)?;
                let flex = shaketable_dynamics::flex::FlexModes::from_config(&cfg)
                    .map_err(Error::Table)?;
                (cfg.table, hydraulics, flex)
            }
            None => (base.table, base.hydraulics, base.flex),
        };
        let payload = match payload_file {
            Some(p) => plant_payload(p)?,
            None => base.controller.payload,
        };
        Ok(Some(PlantApart {
            table: t,
            hydraulics,
            flex,
            payload,
            table_file: table.map(Path::to_path_buf),
            payload_file: payload_file.map(Path::to_path_buf),
        }))
    }
}

impl PlantApart {
    /// The report's line on the plant: what was set apart from the controller's model.
    pub(crate) fn describe(&self, model_payload_kg: f64) -> String {
        let table = match &self.table_file {
            Some(p) => format!(
                "table {} (sha256 {})",
                p.display(),
                file_hash(Some(p), REFERENCE_TABLE_TOML)
            ),
            None => "the controller's table".to_string(),
        };
        let payload = match &self.payload_file {
            Some(p) => format!(
                "payload {} ({} kg, sha256 {})",
                p.display(),
                self.payload.mass,
                file_hash(Some(p), "")
            ),
            None => format!("the deployment's payload ({} kg)", self.payload.mass),
        };
        format!(
            "plant apart from the controller's model: {table}, {payload}; the controller's \
             model: --table and [controller.payload] ({model_payload_kg} kg)\n"
        )
    }

    /// The telemetry metadata's and the run record's entries for the plant's files.
    pub(crate) fn record(
        &self,
        meta: &mut serde_json::Value,
        head: &mut crate::report::run::RecordHead,
    ) {
        use crate::report::run::FileHash;
        for (role, key, file) in [
            ("plant table", "plant_table_sha256", &self.table_file),
            ("plant payload", "plant_payload_sha256", &self.payload_file),
        ] {
            let Some(p) = file else { continue };
            let sha = file_hash(Some(p), "");
            if let Some(m) = meta.as_object_mut() {
                m.insert(key.into(), sha.clone().into());
            }
            head.files.push(FileHash {
                role: role.into(),
                path: p.display().to_string(),
                sha256: sha,
            });
        }
        if let Some(m) = meta.as_object_mut() {
            m.insert("plant_payload_mass_kg".into(), self.payload.mass.into());
        }
    }
}

/// The payload of a `--plant-payload` file: its `[controller.payload]`, validated by the
/// deployment's `[controller]` validator ([`shaketable_runtime::deployment::controller_section`]:
/// mass, centre of mass and size within their ranges, naming file and field). A file
/// without `[controller.payload]` is refused rather than read as no payload.
fn plant_payload(p: &Path) -> Result<shaketable_motion::control::PayloadConfig, Error> {
    let c = shaketable_runtime::deployment::controller_section(p)?;
    let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
    let has = toml::from_str::<toml::Table>(&text)
        .ok()
        .and_then(|d| d.get("controller")?.get("payload").cloned())
        .is_some();
    if !has {
        return Err(Error::PlantPayload {
            file: p.to_path_buf(),
        });
    }
    Ok(c.payload)
}

/// Every joint-geometry field of `t` the controller's kinematics use, by its dotted name in
/// the table file: gravity, the home pose, each straight's joints, axis and stroke, each
/// bell crank's pivot, axis, pins, base, platform joint, rod, branch, crank-angle range and
/// stroke.
fn geometry_fields(t: &Table) -> Vec<(String, f64)> {
    let mut v: Vec<(String, f64)> = Vec::new();
    let three = |v: &mut Vec<(String, f64)>, name: String, x: &[f64]| {
        for (k, c) in x.iter().enumerate() {
            v.push((format!("{name}[{k}]"), *c));
        }
    };
    three(&mut v, "gravity".into(), t.gravity.as_slice());
    three(
        &mut v,
        "platform.home".into(),
        t.home().to_vector().as_slice(),
    );
    for (i, s) in t.straight.iter().enumerate() {
        let f = |k: &str| format!("straight[{i}].{k}");
        three(&mut v, f("base_joint"), s.base_joint.as_slice());
        three(&mut v, f("u_axis"), s.u_axis.as_slice());
        three(&mut v, f("platform_joint"), s.platform_joint.as_slice());
        v.push((f("length_min"), s.length_min));
        v.push((f("length_max"), s.length_max));
    }
    for (i, b) in t.bell_crank.iter().enumerate() {
        let f = |k: &str| format!("bell_crank[{i}].{k}");
        three(&mut v, f("crank_pivot"), b.crank_pivot.as_slice());
        three(&mut v, f("crank_axis"), b.crank_axis.as_slice());
        three(&mut v, f("cylinder_pin"), b.cylinder_pin.as_slice());
        three(&mut v, f("rod_pin"), b.rod_pin.as_slice());
        three(&mut v, f("cylinder_base"), b.cylinder_base.as_slice());
        three(&mut v, f("platform_joint"), b.platform_joint.as_slice());
        v.push((f("rod_length"), b.rod_length));
        v.push((f("branch"), b.branch.sign()));
        v.push((f("theta_min"), b.theta_min));
        v.push((f("theta_max"), b.theta_max));
        v.push((f("length_min"), b.length_min));
        v.push((f("length_max"), b.length_max));
    }
    v
}

/// The 1-based line of `field` (`bell_crank[2].rod_length[0]`, `gravity[1]`) in the table
/// text: the `key =` line after the field's `[[section]]` (its index-th) or `[section]`.
fn table_field_line(text: &str, field: &str) -> Option<usize> {
    let (section, index, rest) = if let Some((head, rest)) = field.split_once("].") {
        let (sec, idx) = head.split_once('[')?;
        (Some(sec), idx.parse::<usize>().ok()?, rest)
    } else if let Some((sec, rest)) = field.split_once('.') {
        (Some(sec), 0, rest)
    } else {
        (None, 0, field)
    };
    let key = rest.split('[').next()?;
    let mut seen = None::<usize>;
    let mut inside = section.is_none();
    for (n, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.starts_with('[') {
            let name = l.trim_matches(|c| c == '[' || c == ']').trim();
            inside = match &section {
                Some(s) if name == *s => {
                    let k = seen.map_or(0, |k| k + 1);
                    seen = Some(k);
                    !l.starts_with("[[") || k == index
                }
                _ => false,
            };
            continue;
        }
        if inside {
            if let Some((k, _)) = l.split_once('=') {
                if k.trim() == key {
                    return Some(n + 1);
                }
            }
        }
    }
    None
}

/// Refuses a plant table whose joint geometry differs from the controller's table's by more
/// than [`PLANT_GEOMETRY_TOLERANCE`]: the error names the plant file, the line, the field,
/// both values and what may differ.
fn check_plant_geometry(
    model: &Table,
    model_file: Option<&Path>,
    plant: &Table,
    plant_file: &Path,
    plant_text: &str,
) -> Result<(), Error> {
    for ((field, m), (_, p)) in geometry_fields(model).iter().zip(geometry_fields(plant)) {
        if (m - p).abs() <= PLANT_GEOMETRY_TOLERANCE {
            continue;
        }
        let line =
            table_field_line(plant_text, field).map_or_else(String::new, |l| format!("line {l}: "));
        let model_name = model_file.map_or_else(
            || "the embedded reference table".to_string(),
            |f| f.display().to_string(),
        );
        return Err(Error::Table(shaketable_kinematics::config::GeometryError {
            field: String::new(),
            message: format!(
                "{}: {line}{field} = {p}: the plant table's joint geometry must be the \
                 controller's table's ({model_name}: {m}) within {PLANT_GEOMETRY_TOLERANCE} \
                 (m, rad); only masses, inertias, hydraulics, friction, limits and flexible \
                 modes may differ",
                plant_file.display()
            ),
        }));
    }
    Ok(())
}

/// What the final report's headline names besides the deployment.
pub(crate) struct Headline<'a> {
    /// The subcommand: `run` or `simulate`.
    pub(crate) mode: &'static str,
    /// What ran: `profile "…"` or `test …`.
    pub(crate) name: &'a str,
    /// Where it ran: `buses can0, can1` or `full plant`.
    pub(crate) place: String,
}

/// What to play in the running state, as the command line names it.
#[derive(Debug, Clone)]
pub(crate) enum Play {
    /// A profile file; `None`: the embedded 6-DOF sine.
    Profile(Option<PathBuf>),
    /// A vibration test run live.
    Test(TestOptions),
}

/// What [`Setup::load`] reads.
#[derive(Debug, Clone)]
pub(crate) struct Inputs {
    /// Table TOML (default: the embedded reference table).
    pub(crate) table: Option<PathBuf>,
    /// Deployment TOML (default: the embedded default deployment).
    pub(crate) deployment: Option<PathBuf>,
    /// The profile or the test. A profile, a replication's record and each of its
    /// iterations' drives, and a random or sine test's drive at its top level (nominal, and
    /// again from the identified FRF before the level schedule starts) are pre-checked
    /// against the table, the payload and the hydraulics before they move it, by `run` and
    /// `simulate` alike ([`precheck_test`]); what the equalisation makes of a random or
    /// sine drive as it runs, the limiter and the watchdogs hold.
    pub(crate) play: Play,
}

/// Wall-clock time a pre-check runs before it prints its progress, and between two lines.
const PROGRESS_PERIOD: std::time::Duration = std::time::Duration::from_millis(500);

/// The pre-check of `traj` at its 1 ms step ([`shaketable_motion::precheck`]) as every
/// command runs it (`check --profile`, `simulate`, `run`): on long work a progress line on
/// stderr at most twice a second (`pre-check: 120.0 of 3600.0 s of profile checked (3 %)`).
pub(crate) fn precheck_profile(
    traj: &Trajectory,
    dynamics: &Dynamics,
    hydraulics: &Hydraulics,
    file: &str,
) -> Result<shaketable_motion::precheck::Peaks, shaketable_motion::precheck::Rejection> {
    let start = std::time::Instant::now();
    let mut last = start;
    let mut printed = false;
    let r = shaketable_motion::precheck::precheck_with_progress(
        traj,
        dynamics,
        hydraulics,
        file,
        PRECHECK_STEP_S,
        &mut |t, total| {
            let now = std::time::Instant::now();
            if now.duration_since(last) >= PROGRESS_PERIOD {
                last = now;
                printed = true;
                eprintln!(
                    "pre-check: {t:.1} of {total:.1} s of profile checked ({:.0} %)",
                    100.0 * t / total.max(f64::MIN_POSITIVE)
                );
            }
        },
    );
    if printed {
        eprintln!("pre-check: done in {:.1} s", start.elapsed().as_secs_f64());
    }
    r
}

/// The pre-check's sampling step, s.
const PRECHECK_STEP_S: f64 = 1e-3;

/// A vibration test's drive pre-checked before anything moves, as a profile is
/// (`check --test`, `simulate --test`, `run --test` alike); returns what was checked with
/// its margin. A replication: the motion its record asks of the table
/// ([`shaketable_vibration::twr::requested_motion`], band-limited and padded as each pass
/// plays it) through the drive integrator, by the profile pre-check with the payload; a
/// breach refuses the test naming `replication.file`, every breach and the largest scale of
/// the record that passes. With `live`, each iteration's drive is pre-checked again before
/// it plays (`TwrConfig::limits`). A random or sine test: its drive at the top of its level
/// schedule on a table that tracks its reference
/// ([`shaketable_vibration::drive_limits::LevelCheck`]); a breach refuses it at the level
/// step (`file:line: levels.steps[i] = [dB, s]`) with every breach, its margin and the
/// largest permissible level. With `live`, the drive the identified FRF predicts is checked
/// the same way after identification, before the level schedule starts
/// (`TestSpec::drive_check`).
pub(crate) fn precheck_test(
    spec: &mut shaketable_vibration::spec::TestSpec,
    test: &Path,
    rate: f64,
    dynamics: &Dynamics,
    hydraulics: &Hydraulics,
    live: bool,
) -> Result<String, Error> {
    use shaketable_vibration::drive_limits::{DriveLimits, LevelCheck, LevelSite};
    use shaketable_vibration::spec::TestKind;
    let limits = DriveLimits {
        dynamics: *dynamics,
        hydraulics: *hydraulics,
        file: test.display().to_string(),
    };
    let schedule = match &mut spec.kind {
        TestKind::Replication {
            config,
            reference,
            file,
        } => {
            let record = file.file_name().map_or_else(
                || file.display().to_string(),
                |f| f.to_string_lossy().into_owned(),
            );
            let motion = shaketable_vibration::twr::requested_motion(reference, config, rate)?;
            let what =
                format!("replication.file = \"{record}\": the motion the record asks of the table");
            let peaks = limits.check(&motion, rate, &what)?;
            let margin = peaks.margin(dynamics);
            if live {
                config.limits = Some(Box::new(limits));
            }
            return Ok(format!(
                "{what}: margin {:.2} % to the nearest actuator rate, force or valve-flow limit",
                100.0 * margin
            ));
        }
        TestKind::Random(c) => c.schedule.clone(),
        TestKind::Sine(c) => c.schedule.clone(),
    };
    // The line of `steps =`: the file was read a moment ago; unreadable now, the message
    // goes without its line.
    let line = std::fs::read_to_string(test)
        .ok()
        .and_then(|t| shaketable_vibration::spec::field_line(&t, "levels", "steps"));
    let site = LevelSite::top(&test.display().to_string(), line, &schedule)
        .ok_or(shaketable_vibration::VibError::NoLevelStep)?;
    let check = LevelCheck { limits, site };
    let pass = match &spec.kind {
        TestKind::Random(c) => check.random(c, None, rate)?,
        TestKind::Sine(c) => check.sine(c, None, rate, 0)?,
        TestKind::Replication { .. } => return Ok(String::new()),
    };
    if live {
        spec.drive_check = Some(Box::new(check));
    }
    Ok(pass.to_string())
}

/// What plays, loaded.
pub(crate) enum What {
    /// A profile's trajectory.
    Profile(Trajectory),
    /// A vibration test, before its controller thread starts (boxed: it is much larger than
    /// a profile).
    Test(Box<PreparedTest>),
}

/// Everything `run` and `simulate` set up before they choose a transport, a clock and a
/// loop.
pub(crate) struct Setup {
    /// Table, deployment, plan, controller configuration, hydraulics.
    pub(crate) base: Base,
    /// The deployment's motion controller.
    pub(crate) controller: Controller,
    /// What plays.
    pub(crate) what: What,
    /// What plays, as the reports name it: `profile "…"` or `test …`.
    pub(crate) name: String,
    /// The file that plays (`None`: the embedded profile), for its hash.
    played_file: Option<PathBuf>,
    /// The pre-check's result, one sentence (a refused pre-check never gets this far).
    pub(crate) precheck: String,
}

impl Setup {
    /// Loads `i`: [`Base::load`], the controller, then the profile (pre-checked) or the
    /// test (its limit channels against the sensor node's).
    pub(crate) fn load(i: &Inputs) -> Result<Setup, Error> {
        let base = Base::load(i.table.as_deref(), i.deployment.as_deref())?;
        let controller = build_controller(
            &base.controller,
            &base.table,
            &base.hydraulics,
            base.deployment.can.command_mode,
        )?;
        let (what, name, played_file, precheck) = match &i.play {
            Play::Profile(p) => {
                let traj = match p {
                    Some(p) => shaketable_motion::profile::load(p, base.home())?,
                    None => shaketable_motion::profile::default_profile(base.home())?,
                };
                let dynamics =
                    Dynamics::with_payload(&base.table, base.controller.payload.payload())?;
                let file = p.as_deref().map_or_else(
                    || "(embedded profile)".to_string(),
                    |p| p.display().to_string(),
                );
                let peaks = precheck_profile(&traj, &dynamics, &base.hydraulics, &file)?;
                let precheck = format!(
                    "passed: {} samples of {file} checked ({:.2} s), margin {:.2} % to the \
                     nearest actuator velocity, acceleration, force or valve-flow limit",
                    peaks.samples,
                    traj.duration(),
                    100.0 * peaks.margin(&dynamics)
                );
                let name = format!("profile \"{}\"", traj.name());
                (What::Profile(traj), name, p.clone(), precheck)
            }
            Play::Test(t) => {
                if base.standard.is_some() {
                    return Err(Error::TestNeedsPlatformSensor);
                }
                let mut prepared = PreparedTest::load(t, base.rate_hz(), base.specimen_channels())?;
                let dynamics =
                    Dynamics::with_payload(&base.table, base.controller.payload.payload())?;
                let drive = precheck_test(
                    &mut prepared.spec,
                    &t.spec,
                    base.rate_hz(),
                    &dynamics,
                    &base.hydraulics,
                    true,
                )?;
                let precheck = if drive.is_empty() {
                    "passed".to_string()
                } else {
                    format!("passed: {drive}")
                };
                let name = format!("test {}", prepared.spec.name);
                (
                    What::Test(Box::new(prepared)),
                    name,
                    Some(t.spec.clone()),
                    precheck,
                )
            }
        };
        Ok(Setup {
            base,
            controller,
            what,
            name,
            played_file,
            precheck,
        })
    }

    /// The run report's head: the files with the hashes [`Setup::metadata`] gives the
    /// telemetry, and the pre-check's result.
    pub(crate) fn record_head(&self, command: &'static str) -> crate::report::run::RecordHead {
        use crate::report::run::FileHash;
        let path = |p: Option<&Path>, embedded: &str| {
            p.map_or_else(|| embedded.to_string(), |p| p.display().to_string())
        };
        let played_role = if self.name.starts_with("test ") {
            "test"
        } else {
            "profile"
        };
        let files = vec![
            FileHash {
                role: "table".into(),
                path: path(
                    self.base.table_file.as_deref(),
                    "(embedded reference table)",
                ),
                sha256: file_hash(self.base.table_file.as_deref(), REFERENCE_TABLE_TOML),
            },
            FileHash {
                role: "deployment".into(),
                path: path(
                    self.base.deployment_file.as_deref(),
                    "(embedded default deployment)",
                ),
                sha256: file_hash(self.base.deployment_file.as_deref(), DEFAULT_DEPLOYMENT),
            },
            FileHash {
                role: played_role.into(),
                path: path(
                    self.played_file.as_deref(),
                    "(embedded profile configs/profiles/sine6.toml)",
                ),
                sha256: file_hash(
                    self.played_file.as_deref(),
                    shaketable_motion::profile::SINE6,
                ),
            },
        ];
        crate::report::run::RecordHead {
            command,
            what: self.name.clone(),
            files,
            precheck: self.precheck.clone(),
        }
    }

    /// The telemetry metadata: software, `mode`, rate, the `buses` opened (hardware only),
    /// the hashes of the table, the deployment and what plays, the state and cause names.
    pub(crate) fn metadata(&self, mode: &str, buses: Option<Vec<String>>) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        m.insert(
            "software".into(),
            format!("shaketable {}", env!("CARGO_PKG_VERSION")).into(),
        );
        m.insert("mode".into(), mode.into());
        m.insert("rate_hz".into(), self.base.rate_hz().into());
        if let Some(b) = buses {
            m.insert("buses".into(), b.into());
        }
        m.insert(
            "table_sha256".into(),
            file_hash(self.base.table_file.as_deref(), REFERENCE_TABLE_TOML).into(),
        );
        m.insert(
            "deployment_sha256".into(),
            file_hash(self.base.deployment_file.as_deref(), DEFAULT_DEPLOYMENT).into(),
        );
        m.insert(
            "profile_sha256".into(),
            file_hash(
                self.played_file.as_deref(),
                shaketable_motion::profile::SINE6,
            )
            .into(),
        );
        m.insert("profile".into(), self.name.clone().into());
        m.insert(
            "states".into(),
            shaketable_runtime::lifecycle::STATES
                .iter()
                .map(|s| s.name())
                .collect::<Vec<_>>()
                .into(),
        );
        m.insert(
            "causes".into(),
            shaketable_motion::safety::Cause::NAMES
                .iter()
                .map(|(c, n)| serde_json::json!({"code": c, "name": n}))
                .collect::<Vec<_>>()
                .into(),
        );
        serde_json::Value::Object(m)
    }
}

impl What {
    /// The runtime's source: the profile, or the test with its controller thread started.
    /// `board`: the console's board for a test's live figures (`None`: no console, nothing
    /// published).
    pub(crate) fn start(
        self,
        base: &Base,
        board: Option<std::sync::Arc<shaketable_runtime::tap::VibBoard>>,
    ) -> Result<(Source, Option<RunningTest>), Error> {
        match self {
            What::Profile(traj) => Ok((Source::Profile(traj), None)),
            What::Test(t) => {
                let (src, run) = t.with_board(board).start(
                    base.rate_hz(),
                    base.specimen_channels(),
                    base.home(),
                )?;
                Ok((Source::Test(Box::new(src)), Some(run)))
            }
        }
    }
}

/// The telemetry files of a run, open.
pub(crate) struct Telemetry {
    dir: PathBuf,
    writer: TelemetryWriter,
}

impl Telemetry {
    /// Opens `<dir>/<stem>.npy` and its `.json` with `meta` for `capacity` queued records;
    /// returns the loop's end and the files.
    pub(crate) fn open(
        dir: &Path,
        stem: &str,
        capacity: usize,
        meta: serde_json::Value,
    ) -> Result<(TelemetryTx, Telemetry), Error> {
        // A second instance on the same files is refused here, naming the holder's pid.
        let (tx, writer) = shaketable_runtime::telemetry::open(dir, stem, capacity, meta)?;
        Ok((
            tx,
            Telemetry {
                dir: dir.to_path_buf(),
                writer,
            },
        ))
    }

    /// Finishes the files with the run's outcome and its report (`report`, kept in the
    /// sidecar too); returns the report's telemetry lines and whether the record is whole.
    /// Never fails: a file that cannot be finished (a full disk) is said in the lines, and
    /// the report is printed whatever happened to the files.
    pub(crate) fn finish(self, outcome: &Outcome, report: &str) -> (String, bool) {
        let npy = self.writer.npy().to_path_buf();
        let s = self.writer.finish(serde_json::json!({
            "final_state": outcome.state.name(),
            "cause": outcome.cause.map(|c| c.name()),
            "cause_text": outcome.cause.map(|c| c.to_string()),
            "report": report,
        }));
        let mut text = format!(
            "telemetry: {} records, {} dropped ({})\n",
            s.written,
            s.dropped,
            self.dir.display()
        );
        if let Some(f) = &s.failure {
            text.push_str(&format!(
                "telemetry: {}: {f}; {} records lost; the file reads up to record {}\n",
                npy.display(),
                s.lost,
                f.at_record
            ));
        }
        if let Some(e) = &s.sidecar_error {
            text.push_str(&format!(
                "telemetry: the sidecar next to {} could not be finished: {e}\n",
                npy.display()
            ));
        }
        (text, s.recorded())
    }

    /// [`Telemetry::finish`] of the run's recording if it has one, its lines appended to
    /// the report `text`; whether the record is whole (no recording: nothing lost).
    pub(crate) fn finish_into(t: Option<Self>, outcome: &Outcome, text: &mut String) -> bool {
        match t {
            Some(w) => {
                let (lines, ok) = w.finish(outcome, text);
                text.push_str(&lines);
                ok
            }
            None => true,
        }
    }
}

/// Opens one SocketCAN socket per bus of `plan`, each accepting `accept(bus)`; a bus that
/// cannot be opened is an error naming the bus and its interface. `run` and the drive
/// simulator open their buses alike; only what each accepts differs.
#[cfg(target_os = "linux")]
pub(crate) fn open_buses(
    plan: &NetworkPlan,
    clock: shaketable_canbus::clock::MonotonicClock,
    accept: impl Fn(&shaketable_canbus::config::BusPlan) -> Vec<u16>,
) -> Result<Vec<shaketable_canbus::transport::socketcan::SocketCanTransport>, Error> {
    use shaketable_canbus::transport::socketcan::SocketCanTransport;
    /// Socket receive buffer asked for on every bus (a reader that falls behind loses
    /// nothing).
    const RX_BUFFER: usize = 1 << 20;
    let mut v = Vec::new();
    for b in &plan.buses {
        let t =
            SocketCanTransport::open(&b.config.interface, b.is_fd(), &accept(b), b.index, clock)
                .map_err(|source| Error::OpenBus {
                    bus: b.config.name.clone(),
                    interface: b.config.interface.clone(),
                    fd: b.is_fd(),
                    source,
                })?;
        if let Err(e) = t.set_rx_buffer(RX_BUFFER) {
            tracing::warn!(bus = %b.config.name, "receive buffer not enlarged: {e}");
        }
        v.push(t);
    }
    Ok(v)
}

/// Opens the SocketCAN interface of every bus of a standard plan (classic CAN), each
/// filtered to what its nodes send.
#[cfg(target_os = "linux")]
pub(crate) fn open_std_buses(
    plan: &shaketable_canbus::standard::plan::StdPlan,
    clock: shaketable_canbus::clock::MonotonicClock,
) -> Result<Vec<shaketable_canbus::transport::socketcan::SocketCanTransport>, Error> {
    use shaketable_canbus::transport::socketcan::SocketCanTransport;
    const RX_BUFFER: usize = 1 << 20;
    let mut v = Vec::new();
    for (i, b) in plan.buses.iter().enumerate() {
        let t = SocketCanTransport::open(&b.interface, false, &plan.accepted_cob_ids(i), i, clock)
            .map_err(|source| Error::OpenBus {
                bus: b.name.clone(),
                interface: b.interface.clone(),
                fd: false,
                source,
            })?;
        if let Err(e) = t.set_rx_buffer(RX_BUFFER) {
            tracing::warn!(bus = %b.name, "receive buffer not enlarged: {e}");
        }
        v.push(t);
    }
    Ok(v)
}

/// Gives the calling thread (the loop's) the deployment's `[loop]` real-time settings —
/// SCHED_FIFO priority, CPU affinity, mlockall — printing what each achieved; with
/// `require_realtime = true` a setting that could not be applied is an error. `run` and
/// `simulate --realtime` both call it. Not real-time safe (once, before the loop).
pub(crate) fn apply_realtime(l: &shaketable_runtime::deployment::LoopConfig) -> Result<(), Error> {
    let rtr = shaketable_runtime::rt::setup(l.fifo_priority, &l.cpu_affinity, l.mlockall);
    for line in &rtr.lines {
        println!("{line}");
    }
    if rtr.degraded && l.require_realtime {
        return Err(Error::Realtime);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_defaults_set_up_a_profile_and_name_it() {
        let s = Setup::load(&Inputs {
            table: None,
            deployment: None,
            play: Play::Profile(None),
        })
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(s.name.starts_with("profile \""), "{}", s.name);
        let meta = s.metadata("simulate", None);
        assert_eq!(meta["mode"], "simulate");
        assert!(meta.get("buses").is_none());
        assert_eq!(
            meta["profile_sha256"],
            file_hash(None, shaketable_motion::profile::SINE6)
        );
    }

    /// The plant table's joint geometry within 1e-9 of the controller's passes, 2e-9 off is
    /// refused naming the line of the field in the plant file; masses may differ.
    #[test]
    fn a_plant_table_must_keep_the_controllers_joint_geometry() {
        let model = Table::reference();
        let text = REFERENCE_TABLE_TOML;
        let mut plant = model;
        plant.platform.mass *= 1.3;
        plant.straight[2].rod.mass *= 2.0;
        plant.bell_crank[1].platform_joint[2] += 0.9e-9;
        let f = Path::new("plant.toml");
        assert!(check_plant_geometry(&model, None, &plant, f, text).is_ok());
        plant.bell_crank[1].platform_joint[2] += 1.2e-9;
        let e = check_plant_geometry(&model, None, &plant, f, text)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        // T2's platform_joint: the second `[[bell_crank]]`'s `platform_joint =` line.
        let t2 = text.find("name = \"T2\"").unwrap_or(0);
        let line = text[..t2].matches('\n').count()
            + 1
            + text[t2..]
                .lines()
                .position(|l| l.starts_with("platform_joint ="))
                .unwrap_or(0);
        assert!(
            e.starts_with(&format!(
                "plant.toml: line {line}: bell_crank[1].platform_joint[2] = "
            )) && e.contains("(the embedded reference table: "),
            "{e}"
        );
        // Top-level and plain sections too.
        assert_eq!(
            table_field_line(text, "gravity[2]"),
            text.lines()
                .position(|l| l.starts_with("gravity ="))
                .map(|l| l + 1)
        );
        let home = text
            .lines()
            .position(|l| l.starts_with("home ="))
            .map(|l| l + 1);
        assert_eq!(table_field_line(text, "platform.home[2]"), home);
        let mut flipped = model;
        flipped.straight[0].length_max += 1e-6;
        let e = check_plant_geometry(&model, None, &flipped, f, text)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("straight[0].length_max = 2.505001"), "{e}");
    }

    #[test]
    fn a_missing_deployment_is_an_error_naming_the_file() {
        let e = Base::load(None, Some(Path::new("/nonexistent/deployment.toml")))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.starts_with("/nonexistent/deployment.toml: cannot be read: "),
            "{e}"
        );
    }

    #[test]
    fn simulate_and_run_pre_check_a_profile_that_leaves_the_workspace() {
        // Half its swing is outside: z ± 0.8 m. Before, `simulate` ran it for 7.2 s until
        // the runtime's limits stopped it 5.1 mm short of S1–S3's end stops.
        let dir = std::env::temp_dir().join(format!("sizes-setup-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let p = dir.join("out.toml");
        std::fs::write(
            &p,
            "duration = 10.0\n[[channel]]\ndof = \"z\"\ntype = \"sine\"\nfrequency = 0.1\ndisplacement = 0.8\n",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let e = Setup::load(&Inputs {
            table: None,
            deployment: None,
            play: Play::Profile(Some(p.clone())),
        })
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            e.contains("out.toml: at t = ") && e.contains("leaves the workspace"),
            "{e}"
        );
    }
}
