//! The `[hydraulics]` section of the table TOML: serde types with documented defaults, and
//! validation whose errors name the field (`hydraulics.supply_pressure: must be > 0, got -1`).

use super::{ClassParams, Hydraulics, Supply};
use crate::Real;
use serde::{Deserialize, Serialize};
use shaketable_kinematics::config::{GeometryError, TableConfig};
use shaketable_kinematics::Table;
use std::format;
use std::string::{String, ToString};

/// `[hydraulics]`: the power unit, the integrator and the two actuator classes. Every field
/// is required: a table's hydraulics are its own (the pre-check's valve-flow limit and the
/// simulated plant use them), never silently another table's. [`Default`] gives the
/// reference table's values ([`Hydraulics::defaults_for`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydraulicsFile {
    /// Supply pressure at the valves, Pa.
    pub supply_pressure: Real,
    /// Tank pressure at the valves, Pa.
    pub tank_pressure: Real,
    /// Effective bulk modulus, Pa.
    pub bulk_modulus: Real,
    /// Laminar–turbulent transition pressure drop of the orifices, Pa.
    pub laminar_transition: Real,
    /// Lowest chamber pressure (cavitation), Pa.
    pub min_pressure: Real,
    /// Cross-port relief pressure, Pa.
    pub relief_pressure: Real,
    /// Largest RK4 sub-step of the hydraulic states, s.
    pub max_substep: Real,
    /// `[hydraulics.straight]`: S1–S3.
    pub straight: ClassFile,
    /// `[hydraulics.bell_crank]`: T1–T3.
    pub bell_crank: ClassFile,
}

/// `[hydraulics.straight]` / `[hydraulics.bell_crank]`: one actuator class.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassFile {
    /// Bore diameter, m.
    pub bore_diameter: Real,
    /// Rod diameter, m.
    pub rod_diameter: Real,
    /// Rod through both ends (equal areas).
    pub double_rod: bool,
    /// Dead volume of each chamber at its stroke end, m³.
    pub dead_volume: Real,
    /// Valve rated flow per metering edge, m³/s.
    pub rated_flow: Real,
    /// Pressure drop per metering edge at rated flow, Pa.
    pub rated_pressure_drop: Real,
    /// Spool natural frequency, Hz.
    pub spool_frequency: Real,
    /// Spool damping ratio.
    pub spool_damping: Real,
    /// Cross-piston leakage, m³/(s·Pa).
    pub internal_leakage: Real,
    /// Leakage of each chamber to drain, m³/(s·Pa).
    pub external_leakage: Real,
    /// Coulomb friction, N.
    pub coulomb_friction: Real,
    /// Velocity over which Coulomb friction builds up, m/s.
    pub friction_velocity: Real,
    /// Viscous friction, N·s/m.
    pub viscous_friction: Real,
    /// End-stop stiffness, N/m.
    pub stop_stiffness: Real,
    /// End-stop damping, N·s/m.
    pub stop_damping: Real,
}

impl From<ClassParams> for ClassFile {
    fn from(p: ClassParams) -> Self {
        Self {
            bore_diameter: p.bore_diameter,
            rod_diameter: p.rod_diameter,
            double_rod: p.double_rod,
            dead_volume: p.dead_volume,
            rated_flow: p.rated_flow,
            rated_pressure_drop: p.rated_pressure_drop,
            spool_frequency: p.spool_frequency_hz,
            spool_damping: p.spool_damping,
            internal_leakage: p.internal_leakage,
            external_leakage: p.external_leakage,
            coulomb_friction: p.coulomb_friction,
            friction_velocity: p.friction_velocity,
            viscous_friction: p.viscous_friction,
            stop_stiffness: p.stop_stiffness,
            stop_damping: p.stop_damping,
        }
    }
}

impl Default for ClassFile {
    fn default() -> Self {
        ClassParams::STRAIGHT.into()
    }
}

impl Default for HydraulicsFile {
    fn default() -> Self {
        let d = Supply::DEFAULT;
        Self {
            supply_pressure: d.supply_pressure,
            tank_pressure: d.tank_pressure,
            bulk_modulus: d.bulk_modulus,
            laminar_transition: d.laminar_transition,
            min_pressure: d.min_pressure,
            relief_pressure: d.relief_pressure,
            max_substep: Hydraulics::DEFAULT_MAX_SUBSTEP,
            straight: ClassParams::STRAIGHT.into(),
            bell_crank: ClassParams::BELL_CRANK.into(),
        }
    }
}

