//! Hydraulic actuator model against hand calculations: orifice flows, steady pressures of a
//! moving piston, a blocked cylinder's pressure step and leakage decay, spool dynamics,
//! the sizing of the reference table, the TOML section, and the coupled plant at rest.
mod common;

use approx::assert_relative_eq;
use shaketable_dynamics::hydraulics::config::HydraulicsFile;
use shaketable_dynamics::hydraulics::{
    Cylinder, CylinderState, Hydraulics, PistonMotion, Plant, Supply,
};
use shaketable_dynamics::kinematics::config::TableConfig;
use shaketable_dynamics::kinematics::{Pose, Vector6};

const LPM: f64 = 1.0 / 60_000.0;

fn reference() -> Hydraulics {
    Hydraulics::reference().unwrap()
}

/// A straight-actuator cylinder without leakage or friction.
fn clean_cylinder() -> (Supply, Cylinder) {
    let h = reference();
    let mut c = h.cylinders[0];
    c.internal_leakage = 0.0;
    c.external_leakage = 0.0;
    (h.supply, c)
}

#[test]
fn orifice_flow_matches_the_rating_by_hand() {
    // 150 L/min at 35 bar per edge; half open across 140 bar: Q = 0.5 · 150 · √(140/35) = 150 L/min.
    let (supply, c) = clean_cylinder();
    let ps = supply.supply_pressure;
    let s = CylinderState {
        spool: 0.5,
        spool_rate: 0.0,
        pressure_a: ps - 14.0e6,
        pressure_b: supply.tank_pressure + 3.5e6,
    };
    let f = c.flows(&supply, &s);
    assert_relative_eq!(f.valve_a, 150.0 * LPM, max_relative = 1e-4);
    // B → T across 35 bar at half opening: 75 L/min out of B.
    assert_relative_eq!(f.valve_b, -75.0 * LPM, max_relative = 1e-4);
    // Reversed spool: A → T across (p_A − p_t), P → B across (p_s − p_B).
    let r = CylinderState { spool: -0.25, ..s };
    let f = c.flows(&supply, &r);
    let a_t = (ps - 14.0e6 - supply.tank_pressure) / 3.5e6;
    assert_relative_eq!(
        f.valve_a,
        -0.25 * 150.0 * LPM * a_t.sqrt(),
        max_relative = 1e-4
    );
    let p_b = (ps - supply.tank_pressure - 3.5e6) / 3.5e6;
    assert_relative_eq!(
        f.valve_b,
        0.25 * 150.0 * LPM * p_b.sqrt(),
        max_relative = 1e-4
    );
    // Closed spool: no valve flow.
    let z = CylinderState { spool: 0.0, ..s };
    assert_eq!(c.flows(&supply, &z).valve_a, 0.0);
}

#[test]
fn flow_feed_forward_opens_the_valve_for_the_displacement_flow() {
    let (supply, c) = clean_cylinder();
    let s = CylinderState {
        spool: 0.0,
        spool_rate: 0.0,
        pressure_a: 12.0e6,
        pressure_b: 9.0e6,
    };
    for v in [0.3, -0.2] {
        let x = c.spool_for_rate(&supply, &s, v);
        let f = c.flows(&supply, &CylinderState { spool: x, ..s });
        // The tighter edge delivers exactly the displacement flow.
        let (fill, drain) = if v > 0.0 {
            (f.valve_a, -f.valve_b)
        } else {
            (-f.valve_b, f.valve_a)
        };
        let need = c.area_a * v;
        assert!(
            (fill - need).abs() <= 1e-9 * need.abs() || (drain - need).abs() <= 1e-9 * need.abs(),
            "v {v}: x {x}, flows {fill} {drain}, need {need}"
        );
    }
    assert_eq!(c.spool_for_rate(&supply, &s, 50.0), 1.0);
}

