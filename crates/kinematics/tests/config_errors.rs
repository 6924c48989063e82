//! One test per validation error of the table TOML: each names the field (or line) and value.

use shaketable_kinematics::config::{TableConfig, REFERENCE_TABLE_TOML};

/// The reference file with one line replaced (the `nth` line starting with `key =`).
fn edit(key: &str, nth: usize, new_value: &str) -> String {
    let mut seen = 0;
    let mut done = false;
    let out: Vec<String> = REFERENCE_TABLE_TOML
        .lines()
        .map(|l| {
            if !done && l.trim_start().starts_with(&format!("{key} =")) {
                if seen == nth {
                    done = true;
                    return format!("{key} = {new_value}");
                }
                seen += 1;
            }
            l.to_string()
        })
        .collect();
    assert!(done, "no line {key} #{nth} in the reference table");
    out.join("\n")
}

fn error_of(text: &str) -> String {
    match TableConfig::from_toml_str(text) {
        Ok(_) => panic!("expected a validation error"),
        Err(e) => e.to_string(),
    }
}

#[track_caller]
fn expect(text: &str, needles: &[&str]) {
    let e = error_of(text);
    for n in needles {
        assert!(e.contains(n), "error {e:?} lacks {n:?}");
    }
}

#[test]
fn reference_table_is_valid_and_round_trips() {
    let c = TableConfig::reference();
    let again = TableConfig::from_toml_str(&c.to_toml()).unwrap();
    assert_eq!(again.table, c.table);
}

#[test]
fn negative_rod_length_names_field_and_value() {
    let text = edit("rod_length", 2, "-0.5");
    assert_eq!(
        error_of(&text),
        "bell_crank[2].rod_length: must be > 0, got -0.5"
    );
}

#[test]
fn nan_is_rejected() {
    expect(
        &edit("mass", 0, "nan"),
        &["platform.mass", "must be in (0, 100000] kg", "NaN"],
    );
}

#[test]
fn infinity_is_rejected() {
    expect(
        &edit("clearance", 0, "inf"),
        &["clearance", "must be finite", "inf"],
    );
}

#[test]
fn non_finite_vector_component_is_rejected() {
    expect(
        &edit("base_joint", 1, "[0.0, nan, 0.3]"),
        &["straight[1].base_joint[1]", "finite"],
    );
}

#[test]
fn unknown_field_is_rejected_with_line() {
    let text =
        REFERENCE_TABLE_TOML.replace("clearance = 0.02", "clearance = 0.02\nclearence = 0.03");
    expect(&text, &["line", "unknown field", "clearence"]);
}

#[test]
fn malformed_toml_gives_the_line() {
    let text = REFERENCE_TABLE_TOML.replace("clearance = 0.02", "clearance = = 0.02");
    let e = error_of(&text);
    // The parser's error names the line; the line names the field and the value.
    assert!(
        e.starts_with("clearance: line 9: clearance = = 0.02: "),
        "{e}"
    );
}

/// Regression: a type error named only the line ("invalid type: string, expected f64");
/// it names the field and the value as written too.
#[test]
fn a_type_error_names_the_field_and_the_value() {
    let text = REFERENCE_TABLE_TOML.replace("mass = 1500.0", "mass = \"heavy\"");
    expect(
        &text,
        &["platform.mass", "line", "\"heavy\"", "invalid type"],
    );
}

#[test]
fn missing_field_is_rejected() {
    let text = REFERENCE_TABLE_TOML.replace("clearance = 0.02\n", "");
    expect(&text, &["clearance"]);
}

#[test]
fn non_unit_axis_is_rejected() {
    expect(
        &edit("crank_axis", 1, "[0.0, 2.0, 0.0]"),
        &["bell_crank[1].crank_axis", "unit vector", "norm 2"],
    );
    expect(
        &edit("u_axis", 0, "[1.0, 0.1, 0.0]"),
        &["straight[0].u_axis", "unit vector"],
    );
}

#[test]
fn unreachable_home_is_rejected() {
    // Home 1 m higher: the crank rods cannot reach up there.
    expect(
        &edit("home", 0, "[0.0, 0.0, 3.55, 0.0, 0.0, 0.0]"),
        &[
            "platform.home",
            "not reachable",
            "T1",
            "cannot reach",
            "too short by 0.2",
        ],
    );
    // S1's stroke ends below its home length.
    expect(
        &edit("length_max", 0, "1.9"),
        &["platform.home", "not feasible", "S1", "stroke"],
    );
}

