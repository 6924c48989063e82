//! The simulated devices as a CiA 301 slave for a foreign master. The master here is written
//! from the standard, not from the device code: it speaks SDO with the crate's frame helpers
//! only, and learns the objects from the shipped EDS files, parsed by a minimal INI reader of
//! its own. It reads every object the EDS declares readable, remaps a TPDO with objects the
//! own profile never maps there, and checks the transmission types and the refusals (SDO
//! abort codes of CiA 301).

use shaketable_canbus::config::{check_deployment, NodePlan};
use shaketable_canbus::device::{Device, ExternalFeedback};
use shaketable_canbus::od;
use shaketable_canbus::sdo::{self, ObjAddr, SdoResponse};
use shaketable_canbus::{Actuator, CanFrame, NodeRole};

const DEFAULT: &str = include_str!("../../../configs/deployment.toml");
const VALVE_EDS: &str = include_str!("../interop/valve-drive.eds");
const SENSOR_EDS: &str = include_str!("../interop/sensor-io.eds");
const MS: u64 = 1_000_000;

#[path = "common/eds.rs"]
mod eds;

use eds::{dummy_usage, eds_entries, parse_int, type_size};

// --- the foreign master ----------------------------------------------------------------------

struct Master {
    dev: Device,
    plan: NodePlan,
    now: u64,
    sync_cob: u16,
    /// Every frame the node sent that was not an SDO response.
    rx: Vec<CanFrame>,
}

fn at(index: u16, sub: u8) -> ObjAddr {
    ObjAddr { index, sub }
}

impl Master {
    /// A node of `role` from the shipped deployment, booted, on a bus of kind `fd`.
    fn new(role: NodeRole, fd: bool) -> Master {
        let (plan, _) = check_deployment(DEFAULT).unwrap();
        let node = plan
            .buses
            .iter()
            .flat_map(|b| b.nodes.iter())
            .find(|n| n.role == role)
            .unwrap()
            .clone();
        let mut dev = Device::new(&node, fd, plan.sync_cob_id, 77);
        let boot = dev.boot(0);
        assert_eq!(boot.as_slice().len(), 1, "boot-up message");
        Master {
            dev,
            plan: node,
            now: 0,
            sync_cob: plan.sync_cob_id,
            rx: Vec::new(),
        }
    }

    fn send(&mut self, f: &CanFrame) -> Option<SdoResponse> {
        self.now += 100_000;
        let mut resp = None;
        for r in self.dev.handle(self.now, f).as_slice() {
            if r.cob_id() == self.plan.cobs.sdo_tx {
                let d: [u8; 8] = r.payload().try_into().unwrap();
                resp = sdo::parse_response(&d);
            } else {
                self.rx.push(*r);
            }
        }
        resp
    }

    fn read(&mut self, a: ObjAddr) -> Result<(u32, u8), u32> {
        let req = sdo::upload_request(self.plan.cobs.sdo_rx, a);
        match self.send(&req) {
            Some(SdoResponse::Uploaded { addr, value, size }) if addr == a => Ok((value, size)),
            Some(SdoResponse::Abort { addr, code }) if addr == a => Err(code),
            other => panic!("{a}: unexpected answer {other:?}"),
        }
    }

    fn value(&mut self, a: ObjAddr) -> u32 {
        self.read(a)
            .unwrap_or_else(|c| panic!("{a}: abort 0x{c:08X}"))
            .0
    }

    fn write(&mut self, a: ObjAddr, value: u32, size: u8) -> Result<(), u32> {
        let req = sdo::download_request(self.plan.cobs.sdo_rx, a, value, size);
        match self.send(&req) {
            Some(SdoResponse::Downloaded(addr)) if addr == a => Ok(()),
            Some(SdoResponse::Abort { addr, code }) if addr == a => Err(code),
            other => panic!("{a}: unexpected answer {other:?}"),
        }
    }

    fn ok(&mut self, a: ObjAddr, value: u32, size: u8) {
        if let Err(c) = self.write(a, value, size) {
            panic!("{a} = 0x{value:X}: abort 0x{c:08X}");
        }
    }

    fn start(&mut self) {
        let f = CanFrame::classic(0x000, &[0x01, self.plan.id.get()]).unwrap();
        self.send(&f);
    }

