//! The project's half of the peer benchmark (`benches/peers/run.sh`): reads a table TOML,
//! writes the multibody model of that table and seeded states for the C++ peers (Pinocchio,
//! MuJoCo, a plain compiled IK) and the NumPy IK, and times the project's kernels on the same
//! states, one core, warm, least thread CPU time over the repeats.
//!
//! ```text
//! peers --table configs/reference-table.toml --out target/peers [--states 1000] [--repeats 30]
//! ```
//!
//! The model (`model.txt`) is the table's 19 bodies as an open tree plus 9 loop closures,
//! every body frame parallel to the base frame at zero joint angles:
//! - the platform (with the bench payload) on a free joint;
//! - each straight leg: barrel on a two-hinge U joint at aᵢ (hinge 1 the table's `u_axis`,
//!   hinge 2 ⟂ it and the leg), piston with rod on a slide along the leg; closure rod end = bᵢ;
//! - each bell crank: crank on a hinge about its axis at the pivot; crank rod on a U joint at
//!   c₂ (hinge 1 ∥ the crank axis); barrel on a U joint at c₀ (hinge 1 ∥ the crank axis,
//!   hinge 2 in the crank plane); piston on a slide; closures rod end = dᵢ and piston end =
//!   c₁. The second hinge at c₀ turns the planar crank–cylinder loop's redundant out-of-plane
//!   point constraint into a full-rank one (that hinge cannot move: its angle, rate and
//!   acceleration are zero at every state), so every closure is a plain 3-D point
//!   constraint for both peers; the actuator forces are unchanged.

use shaketable_dynamics::kinematics::config::TableConfig;
use shaketable_dynamics::kinematics::{Table, Vector3};
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::{Dynamics, Matrix3};
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::PathBuf;

struct Args {
    table: PathBuf,
    out: PathBuf,
    states: usize,
    repeats: usize,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        table: PathBuf::from("configs/reference-table.toml"),
        out: PathBuf::from("target/peers"),
        states: 1000,
        repeats: 30,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or(format!("{k} needs a value"));
        match k.as_str() {
            "--table" => a.table = PathBuf::from(v()?),
            "--out" => a.out = PathBuf::from(v()?),
            "--states" => a.states = v()?.parse().map_err(|e| format!("--states: {e}"))?,
            "--repeats" => a.repeats = v()?.parse().map_err(|e| format!("--repeats: {e}"))?,
            _ => return Err(format!("unknown argument {k}")),
        }
    }
    if a.states == 0 || a.repeats == 0 {
        return Err("--states and --repeats must be at least 1".into());
    }
    Ok(a)
}

fn unit(v: Vector3) -> Vector3 {
    v / v.norm()
}

/// Inertia about the centre of mass of an axisymmetric part with axis `s`.
fn axisymmetric(it: f64, ia: f64, s: &Vector3) -> Matrix3 {
    Matrix3::identity() * it + s * s.transpose() * (ia - it)
}

fn v3(v: &Vector3) -> String {
    format!("{:.17e} {:.17e} {:.17e}", v.x, v.y, v.z)
}

fn m3(m: &Matrix3) -> String {
    // xx xy xz yy yz zz (symmetric).
    format!(
        "{:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}",
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 2)]
    )
}

