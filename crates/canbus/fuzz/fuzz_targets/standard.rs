//! Fuzz target: the standard profile's decoders on arbitrary input — the CiA 408 status word
//! and state machine, the plan's signal types, the CiA 306 EDS parser, and the CiA 301
//! slave's frame handler (SDO server, NMT, SYNC, PDOs) on the project's valve EDS with a
//! sequence of arbitrary frames.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use shaketable_canbus::standard::cia::{ControlWord, StatusWord, ValveState};
use shaketable_canbus::standard::eds::{Direction, Eds};
use shaketable_canbus::standard::plan::SigType;
use shaketable_canbus::standard::slave::{NoApp, Slave};
use shaketable_canbus::CanFrame;

static VALVE: &str = include_str!("../../../../configs/eds/valve-408.eds");
static SLAVE: std::sync::OnceLock<Slave> = std::sync::OnceLock::new();

fn slave() -> Slave {
    SLAVE
        .get_or_init(|| {
            let eds = Eds::parse(VALVE, Path::new("valve-408.eds")).expect("shipped EDS parses");
            let mut s = Slave::new(&eds, 5).expect("shipped EDS runs");
            let _ = s.boot(0);
            s
        })
        .clone()
}

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else { return };
    match sel % 3 {
        0 => {
            // Status and control words: every pattern decodes, every transition is defined.
            for w in rest.chunks(4) {
                let raw = u16::from_le_bytes([w.first().copied().unwrap_or(0), w.get(1).copied().unwrap_or(0)]);
                let sw = StatusWord::decode(raw);
                if let Some(s) = sw.state {
                    assert_eq!(ValveState::from_flags(s.flags()), Some(s));
                    let cw = ControlWord(u16::from_le_bytes([w.get(2).copied().unwrap_or(0), w.get(3).copied().unwrap_or(0)]));
                    for fault in [false, true] {
                        let n = s.next(cw, ControlWord(raw), fault);
                        let _ = n.reaction_done().drive_state();
                    }
                }
            }
            for t in SigType::ALL {
                let _ = t.decode(rest);
            }
        }
        1 => {
            // The EDS parser: errors, never panics; queries on what it accepted.
            let text = String::from_utf8_lossy(rest);
            if let Ok(e) = Eds::parse(&text, Path::new("fuzz.eds")) {
                for (o, _) in e.entries() {
                    let _ = e.default_value(o, 1);
                    let _ = e.kind(o.index);
                }
                let _ = e.mapping_capacity(Direction::Tx, 0);
                let _ = e.pdo_count(Direction::Rx);
                let _ = Slave::new(&e, 1);
            }
        }
        _ => {
            // Frames: [id lo, id hi, len, data...] repeated.
            let mut s = slave();
            let mut rest = rest;
            let mut t = 0u64;
            while let Some((head, tail)) = rest.split_first_chunk::<3>() {
                let id = u16::from_le_bytes([head[0], head[1]]) & 0x7FF;
                let len = usize::from(head[2] & 0x0F).min(8).min(tail.len());
                let (payload, next) = tail.split_at(len);
                rest = next;
                t += u64::from(head[2] >> 4) * 1_000_000;
                if let Some(f) = CanFrame::classic(id, payload) {
                    let _ = s.handle(t, &f, &mut NoApp);
                }
                let _ = s.tick(t, &mut NoApp);
            }
        }
    }
});
