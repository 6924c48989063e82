//! Hydraulic actuator model for the simulated plant: a four-way servo valve with
//! second-order spool dynamics and saturation, the turbulent orifice law on each metering
//! edge with supply and tank pressure, chamber compressibility with stroke-dependent
//! volumes, internal and external leakage, Coulomb + viscous friction and end stops; an
//! RK4 integrator with fixed sub-steps that stays stable at the controller's rate.
//!
//! Pressures are absolute, Pa; the spool position and command are normalised to the rated
//! opening (±1). Every method is allocation-free and never panics.

#[cfg(feature = "std")]
pub mod config;
mod plant;

pub use plant::{Plant, PlantError, PlantState};

use crate::{Real, Vector6};
use shaketable_kinematics::Table;

/// Parameters shared by all six actuators: the power unit and the oil.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supply {
    /// Supply pressure p_s at the valves, Pa.
    pub supply_pressure: Real,
    /// Tank (return) pressure p_t at the valves, Pa.
    pub tank_pressure: Real,
    /// Effective bulk modulus β of oil, hoses and cylinder walls, Pa.
    pub bulk_modulus: Real,
    /// Below this pressure drop an orifice's flow turns from turbulent (∝ √Δp) to laminar
    /// (∝ Δp): keeps the flow's slope finite at Δp = 0, Pa.
    pub laminar_transition: Real,
    /// Lowest chamber pressure (cavitation clamp), Pa.
    pub min_pressure: Real,
    /// Cross-port relief pressure: the highest chamber pressure, Pa.
    pub relief_pressure: Real,
}

/// Parameters of one cylinder with its servo valve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    /// Piston area on the cap side A (extension chamber), m².
    pub area_a: Real,
    /// Piston area on the rod side B (retraction chamber), m².
    pub area_b: Real,
    /// Dead volume of chamber A at the shortest length (hoses, manifold), m³.
    pub dead_volume_a: Real,
    /// Dead volume of chamber B at the longest length, m³.
    pub dead_volume_b: Real,
    /// Length between joint centres at the retracted end stop, m.
    pub length_min: Real,
    /// Length between joint centres at the extended end stop, m.
    pub length_max: Real,
    /// Orifice coefficient of each metering edge at full opening: Q = K·x·√Δp, m³/(s·√Pa).
    pub orifice: Real,
    /// Spool natural frequency ω_v, rad/s.
    pub spool_frequency: Real,
    /// Spool damping ratio ζ_v.
    pub spool_damping: Real,
    /// Leakage across the piston A → B, m³/(s·Pa).
    pub internal_leakage: Real,
    /// Leakage of each chamber to drain, m³/(s·Pa).
    pub external_leakage: Real,
    /// Coulomb friction force, N.
    pub coulomb_friction: Real,
    /// Velocity over which the Coulomb force builds up (tanh), m/s.
    pub friction_velocity: Real,
    /// Viscous friction coefficient, N·s/m.
    pub viscous_friction: Real,
    /// End-stop contact stiffness, N/m.
    pub stop_stiffness: Real,
    /// End-stop contact damping, N·s/m.
    pub stop_damping: Real,
}

/// State of one cylinder's hydraulics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderState {
    /// Spool position, normalised (±1 = fully open).
    pub spool: Real,
    /// Spool velocity, 1/s.
    pub spool_rate: Real,
    /// Chamber A pressure, Pa.
    pub pressure_a: Real,
    /// Chamber B pressure, Pa.
    pub pressure_b: Real,
}

/// How the piston moves over one integration step: length at its start and a constant rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PistonMotion {
    /// Length between joint centres at the start of the step, m.
    pub length: Real,
    /// Rate l̇ over the step, m/s.
    pub rate: Real,
}

/// Time derivative of a [`CylinderState`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderRates {
    /// d(spool)/dt.
    pub spool: Real,
    /// d(spool rate)/dt.
    pub spool_rate: Real,
    /// dp_A/dt, Pa/s.
    pub pressure_a: Real,
    /// dp_B/dt, Pa/s.
    pub pressure_b: Real,
}

