//! The CiA device profiles the standard profile speaks, as code: CiA 408 (fluid power
//! valves: control word, status word as flags, device and control modes, spool set-point
//! scaling), and the objects of CiA 406 (encoders) and CiA 401 (generic I/O) it reads.
//!
//! CiA 408's device state machine, as the master sees it in the status word 0x6041 (bits
//! 3..0 = R M H D; R is "ready", 0 in every fault state):
//!
//! | state          | R M H D | reached by                                   |
//! |----------------|---------|----------------------------------------------|
//! | NOT_READY      | 0 0 0 0 | power-on, self test (also FAULT_INIT)         |
//! | INIT           | 1 0 0 0 | self test passed; control word D H M = 0      |
//! | DISABLED       | 1 0 0 1 | control word D                                |
//! | HOLD           | 1 0 1 1 | control word D H                              |
//! | ACTIVE         | 1 1 1 1 | control word D H M                            |
//! | FAULT_DISABLED | 0 0 0 1 | a fault in DISABLED, or after the reaction    |
//! | FAULT_HOLD     | 0 0 1 1 | a fault whose reaction holds the spool        |
//! | FAULT_REACTION | 0 1 1 1 | a fault in ACTIVE: the device's own reaction  |
//!
//! A fault state is left by a rising edge of the control word's R bit (bit 3) once the cause
//! is gone. Status word bits 9 (ramp running), 10 (limit touched) and 11 (control deviation)
//! are reported as [`StatusFlags`].
//!
//! Real-time: everything here is `const` or allocation-free; the module denies `unwrap`,
//! `expect` and indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use core::fmt;

use crate::profile::{DriveState, DriveTarget};

/// An object address (index, sub-index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Obj {
    /// Index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
}

impl Obj {
    /// `index:sub`.
    pub const fn new(index: u16, sub: u8) -> Obj {
        Obj { index, sub }
    }
}

impl fmt::Display for Obj {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X}:{:02X}", self.index, self.sub)
    }
}

// --- CiA 301 communication objects ------------------------------------------------------------

/// Device type (U32): low 16 bits the device profile number, high 16 additional information.
pub const DEVICE_TYPE: Obj = Obj::new(0x1000, 0);
/// Error register (U8).
pub const ERROR_REGISTER: Obj = Obj::new(0x1001, 0);
/// COB-ID SYNC (U32).
pub const COB_ID_SYNC: Obj = Obj::new(0x1005, 0);
/// Manufacturer device name (VISIBLE_STRING).
pub const DEVICE_NAME: Obj = Obj::new(0x1008, 0);
/// Consumer heartbeat time (ARRAY of U32: node id in bits 16..24, time in ms in 0..16).
pub const CONSUMER_HEARTBEAT: u16 = 0x1016;
/// Producer heartbeat time (U16, ms).
pub const PRODUCER_HEARTBEAT: Obj = Obj::new(0x1017, 0);
/// Identity object (RECORD).
pub const IDENTITY: u16 = 0x1018;
/// Identity: vendor id.
pub const VENDOR_ID: Obj = Obj::new(0x1018, 1);
/// Identity: product code.
pub const PRODUCT_CODE: Obj = Obj::new(0x1018, 2);
/// Identity: revision number.
pub const REVISION: Obj = Obj::new(0x1018, 3);
/// Identity: serial number.
pub const SERIAL: Obj = Obj::new(0x1018, 4);
/// Synchronous counter overflow value (U8; 0 = SYNC without counter).
pub const SYNC_COUNTER_OVERFLOW: Obj = Obj::new(0x1019, 0);
/// First RPDO communication parameter record.
pub const RPDO_COMM: u16 = 0x1400;
/// First RPDO mapping record.
pub const RPDO_MAP: u16 = 0x1600;
/// First TPDO communication parameter record.
pub const TPDO_COMM: u16 = 0x1800;
/// First TPDO mapping record.
pub const TPDO_MAP: u16 = 0x1A00;
/// PDO COB-ID bit 31: the PDO does not exist / is not valid.
pub const PDO_INVALID: u32 = 1 << 31;
/// Transmission type: synchronous, every SYNC.
pub const TRANSMISSION_SYNC_EVERY: u8 = 1;
/// Transmission type: event-driven, manufacturer-specific.
pub const TRANSMISSION_EVENT_MANUFACTURER: u8 = 254;
/// Transmission type: event-driven, device-profile-specific.
pub const TRANSMISSION_EVENT_PROFILE: u8 = 255;