    /// One SYNC; returns the frames the node answered it with.
    fn sync(&mut self) -> Vec<CanFrame> {
        let before = self.rx.len();
        let f = CanFrame::classic(self.sync_cob, &[]).unwrap();
        self.send(&f);
        self.rx.split_off(before)
    }

    /// Lets `ns` pass in steps of 1 ms, ticking the node; returns what it sent.
    fn wait(&mut self, ns: u64) -> Vec<CanFrame> {
        let before = self.rx.len();
        let end = self.now + ns;
        while self.now < end {
            self.now += MS;
            let out = self.dev.tick(self.now);
            self.rx.extend_from_slice(out.as_slice());
        }
        self.rx.split_off(before)
    }

    fn tpdo(&self, n: usize) -> u16 {
        0x180 + 0x100 * n as u16 + u16::from(self.plan.id.get())
    }

    fn rpdo(&self, n: usize) -> u16 {
        0x200 + 0x100 * n as u16 + u16::from(self.plan.id.get())
    }

    /// CiA 301's mapping procedure on PDO `comm` / `map`: invalid, count 0, entries, count,
    /// transmission type, valid again. Every step read back.
    fn remap(&mut self, comm: u16, map: u16, cob: u16, entries: &[u32], ty: u8) {
        self.ok(at(comm, 1), 0x8000_0000 | u32::from(cob), 4);
        self.ok(at(map, 0), 0, 1);
        for (k, e) in entries.iter().enumerate() {
            let s = k as u8 + 1;
            self.ok(at(map, s), *e, 4);
            assert_eq!(self.value(at(map, s)), *e, "0x{map:04X}:{s} read back");
        }
        self.ok(at(map, 0), entries.len() as u32, 1);
        assert_eq!(self.value(at(map, 0)), entries.len() as u32);
        self.ok(at(comm, 2), u32::from(ty), 1);
        assert_eq!(self.value(at(comm, 2)), u32::from(ty));
        self.ok(at(comm, 1), u32::from(cob), 4);
        assert_eq!(self.value(at(comm, 1)), u32::from(cob));
    }
}

/// How many of `frames` carry `cob`.
fn count(frames: &[CanFrame], cob: u16) -> usize {
    frames.iter().filter(|f| f.cob_id() == cob).count()
}

const STATUS_WORD: u32 = 0x6041_0010;
const POSITION_ACTUAL: u32 = 0x6381_0120;

fn s1() -> NodeRole {
    NodeRole::Drive(Actuator::S1)
}

// --- tests -----------------------------------------------------------------------------------

#[test]
fn every_object_the_eds_declares_readable_is_read_without_abort() {
    for (role, text) in [(s1(), VALVE_EDS), (NodeRole::SensorIo, SENSOR_EDS)] {
        let eds = eds_entries(text);
        let mut m = Master::new(role, true);
        let mut read = 0;
        let mut records = 0;
        for ((index, sub), e) in &eds {
            if !["ro", "rw", "rwr", "rww", "const"].contains(&e.access.as_str()) {
                continue;
            }
            let a = at(*index, *sub);
            let (value, size) = m
                .read(a)
                .unwrap_or_else(|c| panic!("{role}: {a} declared {} aborts 0x{c:08X}", e.access));
            assert_eq!(size, type_size(e.data_type), "{role}: {a} size");
            if e.access == "const" {
                assert_eq!(
                    u64::from(value),
                    parse_int(&e.default),
                    "{role}: {a} constant"
                );
            }
            if *sub == 0 && eds.contains_key(&(*index, 1)) {
                // Sub-index 0 of a record or array: its highest sub-index, or the number of
                // mapped entries of a mapping object.
                records += 1;
                let highest = eds.keys().filter(|(i, _)| i == index).map(|k| k.1).max();
                if od::is_mapping_index(*index) {
                    assert!(
                        value <= u32::from(highest.unwrap()),
                        "{role}: {a} = {value}"
                    );
                } else {
                    assert_eq!(Some(value as u8), highest, "{role}: {a}");
                }
            }
            read += 1;
        }
        // The data types of the dummy entries: readable, their length in bits.
        let dummies = dummy_usage(text);
        assert_eq!(dummies, [2, 3, 4, 5, 6, 7], "{role}");
        for i in dummies {
            let bits = match i {
                2 | 5 => 8,
                3 | 6 => 16,
                _ => 32,
            };
            assert_eq!(m.read(at(i, 0)), Ok((bits, 4)), "{role}: dummy 0x{i:04X}");
            assert_eq!(m.write(at(i, 0), 1, 4), Err(sdo::abort::READ_ONLY));
        }
        assert!(read > 100, "{role}: only {read} entries read");
        // 0x1016, 0x1018, 4+4 PDO communication and 4+4 mapping records, the profile arrays.
        assert!(records >= 18, "{role}: {records} records and arrays");
        // What the EDS does not declare is absent (CiA 301: TPDO sub-index 4 is reserved).
        assert_eq!(m.read(at(0x1800, 4)), Err(sdo::abort::NO_SUBINDEX));
        assert_eq!(m.read(at(0x1018, 5)), Err(sdo::abort::NO_SUBINDEX));
        assert_eq!(m.read(at(0x1234, 0)), Err(sdo::abort::NO_OBJECT));
    }
}

