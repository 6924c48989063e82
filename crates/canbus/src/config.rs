//! The `[can]` part of the deployment TOML: buses, nodes, COB-ID overrides, command mode;
//! validation that names the field and value, and the per-bus load table.
//!
//! Not real-time: parsing and validation allocate. The controller embeds [`CanConfig`] in its
//! deployment struct (`can: CanConfig`, `deny_unknown_fields` throughout) and calls
//! [`CanConfig::validate`] with the loop rate; [`check_deployment`] does both from TOML text.

use core::fmt;
use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::budget::WireFrame;
use crate::cob::{NodeCobIds, NMT, SYNC_DEFAULT};
use crate::node::{Actuator, NodeId, NodeRole};
use crate::profile::{len, CommandMode, MAX_ARRAY_LINK_CHANNELS, MAX_SPECIMEN_CHANNELS};

/// Classic CAN or CAN FD.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BusKind {
    /// Classic CAN, ≤ 8 bytes, one bit rate.
    Classic,
    /// CAN FD with bit-rate switch.
    Fd,
}

/// One CAN bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// Logical name, referenced by nodes ("can0").
    pub name: String,
    /// SocketCAN interface ("can0", "vcan0").
    pub interface: String,
    /// Classic or FD.
    pub kind: BusKind,
    /// Nominal (arbitration) bit rate, bit/s.
    pub bitrate: u32,
    /// Data-phase bit rate for CAN FD, bit/s; must be absent on classic buses.
    #[serde(default)]
    pub data_bitrate: Option<u32>,
    /// Highest accepted worst-case load, percent (default 80).
    #[serde(default = "default_load_limit")]
    pub load_limit_percent: f64,
}

fn default_load_limit() -> f64 {
    80.0
}

/// What kind of device a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// A valve drive; the node's name must be an actuator name, S1 … T3.
    #[default]
    Drive,
    /// The platform sensor and I/O node.
    SensorIo,
}

/// COB-ID overrides; absent entries use the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CobIdOverrides {
    /// EMCY.
    pub emcy: Option<u16>,
    /// TPDO1.
    pub tpdo1: Option<u16>,
    /// TPDO2.
    pub tpdo2: Option<u16>,
    /// TPDO3.
    pub tpdo3: Option<u16>,
    /// TPDO4.
    pub tpdo4: Option<u16>,
    /// RPDO1.
    pub rpdo1: Option<u16>,
    /// RPDO2.
    pub rpdo2: Option<u16>,
    /// RPDO3.
    pub rpdo3: Option<u16>,
    /// RPDO4.
    pub rpdo4: Option<u16>,
    /// SDO server → client.
    pub sdo_tx: Option<u16>,
    /// SDO client → server.
    pub sdo_rx: Option<u16>,
    /// Heartbeat.
    pub heartbeat: Option<u16>,
}

impl CobIdOverrides {
    /// Applies the overrides to a set of COB-IDs.
    pub fn apply(&self, mut c: NodeCobIds) -> NodeCobIds {
        let set = |v: &mut u16, o: Option<u16>| {
            if let Some(o) = o {
                *v = o;
            }
        };
        set(&mut c.emcy, self.emcy);
        for (slot, o) in c
            .tpdo
            .iter_mut()
            .zip([self.tpdo1, self.tpdo2, self.tpdo3, self.tpdo4])
        {
            set(slot, o);
        }
        for (slot, o) in c
            .rpdo
            .iter_mut()
            .zip([self.rpdo1, self.rpdo2, self.rpdo3, self.rpdo4])
        {
            set(slot, o);
        }
        set(&mut c.sdo_tx, self.sdo_tx);
        set(&mut c.sdo_rx, self.sdo_rx);
        set(&mut c.heartbeat, self.heartbeat);
        c
    }
}