#[test]
fn moving_piston_settles_at_the_hand_calculated_pressures() {
    // Extending at v with the spool at x: K x √(p_s − p_A) = A v = K x √(p_B − p_t).
    let (supply, c) = clean_cylinder();
    // Drops of ~3.7 MPa per edge: far above the 50 kPa laminar core of the orifice law.
    let x = 0.2;
    let v = 0.2;
    let mut s = CylinderState {
        spool: x,
        spool_rate: 0.0,
        pressure_a: 10.0e6,
        pressure_b: 10.0e6,
    };
    let motion = |t: f64| PistonMotion {
        length: c.length_min + 0.3 + v * t,
        rate: v,
    };
    let dt = 1e-3;
    // The chambers' time constant V/(β ∂Q/∂p) is about 30 ms: 0.6 s is 20 of them.
    for k in 0..600 {
        c.step(&supply, &mut s, x, &motion(k as f64 * dt), dt, 20);
    }
    let drop = (c.area_a * v / (c.orifice * x)).powi(2);
    assert_relative_eq!(
        s.pressure_a,
        supply.supply_pressure - drop,
        max_relative = 1e-4
    );
    assert_relative_eq!(
        s.pressure_b,
        supply.tank_pressure + drop,
        max_relative = 2e-4
    );
    // The flow is the piston's displacement flow.
    let f = c.flows(&supply, &s);
    assert_relative_eq!(f.valve_a, c.area_a * v, max_relative = 1e-4);
}

#[test]
fn blocked_cylinder_pressure_step_follows_the_orifice_charging_curve() {
    // Piston blocked, spool held open at x: V/β ṗ = K x √(p_s − p), so √(p_s − p) falls
    // linearly at β K x / (2V) and p reaches p_s at t* = 2V √(p_s − p₀) / (β K x).
    let (supply, c) = clean_cylinder();
    let x = 0.02;
    let l = c.length_min + 0.5;
    let (va, _) = c.volumes(l);
    let p0 = supply.tank_pressure;
    let mut s = CylinderState {
        spool: x,
        spool_rate: 0.0,
        pressure_a: p0,
        pressure_b: supply.supply_pressure,
    };
    let motion = PistonMotion {
        length: l,
        rate: 0.0,
    };
    let slope = supply.bulk_modulus * c.orifice * x / (2.0 * va);
    let t_star = (supply.supply_pressure - p0).sqrt() / slope;
    let dt = t_star / 200.0;
    let mut worst: f64 = 0.0;
    for k in 1..=150 {
        c.step(&supply, &mut s, x, &motion, dt, 10);
        let t = k as f64 * dt;
        let w = (supply.supply_pressure - p0).sqrt() - slope * t;
        let expect = supply.supply_pressure - w * w;
        worst = worst.max(((s.pressure_a - expect) / (supply.supply_pressure - p0)).abs());
    }
    println!("blocked-cylinder charging: t* = {t_star:.4e} s, worst error {worst:.2e} of the step");
    assert!(
        worst <= 1e-4,
        "charging curve off by {worst:.3e} of the step"
    );
}

#[test]
fn blocked_cylinder_leaks_down_with_its_compressibility_time_constant() {
    // Spool closed, chamber A leaking to drain only: τ = V / (β C).
    let (supply, mut c) = clean_cylinder();
    c.external_leakage = 1.0e-12;
    let l = c.length_min + 0.5;
    let (va, _) = c.volumes(l);
    let tau = va / (supply.bulk_modulus * c.external_leakage);
    let pt = supply.tank_pressure;
    let p0 = 15.0e6;
    let mut s = CylinderState {
        spool: 0.0,
        spool_rate: 0.0,
        pressure_a: p0,
        pressure_b: pt,
    };
    let motion = PistonMotion {
        length: l,
        rate: 0.0,
    };
    let n = 1000;
    for _ in 0..n {
        c.step(&supply, &mut s, 0.0, &motion, tau / n as f64, 1);
    }
    let expect = pt + (p0 - pt) / std::f64::consts::E;
    println!(
        "leak-down: tau = {tau:.4} s, p(tau) = {:.6e} Pa, expected {expect:.6e} Pa",
        s.pressure_a
    );
    assert_relative_eq!(s.pressure_a, expect, max_relative = 1e-9);
}

