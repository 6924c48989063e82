//! The interop files cannot drift: the DBC layouts match what the encoders write and the PDO
//! mappings of the object dictionary, and the files in `interop/` are exactly what
//! `shaketable_canbus::interop` generates (run with `UPDATE_INTEROP=1` to rewrite them).

use std::collections::BTreeSet;
use std::path::Path;

#[path = "common/eds.rs"]
mod eds;

use shaketable_canbus::config::check_deployment;
use shaketable_canbus::interop::{self, extract, layouts, Layout};
use shaketable_canbus::od;
use shaketable_canbus::profile::{
    self, ArrayAccel, CommandMode, ControlWord, DriveCommand, DriveFeedback, DriveState, FaultBits,
    IoCommand, IoInputs, IoOutputs, MessageKind, SensorAccel, SensorFeedback, Setpoint, StatusWord,
};
use shaketable_canbus::{Actuator, NodeRole};

const DEFAULT: &str = include_str!("../../../configs/deployment.toml");

fn check(l: &Layout, payload: &[u8], want: &[(&str, i64)]) {
    assert_eq!(payload.len(), l.len, "{:?} length", l.kind);
    for s in l.signals {
        let (_, v) = want
            .iter()
            .find(|(n, _)| *n == s.name)
            .unwrap_or_else(|| panic!("{:?}: no expected value for {}", l.kind, s.name));
        assert_eq!(extract(s, payload), *v, "{:?}.{}", l.kind, s.name);
    }
}

fn layout(role: NodeRole, mode: CommandMode, fd: bool, kind: MessageKind) -> Layout {
    layouts(role, mode, fd)
        .into_iter()
        .find(|l| l.kind == kind)
        .unwrap()
}

