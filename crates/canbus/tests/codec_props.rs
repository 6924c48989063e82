//! Property tests of the codec: every message type survives encode → frame → decode unchanged
//! (both command modes, classic and CAN FD), and decoding arbitrary bytes never panics; each
//! rejection of the sensor accelerations and array channels frames names its field.

use proptest::prelude::*;

use shaketable_canbus::codec::{
    emcy_frame, heartbeat_frame, nmt_frame, BusCodec, Decoded, Emcy, NmtCommand, NmtState,
};
use shaketable_canbus::config::{check_deployment, BusPlan};
use shaketable_canbus::profile::{
    self, len, ArrayAccel, CommandMode, ControlWord, DriveCommand, DriveFeedback, DriveState,
    FaultBits, IoCommand, IoInputs, IoOutputs, MessageKind, SensorAccel, SensorFeedback, Setpoint,
    StatusWord, ACCEL_LIMIT, ANGULAR_ACCEL_LIMIT, ARRAY_ACCEL_LIMIT, FORCE_LIMIT,
    MAX_ARRAY_LINK_CHANNELS, MAX_SPECIMEN_CHANNELS, POSE_LIMIT, POSITION_LIMIT, PRESSURE_LIMIT,
    SPECIMEN_ACCEL_LIMIT, SPOOL_FULL_SCALE,
};
use shaketable_canbus::sdo::{self, ObjAddr, SdoRequest, SdoResponse};
use shaketable_canbus::{Actuator, CanFrame, NodeRole};
use shaketable_canbus::{DecodeError, EncodeError};

const DEFAULT: &str = include_str!("../../../configs/deployment.toml");

/// Bus 1 of the default deployment (T1–T3 and the sensor/I/O node), as CAN FD or classic.
/// Classic CAN cannot carry the sensor frame; it is only decoded on FD.
fn bus(fd: bool) -> BusPlan {
    let (plan, _) = check_deployment(DEFAULT).unwrap();
    let mut b = plan.buses[1].clone();
    if !fd {
        b.config.kind = shaketable_canbus::config::BusKind::Classic;
        b.config.data_bitrate = None;
    }
    b
}

fn codec(mode: CommandMode, fd: bool) -> BusCodec {
    BusCodec::new(&bus(fd), mode, 0x080).without_sequence_check()
}

fn t1() -> NodeRole {
    NodeRole::Drive(Actuator::T1)
}

fn state() -> impl Strategy<Value = DriveState> {
    (0u16..7).prop_map(|c| DriveState::from_code(c).unwrap())
}

fn control() -> impl Strategy<Value = ControlWord> {
    (0u16..16).prop_map(ControlWord)
}

fn setpoint(mode: CommandMode) -> BoxedStrategy<Setpoint> {
    match mode {
        CommandMode::Spool => (-SPOOL_FULL_SCALE..=SPOOL_FULL_SCALE)
            .prop_map(Setpoint::Spool)
            .boxed(),
        CommandMode::PositionForce => {
            (-POSITION_LIMIT..=POSITION_LIMIT, -FORCE_LIMIT..=FORCE_LIMIT)
                .prop_map(|(position, force)| Setpoint::PositionForce { position, force })
                .boxed()
        }
    }
}

fn command(mode: CommandMode) -> impl Strategy<Value = DriveCommand> {
    (control(), any::<u8>(), setpoint(mode)).prop_map(|(control, seq, setpoint)| DriveCommand {
        control,
        seq,
        setpoint,
    })
}

fn feedback() -> impl Strategy<Value = DriveFeedback> {
    (
        (state(), any::<bool>(), any::<bool>(), any::<bool>()),
        any::<u8>(),
        -POSITION_LIMIT..=POSITION_LIMIT,
        0..=PRESSURE_LIMIT,
        0..=PRESSURE_LIMIT,
        0u16..=FaultBits::DEFINED,
    )
        .prop_map(
            |((state, warning, limited, pressure_ok), seq, position, pa, pb, f)| DriveFeedback {
                status: StatusWord {
                    state,
                    warning,
                    limited,
                    pressure_ok,
                },
                seq,
                position,
                pressure_a: pa,
                pressure_b: pb,
                faults: FaultBits(f),
            },
        )
}

fn sensor() -> impl Strategy<Value = SensorFeedback> {
    (
        any::<u8>(),
        0u8..16,
        prop::array::uniform3(-ACCEL_LIMIT..=ACCEL_LIMIT),
        prop::array::uniform6(-POSE_LIMIT..=POSE_LIMIT),
    )
        .prop_map(|(seq, inputs, accel, pose)| SensorFeedback {
            seq,
            inputs: IoInputs(inputs),
            accel,
            pose,
        })
}