#[test]
fn spool_step_overshoots_as_a_second_order_system() {
    let (supply, c) = clean_cylinder();
    let mut s = CylinderState {
        spool: 0.0,
        spool_rate: 0.0,
        pressure_a: 10e6,
        pressure_b: 10e6,
    };
    let motion = PistonMotion {
        length: c.length_min + 0.5,
        rate: 0.0,
    };
    let mut peak: f64 = 0.0;
    for _ in 0..400 {
        c.step(&supply, &mut s, 0.5, &motion, 5e-5, 1);
        peak = peak.max(s.spool);
    }
    let z = c.spool_damping;
    let overshoot = (-z * std::f64::consts::PI / (1.0 - z * z).sqrt()).exp();
    assert_relative_eq!(peak, 0.5 * (1.0 + overshoot), max_relative = 1e-4);
    assert_relative_eq!(s.spool, 0.5, max_relative = 1e-3);
    // Commands beyond ±1 saturate; the spool never passes its stops.
    for _ in 0..400 {
        c.step(&supply, &mut s, 5.0, &motion, 5e-5, 1);
        assert!(s.spool <= 1.0);
    }
    assert_relative_eq!(s.spool, 1.0, max_relative = 1e-6);
}

#[test]
fn end_stops_push_back_and_friction_opposes_motion() {
    let (_, c) = clean_cylinder();
    assert_eq!(c.end_stop(c.length_min + 0.1, 0.0), 0.0);
    assert!(c.end_stop(c.length_min - 1e-3, 0.0) > 0.0);
    assert!(c.end_stop(c.length_max + 1e-3, 0.0) < 0.0);
    assert!(c.friction(0.5) > 0.0 && c.friction(-0.5) < 0.0);
    assert_relative_eq!(
        c.friction(0.5),
        c.coulomb_friction + c.viscous_friction * 0.5,
        max_relative = 1e-9
    );
}

/// The sizing claim: with the 1 t payload, a sine of 1 g peak acceleration and 1 m/s peak
/// velocity in each translational axis needs at most `force_margin` of each cylinder's stall
/// force and at most `flow_margin` of its valve opening at every instant.
#[test]
fn reference_table_with_rated_payload_reaches_1g_and_1mps_per_axis() {
    let d = common::loaded();
    let h = reference();
    let dp = h.supply.supply_pressure - h.supply.tank_pressure;
    let home = d.table().home().to_vector();
    let g = 9.80665;
    let w = g / 1.0;
    let amp = 1.0 / w;
    let mut worst_force: f64 = 0.0;
    let mut worst_opening: f64 = 0.0;
    for axis in 0..3 {
        for k in 0..720 {
            let ph = k as f64 * std::f64::consts::PI / 360.0;
            let mut x = home;
            let mut xd = Vector6::zeros();
            let mut xdd = Vector6::zeros();
            x[axis] += amp * ph.sin();
            xd[axis] = amp * w * ph.cos();
            xdd[axis] = -amp * w * w * ph.sin();
            let id = d
                .inverse_dynamics(&Pose::from_vector(&x), &xd, &xdd)
                .unwrap();
            for i in 0..6 {
                let c = &h.cylinders[i];
                // The pressures must also beat friction.
                let f = id.forces[i] + c.friction(id.rates[i]);
                let pl = f / c.area_a;
                worst_force = worst_force.max(pl.abs() / dp);
                // Matched valve and symmetric cylinder: each edge sees (Δp − sign(v) p_L)/2.
                let v = id.rates[i];
                let edge = 0.5 * (dp - v.signum() * pl);
                assert!(
                    edge > 0.0,
                    "axis {axis}, {}: load pressure {pl:.3e} Pa exceeds the supply",
                    i
                );
                let opening = c.area_a * v.abs() / (c.orifice * edge.sqrt());
                worst_opening = worst_opening.max(opening);
            }
        }
    }
    println!("sizing at 1 g / 1 m/s with 1 t: peak load pressure {:.0}% of Δp, peak valve opening {:.0}%", 100.0 * worst_force, 100.0 * worst_opening);
    assert!(worst_force <= 0.8, "load pressure {worst_force:.2} of Δp");
    assert!(worst_opening <= 0.9, "valve opening {worst_opening:.2}");
}