#[test]
fn dbc_layouts_match_what_the_encoders_write() {
    let s1 = NodeRole::Drive(Actuator::S1);
    let (mut b1, mut b2) = ([0u8; 64], [0u8; 64]);
    let control = ControlWord(0b1111);
    for fd in [false, true] {
        let cmd = DriveCommand {
            control,
            seq: 0x5A,
            setpoint: Setpoint::Spool(-1234),
        };
        let (l1, _) = profile::encode_drive_command(s1, &cmd, fd, &mut b1, &mut b2).unwrap();
        check(
            &layout(s1, CommandMode::Spool, fd, MessageKind::DriveCommand),
            &b1[..l1],
            &[("ControlWord", 15), ("Seq", 0x5A), ("Spool", -1234)],
        );
        let cmd = DriveCommand {
            control,
            seq: 0xA5,
            setpoint: Setpoint::PositionForce {
                position: -1_234_567,
                force: 2_345_678,
            },
        };
        let (l1, l2) = profile::encode_drive_command(s1, &cmd, fd, &mut b1, &mut b2).unwrap();
        let pf = CommandMode::PositionForce;
        let mut want = vec![
            ("ControlWord", 15),
            ("Seq", 0xA5),
            ("PositionSetpoint", -1_234_567),
        ];
        if fd {
            want.push(("ForceFeedForward", 2_345_678));
        } else {
            check(
                &layout(s1, pf, fd, MessageKind::DriveCommandForce),
                &b2[..l2],
                &[("Seq", 0xA5), ("ForceFeedForward", 2_345_678)],
            );
        }
        check(
            &layout(s1, pf, fd, MessageKind::DriveCommand),
            &b1[..l1],
            &want,
        );

        let fb = DriveFeedback {
            status: StatusWord {
                state: DriveState::Active,
                warning: true,
                limited: false,
                pressure_ok: true,
            },
            seq: 0x33,
            position: -7_654_321,
            pressure_a: 12_345,
            pressure_b: 23_456,
            faults: FaultBits(0x81),
        };
        let (l1, l2) = profile::encode_drive_feedback(s1, &fb, fd, &mut b1, &mut b2).unwrap();
        let status = [
            ("StatusState", 4),
            ("StatusWarning", 1),
            ("StatusLimited", 0),
            ("StatusPressureOk", 1),
            ("Seq", 0x33),
            ("Position", -7_654_321),
        ];
        let tail = [
            ("Seq", 0x33),
            ("PressureA", 12_345),
            ("PressureB", 23_456),
            ("Faults", 0x81),
        ];
        for mode in [CommandMode::Spool, pf] {
            let l = layout(s1, mode, fd, MessageKind::DriveFeedback);
            if fd {
                let all: Vec<_> = status.iter().chain(&tail).copied().collect();
                check(&l, &b1[..l1], &all);
            } else {
                check(&l, &b1[..l1], &status);
                check(
                    &layout(s1, mode, fd, MessageKind::DriveFeedbackPressure),
                    &b2[..l2],
                    &tail,
                );
            }
        }
    }
    let io = NodeRole::SensorIo;
    let s = SensorFeedback {
        seq: 9,
        inputs: IoInputs(0b1_1011),
        accel: [-100, 200, 1000],
        pose: [-1, 2, -3, 400_000, -500_000, 600_000],
    };
    let l = profile::encode_sensor_feedback(io, &s, &mut b1).unwrap();
    check(
        &layout(io, CommandMode::Spool, true, MessageKind::SensorFeedback),
        &b1[..l],
        &[
            ("Seq", 9),
            ("EstopChainClosed", 1),
            ("HpuReady", 1),
            ("HpuPressureOk", 0),
            ("HpuFault", 1),
            ("SeqParity", 1),
            ("AccelX", -100),
            ("AccelY", 200),
            ("AccelZ", 1000),
            ("PoseX", -1),
            ("PoseY", 2),
            ("PoseZ", -3),
            ("PoseRoll", 400_000),
            ("PosePitch", -500_000),
            ("PoseYaw", 600_000),
        ],
    );
    let a = SensorAccel {
        seq: 10,
        channels: 8,
        angular: [-1500, 2500, -31_000],
        specimen: [1, -2, 3, -4, 5, -6, 32_000, -32_000],
    };
    let l = profile::encode_sensor_accel(io, &a, &mut b1).unwrap();
    for mode in [CommandMode::Spool, CommandMode::PositionForce] {
        check(
            &layout(io, mode, true, MessageKind::SensorAccel),
            &b1[..l],
            &[
                ("Seq", 10),
                ("Channels", 8),
                ("AngularRoll", -1500),
                ("AngularPitch", 2500),
                ("AngularYaw", -31_000),
                ("Specimen1", 1),
                ("Specimen2", -2),
                ("Specimen3", 3),
                ("Specimen4", -4),
                ("Specimen5", 5),
                ("Specimen6", -6),
                ("Specimen7", 32_000),
                ("Specimen8", -32_000),
            ],
        );
    }
    let r = ArrayAccel {
        seq: 11,
        channels: [1, -2, 3, -4, 5, -6, 7, -8, 9, -10, 32_000, -32_000],
    };
    let l = profile::encode_array_accel(io, &r, 12, &mut b1).unwrap();
    let want: Vec<(String, i64)> = std::iter::once(("Seq".to_string(), 11))
        .chain(
            r.channels
                .iter()
                .enumerate()
                .map(|(k, v)| (format!("Array{}", k + 1), i64::from(*v))),
        )
        .collect();
    let want: Vec<(&str, i64)> = want.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    for mode in [CommandMode::Spool, CommandMode::PositionForce] {
        check(
            &layout(io, mode, true, MessageKind::ArrayAccel),
            &b1[..l],
            &want,
        );
    }
    let c = IoCommand {
        seq: 200,
        outputs: IoOutputs(0b101),
    };
    let l = profile::encode_io_command(io, &c, &mut b1).unwrap();
    check(
        &layout(io, CommandMode::Spool, true, MessageKind::IoCommand),
        &b1[..l],
        &[
            ("Seq", 200),
            ("LowPressureStage", 1),
            ("HighPressureStage", 0),
            ("DumpValveClosed", 1),
        ],
    );
}