/// One CANopen node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeConfig {
    /// "S1" … "T3" for drives; any name for the sensor/I/O node.
    pub name: String,
    /// Drive (default) or sensor/I/O.
    #[serde(default)]
    pub kind: NodeKind,
    /// CANopen node id, 1..=127.
    pub node_id: u8,
    /// Name of the bus it is on.
    pub bus: String,
    /// COB-ID overrides.
    #[serde(default)]
    pub cob_id: CobIdOverrides,
    /// Specimen accelerometer channels fitted to the sensor/I/O node, 0..=8 (absent = 0);
    /// only on `kind = "sensor_io"`. Its TPDO2 carries them, and is sent with 0 too.
    #[serde(default)]
    pub specimen_channels: Option<i64>,
    /// Raw channels of the control accelerometer array the sensor/I/O node sends in its
    /// TPDO3, 0..=12 (absent = 0: no TPDO3); only on `kind = "sensor_io"`. The deployment
    /// requires it to equal its `[[accelerometer]]` count.
    #[serde(default)]
    pub array_channels: Option<i64>,
    /// Standard profile of the node ("cia408", "cia406", "cia401", "cia404"); absent for
    /// the project's own drives. A deployment is standard when its nodes have one.
    #[serde(default)]
    pub profile: Option<String>,
    /// Standard nodes: the vendor's EDS file, relative to the deployment file's directory.
    #[serde(default)]
    pub eds: Option<String>,
    /// Standard nodes: expected vendor id (0x1018:01).
    #[serde(default)]
    pub vendor_id: Option<u32>,
    /// Standard nodes: expected product code (0x1018:02).
    #[serde(default)]
    pub product_code: Option<u32>,
    /// Standard nodes: expected revision (0x1018:03), compared when given.
    #[serde(default)]
    pub revision: Option<u32>,
    /// Standard nodes: expected device type (0x1000); default the EDS's default value.
    #[serde(default)]
    pub device_type: Option<u32>,
    /// CiA 408 valves: control mode written to 0x6043 (1 or 2; default 2).
    #[serde(default)]
    pub control_mode: Option<i64>,
}

/// Where a standard signal lives and how it scales (`{ node, object, sub, type, scale,
/// offset }` or, for spool values, `full_scale` instead of scale/offset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SignalConfig {
    /// Node name (`[[can.node]] name`); for the spool set-point the valve when absent.
    #[serde(default)]
    pub node: Option<String>,
    /// Object index.
    pub object: u16,
    /// Sub-index (default 0).
    #[serde(default)]
    pub sub: u8,
    /// Data type on the wire: i8, u8, i16, u16, i32, u32, f32.
    #[serde(rename = "type", default)]
    pub ty: Option<String>,
    /// SI per count (m or Pa).
    #[serde(default)]
    pub scale: Option<f64>,
    /// SI at count 0.
    #[serde(default)]
    pub offset: Option<f64>,
    /// Spool values: the count of 100 % opening (default 16384).
    #[serde(default)]
    pub full_scale: Option<f64>,
}

/// `[[can.actuator]]` of a standard deployment: where one actuator's command goes and
/// where each of its measurements comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ActuatorConfig {
    /// S1 … T3.
    pub name: String,
    /// Its CiA 408 valve node (control word, status word, EMCY).
    #[serde(default)]
    pub valve: Option<String>,
    /// Spool set-point (default 0x6300:01 i16 on the valve, full scale 16384).
    #[serde(default)]
    pub spool: Option<SignalConfig>,
    /// Spool actual value (optional).
    #[serde(default)]
    pub spool_actual: Option<SignalConfig>,
    /// Cylinder length, m.
    #[serde(default)]
    pub position: Option<SignalConfig>,
    /// Chamber A pressure, Pa.
    #[serde(default)]
    pub pressure_a: Option<SignalConfig>,
    /// Chamber B pressure, Pa.
    #[serde(default)]
    pub pressure_b: Option<SignalConfig>,
}

/// `[can.io]` of a standard deployment: the power unit and E-stop chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct IoConfig {
    /// The I/O node's name.
    pub node: String,
    /// Digital inputs (default type u8).
    pub inputs: SignalConfig,
    /// Digital outputs (default type u8).
    pub outputs: SignalConfig,
}

/// The `[can]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanConfig {
    /// Spool setpoint or position + force feed-forward.
    pub command_mode: CommandMode,
    /// SYNC COB-ID (default 0x080).
    #[serde(default = "default_sync")]
    pub sync_cob_id: u16,
    /// Heartbeat producer period of every node and of the master, ms (default 100).
    #[serde(default = "default_hb")]
    pub heartbeat_period_ms: u16,
    /// Heartbeat consumer timeout, ms (default 250; must exceed the period).
    #[serde(default = "default_hb_timeout")]
    pub heartbeat_timeout_ms: u16,
    /// The buses.
    #[serde(rename = "bus")]
    pub buses: Vec<BusConfig>,
    /// The nodes.
    #[serde(rename = "node")]
    pub nodes: Vec<NodeConfig>,
    /// Standard deployments: SYNC counter overflow (0x1019): 0 = none, 2..=240.
    #[serde(default)]
    pub sync_counter: u8,
    /// Standard deployments: one entry per actuator.
    #[serde(rename = "actuator", default)]
    pub actuators: Vec<ActuatorConfig>,
    /// Standard deployments: the I/O node of the power unit and E-stop chain.
    #[serde(default)]
    pub io: Option<IoConfig>,
}

/// Longest heartbeat producer period, ms.
pub const MAX_HEARTBEAT_PERIOD_MS: u16 = 500;
/// Longest heartbeat consumer timeout, ms: a node silent for longer than a second is lost
/// whatever the period (docs/safety.md).
pub const MAX_HEARTBEAT_TIMEOUT_MS: u16 = 1000;