/// The model file: `gravity`, then `body name parent pos mass com inertia` lines in tree
/// order (parent −1 = base; pos of the body origin in the parent frame at zero angles),
/// each followed by its `joint free|hinge|slide axis` lines (at the body origin, applied in
/// order), then `actuator body` lines (the slide of that body, S1–T3) and `closure bodyA
/// pointA bodyB pointB` lines (points in the bodies' frames).
fn model_text(d: &Dynamics) -> Result<String, String> {
    let t = d.table();
    let home = t
        .leg_states(&t.home())
        .map_err(|e| format!("home pose: {e}"))?;
    let mut s = String::new();
    let body = |s: &mut String,
                name: &str,
                parent: i32,
                pos: &Vector3,
                m: f64,
                com: &Vector3,
                i: &Matrix3| {
        let _ = writeln!(
            s,
            "body {name} {parent} {} {m:.17e} {} {}",
            v3(pos),
            v3(com),
            m3(i)
        );
    };
    let joint = |s: &mut String, kind: &str, axis: &Vector3| {
        let _ = writeln!(s, "joint {kind} {}", v3(axis));
    };
    let _ = writeln!(s, "gravity {}", v3(&t.gravity));
    body(
        &mut s,
        "platform",
        -1,
        &Vector3::zeros(),
        d.moving_platform_mass(),
        &d.moving_platform_com(),
        &d.moving_platform_inertia(),
    );
    joint(&mut s, "free", &Vector3::zeros());
    let mut next = 1;
    let mut actuators = Vec::new();
    let mut closures = Vec::new();
    let names = ["S1", "S2", "S3", "T1", "T2", "T3"];
    for (i, leg) in t.straight.iter().enumerate() {
        let u = unit(leg.u_axis);
        let sh = home.straight[i].direction;
        let s0 = unit(sh - u * u.dot(&sh));
        let h2 = s0.cross(&u);
        let b = &leg.barrel;
        body(
            &mut s,
            &format!("{}_barrel", names[i]),
            -1,
            &leg.base_joint,
            b.mass,
            &(s0 * b.com),
            &axisymmetric(b.inertia_transverse, b.inertia_axial, &s0),
        );
        joint(&mut s, "hinge", &u);
        joint(&mut s, "hinge", &h2);
        let r = &leg.rod;
        body(
            &mut s,
            &format!("{}_rod", names[i]),
            next,
            &Vector3::zeros(),
            r.mass,
            &(s0 * -r.com),
            &axisymmetric(r.inertia_transverse, r.inertia_axial, &s0),
        );
        joint(&mut s, "slide", &s0);
        actuators.push(next + 1);
        closures.push((next + 1, Vector3::zeros(), 0, leg.platform_joint));
        next += 2;
    }
    for (i, leg) in t.bell_crank.iter().enumerate() {
        let n = unit(leg.crank_axis);
        let c = &leg.crank;
        let crank = next;
        body(
            &mut s,
            &format!("{}_crank", names[3 + i]),
            -1,
            &leg.crank_pivot,
            c.mass,
            &(c.com - leg.crank_pivot),
            &c.inertia,
        );
        joint(&mut s, "hinge", &n);
        // Crank rod on its U joint at c₂ (zero angles: the rod ⟂ n toward the home joint).
        let uh = home.bell_crank[i].rod_direction;
        let u0 = unit(uh - n * n.dot(&uh));
        let r = &leg.rod;
        body(
            &mut s,
            &format!("{}_crank_rod", names[3 + i]),
            crank,
            &(leg.rod_pin - leg.crank_pivot),
            r.mass,
            &(u0 * r.com),
            &axisymmetric(r.inertia_transverse, r.inertia_axial, &u0),
        );
        joint(&mut s, "hinge", &n);
        joint(&mut s, "hinge", &u0.cross(&n));
        closures.push((crank + 1, u0 * leg.rod_length, 0, leg.platform_joint));
        // Cylinder: barrel on a U joint at c₀, piston on a slide, pinned to the crank at c₁.
        let t0 = unit(leg.cylinder_pin - leg.cylinder_base);
        let b = &leg.barrel;
        body(
            &mut s,
            &format!("{}_barrel", names[3 + i]),
            -1,
            &leg.cylinder_base,
            b.mass,
            &(t0 * b.com),
            &axisymmetric(b.inertia_transverse, b.inertia_axial, &t0),
        );
        joint(&mut s, "hinge", &n);
        joint(&mut s, "hinge", &t0.cross(&n));
        let p = &leg.piston;
        body(
            &mut s,
            &format!("{}_piston", names[3 + i]),
            crank + 2,
            &Vector3::zeros(),
            p.mass,
            &(t0 * -p.com),
            &axisymmetric(p.inertia_transverse, p.inertia_axial, &t0),
        );
        joint(&mut s, "slide", &t0);
        actuators.push(crank + 3);
        closures.push((
            crank + 3,
            Vector3::zeros(),
            crank,
            leg.cylinder_pin - leg.crank_pivot,
        ));
        next += 4;
    }
    for a in actuators {
        let _ = writeln!(s, "actuator {a}");
    }
    for (a, pa, b, pb) in closures {
        let _ = writeln!(s, "closure {a} {} {b} {}", v3(&pa), v3(&pb));
    }
    Ok(s)
}

/// The geometry the plain compiled IK reads (the inputs of eq. 4–7, as
/// `python/tests/reference_numpy.py` reads them from the TOML): `straight a b_B` and
/// `bell pivot n c1 c2 c0 d_B rod_length branch` lines.
fn geometry_text(t: &Table) -> String {
    let mut s = String::new();
    for l in &t.straight {
        let _ = writeln!(
            s,
            "straight {} {}",
            v3(&l.base_joint),
            v3(&l.platform_joint)
        );
    }
    for l in &t.bell_crank {
        let _ = writeln!(
            s,
            "bell {} {} {} {} {} {} {:.17e} {}",
            v3(&l.crank_pivot),
            v3(&unit(l.crank_axis)),
            v3(&l.cylinder_pin),
            v3(&l.rod_pin),
            v3(&l.cylinder_base),
            v3(&l.platform_joint),
            l.rod_length,
            l.branch.sign()
        );
    }
    s
}