// --- device profiles --------------------------------------------------------------------------

/// CiA 408 (fluid power technology: proportional valves and hydrostatic transmissions).
pub const PROFILE_VALVE: u16 = 408;
/// CiA 406 (encoders).
pub const PROFILE_ENCODER: u16 = 406;
/// CiA 401 (generic I/O modules).
pub const PROFILE_IO: u16 = 401;
/// CiA 404 (measuring devices and closed-loop controllers).
pub const PROFILE_MEASURING: u16 = 404;

/// CiA 408 control word (U16).
pub const CONTROL_WORD: Obj = Obj::new(0x6040, 0);
/// CiA 408 status word (U16).
pub const STATUS_WORD: Obj = Obj::new(0x6041, 0);
/// CiA 408 device mode (I8): 1 = set-point input via the bus.
pub const DEVICE_MODE: Obj = Obj::new(0x6042, 0);
/// CiA 408 control mode (I8): the valve's control structure.
pub const CONTROL_MODE: Obj = Obj::new(0x6043, 0);
/// CiA 408 spool position set-point (I16, [`SPOOL_FULL_SCALE`] = 100 %).
pub const SPOOL_SET_POINT: Obj = Obj::new(0x6300, 1);
/// CiA 408 spool position actual value (I16).
pub const SPOOL_ACTUAL: Obj = Obj::new(0x6301, 1);
/// CiA 408 spool position hold set-point (I16): the spool's set-point in HOLD.
pub const SPOOL_HOLD_SET_POINT: Obj = Obj::new(0x6314, 1);
/// CiA 408 pressure set-point (I16).
pub const PRESSURE_SET_POINT: Obj = Obj::new(0x6380, 1);
/// CiA 408 pressure actual value (I16).
pub const PRESSURE_ACTUAL: Obj = Obj::new(0x6381, 1);
/// CiA 408 axis position set-point (I32; valves with an axis controller).
pub const AXIS_POSITION_SET_POINT: Obj = Obj::new(0x6600, 1);
/// CiA 408 axis position actual value (I32).
pub const AXIS_POSITION_ACTUAL: Obj = Obj::new(0x6601, 1);
/// CiA 406 position value (U32).
pub const ENCODER_POSITION: Obj = Obj::new(0x6004, 0);
/// CiA 401 read input 8-bit, first group (U8).
pub const DIGITAL_INPUTS_8: Obj = Obj::new(0x6000, 1);
/// CiA 401 write output 8-bit, first group (U8).
pub const DIGITAL_OUTPUTS_8: Obj = Obj::new(0x6200, 1);
/// CiA 401 read analogue input 16-bit: sub-index n is input n (I16).
pub const ANALOGUE_INPUTS_16: u16 = 0x6401;

/// Device mode "set-point input via the bus" (0x6042 = 1).
pub const DEVICE_MODE_BUS: i8 = 1;
/// Control mode "spool position control, open loop" (0x6043 = 1).
pub const CONTROL_MODE_SPOOL_OPEN_LOOP: i8 = 1;
/// Control mode "spool position control, closed loop" (0x6043 = 2).
pub const CONTROL_MODE_SPOOL_CLOSED_LOOP: i8 = 2;
/// Spool set-point and actual value of 100 % opening (CiA 408 scaling: 0x4000).
pub const SPOOL_FULL_SCALE: i16 = 16_384;

/// The state machine's name for a [`ControlMode`] value, for messages.
pub const fn control_mode_name(mode: i8) -> &'static str {
    match mode {
        1 => "spool position control, open loop",
        2 => "spool position control, closed loop",
        3 => "pressure control, open loop",
        4 => "pressure control, closed loop",
        5 => "p/Q control",
        _ => "other control mode",
    }
}

// --- control word -----------------------------------------------------------------------------

/// CiA 408 control word 0x6040 as a master writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct ControlWord(pub u16);