fn default_sync() -> u16 {
    SYNC_DEFAULT
}
fn default_hb() -> u16 {
    100
}
fn default_hb_timeout() -> u16 {
    250
}

/// A configuration error: the dotted path of the field, its value and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted path, e.g. `can.node[2].node_id`.
    pub field: String,
    /// The offending value as written.
    pub value: String,
    /// What is wrong and what would be accepted.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.message)
    }
}

impl std::error::Error for ConfigError {}

pub(crate) fn err(
    field: impl Into<String>,
    value: impl fmt::Display,
    message: impl Into<String>,
) -> ConfigError {
    ConfigError {
        field: field.into(),
        value: value.to_string(),
        message: message.into(),
    }
}

/// A validated node.
#[derive(Debug, Clone, PartialEq)]
pub struct NodePlan {
    /// Name from the config.
    pub name: String,
    /// Drive of an actuator, or sensor/I/O.
    pub role: NodeRole,
    /// Node id.
    pub id: NodeId,
    /// Its COB-IDs after overrides.
    pub cobs: NodeCobIds,
    /// Specimen accelerometer channels its TPDO2 carries (sensor/I/O node; 0 for drives).
    pub specimen_channels: u8,
    /// Raw control-array channels its TPDO3 carries (sensor/I/O node; 0 = no TPDO3).
    pub array_channels: u8,
}

/// One frame of the cyclic message set.
#[derive(Debug, Clone, PartialEq)]
pub struct CyclicFrame {
    /// What it is ("SYNC", "S1 RPDO1", …).
    pub label: String,
    /// Its COB-ID.
    pub cob_id: u16,
    /// On the wire.
    pub wire: WireFrame,
    /// How many per control cycle (heartbeats are fractional).
    pub per_cycle: f64,
}

/// A validated bus with its nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct BusPlan {
    /// Index in the config.
    pub index: usize,
    /// The bus config.
    pub config: BusConfig,
    /// Nodes on this bus, drives in actuator order, then the sensor/I/O node.
    pub nodes: Vec<NodePlan>,
}

impl BusPlan {
    /// True for CAN FD.
    pub fn is_fd(&self) -> bool {
        self.config.kind == BusKind::Fd
    }
    /// Data bit rate (the nominal one on classic buses).
    pub fn data_bitrate(&self) -> u32 {
        self.config.data_bitrate.unwrap_or(self.config.bitrate)
    }
}

/// The validated network: what the master and the device emulation are built from.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkPlan {
    /// Control loop rate, Hz.
    pub rate_hz: f64,
    /// Command mode.
    pub mode: CommandMode,
    /// SYNC COB-ID.
    pub sync_cob_id: u16,
    /// Heartbeat period, ms.
    pub heartbeat_period_ms: u16,
    /// Heartbeat consumer timeout, ms.
    pub heartbeat_timeout_ms: u16,
    /// Buses, in config order.
    pub buses: Vec<BusPlan>,
}

impl NetworkPlan {
    /// The bus and node of an actuator's drive.
    pub fn drive(&self, a: Actuator) -> Option<(&BusPlan, &NodePlan)> {
        self.buses.iter().find_map(|b| {
            b.nodes
                .iter()
                .find(|n| n.role == NodeRole::Drive(a))
                .map(|n| (b, n))
        })
    }

    /// The cyclic message set of one bus.
    pub fn cyclic_frames(&self, bus: &BusPlan) -> Vec<CyclicFrame> {
        cyclic_frames(
            self.mode,
            self.sync_cob_id,
            self.heartbeat_period_ms,
            self.rate_hz,
            bus,
        )
    }

    /// Worst-case load of every bus.
    pub fn load_report(&self) -> LoadReport {
        LoadReport {
            rate_hz: self.rate_hz,
            buses: self.buses.iter().map(|b| bus_load(self, b)).collect(),
        }
    }
}

