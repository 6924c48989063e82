//! `standard::plan::StdPlan::build`: the default standard deployment validates (4 classic
//! buses at 1 kHz, greedy PDO packing), and each configuration error `shaketable check
//! --config` must explain names the file/field, the node, the object and the value: a bad EDS
//! path, an unmappable object, a type mismatch, a PDO set over the device's capacity, a bus
//! over its load limit, an FD bus, mixing own and standard nodes, a missing signal.

use std::path::{Path, PathBuf};

use shaketable_canbus::config::parse_deployment;
use shaketable_canbus::standard::plan::{SigType, StdPlan};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn default_text() -> String {
    std::fs::read_to_string(root().join("deployment-cia408.toml")).unwrap()
}

fn build_in(text: &str, dir: &Path) -> Result<StdPlan, String> {
    let d = parse_deployment(text).map_err(|e| e.to_string())?;
    StdPlan::build(&d.can, d.rate_hz, dir).map_err(|e| e.to_string())
}

fn build(text: &str) -> Result<StdPlan, String> {
    build_in(text, &root())
}

#[test]
fn default_standard_deployment_validates() {
    let p = build(&default_text()).unwrap();
    assert_eq!(p.buses.len(), 4);
    assert_eq!(p.nodes.len(), 15);
    let io1 = p.nodes.iter().find(|n| n.name == "IO1").unwrap();
    assert_eq!(io1.tpdos.len(), 1);
    assert_eq!(io1.tpdos[0].len(), 8);
    assert_eq!(io1.tpdos[0].cob_id, 0x180 + 21);
    let v = p.nodes.iter().find(|n| n.name == "S1.valve").unwrap();
    assert_eq!(v.rpdos[0].entries[0], (0x6040, 0, SigType::U16));
    assert_eq!(v.rpdos[0].entries[1], (0x6300, 1, SigType::I16));
    assert_eq!(v.control_mode, Some(2));
    assert_eq!(v.device_type & 0xFFFF, 408);
    let r = p.load_report();
    assert!(r.buses.iter().all(|b| b.ok()), "{r}");
    assert!(r.buses[0].load_percent > 70.0 && r.buses[0].load_percent < 80.0);
    // SI scaling of a position.
    let pos = p.actuators[0].position;
    assert!((pos.to_si(1_000_000.0) - 2.0).abs() < 1e-12);
}

#[test]
fn bad_eds_path_names_node_field_and_path() {
    let t = default_text().replacen(
        "eds = \"eds/valve-408.eds\"",
        "eds = \"eds/no-such.eds\"",
        1,
    );
    let e = build(&t).unwrap_err();
    assert!(
        e.contains("can.node[0].eds") && e.contains("eds/no-such.eds"),
        "{e}"
    );
    assert!(e.contains("S1.valve") && e.contains("cannot read"), "{e}");
}

#[test]
fn unmappable_object_names_node_object_and_field() {
    // 0x6043 control mode is not PDO-mappable in the valve's EDS.
    let t = default_text().replacen(
        "spool_actual = { node = \"S1.valve\", object = 0x6301, sub = 1, type = \"i16\", full_scale = 16384 }",
        "spool_actual = { node = \"S1.valve\", object = 0x6043, sub = 0, type = \"i8\", full_scale = 16384 }",
        1,
    );
    let e = build(&t).unwrap_err();
    assert!(e.contains("can.actuator[0].spool_actual.object"), "{e}");
    assert!(e.contains("S1.valve") && e.contains("0x6043:00"), "{e}");
    assert!(e.contains("not mappable into a TPDO"), "{e}");
}

#[test]
fn type_mismatch_names_node_object_and_both_types() {
    let t = default_text().replacen(
        "object = 0x6004, sub = 0, type = \"u32\"",
        "object = 0x6004, sub = 0, type = \"i16\"",
        1,
    );
    let e = build(&t).unwrap_err();
    assert!(e.contains("can.actuator[0].position.type"), "{e}");
    assert!(e.contains("S1.pos") && e.contains("0x6004:00"), "{e}");
    assert!(e.contains("UNSIGNED32") && e.contains("INTEGER16"), "{e}");
}

#[test]
fn pdo_set_over_capacity_names_node_and_object() {
    // An I/O module with a single TPDO: IO3 needs two (4 pressures + the inputs byte).
    let dir = std::env::temp_dir().join(format!("std_plan_cap_{}", std::process::id()));
    std::fs::create_dir_all(dir.join("eds")).unwrap();
    for f in ["valve-408.eds", "position-406.eds", "io-401.eds"] {
        std::fs::copy(root().join("eds").join(f), dir.join("eds").join(f)).unwrap();
    }
    let io = std::fs::read_to_string(root().join("eds/io-401.eds")).unwrap();
    let mut out = String::new();
    let mut skip = false;
    for l in io.lines() {
        let t = l.trim();
        if t.starts_with('[') {
            let u = t.to_ascii_uppercase();
            skip = u.starts_with("[1A01")
                || u.starts_with("[1A02")
                || u.starts_with("[1A03")
                || u.starts_with("[1801")
                || u.starts_with("[1802")
                || u.starts_with("[1803");
        }
        if !skip {
            out.push_str(l);
            out.push('\n');
        }
    }
    std::fs::write(dir.join("eds/io-1tpdo.eds"), out).unwrap();
    let t = default_text().replace("eds = \"eds/io-401.eds\"", "eds = \"eds/io-1tpdo.eds\"");
    let e = build_in(&t, &dir).unwrap_err();
    assert!(e.contains("IO3") && e.contains("0x6000:01"), "{e}");
    assert!(e.contains("TPDO") && e.contains("does not fit"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bus_over_its_load_limit_is_refused() {
    let t = default_text().replacen("load_limit_percent = 80", "load_limit_percent = 50", 1);
    let e = build(&t).unwrap_err();
    assert!(e.contains("can.bus[0]") && e.contains("can0"), "{e}");
    assert!(e.contains("exceeds the limit 50 %"), "{e}");
    // At 500 Hz the same buses fit.
    let t = default_text().replacen("rate_hz = 1000", "rate_hz = 500", 1);
    build(&t).unwrap();
}

#[test]
fn fd_bus_mixing_and_missing_signals_are_refused() {
    let fd = default_text().replacen(
        "kind = \"classic\"\nbitrate = 1_000_000\n",
        "kind = \"fd\"\nbitrate = 1_000_000\ndata_bitrate = 5_000_000\n",
        1,
    );
    let e = build(&fd).unwrap_err();
    assert!(e.contains("classic CAN"), "{e}");
    let mixed = default_text().replacen("profile = \"cia406\"\n", "", 1);
    let e = build(&mixed).unwrap_err();
    assert!(e.contains("mixing"), "{e}");
    let no_pb = default_text().replacen(
        "pressure_b = { node = \"IO1\", object = 0x6401, sub = 2, type = \"i16\", scale = 1.0e4, offset = 0.0 }",
        "",
        1,
    );
    let e = build(&no_pb).unwrap_err();
    assert!(
        e.contains("can.actuator[0].pressure_b") && e.contains("(missing)"),
        "{e}"
    );
    let wrong_vendor_field = default_text().replacen("vendor_id = 0x0000_02AB\n", "", 1);
    let e = build(&wrong_vendor_field).unwrap_err();
    assert!(e.contains("vendor_id") && e.contains("S1.valve"), "{e}");
    // The own profile's validation refuses a standard deployment rather than misreading it.
    let d = parse_deployment(&default_text()).unwrap();
    assert!(d.can.validate(d.rate_hz).is_err());
}
