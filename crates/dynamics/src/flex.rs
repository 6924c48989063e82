//! The platform's flexible modes (the table file's `[[flexible_mode]]`): modal coordinates
//! driven by the platform's rigid motion, their shapes evaluated at each control
//! accelerometer. Only the simulated sensors (`shaketable-sim`'s rig) see them; the rigid-body dynamics, and so the
//! controller's model, stay as they are.
//!
//! Each mode k is a base-excited oscillator: the platform is carried at its actuator joints,
//! and the overhanging plate between and beyond them lags the joints' motion,
//!
//! q̈_k + 2ζ_k ω_k q̇_k + ω_k² q_k = −Γ_k · ẍ_rigid,
//!
//! with ẍ_rigid the six pose-coordinate accelerations and Γ_k the mode's participation
//! factors (dimensionless for translations, m for rotations). q_k is the elastic
//! displacement, normal to the platform (its z axis), where the shape φ_k is 1; a point at
//! (x, y) of the platform frame moves φ_k(x, y) q_k along z, so an accelerometer with axis n
//! reads n_z φ_k q̈_k on top of the rigid motion. Shapes on the half-sizes a, b:
//!
//! | shape | φ(x, y) |
//! |---|---|
//! | `bending_x` (bends about y) | 1.5 (x/a)² − 0.5 (the free–free beam's first mode as a zero-mean parabola) |
//! | `bending_y` (bends about x) | 1.5 (y/b)² − 0.5 |
//! | `torsion` (twist) | (x/a) (y/b) |

use serde::Deserialize;
use shaketable_kinematics::config::{GeometryError, TableConfig};
use shaketable_kinematics::{Vector3, Vector6};

/// Most flexible modes a table file declares.
pub const MAX_MODES: usize = 4;

/// Frequencies accepted, Hz: below 20 Hz a platform mode sits inside every test band's
/// rigid-body range (not a stiff platform); above 2 kHz it is beyond any loop's Nyquist.
pub const FREQUENCY_RANGE: (f64, f64) = (20.0, 2000.0);

/// Damping ratios accepted: welded steel is 0.2 %–5 %; 20 % is a heavily damped assembly.
pub const DAMPING_RANGE: (f64, f64) = (0.001, 0.2);

/// Largest |participation| of a translation (dimensionless) or a rotation (m).
pub const MAX_PARTICIPATION: f64 = 2.0;

/// A mode shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// Bending about the platform's y axis: 1.5 (x/a)² − 0.5.
    BendingX,
    /// Bending about the platform's x axis: 1.5 (y/b)² − 0.5.
    BendingY,
    /// Twist: (x/a)(y/b).
    Torsion,
}

/// One `[[flexible_mode]]` as written.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeFile {
    /// Name, for messages.
    pub name: String,
    /// Shape.
    pub shape: Shape,
    /// Natural frequency, Hz.
    pub frequency: f64,
    /// Damping ratio.
    pub damping: f64,
    /// Participation factors [x, y, z, roll, pitch, yaw] (rotations in m).
    pub participation: [f64; 6],
}

/// A validated mode and its state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mode {
    /// Shape.
    pub shape: Shape,
    /// Natural frequency, Hz.
    pub frequency: f64,
    /// Damping ratio.
    pub damping: f64,
    /// Participation factors.
    pub participation: [f64; 6],
    q: f64,
    qd: f64,
    qdd: f64,
}

/// The platform's flexible modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlexModes {
    modes: [Option<Mode>; MAX_MODES],
    /// Platform half-sizes a, b, m.
    half: [f64; 2],
}

fn err(field: String, message: String) -> GeometryError {
    GeometryError { field, message }
}

impl FlexModes {
    /// A rigid platform (no modes).
    pub fn rigid(half: [f64; 2]) -> Self {
        Self {
            modes: [None; MAX_MODES],
            half,
        }
    }

    /// The modes of a parsed table file (none when it declares none), validated.
    pub fn from_config(cfg: &TableConfig) -> Result<Self, GeometryError> {
        let size = cfg.file.platform.size;
        let half = [size[0] / 2.0, size[1] / 2.0];
        let Some(list) = &cfg.file.flexible_mode else {
            return Ok(Self::rigid(half));
        };
        if list.len() > MAX_MODES {
            return Err(err(
                "flexible_mode".into(),
                format!("at most {MAX_MODES} modes, got {}", list.len()),
            ));
        }
        let mut out = Self::rigid(half);
        for (i, (t, slot)) in list.iter().zip(out.modes.iter_mut()).enumerate() {
            let f: ModeFile =
                toml::Value::Table(t.clone())
                    .try_into()
                    .map_err(|e: toml::de::Error| {
                        err(format!("flexible_mode[{i}]"), e.message().to_string())
                    })?;
            *slot = Some(validate(i, &f)?);
        }
        Ok(out)
    }

