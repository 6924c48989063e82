//! The hardware seam, in the way ros2_control's `SystemInterface` separates a controller from
//! its hardware: the cycle calls [`Hardware::read`] (this period's feedback in SI units, each
//! signal with its freshness) and [`Hardware::write`] (the six commands, the drives' target
//! and the I/O outputs); commissioning and shutdown run outside the cycle. Bus mapping,
//! freshness tracking, calibration and count scaling live behind it: the engine never sees a
//! frame. [`crate::link::OwnProfile`] is the project's own drive profile over CANopen; a
//! standard CiA 408 / 406 / 401 implementation sits beside it.

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::codec::NmtState;
use shaketable_canbus::profile::{DriveState, DriveTarget, IoInputs, IoOutputs};
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_kinematics::PerActuator;
use shaketable_motion::io::{Commands, Measurements};

/// What [`Hardware::read`] reports besides the measurements.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReadStatus {
    /// The I/O node's input word, when it arrived fresh this period.
    pub(crate) inputs: Option<IoInputs>,
    /// Each drive's device state, as last reported (`None` before its first report).
    pub(crate) drive_state: PerActuator<Option<DriveState>>,
    /// Slowest feedback round trip of this period over all buses, ns.
    pub(crate) rtt_max_ns: u64,
    /// The sequence counter of the frame that carried `inputs` (its parity is latched into
    /// the word's `SEQ_PARITY` bit by the node).
    pub(crate) inputs_seq: u8,
    /// Whether the input word's `SEQ_PARITY` bit follows `inputs_seq` (the project's own
    /// profile). False where the I/O module has no such bit (the standard profile: a module
    /// that stops scanning is seen by its heartbeat and by the SYNC-timestamp freshness).
    pub(crate) inputs_parity: bool,
    /// Each valve's CiA 408 status-word flags this period (bits 4 local, 9 ramp running,
    /// 10 limit touched, 11 control deviation; `cia::StatusFlags`); 0 on the own profile.
    pub(crate) drive_flags: PerActuator<u16>,
    /// Each valve's spool actual value (fraction of full opening) where the hardware reads
    /// one and it arrived fresh this period.
    pub(crate) spool_actual: PerActuator<Option<f64>>,
}

/// Something the hardware reports between cycles' feedback (heartbeats, emergencies, bus
/// states, drive state changes). Drained with [`Hardware::poll_event`] each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HardwareEvent {
    /// A node's heartbeat did not arrive within its timeout.
    HeartbeatLost(NodeRole),
    /// A node sent an emergency message with a nonzero error code.
    Emcy {
        /// The node.
        node: NodeRole,
        /// CiA 301 error code.
        code: u16,
    },
    /// A bus went bus-off (or its transport failed).
    BusOff {
        /// Bus index in the deployment.
        bus: u8,
    },
    /// A drive changed device state.
    DriveState {
        /// The drive.
        actuator: Actuator,
        /// Its new state.
        to: DriveState,
    },
    /// A node sent a boot-up message (it reset: pre-operational, no PDOs).
    NodeRebooted(NodeRole),
    /// A bus's controller went error-passive (an error counter reached 128).
    BusErrorPassive {
        /// Bus index in the deployment.
        bus: u8,
    },
    /// A node's TPDO arrives twice a cycle with its counters out of order: a second node
    /// answers on its COB-ID.
    DuplicateNode(NodeRole),
}

/// A node's CiA 301 NMT state as the master last knew it (the console's `nmt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Nmt {
    /// Nothing heard and nothing commanded yet, or hardware without NMT.
    #[default]
    Unknown,
    /// Initialising: the node's boot-up message was its last word (it reset).
    Initialising,
    /// Pre-operational: SDO and heartbeat, no PDOs.
    PreOperational,
    /// Operational: PDOs run.
    Operational,
    /// Stopped: heartbeat only.
    Stopped,
}

impl Nmt {
    /// Every state, in code order.
    pub const ALL: [Nmt; 5] = [
        Nmt::Unknown,
        Nmt::Initialising,
        Nmt::PreOperational,
        Nmt::Operational,
        Nmt::Stopped,
    ];

    /// From the master's view of a node (`None`: unknown). The boot-up byte is the
    /// initialising state's report.
    pub const fn from_state(s: Option<NmtState>) -> Nmt {
        match s {
            None => Nmt::Unknown,
            Some(NmtState::BootUp) => Nmt::Initialising,
            Some(NmtState::PreOperational) => Nmt::PreOperational,
            Some(NmtState::Operational) => Nmt::Operational,
            Some(NmtState::Stopped) => Nmt::Stopped,
        }
    }

    /// The console frame's code (`tap::Frame::nmt`).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// From [`Nmt::code`]; an unknown code is [`Nmt::Unknown`].
    pub const fn from_code(c: u8) -> Nmt {
        match c {
            1 => Nmt::Initialising,
            2 => Nmt::PreOperational,
            3 => Nmt::Operational,
            4 => Nmt::Stopped,
            _ => Nmt::Unknown,
        }
    }