#[test]
fn reference_section_matches_the_documented_defaults() {
    let cfg = TableConfig::reference();
    assert!(
        cfg.file.hydraulics.is_some(),
        "reference table has a [hydraulics] section"
    );
    assert_eq!(
        Hydraulics::from_config(&cfg).unwrap(),
        Hydraulics::defaults_for(&cfg.table)
    );
    let file = HydraulicsFile::from_toml_table(cfg.file.hydraulics.as_ref().unwrap()).unwrap();
    assert_eq!(file, HydraulicsFile::default());
}

#[test]
fn bad_hydraulics_fields_are_named_with_their_value() {
    let text = shaketable_dynamics::kinematics::config::REFERENCE_TABLE_TOML
        .replace("supply_pressure = 21.0e6", "supply_pressure = -1.0");
    let cfg = TableConfig::from_toml_str(&text).unwrap();
    let e = Hydraulics::from_config(&cfg).unwrap_err();
    assert_eq!(
        e.to_string(),
        "hydraulics.supply_pressure: must be in [1e6, 1e8] Pa, got -1"
    );
    let text = shaketable_dynamics::kinematics::config::REFERENCE_TABLE_TOML
        .replace("bore_diameter = 0.100", "bore_diameter = 0.060");
    let e = Hydraulics::from_config(&TableConfig::from_toml_str(&text).unwrap()).unwrap_err();
    assert_eq!(e.field, "hydraulics.bell_crank.rod_diameter");
    let text = shaketable_dynamics::kinematics::config::REFERENCE_TABLE_TOML.replace(
        "max_substep = 1.0e-4",
        "max_substep = 1.0e-4\nbulk_modulos = 1.0",
    );
    let e = Hydraulics::from_config(&TableConfig::from_toml_str(&text).unwrap()).unwrap_err();
    assert!(e.to_string().contains("bulk_modulos"), "{e}");
}

#[test]
fn a_substep_beyond_rk4_stability_is_rejected() {
    let h = reference();
    let rate = h.stiffest_rate();
    println!(
        "stiffest hydraulic mode {rate:.3e} 1/s, default sub-step λh = {:.2}",
        rate * h.max_substep
    );
    assert!(rate * h.max_substep <= Hydraulics::MAX_STABLE_STEP);
    let text = shaketable_dynamics::kinematics::config::REFERENCE_TABLE_TOML
        .replace("max_substep = 1.0e-4", "max_substep = 1.0e-3");
    let e = Hydraulics::from_config(&TableConfig::from_toml_str(&text).unwrap()).unwrap_err();
    assert_eq!(e.field, "hydraulics.max_substep");
}

#[test]
fn plant_at_rest_stays_at_rest_at_the_controller_rate() {
    let plant = Plant::new(common::loaded(), reference());
    let home = plant.dynamics.table().home();
    let mut s = plant.rest_state(&home).unwrap();
    for _ in 0..500 {
        plant.step(&mut s, &Vector6::zeros(), 1e-3).unwrap();
    }
    let drift = (s.pose.to_vector() - home.to_vector()).amax();
    println!("plant at rest, 0.5 s at 1 kHz: drift {drift:.3e}");
    // Leakage lets it sag slowly; nothing oscillates or blows up.
    assert!(drift < 1e-3, "drift {drift:.3e}");
    assert!(s.rates.amax() < 1e-2);
}

#[test]
fn plant_follows_an_opening_valve_and_stays_stable() {
    let plant = Plant::new(common::loaded(), reference());
    let home = plant.dynamics.table().home();
    let mut s = plant.rest_state(&home).unwrap();
    // Open the three straight actuators' valves a little: the platform rises steadily.
    let cmd = Vector6::new(0.05, 0.05, 0.05, 0.0, 0.0, 0.0);
    for _ in 0..200 {
        plant.step(&mut s, &cmd, 1e-3).unwrap();
    }
    let (_, rates) = plant.actuator_motion(&s).unwrap();
    // Flow-limited speed: Q = K x √((Δp − p_L)/2) / A, well below the 1 m/s a full opening gives.
    assert!(s.pose.position.z > home.position.z, "platform rose");
    for i in 0..3 {
        assert!(
            rates[i] > 0.01 && rates[i] < 0.2,
            "S{} rate {}",
            i + 1,
            rates[i]
        );
    }
}