fn cyclic_frames(
    mode: CommandMode,
    sync: u16,
    hb_ms: u16,
    rate_hz: f64,
    bus: &BusPlan,
) -> Vec<CyclicFrame> {
    let fd = bus.is_fd();
    let pdo = |n: usize| {
        if fd {
            WireFrame::Fd(n)
        } else {
            WireFrame::Classic(n)
        }
    };
    let mut v = vec![CyclicFrame {
        label: "SYNC".into(),
        cob_id: sync,
        wire: WireFrame::Classic(0),
        per_cycle: 1.0,
    }];
    let hb_per_cycle = 1000.0 / (f64::from(hb_ms.max(1)) * rate_hz);
    v.push(CyclicFrame {
        label: "master heartbeat".into(),
        cob_id: 0x700 + u16::from(crate::node::MASTER_NODE_ID),
        wire: WireFrame::Classic(1),
        per_cycle: hb_per_cycle,
    });
    for n in &bus.nodes {
        let mut push = |what: &str, cob_id: u16, wire: WireFrame, per_cycle: f64| {
            v.push(CyclicFrame {
                label: format!("{} {what}", n.name),
                cob_id,
                wire,
                per_cycle,
            })
        };
        match n.role {
            NodeRole::Drive(_) => {
                match (mode, fd) {
                    (CommandMode::Spool, _) => {
                        push("RPDO1", n.cobs.rpdo[0], pdo(len::DRIVE_COMMAND_SPOOL), 1.0)
                    }
                    (CommandMode::PositionForce, true) => push(
                        "RPDO1",
                        n.cobs.rpdo[0],
                        pdo(len::DRIVE_COMMAND_POSFORCE_FD),
                        1.0,
                    ),
                    (CommandMode::PositionForce, false) => {
                        push(
                            "RPDO1",
                            n.cobs.rpdo[0],
                            pdo(len::DRIVE_COMMAND_POSFORCE_CLASSIC),
                            1.0,
                        );
                        push(
                            "RPDO2",
                            n.cobs.rpdo[1],
                            pdo(len::DRIVE_COMMAND_FORCE_CLASSIC),
                            1.0,
                        );
                    }
                }
                if fd {
                    push("TPDO1", n.cobs.tpdo[0], pdo(len::DRIVE_FEEDBACK_FD), 1.0);
                } else {
                    push(
                        "TPDO1",
                        n.cobs.tpdo[0],
                        pdo(len::DRIVE_FEEDBACK_CLASSIC),
                        1.0,
                    );
                    push(
                        "TPDO2",
                        n.cobs.tpdo[1],
                        pdo(len::DRIVE_PRESSURE_CLASSIC),
                        1.0,
                    );
                }
            }
            NodeRole::SensorIo => {
                push("RPDO1", n.cobs.rpdo[0], pdo(len::IO_COMMAND), 1.0);
                push("TPDO1", n.cobs.tpdo[0], pdo(len::SENSOR_FEEDBACK), 1.0);
                push("TPDO2", n.cobs.tpdo[1], pdo(len::SENSOR_ACCEL), 1.0);
                if n.array_channels > 0 {
                    push("TPDO3", n.cobs.tpdo[2], pdo(len::ARRAY_ACCEL), 1.0);
                }
            }
        }
        push(
            "heartbeat",
            n.cobs.heartbeat,
            WireFrame::Classic(1),
            hb_per_cycle,
        );
    }
    v
}

/// Worst-case load of one bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusLoad {
    /// Bus name.
    pub name: String,
    /// Interface.
    pub interface: String,
    /// Classic or FD.
    pub kind: BusKind,
    /// Nominal bit rate.
    pub bitrate: u32,
    /// Data bit rate (= nominal on classic).
    pub data_bitrate: u32,
    /// Node names on the bus.
    pub nodes: Vec<String>,
    /// Frames per cycle, heartbeats amortised.
    pub frames_per_cycle: f64,
    /// Worst-case bus time per cycle, µs.
    pub busy_us_per_cycle: f64,
    /// Load, percent of the cycle.
    pub load_percent: f64,
    /// Configured limit, percent.
    pub limit_percent: f64,
    /// Highest loop rate that stays within the limit, Hz.
    pub max_rate_hz: f64,
}

impl BusLoad {
    /// True if within the limit.
    pub fn ok(&self) -> bool {
        self.load_percent <= self.limit_percent
    }
}

fn bus_load(net: &NetworkPlan, bus: &BusPlan) -> BusLoad {
    let frames = net.cyclic_frames(bus);
    let busy_s: f64 = frames
        .iter()
        .map(|f| f.per_cycle * f.wire.seconds(bus.config.bitrate, bus.data_bitrate()))
        .sum();
    let period = 1.0 / net.rate_hz;
    BusLoad {
        name: bus.config.name.clone(),
        interface: bus.config.interface.clone(),
        kind: bus.config.kind,
        bitrate: bus.config.bitrate,
        data_bitrate: bus.data_bitrate(),
        nodes: bus.nodes.iter().map(|n| n.name.clone()).collect(),
        frames_per_cycle: frames.iter().map(|f| f.per_cycle).sum(),
        busy_us_per_cycle: busy_s * 1e6,
        load_percent: 100.0 * busy_s / period,
        limit_percent: bus.config.load_limit_percent,
        max_rate_hz: bus.config.load_limit_percent / 100.0 / busy_s,
    }
}

/// Per-bus worst-case load of a deployment; `Display` prints the table `shaketable check` shows.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadReport {
    /// Loop rate the loads are computed at.
    pub rate_hz: f64,
    /// One row per bus.
    pub buses: Vec<BusLoad>,
}