#[test]
fn home_outside_crank_range_is_rejected() {
    expect(
        &edit("theta_min", 0, "0.1"),
        &["platform.home", "crank angle", "T1"],
    );
}

#[test]
fn wrong_schema_version_is_rejected() {
    expect(
        &edit("schema_version", 0, "2"),
        &["schema_version", "got 2"],
    );
}

#[test]
fn actuator_names_must_be_in_order() {
    let text = REFERENCE_TABLE_TOML.replacen("name = \"S2\"", "name = \"S3\"", 1);
    expect(&text, &["straight[1].name", "\"S2\"", "got \"S3\""]);
}

#[test]
fn exactly_three_of_each_leg() {
    let start = REFERENCE_TABLE_TOML.find("[[straight]]").unwrap();
    let second = start
        + 1
        + REFERENCE_TABLE_TOML[start + 1..]
            .find("[[straight]]")
            .unwrap();
    let text = format!(
        "{}{}",
        &REFERENCE_TABLE_TOML[..start],
        &REFERENCE_TABLE_TOML[second..]
    );
    expect(&text, &["straight", "exactly 3", "got 2"]);
}

#[test]
fn inverted_ranges_are_rejected() {
    expect(
        &edit("length_max", 0, "1.0"),
        &["straight[0].length_max", "must be >"],
    );
}

#[test]
fn inertia_must_be_positive_definite_and_symmetric() {
    expect(
        &edit(
            "inertia",
            0,
            "[[416.25, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 810.0]]",
        ),
        &["platform.inertia", "positive definite"],
    );
    expect(
        &edit(
            "inertia",
            0,
            "[[416.25, 5.0, 0.0], [0.0, 416.25, 0.0], [0.0, 0.0, 810.0]]",
        ),
        &["platform.inertia", "symmetric"],
    );
    expect(
        &edit(
            "inertia",
            0,
            "[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 810.0]]",
        ),
        &["platform.inertia", "triangle inequality"],
    );
}

#[test]
fn axisymmetric_part_inertia_must_be_physical() {
    let text = REFERENCE_TABLE_TOML.replacen("inertia_axial = 0.15", "inertia_axial = 15.0", 1);
    expect(
        &text,
        &["straight[0].barrel.inertia_axial", "inertia_transverse"],
    );
}

#[test]
fn non_positive_mass_is_rejected() {
    let text = REFERENCE_TABLE_TOML.replacen("mass = 35.0", "mass = 0.0", 1);
    expect(&text, &["straight[0].rod.mass", "must be > 0, got 0"]);
}

#[test]
fn branch_must_be_plus_or_minus() {
    expect(
        &edit("branch", 0, "\"up\""),
        &["bell_crank[0].branch", "\"plus\" or \"minus\"", "\"up\""],
    );
}

#[test]
fn cylinder_must_move_in_the_crank_plane() {
    let text = edit("cylinder_base", 0, "[-1.7, 0.7, 0.85]");
    expect(&text, &["bell_crank[0].cylinder_base", "crank plane"]);
}

#[test]
fn crank_pin_on_the_axis_is_rejected() {
    expect(
        &edit("rod_pin", 0, "[-2.1, 0.6, 1.95]"),
        &["bell_crank[0].rod_pin", "off the crank axis"],
    );
}

#[test]
fn swing_limit_must_be_below_a_right_angle() {
    let text = REFERENCE_TABLE_TOML.replacen("swing = [0.35, 0.35]", "swing = [2.0, 0.35]", 1);
    expect(&text, &["straight[0].spherical_joint.swing[0]", "π/2"]);
}

#[test]
fn dead_centre_threshold_must_be_below_one() {
    expect(
        &edit("dead_centre_threshold", 0, "1.5"),
        &["singularity.dead_centre_threshold", "< 1"],
    );
}

#[test]
fn rate_limits_must_be_positive() {
    let text = REFERENCE_TABLE_TOML.replacen("velocity = 1.2", "velocity = -1.2", 1);
    expect(
        &text,
        &[
            "straight[0].limits.velocity",
            "must be in (0, 5] m/s, got -1.2",
        ],
    );
}

#[test]
fn crank_range_must_lie_within_pi() {
    expect(
        &edit("theta_max", 1, "4.0"),
        &["bell_crank[1].theta_max", "[-π, π]"],
    );
}