fn err(field: &str, message: String) -> GeometryError {
    GeometryError {
        field: format!("hydraulics.{field}"),
        message,
    }
}

/// `v` in `lo…hi` (`lo` excluded when `lo_open`) `unit`: the physical range of a
/// hydraulic parameter (docs/dynamics.md).
fn within(
    field: &str,
    v: Real,
    lo: Real,
    lo_open: bool,
    hi: Real,
    unit: &str,
) -> Result<(), GeometryError> {
    let above = if lo_open { v > lo } else { v >= lo };
    if above && v <= hi {
        Ok(())
    } else {
        let open = if lo_open { '(' } else { '[' };
        Err(err(
            field,
            format!("must be in {open}{lo:e}, {hi:e}] {unit}, got {v}"),
        ))
    }
}

impl ClassFile {
    fn validate(&self, class: &str, supply: Real) -> Result<ClassParams, GeometryError> {
        let f = |name: &str| format!("{class}.{name}");
        within(
            &f("bore_diameter"),
            self.bore_diameter,
            1e-3,
            false,
            1.0,
            "m",
        )?;
        within(&f("rod_diameter"), self.rod_diameter, 1e-3, false, 1.0, "m")?;
        if self.rod_diameter >= self.bore_diameter {
            return Err(err(
                &f("rod_diameter"),
                format!(
                    "must be < bore_diameter ({}), got {}",
                    self.bore_diameter, self.rod_diameter
                ),
            ));
        }
        within(&f("dead_volume"), self.dead_volume, 1e-5, true, 0.1, "m³")?;
        within(&f("rated_flow"), self.rated_flow, 1e-6, true, 0.1, "m³/s")?;
        within(
            &f("rated_pressure_drop"),
            self.rated_pressure_drop,
            1e4,
            true,
            supply,
            "Pa (at most supply_pressure)",
        )?;
        within(
            &f("spool_frequency"),
            self.spool_frequency,
            1.0,
            true,
            1e3,
            "Hz",
        )?;
        within(&f("spool_damping"), self.spool_damping, 0.05, true, 5.0, "")?;
        within(
            &f("internal_leakage"),
            self.internal_leakage,
            0.0,
            false,
            1e-8,
            "m³/(s·Pa)",
        )?;
        within(
            &f("external_leakage"),
            self.external_leakage,
            0.0,
            false,
            1e-8,
            "m³/(s·Pa)",
        )?;
        within(
            &f("coulomb_friction"),
            self.coulomb_friction,
            0.0,
            false,
            1e5,
            "N",
        )?;
        within(
            &f("friction_velocity"),
            self.friction_velocity,
            1e-6,
            true,
            1.0,
            "m/s",
        )?;
        within(
            &f("viscous_friction"),
            self.viscous_friction,
            0.0,
            false,
            1e5,
            "N·s/m",
        )?;
        within(
            &f("stop_stiffness"),
            self.stop_stiffness,
            0.0,
            false,
            1e10,
            "N/m",
        )?;
        within(
            &f("stop_damping"),
            self.stop_damping,
            0.0,
            false,
            1e7,
            "N·s/m",
        )?;
        Ok(ClassParams {
            bore_diameter: self.bore_diameter,
            rod_diameter: self.rod_diameter,
            double_rod: self.double_rod,
            dead_volume: self.dead_volume,
            rated_flow: self.rated_flow,
            rated_pressure_drop: self.rated_pressure_drop,
            spool_frequency_hz: self.spool_frequency,
            spool_damping: self.spool_damping,
            internal_leakage: self.internal_leakage,
            external_leakage: self.external_leakage,
            coulomb_friction: self.coulomb_friction,
            friction_velocity: self.friction_velocity,
            viscous_friction: self.viscous_friction,
            stop_stiffness: self.stop_stiffness,
            stop_damping: self.stop_damping,
        })
    }
}

impl HydraulicsFile {
    /// Parses the `[hydraulics]` table as the kinematics crate's `TableFile` holds it.
    pub fn from_toml_table(t: &toml::Table) -> Result<Self, GeometryError> {
        toml::Value::Table(t.clone())
            .try_into()
            .map_err(|e: toml::de::Error| GeometryError {
                field: "hydraulics".to_string(),
                message: e.message().to_string(),
            })
    }