/// The calling thread's CPU time, ns: what one core spends, unaffected by other processes
/// taking turns on a shared machine.
fn thread_ns() -> f64 {
    use nix::time::{clock_gettime, ClockId};
    clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID)
        .map(|t| t.tv_sec() as f64 * 1e9 + t.tv_nsec() as f64)
        .unwrap_or(f64::NAN)
}

/// Least mean thread CPU time per call over `repeats` passes over `n` inputs, ns, after one
/// warm pass.
fn time_ns(n: usize, repeats: usize, mut f: impl FnMut(usize)) -> f64 {
    for k in 0..n {
        f(k);
    }
    let mut best = f64::INFINITY;
    for _ in 0..repeats {
        let t0 = thread_ns();
        for k in 0..n {
            f(k);
        }
        best = best.min((thread_ns() - t0) / n as f64);
    }
    best
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let cfg = TableConfig::from_path(&args.table).map_err(|e| e.to_string())?;
    let table = cfg.table;
    // The dynamics benches' payload, on the table given.
    let d = Dynamics::with_payload(&table, shaketable_benches::bench_payload())
        .map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let write = |name: &str, text: &str| {
        let p = args.out.join(name);
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    write("model.txt", &model_text(&d)?)?;
    write("geometry.txt", &geometry_text(&table))?;

    let states = shaketable_benches::seeded_states(&table, args.states, 7);
    let mut forces = Vec::with_capacity(states.len());
    let mut text = String::new();
    let mut fd_err: f64 = 0.0;
    let mut fd_peak: f64 = 0.0;
    for (x, xd, xdd) in &states {
        let id = d.inverse_dynamics(x, xd, xdd).map_err(|e| e.to_string())?;
        let ik = table.ik(x).map_err(|e| e.to_string())?;
        let jac = table.jacobian(&ik.legs);
        let fd = d
            .forward_dynamics(x, xd, &id.forces)
            .map_err(|e| e.to_string())?;
        fd_err = fd_err.max((fd - xdd).amax());
        fd_peak = fd_peak.max(xdd.amax());
        let pm = PlatformMotion::from_pose_rates(x, xd, xdd);
        let r = x.rotation();
        let mut line = String::new();
        let mut put = |v: &[f64]| {
            for a in v {
                let _ = write!(line, "{a:.17e} ");
            }
        };
        put(x.position.as_slice());
        put(r.transpose().as_slice()); // row-major
        put(pm.v.as_slice());
        put(pm.w.as_slice());
        put(pm.a.as_slice());
        put(pm.dw.as_slice());
        put(id.forces.as_slice());
        put(ik.lengths.as_slice());
        put(jac.transpose().as_slice()); // row-major
        put(x.to_vector().as_slice());
        let _ = writeln!(text, "{}", line.trim_end());
        forces.push(id.forces);
    }
    write("states.txt", &text)?;

    let n = states.len();
    let r = args.repeats;
    let id_ns = time_ns(n, r, |k| {
        let (x, xd, xdd) = &states[k];
        let _ = black_box(d.inverse_dynamics(black_box(x), black_box(xd), black_box(xdd)));
    });
    let fd_ns = time_ns(n, r, |k| {
        let (x, xd, _) = &states[k];
        let _ = black_box(d.forward_dynamics(black_box(x), black_box(xd), black_box(&forces[k])));
    });
    let ik_ns = time_ns(n, r, |k| {
        let _ = black_box(table.ik(black_box(&states[k].0)));
    });
    let ikj_ns = time_ns(n, r, |k| {
        if let Ok(ik) = table.ik(black_box(&states[k].0)) {
            black_box(table.jacobian(&ik.legs));
        }
    });
    let json = format!(
        "{{\"states\": {n}, \"repeats\": {r}, \"inverse_dynamics_ns\": {id_ns:.3}, \
         \"forward_dynamics_ns\": {fd_ns:.3}, \"ik_ns\": {ik_ns:.3}, \"ik_jacobian_ns\": {ikj_ns:.3}, \
         \"fd_self_check_rel\": {:.3e}}}\n",
        fd_err / fd_peak
    );
    write("project.json", &json)?;
    print!("{json}");
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("peers: {e}");
        std::process::exit(2);
    }
}