/// Every DBC signal lies inside one object the PDO mapping places there, every mapped object
/// carries a signal, and the mapping's length is the message length.
#[test]
fn dbc_layouts_match_the_pdo_mappings_of_the_object_dictionary() {
    for role in [NodeRole::Drive(Actuator::T2), NodeRole::SensorIo] {
        for mode in [CommandMode::Spool, CommandMode::PositionForce] {
            for fd in [false, true] {
                if role == NodeRole::SensorIo && !fd {
                    continue;
                }
                let (set, _) = od::pdo_set(role, mode, fd);
                let ls = layouts(role, mode, fd);
                assert_eq!(
                    ls.len(),
                    set.iter().flatten().count(),
                    "{role} {mode:?} {fd}"
                );
                for l in &ls {
                    let spec = set
                        .iter()
                        .flatten()
                        .find(|p| p.dir == l.dir && p.num == l.num)
                        .unwrap();
                    // CAN FD has no 25-byte frame: the sensor node's TPDO3 maps 25 bytes
                    // (the node's 13 entries) into the 32-byte frame, the rest padding.
                    let frame_len = |n: usize| {
                        [8usize, 12, 16, 20, 24, 32, 48, 64]
                            .into_iter()
                            .find(|l| *l >= n)
                            .map_or(n, |l| if n <= 8 { n } else { l })
                    };
                    assert_eq!(frame_len(spec.bytes()), l.len, "{role} {:?} length", l.kind);
                    let mut at = 0u16;
                    let mut objects = Vec::new();
                    for e in spec.entries {
                        let bits = (e & 0xFF) as u16;
                        let index = (e >> 16) as u16;
                        if index > 0x0007 {
                            objects.push((at, at + bits, *e));
                        }
                        at += bits;
                    }
                    for s in l.signals {
                        let (lo, hi) = (s.start, s.start + u16::from(s.bits));
                        assert!(
                            objects.iter().any(|(a, b, _)| *a <= lo && hi <= *b),
                            "{role} {:?}.{} at {lo}..{hi} not in a mapped object",
                            l.kind,
                            s.name
                        );
                    }
                    for (a, b, e) in &objects {
                        assert!(
                            l.signals
                                .iter()
                                .any(|s| *a <= s.start && s.start + u16::from(s.bits) <= *b),
                            "{role} {:?}: mapped object 0x{e:08X} carries no signal",
                            l.kind
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn interop_files_are_generated_from_the_rust_definitions() {
    let (plan, _) = check_deployment(DEFAULT).unwrap();
    let nodes: Vec<_> = plan.buses.iter().flat_map(|b| b.nodes.clone()).collect();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("interop");
    let update = std::env::var_os("UPDATE_INTEROP").is_some();
    let mut stale = Vec::new();
    for (name, text) in interop::files(&nodes) {
        let path = dir.join(name);
        if update {
            std::fs::write(&path, &text).unwrap();
        } else if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
            stale.push(name);
        }
    }
    assert!(
        stale.is_empty(),
        "interop files differ from the Rust definitions: {stale:?}; regenerate with \
         `UPDATE_INTEROP=1 cargo test -p shaketable-canbus --test interop` and commit them"
    );
}

/// The EDS declares exactly the entries the device boots with, sub-index 0 of every record
/// and array included, with their size, access and value: one source, no entry made up for
/// the EDS alone (the device aborted with 0x06090011 on sub-indices 0 the EDS declared).
#[test]
fn the_eds_declares_exactly_the_dictionary_the_device_boots_with() {
    for role in [NodeRole::Drive(Actuator::S1), NodeRole::SensorIo] {
        let text = interop::eds(role);
        let dummies: Vec<u16> = (1..=7).filter(|i| od::dummy_bits(*i).is_some()).collect();
        assert_eq!(eds::dummy_usage(&text), dummies, "{role}: [DummyUsage]");
        let declared = eds::eds_entries(&text);
        let dict = od::default_od(role, 0, 0);
        let in_od: BTreeSet<(u16, u8)> = dict.iter().map(|e| (e.addr.index, e.addr.sub)).collect();
        let in_eds: BTreeSet<(u16, u8)> = declared.keys().copied().collect();
        let only_eds: Vec<_> = in_eds.difference(&in_od).collect();
        let only_od: Vec<_> = in_od.difference(&in_eds).collect();
        assert!(
            only_eds.is_empty() && only_od.is_empty(),
            "{role}: only in the EDS {only_eds:X?}, only in the dictionary {only_od:X?}"
        );
        for e in &dict {
            let d = &declared[&(e.addr.index, e.addr.sub)];
            let what = format!("{role}: {}", e.addr);
            assert_eq!(eds::type_size(d.data_type), e.size, "{what} size");
            let access = match e.access {
                od::Access::Ro => "ro",
                od::Access::Rw => "rw",
                od::Access::Const => "const",
            };
            assert_eq!(d.access, access, "{what} access");
            let default = match d.default.strip_prefix("$NODEID+") {
                Some(rest) => eds::parse_int(rest),
                None => eds::parse_int(&d.default),
            };
            assert_eq!(default, u64::from(e.value), "{what} default");
            let mappable = od::describe(e.addr.index, e.addr.sub).mappable;
            assert_eq!(d.mappable, mappable, "{what} PDOMapping");
            if e.addr.sub > 0 {
                assert!(in_od.contains(&(e.addr.index, 0)), "{what}: no sub-index 0");
            }
            if e.addr.sub == 0 && in_od.contains(&(e.addr.index, 1)) {
                let highest = in_od
                    .iter()
                    .filter(|k| k.0 == e.addr.index)
                    .map(|k| k.1)
                    .max();
                if od::is_mapping_index(e.addr.index) {
                    assert_eq!(e.access, od::Access::Rw, "{what}: number of mapped objects");
                } else {
                    assert_eq!(Some(e.value as u8), highest, "{what}: highest sub-index");
                }
            }
        }
    }
}