pub(crate) fn rate(bps: u32) -> String {
    if bps.is_multiple_of(1_000_000) {
        format!("{}M", bps / 1_000_000)
    } else {
        format!("{}k", bps / 1000)
    }
}

impl fmt::Display for LoadReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "CAN bus load at {} Hz (worst case, bit stuffing included)",
            self.rate_hz
        )?;
        writeln!(
            f,
            "{:<6} {:<8} {:<7} {:<9} {:<20} {:>7} {:>9} {:>7} {:>6} {:>9}  ok",
            "bus",
            "iface",
            "kind",
            "bitrate",
            "nodes",
            "frames",
            "us/cycle",
            "load",
            "limit",
            "max rate"
        )?;
        for b in &self.buses {
            let kind = match b.kind {
                BusKind::Classic => "classic",
                BusKind::Fd => "fd",
            };
            let br = match b.kind {
                BusKind::Classic => rate(b.bitrate),
                BusKind::Fd => format!("{}/{}", rate(b.bitrate), rate(b.data_bitrate)),
            };
            writeln!(
                f,
                "{:<6} {:<8} {:<7} {:<9} {:<20} {:>7.2} {:>9.1} {:>6.1}% {:>5.0}% {:>6.0} Hz  {}",
                b.name,
                b.interface,
                kind,
                br,
                b.nodes.join(","),
                b.frames_per_cycle,
                b.busy_us_per_cycle,
                b.load_percent,
                b.limit_percent,
                b.max_rate_hz,
                if b.ok() { "ok" } else { "OVER" }
            )?;
        }
        Ok(())
    }
}

impl CanConfig {
    /// Parses the `[can]` table.
    pub fn from_table(table: &toml::Table) -> Result<CanConfig, ConfigError> {
        CanConfig::deserialize(toml::Value::Table(table.clone()))
            .map_err(|e| err("can", "{…}", e.to_string()))
    }

    /// True when the deployment's nodes name a standard profile (`profile = "cia408"` …):
    /// validate it with [`crate::standard::plan::StdPlan::build`], not [`CanConfig::validate`].
    pub fn is_standard(&self) -> bool {
        self.nodes.iter().any(|n| n.profile.is_some())
    }

    /// Validates against the loop rate; the result drives masters and emulators.
    pub fn validate(&self, rate_hz: f64) -> Result<NetworkPlan, ConfigError> {
        self.refuse_standard_fields()?;
        let buses = self.validate_buses(rate_hz)?;
        self.validate_own(rate_hz, buses)
    }

    /// An own-profile deployment with standard fields: refused by name (mixing the two
    /// profiles is not supported).
    fn refuse_standard_fields(&self) -> Result<(), ConfigError> {
        if self.is_standard() {
            return Err(self.mixed().unwrap_or_else(|| {
                err(
                    "can.node",
                    "(standard nodes)",
                    "a standard deployment is planned by standard::plan::StdPlan::build \
                     (Deployment::plan), not as the own profile's network",
                )
            }));
        }
        for (i, n) in self.nodes.iter().enumerate() {
            for (f, set) in [
                ("eds", n.eds.is_some()),
                ("vendor_id", n.vendor_id.is_some()),
                ("product_code", n.product_code.is_some()),
                ("revision", n.revision.is_some()),
                ("device_type", n.device_type.is_some()),
                ("control_mode", n.control_mode.is_some()),
            ] {
                if set {
                    return Err(err(
                        format!("can.node[{i}].{f}"),
                        &n.name,
                        "only standard nodes (with `profile = ...`) take this field",
                    ));
                }
            }
        }
        if self.sync_counter != 0 {
            return Err(err(
                "can.sync_counter",
                self.sync_counter,
                "only standard deployments have a SYNC counter; the own profile's sequence \
                 byte does its work",
            ));
        }
        if !self.actuators.is_empty() {
            return Err(err(
                "can.actuator",
                "[...]",
                "[[can.actuator]] belongs to standard deployments (nodes with `profile`)",
            ));
        }
        if self.io.is_some() {
            return Err(err(
                "can.io",
                "{...}",
                "[can.io] belongs to standard deployments (nodes with `profile`)",
            ));
        }
        Ok(())
    }

    /// The error for a deployment that mixes own-profile drives and standard nodes.
    pub(crate) fn mixed(&self) -> Option<ConfigError> {
        if !self.is_standard() {
            return None;
        }
        let (i, n) = self
            .nodes
            .iter()
            .enumerate()
            .find(|(_, n)| n.profile.is_none())?;
        Some(err(
            format!("can.node[{i}].profile"),
            format!("(missing, node {})", n.name),
            "a deployment is either all the project's own drives (no `profile`) or all \
             standard nodes (`profile = \"cia408\"` …); mixing them is not supported",
        ))
    }