fn sensor_accel() -> impl Strategy<Value = SensorAccel> {
    (
        any::<u8>(),
        0..=MAX_SPECIMEN_CHANNELS as u8,
        prop::array::uniform3(-ANGULAR_ACCEL_LIMIT..=ANGULAR_ACCEL_LIMIT),
        prop::array::uniform8(-SPECIMEN_ACCEL_LIMIT..=SPECIMEN_ACCEL_LIMIT),
    )
        .prop_map(|(seq, channels, angular, mut specimen)| {
            for s in specimen.iter_mut().skip(usize::from(channels)) {
                *s = 0;
            }
            SensorAccel {
                seq,
                channels,
                angular,
                specimen,
            }
        })
}

/// The FD bus with the sensor/I/O node configured for `channels` specimen channels (whatever
/// the shipped deployment fits).
fn bus_with_channels(channels: u8) -> BusPlan {
    let mut b = bus(true);
    for n in &mut b.nodes {
        if n.role == NodeRole::SensorIo {
            n.specimen_channels = channels;
        }
    }
    b
}

/// [`bus_with_channels`]' codec, without the sequence check.
fn codec_with_channels(channels: u8) -> BusCodec {
    BusCodec::new(&bus_with_channels(channels), CommandMode::Spool, 0x080).without_sequence_check()
}

fn frame(cob: u16, b: &[u8], fd: bool) -> CanFrame {
    CanFrame::new_for_bus(cob, b, fd).unwrap()
}

/// Encodes a drive command as the master sends it and decodes it as the drive's codec does;
/// on classic position/force the force arrives in RPDO2 and is merged.
fn command_round_trip(mode: CommandMode, fd: bool, cmd: &DriveCommand) -> DriveCommand {
    let (mut b1, mut b2) = ([0u8; 64], [0u8; 64]);
    let (l1, l2) = profile::encode_drive_command(t1(), cmd, fd, &mut b1, &mut b2).unwrap();
    let mut c = codec(mode, fd);
    let mut got = match c.decode(&frame(0x204, &b1[..l1], fd)).unwrap() {
        Decoded::DriveCommand { actuator, command } => {
            assert_eq!(actuator, Actuator::T1);
            command
        }
        d => panic!("decoded as {d:?}"),
    };
    if l2 > 0 {
        match c.decode(&frame(0x304, &b2[..l2], fd)).unwrap() {
            Decoded::DriveForce { seq, force, .. } => {
                assert_eq!(seq, cmd.seq);
                if let Setpoint::PositionForce { force: f, .. } = &mut got.setpoint {
                    *f = force;
                }
            }
            d => panic!("decoded as {d:?}"),
        }
    }
    got
}