    /// Parses the `[hydraulics]` section of the table file's `text` with its line: a type
    /// error names the line, the field and the value ([`TableConfig`] keeps the section as a
    /// plain TOML table, whose conversion knows neither). `Ok(None)` when the file has none.
    pub fn from_table_text(text: &str) -> Result<Option<Self>, GeometryError> {
        #[derive(Deserialize)]
        struct Doc {
            #[serde(default)]
            hydraulics: Option<HydraulicsFile>,
        }
        toml::from_str::<Doc>(text)
            .map(|d| d.hydraulics)
            .map_err(|e| {
                let site = e
                    .span()
                    .map(|s| shaketable_kinematics::config::TomlSite::at(text, s.start));
                let field = match &site {
                    Some(s) if s.field.starts_with("hydraulics") => s.field.clone(),
                    _ => "hydraulics".to_string(),
                };
                let message = match &site {
                    Some(s) => match &s.value {
                        Some(v) => format!("line {}: {field} = {v}: {}", s.line, e.message()),
                        None => format!("line {}: {}", s.line, e.message()),
                    },
                    None => e.message().to_string(),
                };
                GeometryError { field, message }
            })
    }

    /// Validates the section and builds the model for `table`'s strokes.
    pub fn validate(&self, table: &Table) -> Result<Hydraulics, GeometryError> {
        within(
            "supply_pressure",
            self.supply_pressure,
            1e6,
            false,
            1e8,
            "Pa",
        )?;
        within("min_pressure", self.min_pressure, 0.0, false, 1e6, "Pa")?;
        if !(self.tank_pressure >= self.min_pressure
            && self.tank_pressure < self.supply_pressure
            && self.tank_pressure <= 2e6)
        {
            return Err(err(
                "tank_pressure",
                format!(
                    "must be in [min_pressure ({}), 2e6] Pa and < supply_pressure ({}), got {}",
                    self.min_pressure, self.supply_pressure, self.tank_pressure
                ),
            ));
        }
        within("bulk_modulus", self.bulk_modulus, 1e8, false, 1e10, "Pa")?;
        within(
            "laminar_transition",
            self.laminar_transition,
            1.0,
            false,
            1e6,
            "Pa",
        )?;
        within(
            "relief_pressure",
            self.relief_pressure,
            self.supply_pressure,
            false,
            2.0 * self.supply_pressure,
            "Pa (supply_pressure to twice it)",
        )?;
        within("max_substep", self.max_substep, 1e-7, false, 1e-3, "s")?;
        let straight = self.straight.validate("straight", self.supply_pressure)?;
        let bell = self
            .bell_crank
            .validate("bell_crank", self.supply_pressure)?;
        let cylinders = core::array::from_fn(|i| {
            if i < 3 {
                let l = &table.straight[i];
                straight.cylinder(l.length_min, l.length_max)
            } else {
                let l = &table.bell_crank[i - 3];
                bell.cylinder(l.length_min, l.length_max)
            }
        });
        let h = Hydraulics {
            supply: Supply {
                supply_pressure: self.supply_pressure,
                tank_pressure: self.tank_pressure,
                bulk_modulus: self.bulk_modulus,
                laminar_transition: self.laminar_transition,
                min_pressure: self.min_pressure,
                relief_pressure: self.relief_pressure,
            },
            cylinders,
            max_substep: self.max_substep,
        };
        let stable = Hydraulics::MAX_STABLE_STEP / h.stiffest_rate();
        if self.max_substep > stable {
            return Err(err(
                "max_substep",
                format!(
                    "must be <= {stable:.3e} s for a stable RK4 sub-step (stiffest hydraulic mode {:.3e} 1/s), got {}",
                    h.stiffest_rate(),
                    self.max_substep
                ),
            ));
        }
        Ok(h)
    }
}

impl Hydraulics {
    /// The hydraulics of a parsed table file: its `[hydraulics]` section validated. A file
    /// without one is refused: another table's valves and cylinders would make the
    /// pre-check's flow limit and the simulated plant silently wrong.
    pub fn from_config(config: &TableConfig) -> Result<Self, GeometryError> {
        match &config.file.hydraulics {
            Some(t) => HydraulicsFile::from_toml_table(t)?.validate(&config.table),
            None => Err(GeometryError {
                field: "hydraulics".to_string(),
                message: "section missing: every table file states its own [hydraulics], \
                          [hydraulics.straight] and [hydraulics.bell_crank] (docs/dynamics.md)"
                    .to_string(),
            }),
        }
    }

    /// The reference table's hydraulics (its `[hydraulics]` section).
    pub fn reference() -> Result<Self, GeometryError> {
        Self::from_config(&TableConfig::reference())
    }
}