    /// The reference table's modes.
    pub fn reference() -> Result<Self, GeometryError> {
        Self::from_config(&TableConfig::reference())
    }

    /// Validates the table file's `text` as [`FlexModes::from_config`] does, and puts the
    /// line of the offending `[[flexible_mode]]` field into the message.
    pub fn check_table_text(text: &str, cfg: &TableConfig) -> Result<(), GeometryError> {
        Self::from_config(cfg).map(|_| ()).map_err(|e| {
            let line = mode_line(text, &e.field);
            match line {
                Some(l) => GeometryError {
                    message: format!("line {l}: {}", e.message),
                    ..e
                },
                None => e,
            }
        })
    }

    /// The modes declared.
    pub fn modes(&self) -> impl Iterator<Item = &Mode> {
        self.modes.iter().flatten()
    }

    /// Advances every mode by `dt` under the rigid pose-coordinate accelerations `rigid`
    /// (semi-implicit Euler, sub-steps of at most 0.05/ω). Allocation-free.
    pub fn step(&mut self, rigid: &Vector6, dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        for m in self.modes.iter_mut().flatten() {
            let w = 2.0 * core::f64::consts::PI * m.frequency;
            let force: f64 = m
                .participation
                .iter()
                .zip(rigid.iter())
                .map(|(g, a)| -g * a)
                .sum();
            let force = if force.is_finite() { force } else { 0.0 };
            let sub = ((w * dt / 0.05).ceil() as usize).clamp(1, 4096);
            let h = dt / sub as f64;
            for _ in 0..sub {
                m.qdd = force - 2.0 * m.damping * w * m.qd - w * w * m.q;
                m.qd += m.qdd * h;
                m.q += m.qd * h;
            }
        }
    }

    /// The elastic acceleration along the platform's z axis at `r` (platform frame):
    /// Σ φ_k(r) q̈_k. Allocation-free.
    pub fn elastic_acceleration(&self, r: &Vector3) -> f64 {
        self.modes()
            .map(|m| shape_at(m.shape, self.half, r) * m.qdd)
            .sum()
    }

    /// Displaces mode `index` (in declaration order) to `q` at rest, the others at rest at
    /// zero: the start of a free decay. False when there is no such mode.
    pub fn kick(&mut self, index: usize, q: f64) -> bool {
        let found = self.modes.get(index).is_some_and(Option::is_some);
        if found {
            for (k, m) in self.modes.iter_mut().enumerate() {
                if let Some(m) = m {
                    m.q = if k == index { q } else { 0.0 };
                    m.qd = 0.0;
                    m.qdd = 0.0;
                }
            }
        }
        found
    }

    /// The platform's half-sizes a, b, m.
    pub fn half(&self) -> [f64; 2] {
        self.half
    }
}

/// φ of `shape` at `r` on half-sizes `half`.
pub fn shape_at(shape: Shape, half: [f64; 2], r: &Vector3) -> f64 {
    let (u, v) = (r.x / half[0], r.y / half[1]);
    match shape {
        Shape::BendingX => 1.5 * u * u - 0.5,
        Shape::BendingY => 1.5 * v * v - 0.5,
        Shape::Torsion => u * v,
    }
}

fn validate(i: usize, f: &ModeFile) -> Result<Mode, GeometryError> {
    let field = |k: &str| format!("flexible_mode[{i}].{k}");
    let range = |k: &str, v: f64, (lo, hi): (f64, f64), unit: &str| {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(v)
        } else {
            Err(err(
                field(k),
                format!("{} = {v}: must be in [{lo}, {hi}]{unit}", field(k)),
            ))
        }
    };
    if f.name.trim().is_empty() || f.name.len() > 32 {
        return Err(err(
            field("name"),
            format!(
                "{} = {:?}: must be 1 to 32 characters",
                field("name"),
                f.name
            ),
        ));
    }
    let frequency = range("frequency", f.frequency, FREQUENCY_RANGE, " Hz")?;
    let damping = range("damping", f.damping, DAMPING_RANGE, "")?;
    for (j, g) in f.participation.iter().enumerate() {
        if !(g.is_finite() && g.abs() <= MAX_PARTICIPATION) {
            return Err(err(
                field("participation"),
                format!(
                    "{}[{j}] = {g}: must be in [-{MAX_PARTICIPATION}, {MAX_PARTICIPATION}] \
                     (dimensionless for x, y, z; m for roll, pitch, yaw)",
                    field("participation")
                ),
            ));
        }
    }
    Ok(Mode {
        shape: f.shape,
        frequency,
        damping,
        participation: f.participation,
        q: 0.0,
        qd: 0.0,
        qdd: 0.0,
    })
}