proptest! {
    #[test]
    fn drive_command_round_trips_in_both_modes_classic_and_fd(
        fd in any::<bool>(),
        spool in command(CommandMode::Spool),
        pf in command(CommandMode::PositionForce),
    ) {
        prop_assert_eq!(command_round_trip(CommandMode::Spool, fd, &spool), spool);
        prop_assert_eq!(command_round_trip(CommandMode::PositionForce, fd, &pf), pf);
    }

    #[test]
    fn drive_feedback_round_trips_classic_and_fd(fd in any::<bool>(), fb in feedback()) {
        let (mut b1, mut b2) = ([0u8; 64], [0u8; 64]);
        let (l1, l2) = profile::encode_drive_feedback(t1(), &fb, fd, &mut b1, &mut b2).unwrap();
        let mut c = codec(CommandMode::Spool, fd);
        let mut got = match c.decode(&frame(0x184, &b1[..l1], fd)).unwrap() {
            Decoded::DriveFeedback { feedback, .. } => feedback,
            d => panic!("decoded as {d:?}"),
        };
        prop_assert_eq!(l2 > 0, !fd);
        if l2 > 0 {
            match c.decode(&frame(0x284, &b2[..l2], fd)).unwrap() {
                Decoded::DrivePressure { seq, pressure_a, pressure_b, faults, .. } => {
                    prop_assert_eq!(seq, fb.seq);
                    got.pressure_a = pressure_a;
                    got.pressure_b = pressure_b;
                    got.faults = faults;
                }
                d => panic!("decoded as {d:?}"),
            }
        }
        prop_assert_eq!(got, fb);
    }

    #[test]
    fn sensor_feedback_round_trips(s in sensor()) {
        let mut b = [0u8; 64];
        let l = profile::encode_sensor_feedback(NodeRole::SensorIo, &s, &mut b).unwrap();
        let got = codec(CommandMode::Spool, true).decode(&frame(0x190, &b[..l], true)).unwrap();
        prop_assert_eq!(got, Decoded::SensorFeedback(s));
    }

    #[test]
    fn sensor_accel_round_trips(s in sensor_accel()) {
        let io = NodeRole::SensorIo;
        let mut b = [0u8; 64];
        let l = profile::encode_sensor_accel(io, &s, &mut b).unwrap();
        prop_assert_eq!(l, len::SENSOR_ACCEL);
        prop_assert_eq!(profile::decode_sensor_accel(io, &b[..l]).unwrap(), s);
        let got = codec_with_channels(s.channels).decode(&frame(0x290, &b[..l], true)).unwrap();
        prop_assert_eq!(got, Decoded::SensorAccel(s));
        let si = s.specimen_mps2();
        for (i, v) in si.iter().enumerate() {
            let want = if i < usize::from(s.channels) {
                f64::from(s.specimen[i]) * profile::ACCEL_MPS2_PER_COUNT
            } else {
                0.0
            };
            prop_assert_eq!(*v, want);
        }
        prop_assert_eq!(
            s.angular_radps2(),
            s.angular.map(|a| f64::from(a) * profile::ANGULAR_ACCEL_RADPS2_PER_COUNT)
        );
    }

    #[test]
    fn io_command_round_trips(fd in any::<bool>(), seq in any::<u8>(), out in 0u8..8) {
        let c = IoCommand { seq, outputs: IoOutputs(out) };
        let mut b = [0u8; 64];
        let l = profile::encode_io_command(NodeRole::SensorIo, &c, &mut b).unwrap();
        let got = codec(CommandMode::Spool, fd).decode(&frame(0x210, &b[..l], fd)).unwrap();
        prop_assert_eq!(got, Decoded::IoCommand(c));
    }

    #[test]
    fn service_frames_round_trip(
        code in any::<u16>(),
        register in any::<u8>(),
        faults in 0u16..=FaultBits::DEFINED,
        st in any::<u8>(),
        nmt in prop::sample::select(vec![
            NmtState::BootUp, NmtState::Stopped, NmtState::Operational, NmtState::PreOperational,
        ]),
        cmd in prop::sample::select(vec![
            NmtCommand::Start, NmtCommand::Stop, NmtCommand::EnterPreOperational,
            NmtCommand::ResetNode, NmtCommand::ResetCommunication,
        ]),
        target in any::<u8>(),
    ) {
        let fd = true;
        let mut c = codec(CommandMode::Spool, fd);
        let emcy = Emcy { code, register, faults: FaultBits(faults), state: st };
        prop_assert_eq!(
            c.decode(&emcy_frame(0x084, &emcy)).unwrap(),
            Decoded::Emcy { node: t1(), emcy }
        );
        prop_assert_eq!(
            c.decode(&heartbeat_frame(0x704, nmt)).unwrap(),
            Decoded::Heartbeat { node: t1(), state: nmt }
        );
        prop_assert_eq!(
            c.decode(&nmt_frame(cmd, target)).unwrap(),
            Decoded::Nmt { command: cmd, target }
        );
    }

    #[test]
    fn sdo_requests_and_responses_round_trip(
        index in any::<u16>(),
        sub in any::<u8>(),
        value in any::<u32>(),
        size in prop::sample::select(vec![1u8, 2, 4]),
        code in any::<u32>(),
    ) {
        let a = ObjAddr { index, sub };
        let mask = if size == 4 { u32::MAX } else { (1u32 << (8 * u32::from(size))) - 1 };
        let v = value & mask;
        let payload = |f: CanFrame| <[u8; 8]>::try_from(f.payload()).unwrap();
        prop_assert_eq!(
            sdo::parse_request(&payload(sdo::upload_request(0x604, a))),
            SdoRequest::Upload(a)
        );
        prop_assert_eq!(
            sdo::parse_request(&payload(sdo::download_request(0x604, a, v, size))),
            SdoRequest::Download { addr: a, value: v, size }
        );
        for r in [
            SdoResponse::Uploaded { addr: a, value: v, size },
            SdoResponse::Downloaded(a),
            SdoResponse::Abort { addr: a, code },
        ] {
            prop_assert_eq!(sdo::parse_response(&payload(sdo::response_frame(0x584, &r))), Some(r));
        }
    }

    /// Whatever the id, length, format and bytes, decoding returns (a value or a typed error).
    #[test]
    fn decoding_arbitrary_frames_never_panics(
        cob in 0u16..0x800,
        fd_bus in any::<bool>(),
        fd_frame in any::<bool>(),
        mode in prop::sample::select(vec![CommandMode::Spool, CommandMode::PositionForce]),
        bytes in prop::collection::vec(any::<u8>(), 0..=64),
    ) {
        let mut c = BusCodec::new(&bus(fd_bus), mode, 0x080);
        if let Some(f) = CanFrame::new_for_bus(cob, &bytes, fd_frame) {
            let _ = c.decode(&f);
            let _ = c.decode(&f);
        }
    }
}