    /// The checks every deployment's timing and buses pass (own and standard profile).
    pub(crate) fn validate_buses(&self, rate_hz: f64) -> Result<Vec<BusPlan>, ConfigError> {
        if !rate_hz.is_finite() || rate_hz <= 0.0 || rate_hz > 10_000.0 {
            return Err(err("loop.rate_hz", rate_hz, "must be in (0, 10000] Hz"));
        }
        check_cob("can.sync_cob_id", self.sync_cob_id)?;
        if self.heartbeat_period_ms == 0 || self.heartbeat_period_ms > MAX_HEARTBEAT_PERIOD_MS {
            return Err(err(
                "can.heartbeat_period_ms",
                self.heartbeat_period_ms,
                format!("must be 1…{MAX_HEARTBEAT_PERIOD_MS} ms"),
            ));
        }
        if self.heartbeat_timeout_ms <= self.heartbeat_period_ms
            || self.heartbeat_timeout_ms > MAX_HEARTBEAT_TIMEOUT_MS
        {
            return Err(err(
                "can.heartbeat_timeout_ms",
                self.heartbeat_timeout_ms,
                format!(
                    "must exceed can.heartbeat_period_ms ({}) and be at most \
                     {MAX_HEARTBEAT_TIMEOUT_MS} ms",
                    self.heartbeat_period_ms
                ),
            ));
        }
        if self.buses.is_empty() {
            return Err(err("can.bus", "[]", "at least one bus is needed"));
        }
        let mut buses: Vec<BusPlan> = Vec::new();
        for (i, b) in self.buses.iter().enumerate() {
            let at = format!("can.bus[{i}]");
            if b.name.is_empty() {
                return Err(err(format!("{at}.name"), "\"\"", "must not be empty"));
            }
            if buses.iter().any(|o| o.config.name == b.name) {
                return Err(err(
                    format!("{at}.name"),
                    &b.name,
                    "bus names must be unique",
                ));
            }
            if buses.iter().any(|o| o.config.interface == b.interface) {
                return Err(err(
                    format!("{at}.interface"),
                    &b.interface,
                    "another bus uses this interface",
                ));
            }
            if b.interface.is_empty() || b.interface.len() > 15 {
                return Err(err(
                    format!("{at}.interface"),
                    &b.interface,
                    "must be 1..=15 characters (IFNAMSIZ)",
                ));
            }
            if b.bitrate < 10_000 || b.bitrate > 1_000_000 {
                return Err(err(
                    format!("{at}.bitrate"),
                    b.bitrate,
                    "nominal bit rate must be 10 kbit/s ..= 1 Mbit/s",
                ));
            }
            match (b.kind, b.data_bitrate) {
                (BusKind::Classic, Some(d)) => {
                    return Err(err(
                        format!("{at}.data_bitrate"),
                        d,
                        "only CAN FD buses have a data bit rate; remove it or set kind = \"fd\"",
                    ))
                }
                (BusKind::Fd, None) => {
                    return Err(err(
                        format!("{at}.data_bitrate"),
                        "(missing)",
                        "a CAN FD bus needs a data bit rate, e.g. 5000000",
                    ))
                }
                (BusKind::Fd, Some(d)) if d < b.bitrate || d > 8_000_000 => {
                    return Err(err(
                        format!("{at}.data_bitrate"),
                        d,
                        format!(
                            "must be between the nominal bit rate ({}) and 8 Mbit/s",
                            b.bitrate
                        ),
                    ))
                }
                _ => {}
            }
            if !(b.load_limit_percent > 0.0 && b.load_limit_percent <= 100.0) {
                return Err(err(
                    format!("{at}.load_limit_percent"),
                    b.load_limit_percent,
                    "must be in (0, 100]",
                ));
            }
            buses.push(BusPlan {
                index: i,
                config: b.clone(),
                nodes: Vec::new(),
            });
        }
        Ok(buses)
    }