#[test]
fn the_eds_declares_the_mapping_capacity_and_what_may_be_mapped() {
    for (role, text) in [(s1(), VALVE_EDS), (NodeRole::SensorIo, SENSOR_EDS)] {
        let eds = eds_entries(text);
        let cap = od::mapping_capacity(role);
        for map in [
            0x1600u16, 0x1601, 0x1602, 0x1603, 0x1A00, 0x1A01, 0x1A02, 0x1A03,
        ] {
            let subs = eds.keys().filter(|(i, _)| *i == map).count();
            assert_eq!(
                subs,
                usize::from(cap) + 1,
                "{role}: 0x{map:04X} sub-entries"
            );
            assert!(text.contains(&format!("[{map:04X}sub0]")));
        }
        let mut m = Master::new(role, true);
        // Whatever the EDS calls mappable, the device maps into a TPDO (readable) and into an
        // RPDO when writable; what it calls not mappable, it refuses.
        m.ok(at(0x1802, 1), 0x8000_0000 | u32::from(m.tpdo(2)), 4);
        m.ok(at(0x1402, 1), 0x8000_0000 | u32::from(m.rpdo(2)), 4);
        m.ok(at(0x1A02, 0), 0, 1);
        m.ok(at(0x1602, 0), 0, 1);
        for ((index, sub), e) in &eds {
            if *index < 0x2000 || (*sub == 0 && eds.contains_key(&(*index, 1))) {
                continue;
            }
            let entry = (u32::from(*index) << 16)
                | (u32::from(*sub) << 8)
                | (u32::from(type_size(e.data_type)) * 8);
            let tx = m.write(at(0x1A02, 1), entry, 4);
            let rx = m.write(at(0x1602, 1), entry, 4);
            let what = format!("{role}: 0x{index:04X}:{sub} ({})", e.access);
            if e.mappable {
                assert_eq!(tx, Ok(()), "{what} into a TPDO");
                let want = if e.access == "rw" {
                    Ok(())
                } else {
                    Err(sdo::abort::CANNOT_MAP)
                };
                assert_eq!(rx, want, "{what} into an RPDO");
            } else {
                assert_eq!(tx, Err(sdo::abort::CANNOT_MAP), "{what} into a TPDO");
                assert_eq!(rx, Err(sdo::abort::CANNOT_MAP), "{what} into an RPDO");
            }
        }
    }
}