/// The 1-based line of `flexible_mode[i].key` (or of the i-th header) in `text`.
fn mode_line(text: &str, field: &str) -> Option<usize> {
    let rest = field.strip_prefix("flexible_mode")?;
    let (nth, key) = match rest.strip_prefix('[') {
        Some(r) => {
            let (n, k) = r.split_once(']')?;
            (n.parse::<usize>().ok()?, k.strip_prefix('.'))
        }
        None => (0, None),
    };
    let mut seen = 0usize;
    let mut header = None;
    for (l, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            if header.is_some() {
                break;
            }
            if t == "[[flexible_mode]]" {
                if seen == nth {
                    header = Some(l + 1);
                }
                seen += 1;
            }
            continue;
        }
        if let (Some(_), Some(k)) = (header, key) {
            if t.strip_prefix(k)
                .is_some_and(|r| r.trim_start().starts_with('='))
            {
                return Some(l + 1);
            }
        }
    }
    header
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ω_n and ζ of a sampled free decay by an AR(2) (Prony) fit: x[n+1] = c1 x[n] + c2
    /// x[n−1] by least squares, whose poles are e^{(−ζω ± jω_d) T}.
    pub(crate) fn prony(x: &[f64], dt: f64) -> (f64, f64) {
        let (mut s11, mut s12, mut s22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for w in x.windows(3) {
            let (x0, x1, x2) = (w[0], w[1], w[2]);
            s11 += x1 * x1;
            s12 += x1 * x0;
            s22 += x0 * x0;
            b1 += x2 * x1;
            b2 += x2 * x0;
        }
        let det = s11 * s22 - s12 * s12;
        let c1 = (b1 * s22 - b2 * s12) / det;
        let c2 = (s11 * b2 - s12 * b1) / det;
        // z² − c1 z − c2 = 0, complex pair: |z|² = −c2, Re z = c1/2.
        let r = (-c2).sqrt();
        let theta = (c1 / (2.0 * r)).acos();
        let (sigma, wd) = (-r.ln() / dt, theta / dt);
        let wn = (sigma * sigma + wd * wd).sqrt();
        (wn / (2.0 * core::f64::consts::PI), sigma / wn)
    }

    #[test]
    fn the_reference_table_declares_its_three_modes() {
        let f = FlexModes::reference().unwrap();
        let freqs: Vec<f64> = f.modes().map(|m| m.frequency).collect();
        assert_eq!(freqs, vec![72.0, 78.0, 115.0]);
        assert_eq!(f.half(), [0.9, 0.9]);
    }

    #[test]
    fn each_mode_decays_freely_at_its_frequency_and_damping() {
        let f0 = FlexModes::reference().unwrap();
        let corner = Vector3::new(0.85, 0.85, 0.15);
        for (k, m) in f0.modes().enumerate() {
            let mut f = f0;
            assert!(f.kick(k, 1e-4));
            let dt = 1e-3;
            let x: Vec<f64> = (0..400)
                .map(|_| {
                    f.step(&Vector6::zeros(), dt);
                    f.elastic_acceleration(&corner)
                })
                .collect();
            let (fr, z) = prony(&x, dt);
            assert!(
                (fr / m.frequency - 1.0).abs() < 2e-3,
                "mode {k}: {fr} Hz vs {}",
                m.frequency
            );
            assert!(
                (z / m.damping - 1.0).abs() < 0.02,
                "mode {k}: ζ {z} vs {}",
                m.damping
            );
        }
    }

    #[test]
    fn a_mode_is_driven_by_its_participating_dofs_only() {
        let mut f = FlexModes::reference().unwrap();
        let pitch = Vector6::new(0.0, 0.0, 0.0, 0.0, 10.0, 0.0);
        for _ in 0..50 {
            f.step(&pitch, 1e-3);
        }
        let q: Vec<f64> = f.modes().map(|m| m.q.abs()).collect();
        assert!(q[0] == 0.0 && q[1] == 0.0 && q[2] > 1e-6, "{q:?}");
    }

    #[test]
    fn modes_out_of_range_are_refused_with_line_field_and_range() {
        let text = reference_text().replace("frequency = 115.0", "frequency = 5.0");
        let cfg = TableConfig::from_toml_str(&text).unwrap();
        let e = FlexModes::check_table_text(&text, &cfg).unwrap_err();
        assert_eq!(e.field, "flexible_mode[2].frequency");
        assert!(
            e.message
                .contains("frequency = 5: must be in [20, 2000] Hz")
                && e.message.starts_with("line "),
            "{}",
            e.message
        );
        let line: usize = e.message[5..].split(':').next().unwrap().parse().unwrap();
        assert!(text
            .lines()
            .nth(line - 1)
            .unwrap()
            .starts_with("frequency = 5.0"));
        let text = reference_text().replace("damping = 0.02\n", "damping = 0.5\n");
        let cfg = TableConfig::from_toml_str(&text).unwrap();
        let e = FlexModes::check_table_text(&text, &cfg).unwrap_err();
        assert_eq!(e.field, "flexible_mode[2].damping");
    }

    pub(crate) fn reference_text() -> String {
        include_str!("../../../configs/reference-table.toml").to_string()
    }
}
