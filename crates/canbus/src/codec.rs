//! Per-bus codec: maps COB-IDs to nodes and messages, decodes every frame into [`Decoded`],
//! checks sequence counters, and builds the service frames (NMT, SYNC, heartbeat, EMCY).
//!
//! [`BusCodec::decode`] is real-time safe: no allocation, no lock, no panic. It is built once
//! from a validated [`BusPlan`] (that allocates nothing either; the table is inline).
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use crate::config::BusPlan;
use crate::error::DecodeError;
use crate::frame::CanFrame;
use crate::node::{Actuator, NodeId, NodeRole};
use crate::profile::{
    self, check_sequence, ArrayAccel, CommandMode, DriveCommand, DriveFeedback, FaultBits,
    IoCommand, MessageKind, SensorAccel, SensorFeedback,
};

/// Most nodes on one bus (six drives and the sensor/I/O node fit with room to spare).
pub const MAX_NODES: usize = 16;
pub use crate::node::MASTER_NODE_ID;

/// NMT node states, as heartbeats report them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// Boot-up message (sent once after reset).
    BootUp,
    /// Stopped.
    Stopped,
    /// Operational: PDOs run.
    Operational,
    /// Pre-operational: SDO only.
    PreOperational,
}

impl NmtState {
    /// Heartbeat byte.
    pub const fn code(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }
    /// From a heartbeat byte.
    pub const fn from_code(c: u8) -> Option<NmtState> {
        match c {
            0x00 => Some(NmtState::BootUp),
            0x04 => Some(NmtState::Stopped),
            0x05 => Some(NmtState::Operational),
            0x7F => Some(NmtState::PreOperational),
            _ => None,
        }
    }
}

/// NMT commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    /// Start remote node (→ operational).
    Start,
    /// Stop remote node.
    Stop,
    /// Enter pre-operational.
    EnterPreOperational,
    /// Reset node (application and communication).
    ResetNode,
    /// Reset communication.
    ResetCommunication,
}

impl NmtCommand {
    /// Command specifier byte.
    pub const fn code(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }
    /// From a command specifier byte.
    pub const fn from_code(c: u8) -> Option<NmtCommand> {
        match c {
            0x01 => Some(NmtCommand::Start),
            0x02 => Some(NmtCommand::Stop),
            0x80 => Some(NmtCommand::EnterPreOperational),
            0x81 => Some(NmtCommand::ResetNode),
            0x82 => Some(NmtCommand::ResetCommunication),
            _ => None,
        }
    }
}

/// An EMCY message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Emcy {
    /// CiA 301 error code (0x0000 = error reset).
    pub code: u16,
    /// Error register (object 0x1001).
    pub register: u8,
    /// Drive fault bits at the time.
    pub faults: FaultBits,
    /// Drive state code at the time.
    pub state: u8,
}

/// A decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded {
    /// NMT command; `target` 0 = all nodes.
    Nmt {
        /// Command.
        command: NmtCommand,
        /// Node id, 0 = broadcast.
        target: u8,
    },
    /// SYNC.
    Sync,
    /// The master's heartbeat.
    MasterHeartbeat(NmtState),
    /// Heartbeat or boot-up of a node.
    Heartbeat {
        /// Which node.
        node: NodeRole,
        /// Its state.
        state: NmtState,
    },
    /// Emergency of a node.
    Emcy {
        /// Which node.
        node: NodeRole,
        /// Content.
        emcy: Emcy,
    },
    /// SDO request to a node (8 raw bytes; see [`crate::sdo`]).
    SdoRequest {
        /// Which node.
        node: NodeRole,
        /// Payload.
        data: [u8; 8],
    },
    /// SDO response from a node.
    SdoResponse {
        /// Which node.
        node: NodeRole,
        /// Payload.
        data: [u8; 8],
    },
    /// Drive command (RPDO1).
    DriveCommand {
        /// Which drive.
        actuator: Actuator,
        /// Content (force is 0 on classic position/force until RPDO2 arrives).
        command: DriveCommand,
    },
    /// Drive force command (RPDO2, classic position/force).
    DriveForce {
        /// Which drive.
        actuator: Actuator,
        /// Sequence counter (matches RPDO1's).
        seq: u8,
        /// Force feed-forward, 0.1 N.
        force: i32,
    },
    /// Drive feedback (TPDO1).
    DriveFeedback {
        /// Which drive.
        actuator: Actuator,
        /// Content (pressures and faults are 0 on classic until TPDO2 arrives).
        feedback: DriveFeedback,
    },
    /// Drive pressures (TPDO2, classic).
    DrivePressure {
        /// Which drive.
        actuator: Actuator,
        /// Sequence counter (matches TPDO1's).
        seq: u8,
        /// Chamber A, 0.01 bar.
        pressure_a: u16,
        /// Chamber B, 0.01 bar.
        pressure_b: u16,
        /// Fault bits.
        faults: FaultBits,
    },
    /// Sensor/I/O feedback.
    SensorFeedback(SensorFeedback),
    /// Sensor/I/O accelerations (TPDO2), with the channel count the deployment configures.
    SensorAccel(SensorAccel),
    /// Raw control-array channels (TPDO3), the deployment's `array_channels` of them.
    ArrayAccel(ArrayAccel),
    /// I/O command.
    IoCommand(IoCommand),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Entry {
    node: u8,
    role: NodeRole,
    kind: MessageKind,
}

