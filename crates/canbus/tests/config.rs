//! Deployment config: the shipped default passes the budget; bad values are named in errors.

use shaketable_canbus::config::{check_deployment, parse_deployment};

mod common;
use common::{without_specimen_channels, DEFAULT};

#[test]
fn shipped_default_passes_and_prints_table() {
    let (plan, report) = check_deployment(DEFAULT).unwrap();
    assert_eq!(plan.buses.len(), 2);
    let text = report.to_string();
    println!("{text}");
    assert!(text.contains("can0") && text.contains("can1"));
    for b in &report.buses {
        assert!(b.ok(), "{} at {:.1} %", b.name, b.load_percent);
    }
    assert!(report.buses[0].load_percent > 30.0);
}

/// The figures docs/can-protocol.md quotes: can0 44.0 %, can1 78.33 % (67.85 % before the
/// sensor node's 32-byte TPDO3, +104.8 µs per cycle; 59.0 % before its 24-byte TPDO2, +88.8
/// µs); both within the 80 % budget.
#[test]
fn shipped_default_load_figures() {
    let (plan, report) = check_deployment(DEFAULT).unwrap();
    let near = |a: f64, b: f64, tol: f64| (a - b).abs() < tol;
    let [can0, can1] = &report.buses[..] else {
        panic!("two buses")
    };
    assert!(
        near(can0.load_percent, 44.04, 0.01),
        "{}",
        can0.load_percent
    );
    assert!(
        near(can1.load_percent, 78.33, 0.01),
        "{}",
        can1.load_percent
    );
    assert!(near(can1.busy_us_per_cycle, 783.3, 0.05));
    assert!(near(can1.frames_per_cycle, 11.05, 1e-9));
    assert!(can1.ok() && can1.limit_percent == 80.0);
    let frames = plan.cyclic_frames(&plan.buses[1]);
    let tpdo2 = frames.iter().find(|f| f.label == "IO TPDO2").unwrap();
    assert_eq!(tpdo2.cob_id, 0x290);
    assert_eq!(tpdo2.wire, shaketable_canbus::budget::WireFrame::Fd(24));
}

#[test]
fn specimen_channels_are_read_and_checked() {
    let absent = without_specimen_channels();
    let io = "kind = \"sensor_io\"\n";
    let set = |n: &str| absent.replacen(io, &format!("{io}specimen_channels = {n}\n"), 1);
    let sensor = |text: &str| {
        let (plan, _) = check_deployment(text).unwrap();
        let n = plan.buses[1].nodes.iter().find(|n| n.name == "IO").unwrap();
        n.specimen_channels
    };
    assert_eq!(sensor(&absent), 0, "absent = 0");
    assert_eq!(sensor(&set("0")), 0);
    assert_eq!(sensor(&set("8")), 8);
    // The drives have none.
    let (plan, _) = check_deployment(&set("8")).unwrap();
    assert!(plan.buses[0].nodes.iter().all(|n| n.specimen_channels == 0));
    // Out of range, and on a drive node: named with the value.
    for (text, want) in [
        (set("9"), "can.node[6].specimen_channels = 9: must be 0..=8"),
        (
            set("-1"),
            "can.node[6].specimen_channels = -1: must be 0..=8",
        ),
        (
            set("300"),
            "can.node[6].specimen_channels = 300: must be 0..=8",
        ),
        (
            with("node_id = 1\n", "node_id = 1\nspecimen_channels = 2\n"),
            "can.node[0].specimen_channels = 2: only the sensor/I/O node",
        ),
    ] {
        let e = check_deployment(&text).unwrap_err().to_string();
        assert!(e.starts_with(want), "want {want:?} in {e:?}");
    }
}

/// `array_channels` (the raw control-array channels on the sensor node's TPDO3): read,
/// 0..=12, only on the sensor/I/O node; with channels the bus-load table has the 32-byte
/// TPDO3, without them it has none.
#[test]
fn array_channels_are_read_and_checked() {
    let set = |n: &str| with("array_channels = 12\n", &format!("array_channels = {n}\n"));
    let tpdo3 = |plan: &shaketable_canbus::config::NetworkPlan| {
        plan.cyclic_frames(&plan.buses[1])
            .iter()
            .filter(|f| f.label == "IO TPDO3")
            .count()
    };
    let (plan, load) = check_deployment(DEFAULT).unwrap();
    let io = plan.buses[1].nodes.iter().find(|n| n.name == "IO").unwrap();
    assert_eq!(io.array_channels, 12);
    assert!(plan.buses[0].nodes.iter().all(|n| n.array_channels == 0));
    assert_eq!(tpdo3(&plan), 1);
    // 32 bytes at 1M/5M: 33 nominal bits + 359 data bits = 104.8 µs a cycle on can1.
    let with_array = load.buses[1].busy_us_per_cycle;
    let (plan, load) = check_deployment(&with("array_channels = 12\n", "")).unwrap();
    let io = plan.buses[1].nodes.iter().find(|n| n.name == "IO").unwrap();
    assert_eq!(io.array_channels, 0, "absent = 0");
    assert_eq!(tpdo3(&plan), 0);
    let d = with_array - load.buses[1].busy_us_per_cycle;
    assert!((d - 104.8).abs() < 1e-9, "TPDO3 costs {d} µs");
    for (text, want) in [
        (set("13"), "can.node[6].array_channels = 13: must be 0..=12"),
        (set("-1"), "can.node[6].array_channels = -1: must be 0..=12"),
        (
            with("node_id = 1\n", "node_id = 1\narray_channels = 6\n"),
            "can.node[0].array_channels = 6: only the sensor/I/O node",
        ),
    ] {
        let e = check_deployment(&text).unwrap_err().to_string();
        assert!(e.starts_with(want), "want {want:?} in {e:?}");
    }
}