/// Flows of one cylinder at a state, m³/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flows {
    /// Valve flow into chamber A (negative: out of A to tank).
    pub valve_a: Real,
    /// Valve flow into chamber B.
    pub valve_b: Real,
    /// Leakage A → B.
    pub internal: Real,
    /// Leakage out of A and out of B to drain.
    pub external: [Real; 2],
}

/// Spool opening that passes load flow `q` (m³/s, positive into chamber A) through a
/// critically centred four-way valve at the measured chamber pressures: the orifice law with
/// equal drops on both metering edges, Q = K·x·√((p_s − p_t ∓ p_L)/2), with a floor on the
/// drop so the inversion stays bounded near the pressure limits. Saturated to ±1.
#[inline]
pub fn spool_for_flow(
    cyl: &Cylinder,
    supply: &Supply,
    q: Real,
    pressure_a: Real,
    pressure_b: Real,
    min_drop_fraction: Real,
) -> Real {
    let span = supply.supply_pressure - supply.tank_pressure;
    let load = pressure_a - pressure_b;
    let drop = if q >= 0.0 {
        0.5 * (span - load)
    } else {
        0.5 * (span + load)
    };
    let drop = drop.max(min_drop_fraction * span);
    let x = q / (cyl.orifice * libm::sqrt(drop));
    if x.is_finite() {
        x.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

/// Hydraulic stiffness of the two oil columns at length `l`, N/m: β(A_A²/V_A + A_B²/V_B).
#[inline]
pub fn hydraulic_stiffness(cyl: &Cylinder, supply: &Supply, l: Real) -> Real {
    let (va, vb) = cyl.volumes(l);
    supply.bulk_modulus * (cyl.area_a * cyl.area_a / va + cyl.area_b * cyl.area_b / vb)
}

/// sign(Δp)·√|Δp| with a laminar core of width `p0`: Δp / (Δp² + p0²)^¼.
#[inline]
pub fn signed_sqrt(dp: Real, p0: Real) -> Real {
    dp / libm::sqrt(libm::sqrt(dp * dp + p0 * p0))
}

impl Supply {
    /// The documented defaults: 21 MPa supply, 0.3 MPa return, effective β = 1.2 GPa.
    pub const DEFAULT: Self = Self {
        supply_pressure: 21.0e6,
        tank_pressure: 0.3e6,
        bulk_modulus: 1.2e9,
        laminar_transition: 5.0e4,
        min_pressure: 1.0e3,
        relief_pressure: 25.0e6,
    };

    /// The orifice flow through an edge of coefficient `k` at opening `x` ≥ 0 from pressure
    /// `from` to `to`, m³/s.
    #[inline]
    pub fn orifice_flow(&self, k: Real, x: Real, from: Real, to: Real) -> Real {
        k * x * signed_sqrt(from - to, self.laminar_transition)
    }
}

impl Cylinder {
    /// Orifice coefficient from a catalogue rating: rated flow `q` (m³/s) through one
    /// metering edge at pressure drop `dp` (Pa) per edge, K = q/√dp.
    pub fn orifice_from_rating(q: Real, dp: Real) -> Real {
        q / libm::sqrt(dp)
    }

    /// Stroke between the end stops, m.
    pub fn stroke(&self) -> Real {
        self.length_max - self.length_min
    }

    /// Chamber volumes (A, B) at length `l`, m³ (dead volume at least, beyond the stops).
    #[inline]
    pub fn volumes(&self, l: Real) -> (Real, Real) {
        let y = (l - self.length_min).clamp(0.0, self.stroke());
        (
            self.dead_volume_a + self.area_a * y,
            self.dead_volume_b + self.area_b * (self.stroke() - y),
        )
    }

    /// Valve and leakage flows at a state.
    #[inline]
    pub fn flows(&self, supply: &Supply, s: &CylinderState) -> Flows {
        let x = s.spool.clamp(-1.0, 1.0);
        let (pa, pb) = (s.pressure_a, s.pressure_b);
        let (ps, pt) = (supply.supply_pressure, supply.tank_pressure);
        // Critically centred four-way valve: x > 0 opens P→A and B→T, x < 0 opens P→B and A→T.
        let (valve_a, valve_b) = if x >= 0.0 {
            (
                supply.orifice_flow(self.orifice, x, ps, pa),
                -supply.orifice_flow(self.orifice, x, pb, pt),
            )
        } else {
            (
                -supply.orifice_flow(self.orifice, -x, pa, pt),
                supply.orifice_flow(self.orifice, -x, ps, pb),
            )
        };
        Flows {
            valve_a,
            valve_b,
            internal: self.internal_leakage * (pa - pb),
            external: [
                self.external_leakage * (pa - supply.tank_pressure),
                self.external_leakage * (pb - supply.tank_pressure),
            ],
        }
    }

    /// Time derivative of the hydraulic state under spool command `command` (saturated to
    /// ±1) with the piston at length `l` moving at `rate`.
    #[inline]
    pub fn rates(
        &self,
        supply: &Supply,
        s: &CylinderState,
        command: Real,
        l: Real,
        rate: Real,
    ) -> CylinderRates {
        let u = command.clamp(-1.0, 1.0);
        let w = self.spool_frequency;
        let f = self.flows(supply, s);
        let (va, vb) = self.volumes(l);
        CylinderRates {
            spool: s.spool_rate,
            spool_rate: w * w * (u - s.spool) - 2.0 * self.spool_damping * w * s.spool_rate,
            pressure_a: supply.bulk_modulus / va
                * (f.valve_a - self.area_a * rate - f.internal - f.external[0]),
            pressure_b: supply.bulk_modulus / vb
                * (f.valve_b + self.area_b * rate + f.internal - f.external[1]),
        }
    }

    /// Flow feed-forward: the spool opening (±1, saturated) whose inflow to the chamber
    /// being filled equals its displacement flow at piston rate `rate`, from the orifice
    /// equation at the present chamber pressures (x > 0 fills A from supply, x < 0 fills B).
    #[inline]
    pub fn spool_for_rate(&self, supply: &Supply, s: &CylinderState, rate: Real) -> Real {
        let (ps, pt) = (supply.supply_pressure, supply.tank_pressure);
        let p0 = supply.laminar_transition;
        let x = if rate >= 0.0 {
            let q = self.area_a * rate;
            let a = self.orifice * signed_sqrt(ps - s.pressure_a, p0);
            let b = self.orifice * signed_sqrt(s.pressure_b - pt, p0);
            // The opening that meters both edges; the tighter edge rules.
            q / a.min(b).max(Real::MIN_POSITIVE)
        } else {
            let q = -self.area_b * rate;
            let a = self.orifice * signed_sqrt(ps - s.pressure_b, p0);
            let b = self.orifice * signed_sqrt(s.pressure_a - pt, p0);
            -q / a.min(b).max(Real::MIN_POSITIVE)
        };
        x.clamp(-1.0, 1.0)
    }

    /// Net pressure force p_A·A_A − p_B·A_B, N (positive pushes the ends apart).
    #[inline]
    pub fn pressure_force(&self, s: &CylinderState) -> Real {
        s.pressure_a * self.area_a - s.pressure_b * self.area_b
    }

    /// Friction force opposing the motion at `rate`, N (subtract it from the pressure force).
    #[inline]
    pub fn friction(&self, rate: Real) -> Real {
        let v0 = self.friction_velocity.max(Real::MIN_POSITIVE);
        self.coulomb_friction * libm::tanh(rate / v0) + self.viscous_friction * rate
    }

    /// End-stop force at length `l` and `rate`, N (positive pushes the ends apart); zero
    /// inside the stroke; contact pushes back but never pulls.
    #[inline]
    pub fn end_stop(&self, l: Real, rate: Real) -> Real {
        if l < self.length_min {
            (self.stop_stiffness * (self.length_min - l) - self.stop_damping * rate).max(0.0)
        } else if l > self.length_max {
            (-self.stop_stiffness * (l - self.length_max) - self.stop_damping * rate).min(0.0)
        } else {
            0.0
        }
    }

    /// Force the actuator applies between its joint centres, N (positive pushes apart):
    /// pressure force − friction + end stop.
    #[inline]
    pub fn force(&self, s: &CylinderState, l: Real, rate: Real) -> Real {
        self.pressure_force(s) - self.friction(rate) + self.end_stop(l, rate)
    }

    /// Hydraulic state in equilibrium at rest holding `force` (N) with the spool centred:
    /// the chamber pressures that give the force with p_A + p_B = p_s + p_t (for equal areas).
    pub fn equilibrium(&self, supply: &Supply, force: Real) -> CylinderState {
        // p_A A_A − p_B A_B = F and p_A + p_B = p_s + p_t.
        let sum = supply.supply_pressure + supply.tank_pressure;
        let pb = (sum * self.area_a - force) / (self.area_a + self.area_b);
        let pa = sum - pb;
        CylinderState {
            spool: 0.0,
            spool_rate: 0.0,
            pressure_a: pa.clamp(supply.min_pressure, supply.relief_pressure),
            pressure_b: pb.clamp(supply.min_pressure, supply.relief_pressure),
        }
    }

    /// Advances the hydraulic state by `dt` under a constant spool command with the piston
    /// moving as `motion`, in `substeps` equal RK4 steps; pressures are clamped to
    /// [min_pressure, relief_pressure] and the spool to ±1 after each. Returns the mean
    /// actuator force over the step, N.
    ///
    /// Allocation-free, no panics.
    pub fn step(
        &self,
        supply: &Supply,
        s: &mut CylinderState,
        command: Real,
        motion: &PistonMotion,
        dt: Real,
        substeps: u32,
    ) -> Real {
        let n = substeps.max(1);
        let h = dt / n as Real;
        let mut mean = 0.0;
        for k in 0..n {
            let t0 = k as Real * h;
            let l = |t: Real| motion.length + motion.rate * t;
            let f0 = self.force(s, l(t0), motion.rate);
            let k1 = self.rates(supply, s, command, l(t0), motion.rate);
            let s2 = add(s, &k1, 0.5 * h);
            let k2 = self.rates(supply, &s2, command, l(t0 + 0.5 * h), motion.rate);
            let s3 = add(s, &k2, 0.5 * h);
            let k3 = self.rates(supply, &s3, command, l(t0 + 0.5 * h), motion.rate);
            let s4 = add(s, &k3, h);
            let k4 = self.rates(supply, &s4, command, l(t0 + h), motion.rate);
            s.spool += h / 6.0 * (k1.spool + 2.0 * k2.spool + 2.0 * k3.spool + k4.spool);
            s.spool_rate += h / 6.0
                * (k1.spool_rate + 2.0 * k2.spool_rate + 2.0 * k3.spool_rate + k4.spool_rate);
            s.pressure_a += h / 6.0
                * (k1.pressure_a + 2.0 * k2.pressure_a + 2.0 * k3.pressure_a + k4.pressure_a);
            s.pressure_b += h / 6.0
                * (k1.pressure_b + 2.0 * k2.pressure_b + 2.0 * k3.pressure_b + k4.pressure_b);
            clamp_state(supply, s);
            let f1 = self.force(s, l(t0 + h), motion.rate);
            mean += 0.5 * (f0 + f1) / n as Real;
        }
        mean
    }
}

#[inline]
fn add(s: &CylinderState, r: &CylinderRates, h: Real) -> CylinderState {
    CylinderState {
        spool: s.spool + h * r.spool,
        spool_rate: s.spool_rate + h * r.spool_rate,
        pressure_a: s.pressure_a + h * r.pressure_a,
        pressure_b: s.pressure_b + h * r.pressure_b,
    }
}

#[inline]
fn clamp_state(supply: &Supply, s: &mut CylinderState) {
    // The spool hits its mechanical stops at ±1 and stops there.
    if s.spool > 1.0 {
        s.spool = 1.0;
        s.spool_rate = s.spool_rate.min(0.0);
    } else if s.spool < -1.0 {
        s.spool = -1.0;
        s.spool_rate = s.spool_rate.max(0.0);
    }
    s.pressure_a = s
        .pressure_a
        .clamp(supply.min_pressure, supply.relief_pressure);
    s.pressure_b = s
        .pressure_b
        .clamp(supply.min_pressure, supply.relief_pressure);
}

/// The six actuators' hydraulics: the power unit, one cylinder per actuator S1–T3, and the
/// integrator's largest sub-step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hydraulics {
    /// Power unit and oil.
    pub supply: Supply,
    /// Cylinders S1–T3.
    pub cylinders: [Cylinder; 6],
    /// Largest RK4 sub-step of the hydraulic states, s.
    pub max_substep: Real,
}

impl Hydraulics {
    /// Every servo valve's flow gain (orifice coefficient) times `k`: the plant change of
    /// the vibration tests' abort paths (a valve losing gain).
    pub fn scale_valve_flow_gain(&mut self, k: Real) {
        for c in self.cylinders.iter_mut() {
            c.orifice *= k;
        }
    }

    /// Number of RK4 sub-steps for a step of `dt`.
    pub fn substeps(&self, dt: Real) -> u32 {
        let n = libm::ceil(dt / self.max_substep);
        if n.is_finite() && n >= 1.0 {
            (n as u32).max(1)
        } else {
            1
        }
    }

    /// States in equilibrium holding `forces` at rest, spools centred.
    pub fn equilibrium(&self, forces: &Vector6) -> [CylinderState; 6] {
        core::array::from_fn(|i| self.cylinders[i].equilibrium(&self.supply, forces[i]))
    }

    /// Actuator forces S1–T3 at lengths `l` and rates `rates`, N.
    pub fn forces(&self, states: &[CylinderState; 6], l: &Vector6, rates: &Vector6) -> Vector6 {
        Vector6::from_fn(|i, _| self.cylinders[i].force(&states[i], l[i], rates[i]))
    }

    /// Advances all six cylinders by `dt` under spool commands `commands` with the pistons
    /// moving at constant `rates` from `lengths`; returns the mean forces over the step.
    ///
    /// Allocation-free, no panics.
    pub fn step(
        &self,
        states: &mut [CylinderState; 6],
        commands: &Vector6,
        lengths: &Vector6,
        rates: &Vector6,
        dt: Real,
    ) -> Vector6 {
        let n = self.substeps(dt);
        Vector6::from_fn(|i, _| {
            let motion = PistonMotion {
                length: lengths[i],
                rate: rates[i],
            };
            self.cylinders[i].step(&self.supply, &mut states[i], commands[i], &motion, dt, n)
        })
    }

    /// The documented defaults for `table` (see `docs/dynamics.md`): 21 MPa supply; straight
    /// actuators Ø80/56 mm double-rod, bell cranks Ø100/70 mm double-rod, 150 L/min valves
    /// (35 bar per edge) at 120 Hz — sized so the reference table with a 1 t payload reaches
    /// 1 g and 1 m/s in each translational axis.
    pub fn defaults_for(table: &Table) -> Self {
        let supply = Supply::DEFAULT;
        let straight = ClassParams::STRAIGHT;
        let bell = ClassParams::BELL_CRANK;
        let cylinders = core::array::from_fn(|i| {
            if i < 3 {
                let l = &table.straight[i];
                straight.cylinder(l.length_min, l.length_max)
            } else {
                let l = &table.bell_crank[i - 3];
                bell.cylinder(l.length_min, l.length_max)
            }
        });
        Self {
            supply,
            cylinders,
            max_substep: Self::DEFAULT_MAX_SUBSTEP,
        }
    }

    /// Default largest RK4 sub-step, s (10 kHz): the stiffest hydraulic mode of the reference
    /// table (about 1.4·10⁴ s⁻¹, see [`Hydraulics::stiffest_rate`]) then sits at λh ≈ 1.4,
    /// inside RK4's stability interval (λh < 2.78).
    pub const DEFAULT_MAX_SUBSTEP: Real = 1.0e-4;

    /// The largest λh accepted for the RK4 sub-step (RK4 is stable on the negative real
    /// axis up to 2.78; the margin covers the spool's complex pair).
    pub const MAX_STABLE_STEP: Real = 2.5;

    /// Rate of the stiffest hydraulic mode, 1/s: the larger of the spool's natural frequency
    /// and β/V_min · ∂Q/∂p at zero pressure drop, K/√p_lam (the orifice's laminar core at
    /// full opening, the smallest chamber volume).
    pub fn stiffest_rate(&self) -> Real {
        let s = &self.supply;
        self.cylinders.iter().fold(0.0, |acc: Real, c| {
            let v_min = c.dead_volume_a.min(c.dead_volume_b);
            let slope = c.orifice / libm::sqrt(s.laminar_transition);
            let leak = c.internal_leakage + c.external_leakage;
            acc.max(s.bulk_modulus / v_min * (slope + leak))
                .max(c.spool_frequency)
        })
    }
}

/// Catalogue-style parameters of one actuator class, from which a [`Cylinder`] is built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassParams {
    /// Bore diameter, m.
    pub bore_diameter: Real,
    /// Rod diameter, m.
    pub rod_diameter: Real,
    /// Rod on both sides (equal areas) or on the B side only.
    pub double_rod: bool,
    /// Dead volume of each chamber, m³.
    pub dead_volume: Real,
    /// Valve rated flow per metering edge, m³/s.
    pub rated_flow: Real,
    /// Pressure drop per metering edge at the rated flow, Pa.
    pub rated_pressure_drop: Real,
    /// Spool natural frequency, Hz.
    pub spool_frequency_hz: Real,
    /// Spool damping ratio.
    pub spool_damping: Real,
    /// Cross-piston leakage, m³/(s·Pa).
    pub internal_leakage: Real,
    /// Leakage of each chamber to drain, m³/(s·Pa).
    pub external_leakage: Real,
    /// Coulomb friction, N.
    pub coulomb_friction: Real,
    /// Friction build-up velocity, m/s.
    pub friction_velocity: Real,
    /// Viscous friction, N·s/m.
    pub viscous_friction: Real,
    /// End-stop stiffness, N/m.
    pub stop_stiffness: Real,
    /// End-stop damping, N·s/m.
    pub stop_damping: Real,
}