/// Decoder and encoder for one bus.
#[derive(Clone)]
pub struct BusCodec {
    fd: bool,
    mode: CommandMode,
    sync: u16,
    /// COB-ID → 1 + index into `entries` (0 = unknown).
    table: [u8; 0x800],
    entries: [Option<Entry>; 255],
    n_entries: usize,
    roles: [Option<NodeRole>; MAX_NODES],
    ids: [u8; MAX_NODES],
    /// Specimen channels each node's plan configures (sensor/I/O node; 0 for drives).
    channels: [u8; MAX_NODES],
    /// Raw array channels each node's plan configures (sensor/I/O node; 0 for drives).
    array_channels: [u8; MAX_NODES],
    /// Last sequence counter per node and PDO: RPDO1, RPDO2 (master's), TPDO1, TPDO2, TPDO3
    /// (node's). Each direction counts on its own, so a bus monitor decoding both sees no
    /// false stale.
    seq: [[Option<u8>; 5]; MAX_NODES],
    skipped: u64,
    check_sequence: bool,
}

impl core::fmt::Debug for BusCodec {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BusCodec")
            .field("fd", &self.fd)
            .field("mode", &self.mode)
            .finish_non_exhaustive()
    }
}

impl BusCodec {
    /// Builds the table for `bus` from a validated plan.
    pub fn new(bus: &BusPlan, mode: CommandMode, sync_cob_id: u16) -> BusCodec {
        let mut c = BusCodec {
            fd: bus.is_fd(),
            mode,
            sync: sync_cob_id,
            table: [0; 0x800],
            entries: [None; 255],
            n_entries: 0,
            roles: [None; MAX_NODES],
            ids: [0; MAX_NODES],
            channels: [0; MAX_NODES],
            array_channels: [0; MAX_NODES],
            seq: [[None; 5]; MAX_NODES],
            skipped: 0,
            check_sequence: true,
        };
        // Zipping with the per-node arrays takes at most MAX_NODES nodes.
        let per_node = c
            .roles
            .iter_mut()
            .zip(&mut c.ids)
            .zip(c.channels.iter_mut().zip(&mut c.array_channels));
        for (i, (n, ((role, id), (channels, array)))) in bus.nodes.iter().zip(per_node).enumerate()
        {
            *role = Some(n.role);
            *id = n.id.get();
            *channels = n.specimen_channels;
            *array = n.array_channels;
            let node = i as u8;
            let mut add = |cob: u16, kind: MessageKind| {
                if let (Some(entry), Some(slot)) = (
                    c.entries.get_mut(c.n_entries),
                    c.table.get_mut(usize::from(cob)),
                ) {
                    *entry = Some(Entry {
                        node,
                        role: n.role,
                        kind,
                    });
                    c.n_entries += 1;
                    // At most `entries.len()` = 255 entries, so this fits a u8.
                    *slot = c.n_entries as u8;
                }
            };
            add(n.cobs.emcy, MessageKind::Emcy);
            add(n.cobs.heartbeat, MessageKind::Heartbeat);
            add(n.cobs.sdo_tx, MessageKind::SdoResponse);
            add(n.cobs.sdo_rx, MessageKind::SdoRequest);
            match n.role {
                NodeRole::Drive(_) => {
                    add(n.cobs.rpdo[0], MessageKind::DriveCommand);
                    add(n.cobs.tpdo[0], MessageKind::DriveFeedback);
                    if !c.fd {
                        add(n.cobs.tpdo[1], MessageKind::DriveFeedbackPressure);
                        if mode == CommandMode::PositionForce {
                            add(n.cobs.rpdo[1], MessageKind::DriveCommandForce);
                        }
                    }
                }
                NodeRole::SensorIo => {
                    add(n.cobs.rpdo[0], MessageKind::IoCommand);
                    add(n.cobs.tpdo[0], MessageKind::SensorFeedback);
                    add(n.cobs.tpdo[1], MessageKind::SensorAccel);
                    if n.array_channels > 0 {
                        add(n.cobs.tpdo[2], MessageKind::ArrayAccel);
                    }
                }
            }
        }
        c
    }