/// The default with one edit in its `[can]` part (other sections, owned by other crates,
/// may hold the same text: `name = "S1"` is also an actuator's calibration). `rate_hz` and
/// `schema_version` come before `[can]`.
fn with(find: &str, replace: &str) -> String {
    let at = if find.starts_with("rate_hz") || find.starts_with("schema_version") {
        0
    } else {
        DEFAULT.find("\n[can]\n").expect("[can] section")
    };
    let (head, tail) = DEFAULT.split_at(at);
    assert!(tail.contains(find), "{find}");
    format!("{head}{}", tail.replacen(find, replace, 1))
}

#[test]
fn six_drives_on_one_classic_bus_are_rejected_with_what_would_fit() {
    // can0 classic with all six drives; the sensor/I/O node (required, CAN FD) stays on can1.
    let text = without_specimen_channels()
        .replacen(
            "kind = \"fd\"\nbitrate = 1_000_000\ndata_bitrate = 5_000_000",
            "kind = \"classic\"\nbitrate = 1_000_000",
            1,
        )
        .replace("bus = \"can1\"", "bus = \"can0\"")
        .replace(
            "kind = \"sensor_io\"\nnode_id = 16\nbus = \"can0\"",
            "kind = \"sensor_io\"\nnode_id = 16\nbus = \"can1\"",
        );
    let e = check_deployment(&text).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with("can.bus[0] = can0: worst-case load"),
        "{msg}"
    );
    assert!(msg.contains("at most") && msg.contains("CAN FD"), "{msg}");
}

/// The watchdogs read the E-stop chain, the power unit and the platform sensor from the
/// sensor/I/O node: a deployment without one is refused naming the node list.
#[test]
fn a_deployment_without_the_sensor_io_node_is_refused() {
    let text = without_specimen_channels()
        .replacen(
            "[[can.node]]\nname = \"IO\"\nkind = \"sensor_io\"\nnode_id = 16\nbus = \"can1\"\n",
            "",
            1,
        )
        .replace("array_channels = 12\n", "");
    let msg = check_deployment(&text).unwrap_err().to_string();
    assert!(
        msg.starts_with("can.node = (no sensor/I/O node): a sensor/I/O node"),
        "{msg}"
    );
}

#[test]
fn bad_fields_are_named() {
    let cases = [
        (
            with("node_id = 2\n", "node_id = 0\n"),
            "can.node[1].node_id = 0",
        ),
        (
            with("node_id = 2\n", "node_id = 1\n"),
            "can.node[1].node_id = 1",
        ),
        (
            with("name = \"S2\"", "name = \"S7\""),
            "can.node[1].name = S7",
        ),
        (
            with("bus = \"can1\"", "bus = \"can9\""),
            "can.node[3].bus = can9",
        ),
        (with("rate_hz = 1000", "rate_hz = -5"), "loop.rate_hz = -5"),
        (
            with("load_limit_percent = 80", "load_limit_percent = 180"),
            "can.bus[0].load_limit_percent = 180",
        ),
        (
            with("data_bitrate = 5_000_000", "data_bitrate = 50_000_000"),
            "can.bus[0].data_bitrate = 50000000",
        ),
        (
            with(
                "bus = \"can0\"\n\n[[can.node]]\nname = \"S2\"",
                "bus = \"can0\"\ncob_id = { tpdo1 = 0x182 }\n\n[[can.node]]\nname = \"S2\"",
            ),
            "collides",
        ),
        (
            with("schema_version = 1", "schema_version = 2"),
            "schema_version = 2",
        ),
        (
            with(
                "name = \"IO\"\nkind = \"sensor_io\"",
                "name = \"S1\"\nkind = \"sensor_io\"",
            ),
            "can.node[6].name = S1",
        ),
    ];
    for (text, want) in cases {
        let e = check_deployment(&text).unwrap_err().to_string();
        assert!(e.contains(want), "want {want:?} in {e:?}");
    }
}

#[test]
fn unknown_can_keys_are_rejected() {
    let text = with(
        "command_mode = \"spool\"",
        "command_mode = \"spool\"\nbogus = 1",
    );
    let e = parse_deployment(&text).unwrap_err().to_string();
    assert!(e.contains("bogus"), "{e}");
    let text = with("command_mode = \"spool\"", "command_mode = \"torque\"");
    assert!(parse_deployment(&text).is_err());
}

#[test]
fn sensor_node_needs_fd() {
    let text = DEFAULT.replacen(
        "name = \"can1\"\ninterface = \"can1\"\nkind = \"fd\"\nbitrate = 1_000_000\ndata_bitrate = 5_000_000",
        "name = \"can1\"\ninterface = \"can1\"\nkind = \"classic\"\nbitrate = 1_000_000",
        1,
    );
    let e = check_deployment(&text.replace("rate_hz = 1000", "rate_hz = 200"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("can.node[6].bus = can1") && e.contains("CAN FD"),
        "{e}"
    );
}

#[test]
fn classic_drives_fit_at_lower_rates() {
    // The drives of can0 on a classic bus; the sensor/I/O node (required) needs CAN FD.
    let text = without_specimen_channels()
        .replacen(
            "kind = \"fd\"\nbitrate = 1_000_000\ndata_bitrate = 5_000_000",
            "kind = \"classic\"\nbitrate = 1_000_000",
            1,
        )
        .replace("rate_hz = 1000", "rate_hz = 500");
    let (_, report) = check_deployment(&text).unwrap();
    println!("{report}");
    assert!(report.buses.iter().all(|b| b.ok()));
}