#[test]
fn a_foreign_tpdo1_mapping_is_accepted_read_back_and_sent_from_the_dictionary() {
    for fd in [false, true] {
        let mut m = Master::new(s1(), fd);
        let cob = m.tpdo(0);
        m.remap(0x1800, 0x1A00, cob, &[STATUS_WORD, POSITION_ACTUAL], 1);
        m.dev.set_external_feedback(Some(ExternalFeedback {
            position: -1_234_567,
            pressure_a: 10_000,
            pressure_b: 9_000,
        }));
        m.start();
        for k in 0..3 {
            let frames = m.sync();
            let tpdo: Vec<_> = frames.iter().filter(|f| f.cob_id() == cob).collect();
            assert_eq!(tpdo.len(), 1, "fd {fd}, SYNC {k}: one TPDO1");
            let p = tpdo[0].payload();
            assert_eq!(p.len(), 6, "fd {fd}: 2 + 4 mapped bytes");
            assert_eq!(tpdo[0].is_fd(), fd);
            let status = u32::from(u16::from_le_bytes([p[0], p[1]]));
            let position = u32::from_le_bytes([p[2], p[3], p[4], p[5]]);
            assert_eq!(status, m.value(at(0x6041, 0)), "status word = OD");
            assert_eq!(position, m.value(at(0x6381, 1)), "position = OD");
            assert_eq!(position as i32, -1_234_567);
            assert_eq!(
                status & 0xF,
                1,
                "the drive reached init after its first SYNC"
            );
        }
        // No other TPDO was enabled: nothing else on the bus.
        assert!(m
            .rx
            .iter()
            .all(|f| f.cob_id() == cob || f.cob_id() >= 0x700));
    }
}

#[test]
fn the_own_default_mapping_keeps_the_profile_encoder_and_agrees_with_the_dictionary() {
    // The own master's commissioning, done by the foreign master: the wire is the profile
    // encoder's (sequence byte and all), and it is what the mapped objects hold.
    for fd in [false, true] {
        let mut m = Master::new(s1(), fd);
        let (set, _) = od::pdo_set(s1(), shaketable_canbus::profile::CommandMode::Spool, fd);
        for spec in set.iter().flatten() {
            let cob = match spec.dir {
                od::PdoDir::Rx => m.rpdo(usize::from(spec.num)),
                od::PdoDir::Tx => m.tpdo(usize::from(spec.num)),
            };
            m.remap(spec.comm_index(), spec.map_index(), cob, spec.entries, 1);
        }
        m.start();
        for k in 1..=3u8 {
            let frames = m.sync();
            for spec in set.iter().flatten().filter(|s| s.dir == od::PdoDir::Tx) {
                let cob = m.tpdo(usize::from(spec.num));
                let f = frames.iter().find(|f| f.cob_id() == cob).unwrap();
                // The own layout: status word, then the sequence byte (TPDO1).
                if spec.num == 0 {
                    assert_eq!(f.payload()[2], k, "fd {fd}: sequence byte");
                }
                let mut packed = Vec::new();
                for e in spec.entries {
                    let (index, sub, bytes) = ((e >> 16) as u16, (e >> 8) as u8, (e & 0xFF) / 8);
                    let v = if index <= 7 {
                        0
                    } else {
                        m.value(at(index, sub))
                    };
                    packed.extend_from_slice(&v.to_le_bytes()[..bytes as usize]);
                }
                assert_eq!(
                    &f.payload()[..packed.len()],
                    &packed[..],
                    "fd {fd}: {spec:?}"
                );
            }
        }
    }
}

