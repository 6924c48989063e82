//! The runtime's lifecycle: unconfigured → commissioning → inactive → pressurising → homing →
//! running → stopping → depressurised → finalized, with the fault state as the end of an
//! emergency stop. What each state asks of the drives (CiA 408) and of the power unit.

use shaketable_canbus::profile::{DriveTarget, IoOutputs};

/// Lifecycle state. The discriminant is the code written to telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum State {
    /// Configuration read, no bus traffic yet.
    Unconfigured = 0,
    /// SDO commissioning of every node, then NMT start (outside the cycle).
    Commissioning = 1,
    /// Drives and sensors read, valves held, power unit off, dump valve open.
    Inactive = 2,
    /// Power unit's low-pressure stage, then the high stage; drives holding.
    Pressurising = 3,
    /// Slow ramp from the rest pose to home; drives active.
    Homing = 4,
    /// Following the profile (pause slows its clock to zero).
    Running = 5,
    /// Ramp to home at limited velocity (end of profile, abort, signal, controlled stop).
    Stopping = 6,
    /// Power unit off, dump valve open, drives holding then disabled.
    Depressurised = 7,
    /// Done; the loop ends.
    Finalized = 8,
    /// Emergency stop: valves to their safe position, drives holding, dump valve open.
    Fault = 9,
}

/// All states, in code order.
pub const STATES: [State; 10] = [
    State::Unconfigured,
    State::Commissioning,
    State::Inactive,
    State::Pressurising,
    State::Homing,
    State::Running,
    State::Stopping,
    State::Depressurised,
    State::Finalized,
    State::Fault,
];

impl State {
    /// Name for logs and reports.
    pub const fn name(self) -> &'static str {
        match self {
            State::Unconfigured => "unconfigured",
            State::Commissioning => "commissioning",
            State::Inactive => "inactive",
            State::Pressurising => "pressurising",
            State::Homing => "homing",
            State::Running => "running",
            State::Stopping => "stopping",
            State::Depressurised => "depressurised",
            State::Finalized => "finalized",
            State::Fault => "fault",
        }
    }

    /// From the telemetry code.
    pub fn from_code(c: u8) -> Option<State> {
        STATES.get(usize::from(c)).copied()
    }

    /// The CiA 408 state the drives are asked for.
    pub(crate) const fn drive_target(self) -> DriveTarget {
        match self {
            State::Unconfigured | State::Commissioning | State::Finalized => DriveTarget::Init,
            State::Inactive | State::Pressurising | State::Fault => DriveTarget::Hold,
            State::Homing | State::Running | State::Stopping => DriveTarget::Active,
            State::Depressurised => DriveTarget::Hold,
        }
    }

    /// True while the table may move under control (the controller runs).
    pub(crate) const fn controlled(self) -> bool {
        matches!(self, State::Homing | State::Running | State::Stopping)
    }

    /// True once the power unit has been asked for pressure and until it is switched off.
    pub(crate) const fn pressurised(self) -> bool {
        matches!(self, State::Homing | State::Running | State::Stopping)
    }
}

impl core::fmt::Display for State {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Power-unit outputs for a state; `high` = the high-pressure stage is due.
pub(crate) const fn io_outputs(state: State, high: bool) -> IoOutputs {
    let low = IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::DUMP_VALVE_CLOSED;
    IoOutputs(match state {
        State::Pressurising if !high => low,
        State::Pressurising | State::Homing | State::Running | State::Stopping => {
            low | IoOutputs::HIGH_PRESSURE_STAGE
        }
        // De-energised: stages off, dump valve open (its fail-safe position).
        _ => 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for s in STATES {
            assert_eq!(State::from_code(s as u8), Some(s));
        }
        assert_eq!(State::from_code(10), None);
    }

    #[test]
    fn dump_valve_is_open_outside_the_pressurised_states() {
        for s in STATES {
            let o = io_outputs(s, true);
            let closed = o.0 & IoOutputs::DUMP_VALVE_CLOSED != 0;
            assert_eq!(closed, s.pressurised() || s == State::Pressurising, "{s}");
        }
    }
}