    /// Turns the stale-sequence check off (the fuzz target and log decoders use it).
    pub fn without_sequence_check(mut self) -> BusCodec {
        self.check_sequence = false;
        self
    }

    /// True for CAN FD.
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// The configured command mode.
    pub fn mode(&self) -> CommandMode {
        self.mode
    }

    /// SYNC COB-ID.
    pub fn sync_cob_id(&self) -> u16 {
        self.sync
    }

    /// Index (0..) on this bus of the node with this role.
    pub fn node_index(&self, role: NodeRole) -> Option<usize> {
        self.roles.iter().position(|r| *r == Some(role))
    }

    /// Frames skipped, as seen from sequence counters that jumped ahead.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Forgets a node's sequence counters (after it reset).
    pub fn reset_sequence(&mut self, role: NodeRole) {
        if let Some(seq) = self.node_index(role).and_then(|i| self.seq.get_mut(i)) {
            *seq = [None; 5];
        }
    }

    fn seq(&mut self, e: Entry, slot: usize, got: u8) -> Result<(), DecodeError> {
        if !self.check_sequence {
            return Ok(());
        }
        // Entries are only made for the first MAX_NODES nodes and `slot` is 0..5, so a cell
        // is always found.
        let Some(cell) = self
            .seq
            .get_mut(usize::from(e.node))
            .and_then(|s| s.get_mut(slot))
        else {
            return Ok(());
        };
        let skipped = check_sequence(e.role, e.kind, *cell, got)?;
        self.skipped += u64::from(skipped);
        *cell = Some(got);
        Ok(())
    }