impl ControlWord {
    /// D: leave INIT for DISABLED.
    pub const D: u16 = 1 << 0;
    /// H: HOLD.
    pub const H: u16 = 1 << 1;
    /// M: ACTIVE (device mode active).
    pub const M: u16 = 1 << 2;
    /// R: reset fault, on its rising edge.
    pub const R: u16 = 1 << 3;

    /// The control word that asks for `target`, with the reset bit as given.
    pub const fn for_target(target: DriveTarget, reset: bool) -> ControlWord {
        let bits = match target {
            DriveTarget::Init => 0,
            DriveTarget::Disabled => Self::D,
            DriveTarget::Hold => Self::D | Self::H,
            DriveTarget::Active => Self::D | Self::H | Self::M,
        };
        ControlWord(if reset { bits | Self::R } else { bits })
    }

    /// The state these bits ask for (CiA 408: D H M = 000 INIT, xx1 DISABLED, x11 HOLD, 111
    /// ACTIVE; M without H asks for DISABLED).
    pub const fn target(self) -> DriveTarget {
        let d = self.0 & Self::D != 0;
        let h = self.0 & Self::H != 0;
        let m = self.0 & Self::M != 0;
        match (d, h, m) {
            (true, true, true) => DriveTarget::Active,
            (true, true, false) => DriveTarget::Hold,
            (true, false, _) => DriveTarget::Disabled,
            (false, _, _) => DriveTarget::Init,
        }
    }

    /// The reset-fault bit.
    pub const fn reset(self) -> bool {
        self.0 & Self::R != 0
    }
}

// --- status word ------------------------------------------------------------------------------

/// A CiA 408 device state, as decoded from the status word's flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ValveState {
    /// Self test after power-on or reset (also FAULT_INIT: same flags).
    NotReady,
    /// Ready, waiting for D.
    Init,
    /// Electronics on, spool in its fail-safe position.
    Disabled,
    /// Spool at the hold set-point (0x6314).
    Hold,
    /// Following the set-point.
    Active,
    /// Fault with the spool in its fail-safe position.
    FaultDisabled,
    /// Fault with the spool at the hold set-point.
    FaultHold,
    /// The device's own fault reaction is running.
    FaultReaction,
}

impl ValveState {
    /// Every state, in the table's order.
    pub const ALL: [ValveState; 8] = [
        ValveState::NotReady,
        ValveState::Init,
        ValveState::Disabled,
        ValveState::Hold,
        ValveState::Active,
        ValveState::FaultDisabled,
        ValveState::FaultHold,
        ValveState::FaultReaction,
    ];

    /// Bits 3..0 (R M H D) of the status word in this state.
    pub const fn flags(self) -> u16 {
        match self {
            ValveState::NotReady => 0b0000,
            ValveState::Init => 0b1000,
            ValveState::Disabled => 0b1001,
            ValveState::Hold => 0b1011,
            ValveState::Active => 0b1111,
            ValveState::FaultDisabled => 0b0001,
            ValveState::FaultHold => 0b0011,
            ValveState::FaultReaction => 0b0111,
        }
    }

    /// The state of bits 3..0, or `None` for a combination CiA 408 does not define (1010,
    /// 1100, 1101, 1110, 0010, 0100, 0101, 0110).
    pub const fn from_flags(bits: u16) -> Option<ValveState> {
        match bits & 0xF {
            0b0000 => Some(ValveState::NotReady),
            0b1000 => Some(ValveState::Init),
            0b1001 => Some(ValveState::Disabled),
            0b1011 => Some(ValveState::Hold),
            0b1111 => Some(ValveState::Active),
            0b0001 => Some(ValveState::FaultDisabled),
            0b0011 => Some(ValveState::FaultHold),
            0b0111 => Some(ValveState::FaultReaction),
            _ => None,
        }
    }

    /// A fault state (R = 0 with D set).
    pub const fn is_fault(self) -> bool {
        matches!(
            self,
            ValveState::FaultDisabled | ValveState::FaultHold | ValveState::FaultReaction
        )
    }