#[test]
fn transmission_types_255_1_2_and_0() {
    let mut m = Master::new(s1(), false);
    let cob = m.tpdo(0);
    m.remap(0x1800, 0x1A00, cob, &[STATUS_WORD, POSITION_ACTUAL], 255);
    m.start();
    // Event-driven: once with the current data, once when the drive reached init; then the
    // data stand still and SYNCs do not send it.
    let mut warmup = m.wait(5 * MS);
    warmup.extend(m.sync());
    warmup.extend(m.sync());
    assert_eq!(count(&warmup, cob), 2, "{warmup:?}");
    for k in 0..20 {
        let f = m.sync();
        assert_eq!(count(&f, cob), 0, "type 255, SYNC {k}: no TPDO on SYNC");
    }
    assert_eq!(
        count(&m.wait(100 * MS), cob),
        0,
        "no change, no event timer: silent"
    );
    // A change of the mapped data is sent (no SYNC needed).
    m.dev.set_external_feedback(Some(ExternalFeedback {
        position: 4242,
        pressure_a: 0,
        pressure_b: 0,
    }));
    let f = m.sync();
    assert_eq!(count(&f, cob), 1, "the change is an event");
    let p = f
        .iter()
        .find(|f| f.cob_id() == cob)
        .unwrap()
        .payload()
        .to_vec();
    assert_eq!(i32::from_le_bytes([p[2], p[3], p[4], p[5]]), 4242);
    assert_eq!(count(&m.sync(), cob), 0, "no further change");

    // Event timer 0x1800:05 = 20 ms: periodic without change.
    m.ok(at(0x1800, 5), 20, 2);
    let f = m.wait(200 * MS);
    assert!(
        (9..=11).contains(&count(&f, cob)),
        "{} in 200 ms",
        count(&f, cob)
    );
    m.ok(at(0x1800, 5), 0, 2);

    // Inhibit time 0x1800:03 (100 µs units) only while the PDO is invalid.
    assert_eq!(m.write(at(0x1800, 3), 100, 2), Err(sdo::abort::STATE));
    m.ok(at(0x1800, 1), 0x8000_0000 | u32::from(cob), 4);
    m.ok(at(0x1800, 3), 500, 2); // 50 ms
    let before = m.rx.len();
    m.ok(at(0x1800, 1), u32::from(cob), 4);
    assert_eq!(count(&m.rx[before..], cob), 1, "valid again: sent at once");
    let mut last = m.now;
    for k in 0..3 {
        // A change within the inhibit time waits until it elapsed, then goes out once.
        m.dev.set_external_feedback(Some(ExternalFeedback {
            position: 6000 + k,
            pressure_a: 0,
            pressure_b: 0,
        }));
        assert_eq!(count(&m.sync(), cob), 0, "inhibited {k}");
        while count(&m.wait(MS), cob) == 0 {
            assert!(m.now - last < 100 * MS, "change {k} never sent");
        }
        let delay = m.now - last;
        assert!(
            (50 * MS..=51 * MS).contains(&delay),
            "change {k} sent {delay} ns after the last"
        );
        last = m.now;
    }
    assert_eq!(count(&m.wait(100 * MS), cob), 0, "nothing new");
    m.ok(at(0x1800, 1), 0x8000_0000 | u32::from(cob), 4);
    m.ok(at(0x1800, 3), 0, 2);
    m.ok(at(0x1800, 1), u32::from(cob), 4);

    // Type 1: one per SYNC; type 2: every second SYNC.
    for (ty, want) in [(1u8, 12usize), (2, 6), (3, 4)] {
        m.ok(at(0x1800, 2), u32::from(ty), 1);
        let mut n = 0;
        for _ in 0..12 {
            let f = m.sync();
            n += count(&f, cob);
            assert!(
                count(&m.wait(3 * MS), cob) == 0,
                "type {ty}: nothing between SYNCs"
            );
        }
        assert_eq!(n, want, "type {ty} on 12 SYNCs");
    }
    // Type 2 sends on the 2nd, 4th, ... SYNC after it was set.
    m.ok(at(0x1800, 2), 2, 1);
    let pattern: Vec<usize> = (0..6).map(|_| count(&m.sync(), cob)).collect();
    assert_eq!(pattern, [0, 1, 0, 1, 0, 1]);

    // Type 0: on SYNC, only when the data changed.
    m.ok(at(0x1800, 2), 0, 1);
    let first = count(&m.sync(), cob);
    let quiet: usize = (0..5).map(|_| count(&m.sync(), cob)).sum();
    m.dev.set_external_feedback(Some(ExternalFeedback {
        position: -77,
        pressure_a: 0,
        pressure_b: 0,
    }));
    assert_eq!(count(&m.wait(5 * MS), cob), 0, "type 0 waits for the SYNC");
    let changed = count(&m.sync(), cob);
    assert_eq!((first, quiet, changed), (1, 0, 1), "type 0");
}

