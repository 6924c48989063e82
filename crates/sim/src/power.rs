//! The hydraulic power unit and the valves' fault states behind both simulated tables: the
//! supply pressure at the valves as a first-order state (the accumulator), charged by the
//! pump while a pressure stage is energised and the dump valve shut, vented to tank by the
//! dump valve when it is de-energised (its fail-safe position), draining slowly when the
//! pump stops with the dump valve shut; each actuator's pilot-operated check valves
//! (load-holding valves between servo valve and cylinder), piloted by the supply, which
//! block both chamber lines once the supply falls below their pilot pressure; and servo
//! valves jammed open (fault injection).
//!
//! The check valves are what stops an actuator whose servo valve jams open: the dump valve
//! alone only takes the supply away, and with its spool open both chambers then drain to
//! tank, so the actuator's load drives it to its end stop.
//!
//! The time constants are those of a rig's accumulator circuit: the pump refills in tens of
//! milliseconds, the dump valve vents the accumulator through its orifice in about a tenth
//! of a second, a stopped pump leaves the valves' consumption and leakage draining it over
//! a few tenths. Allocation-free.

/// Pump and accumulator refilling the supply, s.
pub(crate) const CHARGE_TAU_S: f64 = 0.05;
/// The open dump valve venting the supply to tank, s.
pub(crate) const DUMP_TAU_S: f64 = 0.1;
/// A pump that stopped delivering with the dump valve shut: the accumulator drains into the
/// valves' consumption and leakage, s.
pub(crate) const LOST_TAU_S: f64 = 0.3;
/// Pump off (de-energised) with the dump valve shut: leakage only, s.
pub(crate) const IDLE_TAU_S: f64 = 10.0;
/// Supply pressure below which the pilot-operated check valves close, fraction of the
/// nominal supply (they open again above it).
pub(crate) const PILOT_FRACTION: f64 = 0.25;

/// The power unit's state and the valves' jams.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PowerUnit {
    /// Pressure the pump holds, Pa.
    nominal: f64,
    /// Tank (return) pressure, Pa.
    tank: f64,
    /// Supply pressure at the valves now, Pa.
    pressure: f64,
    /// A pressure stage energised.
    pump: bool,
    /// Dump valve energised shut.
    dump_closed: bool,
    /// The pump stopped delivering (fault injection).
    lost: bool,
    /// Valves jammed at a spool position (fault injection), S1…T3.
    stuck: [Option<f64>; 6],
}

impl PowerUnit {
    /// Charged to `nominal`, pump running and dump valve shut until told otherwise (a plant
    /// that nobody drives keeps its supply, as the plants did before this model).
    pub(crate) fn new(nominal: f64, tank: f64) -> Self {
        PowerUnit {
            nominal,
            tank,
            pressure: nominal,
            pump: true,
            dump_closed: true,
            lost: false,
            stuck: [None; 6],
        }
    }

    /// The I/O node's outputs.
    pub(crate) fn set_outputs(&mut self, pump: bool, dump_closed: bool) {
        self.pump = pump;
        self.dump_closed = dump_closed;
    }

    /// The pump stops delivering.
    pub(crate) fn lose(&mut self) {
        self.lost = true;
    }

    /// Valve `i` jams at `spool`.
    pub(crate) fn stick(&mut self, i: usize, spool: f64) {
        if let Some(s) = self.stuck.get_mut(i) {
            *s = Some(if spool.is_finite() {
                spool.clamp(-1.0, 1.0)
            } else {
                0.0
            });
        }
    }

    /// The opening valve `i` meters at under command `u`: a jammed spool's position, and
    /// none while the check valves block the chamber lines (below the pilot pressure).
    pub(crate) fn spool(&self, i: usize, u: f64) -> f64 {
        if self.blocked() {
            return 0.0;
        }
        self.stuck.get(i).copied().flatten().unwrap_or(u)
    }

    /// The pilot-operated check valves are closed.
    pub(crate) fn blocked(&self) -> bool {
        self.pressure < PILOT_FRACTION * self.nominal
    }

    /// Advances the supply by `dt`; returns the supply pressure at the valves, Pa.
    pub(crate) fn step(&mut self, dt: f64) -> f64 {
        let (target, tau) = if !self.dump_closed {
            (self.tank, DUMP_TAU_S)
        } else if self.lost {
            (self.tank, LOST_TAU_S)
        } else if self.pump {
            (self.nominal, CHARGE_TAU_S)
        } else {
            (self.tank, IDLE_TAU_S)
        };
        if dt.is_finite() && dt > 0.0 {
            self.pressure += (target - self.pressure) * (1.0 - (-dt / tau).exp());
        }
        self.pressure = self.pressure.max(self.tank);
        self.pressure
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The open dump valve vents the supply with its time constant: e⁻¹ of the way after
    /// τ, within 1 % of tank after 5 τ; the pump refills it.
    #[test]
    fn the_dump_valve_vents_the_supply_with_its_time_constant() {
        let (ps, pt) = (21e6, 0.3e6);
        let mut p = PowerUnit::new(ps, pt);
        p.set_outputs(false, false);
        let mut t = 0.0;
        let dt = 1e-3;
        let mut at_tau = 0.0;
        while t < 5.0 * DUMP_TAU_S - 1e-9 {
            let now = p.step(dt);
            t += dt;
            if (t - DUMP_TAU_S).abs() < 0.5 * dt {
                at_tau = now;
            }
        }
        let expect = pt + (ps - pt) * (-1.0f64).exp();
        assert!(
            (at_tau - expect).abs() < 0.01 * (ps - pt),
            "{at_tau} vs {expect}"
        );
        assert!(p.step(0.0) - pt < 0.01 * (ps - pt));
        p.set_outputs(true, true);
        for _ in 0..500 {
            p.step(dt);
        }
        assert!((p.step(0.0) - ps).abs() < 1e3);
        p.stick(2, 0.4);
        assert_eq!((p.spool(2, -1.0), p.spool(1, -1.0)), (0.4, -1.0));
        // Vented below the pilot pressure, the check valves block even the jammed valve.
        p.set_outputs(false, false);
        for _ in 0..200 {
            p.step(dt);
        }
        assert!(p.blocked());
        assert_eq!((p.spool(2, -1.0), p.spool(1, -1.0)), (0.0, 0.0));
    }
}