    /// Decodes one frame. Real-time safe; never panics, whatever the bytes.
    pub fn decode(&mut self, frame: &CanFrame) -> Result<Decoded, DecodeError> {
        let cob = frame.cob_id();
        let b = frame.payload();
        if cob == crate::cob::NMT {
            return match b {
                [cs, target] => match NmtCommand::from_code(*cs) {
                    Some(command) => Ok(Decoded::Nmt {
                        command,
                        target: *target,
                    }),
                    None => Err(DecodeError::UnknownCobId { cob_id: cob }),
                },
                _ => Err(DecodeError::UnknownCobId { cob_id: cob }),
            };
        }
        if cob == self.sync {
            return if b.len() <= 1 {
                Ok(Decoded::Sync)
            } else {
                Err(DecodeError::UnknownCobId { cob_id: cob })
            };
        }
        if cob == 0x700 + u16::from(MASTER_NODE_ID) {
            return match b {
                [s] => NmtState::from_code(*s)
                    .map(Decoded::MasterHeartbeat)
                    .ok_or(DecodeError::UnknownCobId { cob_id: cob }),
                _ => Err(DecodeError::UnknownCobId { cob_id: cob }),
            };
        }
        let slot = self.table.get(usize::from(cob)).copied().unwrap_or(0);
        let e = match slot
            .checked_sub(1)
            .and_then(|i| self.entries.get(usize::from(i)).copied().flatten())
        {
            Some(e) => e,
            None => return Err(DecodeError::UnknownCobId { cob_id: cob }),
        };
        let node = e.role;
        let pdo = matches!(
            e.kind,
            MessageKind::DriveCommand
                | MessageKind::DriveCommandForce
                | MessageKind::DriveFeedback
                | MessageKind::DriveFeedbackPressure
                | MessageKind::SensorFeedback
                | MessageKind::SensorAccel
                | MessageKind::ArrayAccel
                | MessageKind::IoCommand
        );
        // Service frames (NMT, heartbeat, EMCY, SDO) are classic on every bus; PDOs follow the bus.
        let want_fd = pdo && self.fd;
        if frame.is_fd() != want_fd {
            return Err(DecodeError::WrongFormat {
                node,
                message: e.kind,
                expected_fd: want_fd,
            });
        }
        let actuator = match node {
            NodeRole::Drive(a) => Some(a),
            NodeRole::SensorIo => None,
        };
        let wrong = |expected: usize| DecodeError::WrongLength {
            node,
            message: e.kind,
            expected,
            got: b.len(),
        };
        match (e.kind, actuator) {
            (MessageKind::Heartbeat, _) => match b {
                [s] => NmtState::from_code(*s)
                    .map(|state| Decoded::Heartbeat { node, state })
                    .ok_or(DecodeError::OutOfRange {
                        node,
                        field: "heartbeat.state",
                        value: i64::from(*s),
                    }),
                _ => Err(wrong(1)),
            },
            (MessageKind::Emcy, _) => {
                let Ok(&[c0, c1, register, f0, f1, state, _, _]) = <&[u8; 8]>::try_from(b) else {
                    return Err(wrong(8));
                };
                let faults = u16::from_le_bytes([f0, f1]);
                if faults & !FaultBits::DEFINED != 0 {
                    return Err(DecodeError::Reserved {
                        node,
                        field: "emcy.faults",
                        value: u32::from(faults),
                    });
                }
                Ok(Decoded::Emcy {
                    node,
                    emcy: Emcy {
                        code: u16::from_le_bytes([c0, c1]),
                        register,
                        faults: FaultBits(faults),
                        state,
                    },
                })
            }
            (MessageKind::SdoRequest | MessageKind::SdoResponse, _) => {
                let data = <[u8; 8]>::try_from(b).map_err(|_| wrong(8))?;
                Ok(if e.kind == MessageKind::SdoRequest {
                    Decoded::SdoRequest { node, data }
                } else {
                    Decoded::SdoResponse { node, data }
                })
            }
            (MessageKind::DriveCommand, Some(actuator)) => {
                let command = profile::decode_drive_command(node, self.mode, self.fd, b)?;
                self.seq(e, 0, command.seq)?;
                Ok(Decoded::DriveCommand { actuator, command })
            }
            (MessageKind::DriveCommandForce, Some(actuator)) => {
                let (seq, force) = profile::decode_drive_force(node, b)?;
                self.seq(e, 1, seq)?;
                Ok(Decoded::DriveForce {
                    actuator,
                    seq,
                    force,
                })
            }
            (MessageKind::DriveFeedback, Some(actuator)) => {
                let feedback = profile::decode_drive_feedback(node, self.fd, b)?;
                self.seq(e, 2, feedback.seq)?;
                Ok(Decoded::DriveFeedback { actuator, feedback })
            }
            (MessageKind::DriveFeedbackPressure, Some(actuator)) => {
                let (seq, pressure_a, pressure_b, faults) =
                    profile::decode_drive_pressure(node, b)?;
                self.seq(e, 3, seq)?;
                Ok(Decoded::DrivePressure {
                    actuator,
                    seq,
                    pressure_a,
                    pressure_b,
                    faults,
                })
            }
            (MessageKind::SensorFeedback, None) => {
                let s = profile::decode_sensor_feedback(node, b)?;
                self.seq(e, 2, s.seq)?;
                Ok(Decoded::SensorFeedback(s))
            }
            (MessageKind::SensorAccel, None) => {
                let s = profile::decode_sensor_accel(node, b)?;
                let configured = self.channels.get(usize::from(e.node)).copied().unwrap_or(0);
                if s.channels != configured {
                    return Err(DecodeError::NotAsConfigured {
                        node,
                        field: "channels",
                        configured: i64::from(configured),
                        got: i64::from(s.channels),
                    });
                }
                self.seq(e, 3, s.seq)?;
                Ok(Decoded::SensorAccel(s))
            }
            (MessageKind::ArrayAccel, None) => {
                let configured = self
                    .array_channels
                    .get(usize::from(e.node))
                    .copied()
                    .unwrap_or(0);
                let a = profile::decode_array_accel(node, b, configured)?;
                self.seq(e, 4, a.seq)?;
                Ok(Decoded::ArrayAccel(a))
            }
            (MessageKind::IoCommand, None) => {
                let c = profile::decode_io_command(node, b)?;
                self.seq(e, 0, c.seq)?;
                Ok(Decoded::IoCommand(c))
            }
            _ => Err(DecodeError::UnknownCobId { cob_id: cob }),
        }
    }
}

/// NMT command frame (`target` 0 = all nodes).
pub fn nmt_frame(command: NmtCommand, target: u8) -> CanFrame {
    CanFrame::classic_masked(crate::cob::NMT, &[command.code(), target])
}

/// SYNC frame (no counter).
pub fn sync_frame(cob_id: u16) -> CanFrame {
    CanFrame::classic_masked(cob_id, &[])
}

/// Heartbeat frame of `node` (or of the master with [`MASTER_NODE_ID`]).
pub fn heartbeat_frame(heartbeat_cob: u16, state: NmtState) -> CanFrame {
    CanFrame::classic_masked(heartbeat_cob, &[state.code()])
}

/// Master heartbeat frame.
pub fn master_heartbeat_frame(state: NmtState) -> CanFrame {
    heartbeat_frame(0x700 + u16::from(MASTER_NODE_ID), state)
}

/// EMCY frame.
pub fn emcy_frame(emcy_cob: u16, e: &Emcy) -> CanFrame {
    let c = e.code.to_le_bytes();
    let f = e.faults.0.to_le_bytes();
    CanFrame::classic_masked(
        emcy_cob,
        &[c[0], c[1], e.register, f[0], f[1], e.state, 0, 0],
    )
}

/// Node id as used on the wire, for NMT targets.
pub fn nmt_target(id: NodeId) -> u8 {
    id.get()
}