    /// The controller's drive state for this valve state (the engine's vocabulary, shared
    /// with the project's own profile).
    pub const fn drive_state(self) -> DriveState {
        match self {
            ValveState::NotReady => DriveState::NotReady,
            ValveState::Init => DriveState::Init,
            ValveState::Disabled => DriveState::Disabled,
            ValveState::Hold => DriveState::Hold,
            ValveState::Active => DriveState::Active,
            ValveState::FaultDisabled => DriveState::Fault,
            ValveState::FaultHold => DriveState::FaultHold,
            ValveState::FaultReaction => DriveState::FaultReaction,
        }
    }

    /// CiA 408's name.
    pub const fn name(self) -> &'static str {
        match self {
            ValveState::NotReady => "NOT_READY",
            ValveState::Init => "INIT",
            ValveState::Disabled => "DISABLED",
            ValveState::Hold => "HOLD",
            ValveState::Active => "ACTIVE",
            ValveState::FaultDisabled => "FAULT_DISABLED",
            ValveState::FaultHold => "FAULT_HOLD",
            ValveState::FaultReaction => "FAULT_REACTION",
        }
    }

    /// The state a device in `self` goes to for control word `cw` when the previous control
    /// word was `prev` and `fault_active` says whether a fault cause is still present (the
    /// transitions a conforming device makes; the simulated valves use it, the master's tests
    /// check against it). Fault states are left only by R's rising edge with the cause gone,
    /// to DISABLED; FAULT_REACTION ends in FAULT_HOLD by the device's own timing
    /// ([`ValveState::reaction_done`]).
    pub const fn next(self, cw: ControlWord, prev: ControlWord, fault_active: bool) -> ValveState {
        if fault_active && !self.is_fault() && !matches!(self, ValveState::NotReady) {
            return match self {
                ValveState::Active => ValveState::FaultReaction,
                ValveState::Hold => ValveState::FaultHold,
                _ => ValveState::FaultDisabled,
            };
        }
        if self.is_fault() {
            let edge = cw.reset() && !prev.reset();
            return if edge && !fault_active && !matches!(self, ValveState::FaultReaction) {
                ValveState::Disabled
            } else {
                self
            };
        }
        match (self, cw.target()) {
            (ValveState::NotReady, _) => ValveState::NotReady,
            (_, DriveTarget::Init) => ValveState::Init,
            (_, DriveTarget::Disabled) => ValveState::Disabled,
            (_, DriveTarget::Hold) => ValveState::Hold,
            // ACTIVE only from HOLD or ACTIVE (CiA 408: HOLD → ACTIVE); from INIT or
            // DISABLED the device goes through HOLD first.
            (ValveState::Hold | ValveState::Active, DriveTarget::Active) => ValveState::Active,
            (_, DriveTarget::Active) => ValveState::Hold,
        }
    }

    /// Where FAULT_REACTION ends once the device's reaction is done.
    pub const fn reaction_done(self) -> ValveState {
        match self {
            ValveState::FaultReaction => ValveState::FaultHold,
            s => s,
        }
    }
}

impl fmt::Display for ValveState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The status word's other CiA 408 flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct StatusFlags(pub u16);

impl StatusFlags {
    /// Bit 4: local mode (the device follows a local control word, not the bus).
    pub const LOCAL: u16 = 1 << 4;
    /// Bit 9: a set-point ramp is running.
    pub const RAMP_RUNNING: u16 = 1 << 9;
    /// Bit 10: a limit was touched (set-point limited).
    pub const LIMIT_TOUCHED: u16 = 1 << 10;
    /// Bit 11: control deviation (the device's own monitor).
    pub const CONTROL_DEVIATION: u16 = 1 << 11;
    /// The flags reported.
    pub const REPORTED: u16 =
        Self::LOCAL | Self::RAMP_RUNNING | Self::LIMIT_TOUCHED | Self::CONTROL_DEVIATION;

    /// Bit test.
    pub const fn has(self, bit: u16) -> bool {
        self.0 & bit != 0
    }
}

/// A decoded status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StatusWord {
    /// The state, or `None` for flags CiA 408 does not define.
    pub state: Option<ValveState>,
    /// Bits 4, 9, 10, 11.
    pub flags: StatusFlags,
    /// The raw word.
    pub raw: u16,
}