#[test]
fn refusals_carry_the_cia301_abort_codes() {
    use sdo::abort::{CANNOT_MAP, MAP_LEN, NO_SUBINDEX, RANGE, READ_ONLY, STATE};
    let mut m = Master::new(s1(), false);
    let cob = u32::from(m.tpdo(0));
    m.ok(at(0x1A00, 0), 0, 1);
    m.ok(at(0x1A00, 1), STATUS_WORD, 4);
    m.ok(at(0x1A00, 0), 1, 1);
    // The mapping of a valid PDO is not written.
    m.ok(at(0x1800, 1), cob, 4);
    assert_eq!(m.write(at(0x1A00, 0), 0, 1), Err(STATE));
    assert_eq!(m.write(at(0x1A00, 1), STATUS_WORD, 4), Err(STATE));
    m.ok(at(0x1800, 1), 0x8000_0000 | cob, 4);
    // Entries only while sub-index 0 is 0.
    assert_eq!(m.write(at(0x1A00, 1), STATUS_WORD, 4), Err(STATE));
    m.ok(at(0x1A00, 0), 0, 1);
    let map = |index: u32, sub: u32, bits: u32| (index << 16) | (sub << 8) | bits;
    let refused = [
        (map(0x1000, 0, 32), "device type: not mappable"),
        (map(0x6043, 0, 8), "control mode: not mappable"),
        (map(0x1A00, 1, 32), "a mapping entry"),
        (map(0x5555, 0, 16), "no such object"),
        (map(0x6381, 9, 32), "no such sub-index"),
        (map(0x6041, 0, 32), "wrong length"),
        (map(0x6041, 0, 0), "zero length"),
        (map(0x0001, 0, 1), "BOOLEAN dummy"),
        (map(0x0006, 0, 8), "dummy of the wrong length"),
    ];
    for (e, what) in refused {
        assert_eq!(m.write(at(0x1A00, 1), e, 4), Err(CANNOT_MAP), "{what}");
    }
    // Read-only objects are not mapped into an RPDO.
    m.ok(at(0x1400, 1), 0x8000_0000 | u32::from(m.rpdo(0)), 4);
    m.ok(at(0x1600, 0), 0, 1);
    assert_eq!(m.write(at(0x1600, 1), STATUS_WORD, 4), Err(CANNOT_MAP));
    m.ok(at(0x1600, 1), map(0x6040, 0, 16), 4);
    // Capacity: 11 entries on a drive; a 12th sub-index does not exist, 12 is too many.
    let cap = od::mapping_capacity(s1());
    assert_eq!(cap, 11);
    assert_eq!(
        m.write(at(0x1A00, cap + 1), STATUS_WORD, 4),
        Err(NO_SUBINDEX)
    );
    assert_eq!(m.write(at(0x1A00, 0), u32::from(cap) + 1, 1), Err(MAP_LEN));
    // Length: 3 × 32 bits exceed a classic PDO's 8 bytes.
    for s in 1..=3 {
        m.ok(at(0x1A00, s), POSITION_ACTUAL, 4);
    }
    assert_eq!(m.write(at(0x1A00, 0), 3, 1), Err(MAP_LEN));
    m.ok(at(0x1A00, 0), 2, 1);
    // An entry set while the count was 0 and found invalid later cannot be: sub 0 re-checks.
    m.ok(at(0x1A00, 0), 0, 1);
    m.ok(at(0x1A00, 3), 0, 4);
    assert_eq!(
        m.write(at(0x1A00, 0), 3, 1),
        Err(CANNOT_MAP),
        "entry 3 is empty"
    );
    m.ok(at(0x1A00, 0), 2, 1);
    // Transmission types: 241..=253 refused (252/253 RTR-only: this device answers no RTR).
    for ty in [241u32, 251, 252, 253] {
        assert_eq!(m.write(at(0x1800, 2), ty, 1), Err(RANGE), "type {ty}");
        assert_eq!(m.write(at(0x1400, 2), ty, 1), Err(RANGE), "RPDO type {ty}");
    }
    for ty in [0u32, 1, 240, 254, 255] {
        m.ok(at(0x1800, 2), ty, 1);
    }
    // COB-IDs: 29-bit ids and reserved bits refused, and no other id while valid.
    assert_eq!(m.write(at(0x1800, 1), 0x2000_0000 | cob, 4), Err(RANGE));
    assert_eq!(m.write(at(0x1800, 1), 0x0001_0000 | cob, 4), Err(RANGE));
    assert_eq!(m.write(at(0x1800, 1), 0, 4), Err(RANGE));
    m.ok(at(0x1800, 1), 0x4000_0000 | cob, 4); // valid, no RTR allowed
    assert_eq!(m.write(at(0x1800, 1), cob + 1, 4), Err(RANGE));
    // Constants stay constant.
    assert_eq!(m.write(at(0x1018, 0), 4, 1), Err(READ_ONLY));
    assert_eq!(m.write(at(0x1800, 0), 5, 1), Err(READ_ONLY));
    // The classic bus's default mapping shipped for CAN FD (16 bytes) is not enabled as is.
    let mut c = Master::new(s1(), false);
    assert_eq!(c.write(at(0x1800, 1), cob, 4), Err(MAP_LEN));
    let mut f = Master::new(s1(), true);
    assert_eq!(f.write(at(0x1800, 1), cob, 4), Ok(()));
}