/// Regression: commands and feedback of one node shared one sequence slot, so a decoder that
/// sees both directions (a bus monitor, the log checks) called the second one stale. The
/// sensor node's two TPDOs share one counter value per SYNC and must not either.
#[test]
fn command_and_feedback_sequences_of_one_node_are_counted_apart() {
    let mut c = BusCodec::new(&bus_with_channels(0), CommandMode::Spool, 0x080);
    let mut b = [0u8; 64];
    for seq in [7u8, 8] {
        let l = profile::encode_io_command(
            NodeRole::SensorIo,
            &IoCommand {
                seq,
                outputs: IoOutputs(0),
            },
            &mut b,
        )
        .unwrap();
        c.decode(&frame(0x210, &b[..l], true)).unwrap();
        let s = SensorFeedback {
            seq,
            inputs: IoInputs(0),
            accel: [0; 3],
            pose: [0; 6],
        };
        let l = profile::encode_sensor_feedback(NodeRole::SensorIo, &s, &mut b).unwrap();
        c.decode(&frame(0x190, &b[..l], true)).unwrap();
        // TPDO2 carries TPDO1's sequence number and is counted in a slot of its own.
        let a = SensorAccel {
            seq,
            channels: 0,
            angular: [1, 2, 3],
            specimen: [0; 8],
        };
        let l = profile::encode_sensor_accel(NodeRole::SensorIo, &a, &mut b).unwrap();
        c.decode(&frame(0x290, &b[..l], true)).unwrap();
    }
}

/// A valid TPDO2 payload: 2 channels fitted, angular and specimen values in range.
fn accel_payload() -> [u8; 64] {
    let s = SensorAccel {
        seq: 5,
        channels: 2,
        angular: [100, -200, 300],
        specimen: [1000, -1000, 0, 0, 0, 0, 0, 0],
    };
    let mut b = [0u8; 64];
    profile::encode_sensor_accel(NodeRole::SensorIo, &s, &mut b).unwrap();
    b
}