    fn validate_own(
        &self,
        rate_hz: f64,
        mut buses: Vec<BusPlan>,
    ) -> Result<NetworkPlan, ConfigError> {
        let mut seen_actuators: [Option<usize>; 6] = [None; 6];
        let mut sensor: Option<usize> = None;
        for (i, n) in self.nodes.iter().enumerate() {
            let at = format!("can.node[{i}]");
            let role = match n.kind {
                NodeKind::Drive => {
                    let a = Actuator::from_name(&n.name).ok_or_else(|| {
                        err(format!("{at}.name"), &n.name, "a drive must be named S1, S2, S3, T1, T2 or T3 (or set kind = \"sensor_io\")")
                    })?;
                    if let Some(j) = seen_actuators[a.index()] {
                        return Err(err(
                            format!("{at}.name"),
                            &n.name,
                            format!("actuator {a} already has a drive (can.node[{j}])"),
                        ));
                    }
                    seen_actuators[a.index()] = Some(i);
                    NodeRole::Drive(a)
                }
                NodeKind::SensorIo => {
                    if let Some(j) = sensor {
                        return Err(err(
                            format!("{at}.kind"),
                            "\"sensor_io\"",
                            format!("only one sensor/I/O node is supported (can.node[{j}] is one)"),
                        ));
                    }
                    if n.name.is_empty() || Actuator::from_name(&n.name).is_some() {
                        return Err(err(
                            format!("{at}.name"),
                            &n.name,
                            "the sensor/I/O node needs a non-actuator name, e.g. \"IO\"",
                        ));
                    }
                    sensor = Some(i);
                    NodeRole::SensorIo
                }
            };
            let id = NodeId::new(n.node_id)
                .ok_or_else(|| err(format!("{at}.node_id"), n.node_id, "must be 1..=127"))?;
            let bus = buses
                .iter_mut()
                .find(|b| b.config.name == n.bus)
                .ok_or_else(|| {
                    err(
                        format!("{at}.bus"),
                        &n.bus,
                        format!(
                            "no such bus; configured: {}",
                            self.buses
                                .iter()
                                .map(|b| b.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    )
                })?;
            if let Some(o) = bus.nodes.iter().find(|o| o.id == id) {
                return Err(err(
                    format!("{at}.node_id"),
                    n.node_id,
                    format!("node {} on bus {} already has this id", o.name, n.bus),
                ));
            }
            if role == NodeRole::SensorIo && bus.config.kind == BusKind::Classic {
                return Err(err(
                    format!("{at}.bus"),
                    &n.bus,
                    format!(
                        "the sensor/I/O node sends a {}-byte TPDO and needs a CAN FD bus",
                        len::SENSOR_FEEDBACK
                    ),
                ));
            }
            let specimen_channels = match (role, n.specimen_channels) {
                (_, None) => 0,
                (NodeRole::Drive(_), Some(c)) => {
                    return Err(err(
                        format!("{at}.specimen_channels"),
                        c,
                        "only the sensor/I/O node (kind = \"sensor_io\") has specimen channels",
                    ))
                }
                (NodeRole::SensorIo, Some(c)) => u8::try_from(c)
                    .ok()
                    .filter(|c| usize::from(*c) <= MAX_SPECIMEN_CHANNELS)
                    .ok_or_else(|| {
                        err(
                            format!("{at}.specimen_channels"),
                            c,
                            format!("must be 0..={MAX_SPECIMEN_CHANNELS}"),
                        )
                    })?,
            };
            let array_channels = match (role, n.array_channels) {
                (_, None) => 0,
                (NodeRole::Drive(_), Some(c)) => {
                    return Err(err(
                        format!("{at}.array_channels"),
                        c,
                        "only the sensor/I/O node (kind = \"sensor_io\") has array channels",
                    ))
                }
                (NodeRole::SensorIo, Some(c)) => u8::try_from(c)
                    .ok()
                    .filter(|c| usize::from(*c) <= MAX_ARRAY_LINK_CHANNELS)
                    .ok_or_else(|| {
                        err(
                            format!("{at}.array_channels"),
                            c,
                            format!("must be 0..={MAX_ARRAY_LINK_CHANNELS}"),
                        )
                    })?,
            };
            let cobs = n.cob_id.apply(NodeCobIds::predefined(id));
            for (name, c) in cobs.all() {
                check_cob(&format!("{at}.cob_id.{name}"), c)?;
            }
            bus.nodes.push(NodePlan {
                name: n.name.clone(),
                role,
                id,
                cobs,
                specimen_channels,
                array_channels,
            });
        }
        if let Some(missing) = Actuator::ALL
            .into_iter()
            .find(|a| seen_actuators[a.index()].is_none())
        {
            return Err(err(
                "can.node",
                format!("(no {missing})"),
                format!("every actuator needs a drive node; {missing} has none"),
            ));
        }
        if sensor.is_none() {
            return Err(err(
                "can.node",
                "(no sensor/I/O node)",
                "a sensor/I/O node (kind = \"sensor_io\") is required: the watchdogs read the \
                 E-stop chain, the power unit and the platform sensor from it",
            ));
        }
        for b in &mut buses {
            b.nodes.sort_by_key(|n| n.role);
        }
        let plan = NetworkPlan {
            rate_hz,
            mode: self.command_mode,
            sync_cob_id: self.sync_cob_id,
            heartbeat_period_ms: self.heartbeat_period_ms,
            heartbeat_timeout_ms: self.heartbeat_timeout_ms,
            buses,
        };
        for b in &plan.buses {
            check_collisions(&plan, b)?;
        }
        let report = plan.load_report();
        for (b, l) in plan.buses.iter().zip(&report.buses) {
            if !l.ok() {
                return Err(over_budget(&plan, b, l));
            }
        }
        Ok(plan)
    }
}

pub(crate) fn check_cob(field: &str, c: u16) -> Result<(), ConfigError> {
    if c == NMT || c > 0x7FF {
        Err(err(
            field,
            format!("0x{c:03X}"),
            "a COB-ID must be 0x001..=0x7FF (0x000 is NMT)",
        ))
    } else {
        Ok(())
    }
}

fn check_collisions(plan: &NetworkPlan, b: &BusPlan) -> Result<(), ConfigError> {
    let mut used: BTreeMap<u16, String> = BTreeMap::new();
    used.insert(plan.sync_cob_id, "can.sync_cob_id".into());
    used.insert(
        0x700 + u16::from(crate::node::MASTER_NODE_ID),
        "master heartbeat (node id 127)".into(),
    );
    for n in &b.nodes {
        let idx = plan_index(plan, &n.name);
        for (name, c) in n.cobs.all() {
            let here = format!("can.node[{idx}].cob_id.{name}");
            if let Some(other) = used.insert(c, here.clone()) {
                return Err(err(
                    here,
                    format!("0x{c:03X}"),
                    format!("collides with {other} on bus {}", b.config.name),
                ));
            }
        }
    }
    Ok(())
}

fn plan_index(plan: &NetworkPlan, name: &str) -> String {
    let mut i = 0;
    for b in &plan.buses {
        for n in &b.nodes {
            if n.name == name {
                return format!("{}", i);
            }
            i += 1;
        }
    }
    name.to_string()
}

fn over_budget(plan: &NetworkPlan, b: &BusPlan, l: &BusLoad) -> ConfigError {
    let mut hint = format!(
        "worst-case load {:.1} % exceeds the limit {:.0} %; this bus fits at most {:.0} Hz",
        l.load_percent, l.limit_percent, l.max_rate_hz
    );
    if b.nodes.len() > 1 {
        let mut fewer = b.clone();
        fewer.nodes.truncate(b.nodes.len().div_ceil(2));
        let half = bus_load(plan, &fewer);
        hint.push_str(&format!(
            "; with {} of its {} nodes moved to another bus it would be {:.1} %",
            b.nodes.len() - fewer.nodes.len(),
            b.nodes.len(),
            half.load_percent
        ));
    }
    if b.config.kind == BusKind::Classic {
        let mut fd = b.clone();
        fd.config.kind = BusKind::Fd;
        fd.config.data_bitrate = Some(5_000_000);
        let fdl = bus_load(plan, &fd);
        hint.push_str(&format!(
            "; as CAN FD at {}/5M it would be {:.1} %",
            rate(b.config.bitrate),
            fdl.load_percent
        ));
    }
    err(format!("can.bus[{}]", b.index), &b.config.name, hint)
}

/// The CAN-relevant part of a deployment file: `schema_version`, `[loop] rate_hz`, `[can]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CanDeployment {
    /// File schema version (1).
    pub schema_version: u32,
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// The `[can]` section.
    pub can: CanConfig,
}

/// Reads the CAN-relevant part of a deployment TOML and leaves other top-level sections to
/// their owners (the controller's full struct is the strict one).
pub fn parse_deployment(text: &str) -> Result<CanDeployment, ConfigError> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| err("(file)", "…", e.to_string()))?;
    let schema_version = match table.get("schema_version") {
        Some(toml::Value::Integer(1)) => 1,
        Some(v) => {
            return Err(err(
                "schema_version",
                v,
                "this build reads schema_version = 1",
            ))
        }
        None => return Err(err("schema_version", "(missing)", "set schema_version = 1")),
    };
    let rate_hz = match table.get("loop").and_then(|l| l.get("rate_hz")) {
        Some(toml::Value::Integer(i)) => *i as f64,
        Some(toml::Value::Float(f)) => *f,
        Some(v) => return Err(err("loop.rate_hz", v, "must be a number")),
        None => {
            return Err(err(
                "loop.rate_hz",
                "(missing)",
                "set [loop] rate_hz, e.g. 1000",
            ))
        }
    };
    let can = match table.get("can") {
        Some(toml::Value::Table(t)) => CanConfig::from_table(t)?,
        Some(v) => return Err(err("can", v.type_str(), "must be a table")),
        None => {
            return Err(err(
                "can",
                "(missing)",
                "the deployment needs a [can] section",
            ))
        }
    };
    Ok(CanDeployment {
        schema_version,
        rate_hz,
        can,
    })
}

/// Parses and validates a deployment's CAN part and returns its per-bus load table: what
/// `shaketable check` prints. Not real-time.
pub fn check_deployment(text: &str) -> Result<(NetworkPlan, LoadReport), ConfigError> {
    let d = parse_deployment(text)?;
    let plan = d.can.validate(d.rate_hz)?;
    let report = plan.load_report();
    Ok((plan, report))
}