#[test]
fn a_foreign_rpdo_mapping_commands_the_drive() {
    let mut m = Master::new(s1(), false);
    let (rx, tx) = (m.rpdo(0), m.tpdo(0));
    // RPDO1: control word and spool set-point, synchronous; TPDO1: status word and position.
    m.remap(0x1400, 0x1600, rx, &[0x6040_0010, 0x6300_0110], 1);
    m.remap(0x1800, 0x1A00, tx, &[STATUS_WORD, POSITION_ACTUAL], 1);
    m.start();
    let command = |cw: u16, spool: i16| {
        let mut d = cw.to_le_bytes().to_vec();
        d.extend_from_slice(&spool.to_le_bytes());
        CanFrame::classic(rx, &d).unwrap()
    };
    // Synchronous: the value is taken over at the next SYNC.
    m.send(&command(0x0007, 8192));
    assert_eq!(m.value(at(0x6040, 0)), 0, "not before the SYNC");
    m.sync();
    assert_eq!(m.value(at(0x6040, 0)), 7);
    assert_eq!(m.value(at(0x6300, 1)), 8192);
    let mut status = 0;
    let mut positions = Vec::new();
    for _ in 0..10 {
        m.send(&command(0x0007, 8192));
        let f = m.sync();
        let p = f
            .iter()
            .find(|f| f.cob_id() == tx)
            .unwrap()
            .payload()
            .to_vec();
        status = u16::from_le_bytes([p[0], p[1]]) & 0xF;
        positions.push(i32::from_le_bytes([p[2], p[3], p[4], p[5]]));
    }
    assert_eq!(status, 4, "active after init, disabled, hold, active");
    assert!(
        positions.windows(2).last().is_some_and(|w| w[1] > w[0]),
        "half spool moves the actuator: {positions:?}"
    );
    assert_eq!(m.dev.stats.rpdo_rejected, 0);
    // Event-driven RPDO (255): taken over at once.
    m.ok(at(0x1400, 2), 255, 1);
    m.send(&command(0x0003, 0));
    assert_eq!(m.value(at(0x6040, 0)), 3, "at once");
    // Too short for the mapping: rejected, nothing written.
    m.send(&CanFrame::classic(rx, &[0x01, 0x00]).unwrap());
    assert_eq!(m.dev.stats.rpdo_rejected, 1);
    assert_eq!(m.value(at(0x6040, 0)), 3);
}

#[test]
fn a_foreign_mapping_on_the_sensor_node() {
    let mut m = Master::new(NodeRole::SensorIo, true);
    let (rx, tx) = (m.rpdo(1), m.tpdo(2));
    // TPDO3: digital inputs and pose x; RPDO2: the digital outputs, event-driven.
    m.remap(0x1802, 0x1A02, tx, &[0x6000_0108, 0x2101_0120], 1);
    m.remap(0x1401, 0x1601, rx, &[0x6200_0108], 255);
    m.start();
    m.send(&CanFrame::fd(rx, &[0x07]).unwrap());
    assert_eq!(m.dev.io_outputs().0, 0x07);
    let f = m.sync();
    let p = f
        .iter()
        .find(|f| f.cob_id() == tx)
        .unwrap()
        .payload()
        .to_vec();
    assert_eq!(p.len(), 5);
    assert_eq!(u32::from(p[0]), m.value(at(0x6000, 1)));
    assert_eq!(
        p[0] & 0x07,
        0x07,
        "E-stop closed, HPU ready, pressure ok with the stages on"
    );
    assert_eq!(
        u32::from_le_bytes([p[1], p[2], p[3], p[4]]),
        m.value(at(0x2101, 1))
    );
}