#[test]
fn sensor_accel_decode_errors_name_their_field() {
    let io = NodeRole::SensorIo;
    let put = |b: &mut [u8; 64], at: usize, v: i16| b[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let ok = accel_payload();
    assert!(profile::decode_sensor_accel(io, &ok[..len::SENSOR_ACCEL]).is_ok());

    let e = profile::decode_sensor_accel(io, &ok[..20]).unwrap_err();
    assert_eq!(
        e,
        DecodeError::WrongLength {
            node: io,
            message: MessageKind::SensorAccel,
            expected: 24,
            got: 20
        }
    );
    assert!(
        e.to_string().contains("sensor accelerations (TPDO2)"),
        "{e}"
    );

    let mut b = ok;
    put(&mut b, 4, ANGULAR_ACCEL_LIMIT + 1);
    let e = profile::decode_sensor_accel(io, &b[..24]).unwrap_err();
    assert_eq!(
        e,
        DecodeError::OutOfRange {
            node: io,
            field: "angular_pitch",
            value: 32_001
        }
    );

    let mut b = ok;
    b[1] = 3;
    put(&mut b, 12, -SPECIMEN_ACCEL_LIMIT - 1);
    let e = profile::decode_sensor_accel(io, &b[..24]).unwrap_err();
    assert_eq!(
        e,
        DecodeError::OutOfRange {
            node: io,
            field: "specimen_3",
            value: -32_001
        }
    );

    let mut b = ok;
    b[1] = 9;
    let e = profile::decode_sensor_accel(io, &b[..24]).unwrap_err();
    assert_eq!(
        e,
        DecodeError::OutOfRange {
            node: io,
            field: "channels",
            value: 9
        }
    );

    let mut b = ok;
    put(&mut b, 16, 7);
    let e = profile::decode_sensor_accel(io, &b[..24]).unwrap_err();
    assert_eq!(
        e,
        DecodeError::Reserved {
            node: io,
            field: "specimen_5",
            value: 7
        }
    );
    let text = e.to_string();
    assert!(
        text.contains("node IO") && text.contains("specimen_5"),
        "{text}"
    );
}

#[test]
fn sensor_accel_encode_errors_name_their_field() {
    let io = NodeRole::SensorIo;
    let good = SensorAccel {
        seq: 1,
        channels: 2,
        angular: [0; 3],
        specimen: [0; 8],
    };
    let mut b = [0u8; 64];
    let field = |s: SensorAccel, b: &mut [u8; 64]| match profile::encode_sensor_accel(io, &s, b) {
        Err(EncodeError::OutOfRange { node, field, .. }) => {
            assert_eq!(node, io);
            field
        }
        r => panic!("{r:?}"),
    };
    let mut s = good;
    s.channels = 9;
    assert_eq!(field(s, &mut b), "channels");
    let mut s = good;
    s.angular[2] = -ANGULAR_ACCEL_LIMIT - 1;
    assert_eq!(field(s, &mut b), "angular_yaw");
    let mut s = good;
    s.specimen[1] = SPECIMEN_ACCEL_LIMIT + 1;
    assert_eq!(field(s, &mut b), "specimen_2");
    let mut s = good;
    s.specimen[2] = 1;
    assert_eq!(field(s, &mut b), "specimen_3");
}

/// The codec takes the channel count from the deployment: a frame with another count is
/// rejected naming the node and field, and its sequence number is not taken.
#[test]
fn sensor_accel_with_another_channel_count_than_configured_is_rejected() {
    let mut c = BusCodec::new(&bus_with_channels(3), CommandMode::Spool, 0x080);
    let b = accel_payload();
    let e = c.decode(&frame(0x290, &b[..24], true)).unwrap_err();
    assert_eq!(
        e,
        DecodeError::NotAsConfigured {
            node: NodeRole::SensorIo,
            field: "channels",
            configured: 3,
            got: 2
        }
    );
    assert!(
        e.to_string()
            .starts_with("node IO, field channels: value 2"),
        "{e}"
    );
    let mut s = profile::decode_sensor_accel(NodeRole::SensorIo, &b[..24]).unwrap();
    s.channels = 3;
    let mut b = [0u8; 64];
    let l = profile::encode_sensor_accel(NodeRole::SensorIo, &s, &mut b).unwrap();
    // Same sequence number as the rejected frame: not stale, that one was never accepted.
    assert_eq!(
        c.decode(&frame(0x290, &b[..l], true)),
        Ok(Decoded::SensorAccel(s))
    );
    assert!(matches!(
        c.decode(&frame(0x290, &b[..l], true)),
        Err(DecodeError::StaleSequence {
            message: MessageKind::SensorAccel,
            ..
        })
    ));
}

// --- the raw control-array channels (sensor/I/O TPDO3) ----------------------------------------

/// The FD bus with the sensor/I/O node configured for `channels` raw array channels.
fn bus_with_array(channels: u8) -> BusPlan {
    let mut b = bus(true);
    for n in &mut b.nodes {
        if n.role == NodeRole::SensorIo {
            n.array_channels = channels;
        }
    }
    b
}

fn array_accel() -> impl Strategy<Value = (ArrayAccel, u8)> {
    (
        any::<u8>(),
        0..=MAX_ARRAY_LINK_CHANNELS as u8,
        prop::array::uniform12(-ARRAY_ACCEL_LIMIT..=ARRAY_ACCEL_LIMIT),
    )
        .prop_map(|(seq, n, mut channels)| {
            for c in channels.iter_mut().skip(usize::from(n)) {
                *c = 0;
            }
            (ArrayAccel { seq, channels }, n)
        })
}

proptest! {
    /// encode → decode (profile and the bus codec with the deployment's `array_channels`)
    /// gives the frame back, every channel exactly 1 mg per count.
    #[test]
    fn array_accel_round_trips((a, n) in array_accel()) {
        let io = NodeRole::SensorIo;
        let mut b = [0u8; 64];
        let l = profile::encode_array_accel(io, &a, n, &mut b).unwrap();
        prop_assert_eq!(l, len::ARRAY_ACCEL);
        prop_assert_eq!(profile::decode_array_accel(io, &b[..l], n).unwrap(), a);
        // TPDO3 of node 16: 0x380 + 16. Without channels the codec has no TPDO3 at all.
        let got = BusCodec::new(&bus_with_array(n), CommandMode::Spool, 0x080)
            .without_sequence_check()
            .decode(&frame(0x390, &b[..l], true));
        if n > 0 {
            prop_assert_eq!(got.unwrap(), Decoded::ArrayAccel(a));
        } else {
            prop_assert_eq!(got, Err(DecodeError::UnknownCobId { cob_id: 0x390 }));
        }
        for (v, c) in a.channels_mps2().iter().zip(a.channels) {
            prop_assert_eq!(*v, f64::from(c) * profile::ACCEL_MPS2_PER_COUNT);
        }
    }

    /// Arbitrary bytes never panic the TPDO3 decoder, at any configured count.
    #[test]
    fn array_accel_decode_never_panics(b in prop::collection::vec(any::<u8>(), 0..=64), n in any::<u8>()) {
        let _ = profile::decode_array_accel(NodeRole::SensorIo, &b, n);
    }
}

/// Every out-of-range field of TPDO3 is refused by its name: each of the 12 channels past
/// ±32 g, each channel beyond the configured count that is not 0, the padding, the length,
/// a configured count past 12 (decode and encode alike).
#[test]
fn array_accel_errors_name_their_field() {
    let io = NodeRole::SensorIo;
    let put = |b: &mut [u8; 64], k: usize, v: i16| {
        b[1 + 2 * k..3 + 2 * k].copy_from_slice(&v.to_le_bytes())
    };
    let ok = [0u8; 64];
    assert!(profile::decode_array_accel(io, &ok[..32], 12).is_ok());
    for k in 0..MAX_ARRAY_LINK_CHANNELS {
        let field = profile::ARRAY_FIELDS[k];
        assert_eq!(field, format!("array_{}", k + 1));
        for v in [ARRAY_ACCEL_LIMIT + 1, -ARRAY_ACCEL_LIMIT - 1] {
            let mut b = ok;
            put(&mut b, k, v);
            assert_eq!(
                profile::decode_array_accel(io, &b[..32], 12),
                Err(DecodeError::OutOfRange {
                    node: io,
                    field,
                    value: i64::from(v)
                })
            );
            let mut a = ArrayAccel {
                seq: 0,
                channels: [0; 12],
            };
            a.channels[k] = v;
            let mut out = [0u8; 64];
            assert!(matches!(
                profile::encode_array_accel(io, &a, 12, &mut out),
                Err(EncodeError::OutOfRange { field: f, .. }) if f == field
            ));
        }
        // Beyond the configured count (k channels fitted): must be 0.
        let mut b = ok;
        put(&mut b, k, 5);
        assert_eq!(
            profile::decode_array_accel(io, &b[..32], k as u8),
            Err(DecodeError::Reserved {
                node: io,
                field,
                value: 5
            })
        );
        // Within the range limit exactly: taken.
        let mut b = ok;
        put(&mut b, k, -ARRAY_ACCEL_LIMIT);
        assert!(profile::decode_array_accel(io, &b[..32], 12).is_ok());
    }
    let mut b = ok;
    b[31] = 1;
    assert_eq!(
        profile::decode_array_accel(io, &b[..32], 12),
        Err(DecodeError::Reserved {
            node: io,
            field: "padding",
            value: 1
        })
    );
    assert_eq!(
        profile::decode_array_accel(io, &ok[..24], 12),
        Err(DecodeError::WrongLength {
            node: io,
            message: MessageKind::ArrayAccel,
            expected: 32,
            got: 24
        })
    );
    assert!(matches!(
        profile::decode_array_accel(io, &ok[..32], 13),
        Err(DecodeError::OutOfRange {
            field: "array_channels",
            value: 13,
            ..
        })
    ));
    let a = ArrayAccel {
        seq: 0,
        channels: [0; 12],
    };
    let mut out = [0u8; 64];
    assert!(matches!(
        profile::encode_array_accel(io, &a, 13, &mut out),
        Err(EncodeError::OutOfRange {
            field: "array_channels",
            ..
        })
    ));
    let e = profile::decode_array_accel(io, &ok[..24], 12).unwrap_err();
    assert!(e.to_string().contains("array channels (TPDO3)"), "{e}");
}
