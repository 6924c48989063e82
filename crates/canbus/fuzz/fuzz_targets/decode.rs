//! Fuzz target: arbitrary frames through every decoder of the default deployment's buses.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shaketable_canbus::codec::BusCodec;
use shaketable_canbus::config::check_deployment;
use shaketable_canbus::profile::{self, CommandMode};
use shaketable_canbus::{sdo, CanFrame, NodeRole};

static DEPLOYMENT: &str = include_str!("../../../../configs/deployment.toml");
static CODECS: std::sync::OnceLock<Vec<BusCodec>> = std::sync::OnceLock::new();

fn codecs() -> &'static [BusCodec] {
    CODECS.get_or_init(|| {
        let (plan, _) = check_deployment(DEPLOYMENT).expect("shipped deployment is valid");
        let mut v = Vec::new();
        for mode in [CommandMode::Spool, CommandMode::PositionForce] {
            for bus in &plan.buses {
                v.push(BusCodec::new(bus, mode, plan.sync_cob_id));
            }
        }
        v
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((head, payload)) = data.split_first_chunk::<3>() else { return };
    let id = u16::from_le_bytes([head[0], head[1]]) & 0x7FF;
    let fd = head[2] & 1 != 0;
    let frame = if fd { CanFrame::fd(id, payload) } else { CanFrame::classic(id, payload) };
    let Some(frame) = frame else { return };
    for codec in codecs() {
        let mut codec = codec.clone();
        let _ = codec.decode(&frame);
        let _ = codec.decode(&frame);
    }
    let node = NodeRole::SensorIo;
    let p = frame.payload();
    for m in [CommandMode::Spool, CommandMode::PositionForce] {
        let _ = profile::decode_drive_command(node, m, fd, p);
    }
    let _ = profile::decode_drive_force(node, p);
    let _ = profile::decode_drive_feedback(node, fd, p);
    let _ = profile::decode_drive_pressure(node, p);
    let _ = profile::decode_sensor_feedback(node, p);
    let _ = profile::decode_sensor_accel(node, p);
    // Every configured array channel count, the refused 13 and 255 too.
    for channels in (0..=13).chain([255]) {
        let _ = profile::decode_array_accel(node, p, channels);
    }
    let _ = profile::decode_io_command(node, p);
    if let Ok(d) = <[u8; 8]>::try_from(p) {
        let _ = sdo::parse_request(&d);
        let _ = sdo::parse_response(&d);
    }
});