    /// The console's name (crates/console/SCHEMA.md).
    pub const fn name(self) -> &'static str {
        match self {
            Nmt::Unknown => "unknown",
            Nmt::Initialising => "initialising",
            Nmt::PreOperational => "pre_operational",
            Nmt::Operational => "operational",
            Nmt::Stopped => "stopped",
        }
    }

    /// How far from operational, for the worst of several devices behind one node: the
    /// operational state least, unknown most.
    const fn badness(self) -> u8 {
        match self {
            Nmt::Operational => 0,
            Nmt::PreOperational => 1,
            Nmt::Initialising => 2,
            Nmt::Stopped => 3,
            Nmt::Unknown => 4,
        }
    }
}

/// One node's NMT state and the bus time of its last heartbeat ([`Hardware::node_health`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeHealth {
    /// Its NMT state.
    pub nmt: Nmt,
    /// Bus time ([`Hardware::now`]'s clock) its last heartbeat arrived, ns; `None` before
    /// the first (or on hardware without heartbeats).
    pub last_heartbeat: Option<Nanos>,
}

impl NodeHealth {
    /// The worse of two devices behind one node (a standard deployment's valve and position
    /// sensor of one actuator, or its several I/O modules): the state farther from
    /// operational, the older heartbeat (none if either has none).
    pub fn worst(self, other: NodeHealth) -> NodeHealth {
        NodeHealth {
            nmt: if other.nmt.badness() > self.nmt.badness() {
                other.nmt
            } else {
                self.nmt
            },
            last_heartbeat: match (self.last_heartbeat, other.last_heartbeat) {
                (Some(a), Some(b)) => Some(a.min(b)),
                _ => None,
            },
        }
    }
}

/// Index of `role` in [`Hardware::node_health`]'s array: 0–5 the drives S1…T3, 6 the
/// sensor/I/O node.
pub const fn node_index(role: NodeRole) -> usize {
    match role {
        NodeRole::Drive(a) => a.index(),
        NodeRole::SensorIo => NODES - 1,
    }
}

/// Nodes [`Hardware::node_health`] reports: the drives S1…T3, then the sensor/I/O node.
pub const NODES: usize = crate::tap::NODES;

/// A transport failure in the cycle: the bus it happened on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusFault {
    /// Bus index in the deployment.
    pub(crate) bus: u8,
}

/// What commissioning takes from the deployment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Commissioning {
    /// Heartbeat period every device produces, ms.
    pub heartbeat_period_ms: u16,
    /// Heartbeat consumer timeout (the master's and the devices'), ms.
    pub heartbeat_timeout_ms: u16,
    /// Longest wait for every device to come up, ns.
    pub timeout_ns: Nanos,
}

/// The controller's view of the table's hardware. `read`, `write`, `poll_event` and `now`
/// are called from the control cycle: real-time safe in every implementation (no
/// allocation, no lock, no panic; `read` waits at most until its deadline). `commission`
/// and `shutdown` run before and after the loop and are not real-time safe.
pub trait Hardware {
    /// Why commissioning failed (naming the device and what it disagreed on).
    type CommissionError: std::error::Error + Send + Sync + 'static;
    /// Brings every device of the deployment from power-up to operational (identity checks,
    /// PDO mapping, heartbeats, start) and returns how many there are. Before the loop.
    fn commission(&mut self, c: &Commissioning) -> Result<usize, Self::CommissionError>;
    /// After the loop: leaves the devices quiet and holding (no cyclic traffic expected from
    /// the master any more). Best effort: what cannot be sent is reported by the devices'
    /// own heartbeat consumers, which end in their safe state.
    fn shutdown(&mut self);
    /// Starts the period (SYNC where the profile has one) and collects feedback until
    /// `deadline` on [`Hardware::now`]'s clock: `m.drives`, `m.platform` and `m.specimen` are
    /// updated where fresh, each with its `fresh` flag set for this period only.
    fn read(
        &mut self,
        deadline: Nanos,
        m: &mut Measurements,
        status: &mut ReadStatus,
    ) -> Result<(), BusFault>;
    /// Sends this period's commands (SI units; scaled to the wire here), the drives' target
    /// state and the I/O node's outputs.
    fn write(
        &mut self,
        cmd: &Commands,
        target: DriveTarget,
        outputs: IoOutputs,
    ) -> Result<(), BusFault>;
    /// The next event since the last call, if any.
    fn poll_event(&mut self) -> Option<HardwareEvent>;
    /// The hardware's clock, ns.
    fn now(&self) -> Nanos;
    /// Whether `read` reports a platform pose sensor (`m.platform`). Without one (the
    /// standard profile: CiA has no 6-DOF pose device) the engine estimates the platform pose
    /// by FK of the measured lengths and the cross-checks that need an independent pose are
    /// not available (docs/safety.md).
    fn platform_sensor(&self) -> bool {
        true
    }
    /// Each node's NMT state and the bus time of its last heartbeat, in [`node_index`] order
    /// (S1…T3, then the sensor/I/O node). Real-time safe (no allocation, no lock): the
    /// engine calls it on the console tap's k-th cycle. The default, for hardware without
    /// NMT, reports every node unknown with no heartbeat.
    fn node_health(&self, out: &mut [NodeHealth; NODES]) {
        *out = [NodeHealth::default(); NODES];
    }
    /// Time this period spent running simulated peers on the caller's thread, ns, taken and
    /// reset by the call (a simulated bus; hardware: always 0). Lets a simulation time the
    /// controller's own work apart from its plant's.
    fn take_peer_time_ns(&mut self) -> u64 {
        0
    }
}