impl ClassParams {
    /// Straight actuators S1–S3.
    pub const STRAIGHT: Self = Self {
        bore_diameter: 0.080,
        rod_diameter: 0.056,
        double_rod: true,
        dead_volume: 0.5e-3,
        rated_flow: 150.0 / 60_000.0,
        rated_pressure_drop: 3.5e6,
        spool_frequency_hz: 120.0,
        spool_damping: 0.7,
        internal_leakage: 2.0e-13,
        external_leakage: 1.0e-14,
        coulomb_friction: 300.0,
        friction_velocity: 1.0e-3,
        viscous_friction: 2000.0,
        stop_stiffness: 5.0e7,
        stop_damping: 2.0e5,
    };

    /// Bell-crank actuators T1–T3.
    pub const BELL_CRANK: Self = Self {
        bore_diameter: 0.100,
        rod_diameter: 0.070,
        double_rod: true,
        dead_volume: 0.5e-3,
        rated_flow: 150.0 / 60_000.0,
        rated_pressure_drop: 3.5e6,
        spool_frequency_hz: 120.0,
        spool_damping: 0.7,
        internal_leakage: 2.0e-13,
        external_leakage: 1.0e-14,
        coulomb_friction: 400.0,
        friction_velocity: 1.0e-3,
        viscous_friction: 2500.0,
        stop_stiffness: 5.0e7,
        stop_damping: 2.0e5,
    };

    /// The cylinder of this class between end stops at `length_min` and `length_max`.
    pub fn cylinder(&self, length_min: Real, length_max: Real) -> Cylinder {
        let q = core::f64::consts::FRAC_PI_4;
        let bore = q * self.bore_diameter * self.bore_diameter;
        let annulus = bore - q * self.rod_diameter * self.rod_diameter;
        Cylinder {
            area_a: if self.double_rod { annulus } else { bore },
            area_b: annulus,
            dead_volume_a: self.dead_volume,
            dead_volume_b: self.dead_volume,
            length_min,
            length_max,
            orifice: Cylinder::orifice_from_rating(self.rated_flow, self.rated_pressure_drop),
            spool_frequency: 2.0 * core::f64::consts::PI * self.spool_frequency_hz,
            spool_damping: self.spool_damping,
            internal_leakage: self.internal_leakage,
            external_leakage: self.external_leakage,
            coulomb_friction: self.coulomb_friction,
            friction_velocity: self.friction_velocity,
            viscous_friction: self.viscous_friction,
            stop_stiffness: self.stop_stiffness,
            stop_damping: self.stop_damping,
        }
    }
}