impl StatusWord {
    /// Decodes a status word (every bit pattern decodes; undefined state flags give `None`,
    /// which the master treats as a fault).
    pub const fn decode(raw: u16) -> StatusWord {
        StatusWord {
            state: ValveState::from_flags(raw),
            flags: StatusFlags(raw & StatusFlags::REPORTED),
            raw,
        }
    }

    /// The word a device in `state` with `flags` sends.
    pub const fn encode(state: ValveState, flags: StatusFlags) -> u16 {
        state.flags() | (flags.0 & StatusFlags::REPORTED)
    }
}

/// Spool fraction (−1..1) to a CiA 408 set-point count, rounded and clamped to ±100 %.
pub fn spool_counts(fraction: f64, full_scale: i16) -> i16 {
    let fs = f64::from(full_scale);
    let v = if fraction.is_finite() { fraction } else { 0.0 };
    (v * fs).round().clamp(-fs, fs) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_round_trip_and_undefined_patterns() {
        for s in ValveState::ALL {
            assert_eq!(ValveState::from_flags(s.flags()), Some(s));
        }
        let defined = ValveState::ALL.map(ValveState::flags);
        for bits in 0..16u16 {
            assert_eq!(
                ValveState::from_flags(bits).is_some(),
                defined.contains(&bits)
            );
        }
    }

    #[test]
    fn control_word_targets() {
        for t in [
            DriveTarget::Init,
            DriveTarget::Disabled,
            DriveTarget::Hold,
            DriveTarget::Active,
        ] {
            assert_eq!(ControlWord::for_target(t, false).target(), t);
            assert!(ControlWord::for_target(t, true).reset());
        }
        assert_eq!(
            ControlWord(ControlWord::D | ControlWord::M).target(),
            DriveTarget::Disabled
        );
    }

    #[test]
    fn faults_leave_only_on_reset_edge() {
        let active = ControlWord::for_target(DriveTarget::Active, false);
        let reset = ControlWord::for_target(DriveTarget::Disabled, true);
        let dis = ControlWord::for_target(DriveTarget::Disabled, false);
        assert_eq!(
            ValveState::Active.next(active, active, true),
            ValveState::FaultReaction
        );
        assert_eq!(
            ValveState::Hold.next(active, active, true),
            ValveState::FaultHold
        );
        assert_eq!(
            ValveState::Disabled.next(dis, dis, true),
            ValveState::FaultDisabled
        );
        // Cause present: R edge does nothing.
        assert_eq!(
            ValveState::FaultHold.next(reset, dis, true),
            ValveState::FaultHold
        );
        // Cause gone, R held (no edge): stays.
        assert_eq!(
            ValveState::FaultHold.next(reset, reset, false),
            ValveState::FaultHold
        );
        // Edge with the cause gone.
        assert_eq!(
            ValveState::FaultHold.next(reset, dis, false),
            ValveState::Disabled
        );
        assert_eq!(
            ValveState::FaultReaction.reaction_done(),
            ValveState::FaultHold
        );
        // INIT → ACTIVE goes through HOLD.
        assert_eq!(ValveState::Init.next(active, dis, false), ValveState::Hold);
        assert_eq!(
            ValveState::Hold.next(active, active, false),
            ValveState::Active
        );
    }

    #[test]
    fn status_word_bits() {
        let w = StatusWord::decode(0x0E0F);
        assert_eq!(w.state, Some(ValveState::Active));
        assert!(w.flags.has(StatusFlags::RAMP_RUNNING));
        assert!(w.flags.has(StatusFlags::LIMIT_TOUCHED));
        assert!(w.flags.has(StatusFlags::CONTROL_DEVIATION));
        assert_eq!(StatusWord::decode(0x000A).state, None);
        assert_eq!(
            StatusWord::encode(
                ValveState::FaultHold,
                StatusFlags(StatusFlags::CONTROL_DEVIATION)
            ),
            0x0803
        );
    }

    #[test]
    fn spool_scaling() {
        assert_eq!(spool_counts(1.0, SPOOL_FULL_SCALE), 16_384);
        assert_eq!(spool_counts(-2.0, SPOOL_FULL_SCALE), -16_384);
        assert_eq!(spool_counts(f64::NAN, SPOOL_FULL_SCALE), 0);
        assert_eq!(spool_counts(0.5, SPOOL_FULL_SCALE), 8192);
    }
}
