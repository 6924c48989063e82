//! Tests of the CiA 301 slave: every SDO abort, the mapping procedure, every transmission
//! type, segmented transfers, NMT, heartbeat and EMCY — against the project's valve EDS and a
//! small EDS written here for the objects it lacks (write-only, rw string, U64).

use std::path::Path;

use super::*;

const ID: u8 = 5;
const MS: Nanos = 1_000_000;

fn valve_eds() -> Eds {
    let text = include_str!("../../../../configs/eds/valve-408.eds");
    Eds::parse(text, Path::new("valve-408.eds")).unwrap()
}

const EXTRA: &str = "\
[DeviceInfo]
NrOfRXPDO=1
NrOfTXPDO=1
[1000]
ParameterName=Device type
DataType=0x0007
AccessType=ro
DefaultValue=0x191
[1001]
ParameterName=Error register
DataType=0x0005
AccessType=ro
[1008]
ParameterName=Name
DataType=0x0009
AccessType=rw
DefaultValue=a device with a long name
[1017]
ParameterName=Producer heartbeat time
DataType=0x0006
AccessType=rw
DefaultValue=0
[1800]
ParameterName=TPDO1 communication
ObjectType=0x9
[1800sub1]
ParameterName=COB-ID
DataType=0x0007
AccessType=rw
DefaultValue=$NODEID+0x80000180
[1800sub2]
ParameterName=Transmission type
DataType=0x0005
AccessType=rw
DefaultValue=1
[1A00]
ParameterName=TPDO1 mapping
ObjectType=0x9
[1A00sub0]
ParameterName=Number
DataType=0x0005
AccessType=rw
DefaultValue=0
[1A00sub1]
ParameterName=Entry 1
DataType=0x0007
AccessType=rw
[1A00sub2]
ParameterName=Entry 2
DataType=0x0007
AccessType=rw
[1400]
ParameterName=RPDO1 communication
ObjectType=0x9
[1400sub1]
ParameterName=COB-ID
DataType=0x0007
AccessType=rw
DefaultValue=$NODEID+0x80000200
[1400sub2]
ParameterName=Transmission type
DataType=0x0005
AccessType=rw
DefaultValue=255
[1600]
ParameterName=RPDO1 mapping
ObjectType=0x9
[1600sub0]
ParameterName=Number
DataType=0x0005
AccessType=rw
DefaultValue=0
[1600sub1]
ParameterName=Entry 1
DataType=0x0007
AccessType=rw
[1600sub2]
ParameterName=Entry 2
DataType=0x0007
AccessType=rw
[2000]
ParameterName=Write-only command
DataType=0x0006
AccessType=wo
PDOMapping=1
[2001]
ParameterName=Counter U64
DataType=0x001B
AccessType=rw
DefaultValue=0x0102030405060708
[2002]
ParameterName=Record without sub 0
ObjectType=0x9
[2002sub1]
ParameterName=Value
DataType=0x0005
AccessType=ro
[2002sub3]
ParameterName=Value 3
DataType=0x0005
AccessType=ro
";

fn extra() -> Slave {
    let eds = Eds::parse(EXTRA, Path::new("extra.eds")).unwrap();
    let mut s = Slave::new(&eds, ID).unwrap();
    s.boot(0);
    s
}

fn valve() -> Slave {
    let mut s = Slave::new(&valve_eds(), ID).unwrap();
    let out = s.boot(0);
    assert_eq!(out.as_slice().len(), 1);
    s
}

fn req(d: [u8; 8]) -> CanFrame {
    CanFrame::classic(0x600 + u16::from(ID), &d).unwrap()
}

/// One SDO request → the one answer.
fn ask(s: &mut Slave, d: [u8; 8]) -> [u8; 8] {
    let out = s.handle(0, &req(d), &mut NoApp);
    let f: Vec<_> = out
        .as_slice()
        .iter()
        .filter(|f| f.cob_id() == 0x580 + u16::from(ID))
        .collect();
    assert_eq!(f.len(), 1, "{out:?}");
    f[0].payload().try_into().unwrap()
}

fn addr(o: Obj) -> [u8; 3] {
    let i = o.index.to_le_bytes();
    [i[0], i[1], o.sub]
}

/// SDO upload, expedited or segmented, as a client does it.
fn upload(s: &mut Slave, o: Obj) -> Result<Vec<u8>, u32> {
    let a = addr(o);
    let r = ask(s, [0x40, a[0], a[1], a[2], 0, 0, 0, 0]);
    match r[0] {
        0x80 => Err(u32::from_le_bytes([r[4], r[5], r[6], r[7]])),
        cs if cs & 0xE3 == 0x43 => {
            let n = usize::from((cs >> 2) & 3);
            Ok(r[4..8 - n].to_vec())
        }
        0x41 => {
            let size = u32::from_le_bytes([r[4], r[5], r[6], r[7]]) as usize;
            let mut v = Vec::new();
            let mut t = 0u8;
            loop {
                let seg = ask(s, [0x60 | t, 0, 0, 0, 0, 0, 0, 0]);
                assert_eq!(seg[0] & 0x10, t, "toggle");
                let n = usize::from((seg[0] >> 1) & 7);
                v.extend_from_slice(&seg[1..8 - n]);
                if seg[0] & 1 != 0 {
                    break;
                }
                t ^= 0x10;
            }
            assert_eq!(v.len(), size);
            Ok(v)
        }
        cs => panic!("unexpected response {cs:#x}"),
    }
}

/// Expedited download with the size indicated.
fn download(s: &mut Slave, o: Obj, v: u64, size: u8) -> Result<(), u32> {
    let a = addr(o);
    let b = v.to_le_bytes();
    let cs = 0x23 | ((4 - size) << 2);
    let r = ask(s, [cs, a[0], a[1], a[2], b[0], b[1], b[2], b[3]]);
    match r[0] {
        0x60 => Ok(()),
        0x80 => Err(u32::from_le_bytes([r[4], r[5], r[6], r[7]])),
        cs => panic!("unexpected response {cs:#x}"),
    }
}

/// Segmented download.
fn download_seg(s: &mut Slave, o: Obj, data: &[u8]) -> Result<(), u32> {
    let a = addr(o);
    let n = (data.len() as u32).to_le_bytes();
    let r = ask(s, [0x21, a[0], a[1], a[2], n[0], n[1], n[2], n[3]]);
    if r[0] == 0x80 {
        return Err(u32::from_le_bytes([r[4], r[5], r[6], r[7]]));
    }
    assert_eq!(r[0], 0x60);
    let mut t = 0u8;
    let chunks: Vec<_> = data.chunks(7).collect();
    for (i, c) in chunks.iter().enumerate() {
        let last = i + 1 == chunks.len();
        let mut d = [0u8; 8];
        d[0] = t | (((7 - c.len()) as u8) << 1) | u8::from(last);
        d[1..1 + c.len()].copy_from_slice(c);
        let r = ask(s, d);
        if r[0] == 0x80 {
            return Err(u32::from_le_bytes([r[4], r[5], r[6], r[7]]));
        }
        assert_eq!(r[0], 0x20 | t);
        t ^= 0x10;
    }
    Ok(())
}

fn nmt(s: &mut Slave, cs: u8) -> FrameBuf {
    s.handle(0, &CanFrame::classic(0, &[cs, ID]).unwrap(), &mut NoApp)
}

fn sync(s: &mut Slave, now: Nanos) -> Vec<CanFrame> {
    s.handle(now, &CanFrame::classic(0x80, &[]).unwrap(), &mut NoApp)
        .as_slice()
        .to_vec()
}

const TPDO1: Obj = Obj::new(0x1800, 1);
const TT1: Obj = Obj::new(0x1800, 2);
const MAP1: u16 = 0x1A00;

/// Maps TPDO1 as CiA 301 says: disable, sub0 = 0, entries, sub0 = n, enable.
fn map_tpdo1(s: &mut Slave, entries: &[u32], ttype: u8) {
    download(s, TPDO1, 0x8000_0000 | 0x185, 4).unwrap();
    download(s, Obj::new(MAP1, 0), 0, 1).unwrap();
    for (i, e) in entries.iter().enumerate() {
        download(s, Obj::new(MAP1, i as u8 + 1), u64::from(*e), 4).unwrap();
    }
    download(s, Obj::new(MAP1, 0), entries.len() as u64, 1).unwrap();
    download(s, TT1, u64::from(ttype), 1).unwrap();
    download(s, TPDO1, 0x185, 4).unwrap();
}

#[test]
fn boot_up_message_and_nmt_states() {
    let mut s = Slave::new(&valve_eds(), ID).unwrap();
    let out = s.boot(0);
    let f = out.as_slice()[0];
    assert_eq!((f.cob_id(), f.payload()), (0x705, &[0u8][..]));
    assert_eq!(s.nmt(), NmtState::PreOperational);
    // Pre-operational: SDO yes, PDO no.
    assert!(sync(&mut s, MS).is_empty());
    nmt(&mut s, 0x01);
    assert_eq!(s.nmt(), NmtState::Operational);
    assert_eq!(
        sync(&mut s, 2 * MS).len(),
        1,
        "TPDO1 of the EDS default map"
    );
    nmt(&mut s, 0x02);
    assert_eq!(s.nmt(), NmtState::Stopped);
    // Stopped: no SDO answer, no PDO.
    let out = s.handle(0, &req([0x40, 0, 0x10, 0, 0, 0, 0, 0]), &mut NoApp);
    assert!(out.as_slice().is_empty());
    assert!(sync(&mut s, 3 * MS).is_empty());
    nmt(&mut s, 0x80);
    assert_eq!(s.nmt(), NmtState::PreOperational);
    // Another node's NMT command is not ours; broadcast (0) is.
    s.handle(
        0,
        &CanFrame::classic(0, &[0x01, ID + 1]).unwrap(),
        &mut NoApp,
    );
    assert_eq!(s.nmt(), NmtState::PreOperational);
    s.handle(0, &CanFrame::classic(0, &[0x01, 0]).unwrap(), &mut NoApp);
    assert_eq!(s.nmt(), NmtState::Operational);
}

#[test]
fn reset_communication_keeps_application_values_reset_node_does_not() {
    let mut s = valve();
    download(&mut s, Obj::new(0x6314, 1), 100, 2).unwrap();
    download(&mut s, cia::PRODUCER_HEARTBEAT, 50, 2).unwrap();
    let out = nmt(&mut s, 0x82);
    assert_eq!(out.as_slice()[0].payload(), &[0]);
    assert_eq!(s.od().get(cia::PRODUCER_HEARTBEAT), Some(0));
    assert_eq!(s.od().get_i64(Obj::new(0x6314, 1)), Some(100));
    nmt(&mut s, 0x81);
    assert_eq!(s.od().get_i64(Obj::new(0x6314, 1)), Some(0));
    assert_eq!(s.nmt(), NmtState::PreOperational);
}

#[test]
fn every_readable_object_uploads_and_sub_zero_exists() {
    let eds = valve_eds();
    let mut s = valve();
    for o in s.od().objects().collect::<Vec<_>>() {
        upload(&mut s, o).unwrap_or_else(|c| panic!("{o}: abort {c:#010x}"));
    }
    // Every array and record has sub-index 0 = highest sub-index.
    for (o, _) in eds.entries() {
        let mapping = (0x1600..0x1800).contains(&o.index) || (0x1A00..0x1C00).contains(&o.index);
        if o.sub > 0 && !mapping {
            let n = upload(&mut s, Obj::new(o.index, 0)).unwrap();
            assert!(n[0] >= o.sub, "{o}");
        }
    }
    assert_eq!(
        upload(&mut s, cia::DEVICE_TYPE).unwrap(),
        0x198u32.to_le_bytes()
    );
    assert_eq!(
        upload(&mut s, Obj::new(0x1800, 1)).unwrap(),
        (0x185u32).to_le_bytes()
    );
    // An EDS that leaves sub 0 out of a record: added, highest sub-index.
    let mut x = extra();
    assert_eq!(upload(&mut x, Obj::new(0x2002, 0)).unwrap(), vec![3]);
}

#[test]
fn sdo_aborts() {
    let mut s = valve();
    let mut x = extra();
    assert_eq!(upload(&mut s, Obj::new(0x2100, 0)), Err(abort::NO_OBJECT));
    assert_eq!(upload(&mut s, Obj::new(0x1018, 9)), Err(abort::NO_SUBINDEX));
    assert_eq!(
        download(&mut s, Obj::new(0x1018, 9), 1, 4),
        Err(abort::NO_SUBINDEX)
    );
    assert_eq!(
        download(&mut s, Obj::new(0x2100, 0), 1, 4),
        Err(abort::NO_OBJECT)
    );
    assert_eq!(upload(&mut x, Obj::new(0x2000, 0)), Err(abort::WRITE_ONLY));
    assert_eq!(download(&mut x, Obj::new(0x2000, 0), 7, 2), Ok(()));
    assert_eq!(
        download(&mut s, cia::VENDOR_ID, 1, 4),
        Err(abort::READ_ONLY)
    );
    assert_eq!(
        download(&mut s, cia::STATUS_WORD, 1, 2),
        Err(abort::READ_ONLY)
    );
    assert_eq!(
        download(&mut s, cia::DEVICE_TYPE, 1, 4),
        Err(abort::READ_ONLY)
    );
    assert_eq!(
        download(&mut s, cia::PRODUCER_HEARTBEAT, 1, 4),
        Err(abort::LENGTH)
    );
    assert_eq!(
        download(&mut s, cia::PRODUCER_HEARTBEAT, 1, 1),
        Err(abort::LENGTH)
    );
    assert_eq!(
        download_seg(&mut s, cia::PRODUCER_HEARTBEAT, &[1, 2, 3, 4, 5]),
        Err(abort::LENGTH)
    );
    // HighLimit 16384 of the set-point; transmission types 241..253; SYNC counter 1.
    assert_eq!(
        download(&mut s, cia::SPOOL_SET_POINT, 16_385, 2),
        Err(abort::RANGE)
    );
    assert_eq!(
        download(&mut s, cia::SPOOL_SET_POINT, (-16_384i16) as u16 as u64, 2),
        Ok(())
    );
    assert_eq!(
        download(&mut s, cia::SPOOL_SET_POINT, (-16_385i16) as u16 as u64, 2),
        Err(abort::RANGE)
    );
    assert_eq!(download(&mut s, TT1, 245, 1), Err(abort::RANGE));
    assert_eq!(download(&mut s, TT1, 252, 1), Err(abort::RANGE));
    assert_eq!(
        download(&mut s, cia::SYNC_COUNTER_OVERFLOW, 1, 1),
        Err(abort::RANGE)
    );
    assert_eq!(
        download(&mut s, cia::SYNC_COUNTER_OVERFLOW, 241, 1),
        Err(abort::RANGE)
    );
    // A valid PDO's COB-ID cannot change; reserved COB-IDs are refused.
    assert_eq!(download(&mut s, TPDO1, 0x190, 4), Err(abort::RANGE));
    assert_eq!(download(&mut s, TPDO1, 0x8000_0000 | 0x190, 4), Ok(()));
    assert_eq!(download(&mut s, TPDO1, 0x705, 4), Err(abort::RANGE));
    assert_eq!(download(&mut s, TPDO1, 0x585, 4), Err(abort::RANGE));
    // Mapping: not mappable, wrong direction, wrong length, missing object.
    assert_eq!(download(&mut s, Obj::new(MAP1, 0), 0, 1), Ok(()));
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 1), 0x6042_0008, 4),
        Err(abort::CANNOT_MAP)
    );
    assert_eq!(
        download(&mut s, Obj::new(0x1600, 1), 0x6041_0010, 4),
        Err(abort::STATE)
    );
    assert_eq!(
        download(&mut s, Obj::new(0x1400, 1), 0x8000_0205, 4),
        Ok(())
    );
    assert_eq!(download(&mut s, Obj::new(0x1600, 0), 0, 1), Ok(()));
    assert_eq!(
        download(&mut s, Obj::new(0x1600, 1), 0x6041_0010, 4),
        Err(abort::CANNOT_MAP)
    );
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 1), 0x6041_0020, 4),
        Err(abort::CANNOT_MAP)
    );
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 1), 0x6041_0048, 4),
        Err(abort::MAP_LENGTH)
    );
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 1), 0x6999_0010, 4),
        Err(abort::NO_OBJECT)
    );
    // Dummy entries: RPDO only.
    assert_eq!(
        download(&mut s, Obj::new(0x1600, 1), 0x0006_0010, 4),
        Ok(())
    );
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 1), 0x0006_0010, 4),
        Err(abort::CANNOT_MAP)
    );
    // Over the mapping capacity (8 entries) and over 64 bits.
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 0), 9, 1),
        Err(abort::MAP_LENGTH)
    );
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 1), 0x1000_0020, 4),
        Err(abort::CANNOT_MAP)
    );
    for (i, e) in [
        0x6041_0010u64,
        0x6301_0110,
        0x6381_0110,
        0x6041_0010,
        0x6301_0110,
    ]
    .into_iter()
    .enumerate()
    {
        download(&mut s, Obj::new(MAP1, i as u8 + 1), e, 4).unwrap();
    }
    assert_eq!(
        download(&mut s, Obj::new(MAP1, 0), 5, 1),
        Err(abort::MAP_LENGTH)
    );
    assert_eq!(download(&mut s, Obj::new(MAP1, 0), 4, 1), Ok(()));
    // Device state: mapping while the PDO is valid, entries while sub 0 is not 0.
    let mut v = valve();
    assert_eq!(download(&mut v, Obj::new(MAP1, 0), 0, 1), Err(abort::STATE));
    assert_eq!(download(&mut v, TPDO1, 0x8000_0185, 4), Ok(()));
    assert_eq!(
        download(&mut v, Obj::new(MAP1, 1), 0x6041_0010, 4),
        Err(abort::STATE)
    );
    // Unknown command: block upload, block download, a segment without a transfer.
    assert_eq!(ask(&mut s, [0xA0, 0, 0x10, 0, 0, 0, 0, 0])[0], 0x80);
    assert_eq!(
        u32::from_le_bytes(
            ask(&mut s, [0xC0, 0, 0x10, 0, 0, 0, 0, 0])[4..]
                .try_into()
                .unwrap()
        ),
        abort::UNKNOWN_COMMAND
    );
    let r = ask(&mut s, [0x60, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        u32::from_le_bytes(r[4..].try_into().unwrap()),
        abort::UNKNOWN_COMMAND
    );
    let r = ask(&mut s, [0x00, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        u32::from_le_bytes(r[4..].try_into().unwrap()),
        abort::UNKNOWN_COMMAND
    );
    // Application refusal: device state.
    struct Busy;
    impl App for Busy {
        fn check_write(&mut self, _: &Od, o: Obj, _: u64) -> Result<(), u32> {
            if o == cia::CONTROL_MODE {
                Err(abort::STATE)
            } else {
                Ok(())
            }
        }
    }
    let a = addr(cia::CONTROL_MODE);
    let out = s.handle(0, &req([0x2F, a[0], a[1], a[2], 1, 0, 0, 0]), &mut Busy);
    let r = out.as_slice()[0].payload();
    assert_eq!(
        u32::from_le_bytes(r[4..8].try_into().unwrap()),
        abort::STATE
    );
    // Consumer heartbeat: two entries for one node.
    download(&mut s, Obj::new(0x1016, 1), 0x0001_0064, 4).unwrap();
    assert_eq!(
        download(&mut s, Obj::new(0x1016, 2), 0x0001_0032, 4),
        Err(abort::INCOMPATIBLE)
    );
    assert!(s.stats.sdo_aborts > 30);
}

#[test]
fn segmented_upload_and_download() {
    let mut x = extra();
    let name = upload(&mut x, cia::DEVICE_NAME).unwrap();
    assert_eq!(name, b"a device with a long name");
    download_seg(&mut x, cia::DEVICE_NAME, b"renamed by a foreign master!").unwrap();
    assert_eq!(
        upload(&mut x, cia::DEVICE_NAME).unwrap(),
        b"renamed by a foreign master!"
    );
    // U64: 8 bytes, segmented both ways.
    let o = Obj::new(0x2001, 0);
    assert_eq!(
        upload(&mut x, o).unwrap(),
        0x0102_0304_0506_0708u64.to_le_bytes()
    );
    download_seg(&mut x, o, &42u64.to_le_bytes()).unwrap();
    assert_eq!(x.od().get(o), Some(42));
    assert_eq!(
        download_seg(&mut x, o, &[1, 2, 3, 4, 5, 6]),
        Err(abort::LENGTH)
    );
    // A wrong toggle bit aborts.
    let a = addr(cia::DEVICE_NAME);
    assert_eq!(ask(&mut x, [0x40, a[0], a[1], a[2], 0, 0, 0, 0])[0], 0x41);
    let r = ask(&mut x, [0x70, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        u32::from_le_bytes(r[4..].try_into().unwrap()),
        abort::TOGGLE
    );
    // A client's abort ends the transfer without an answer.
    assert_eq!(ask(&mut x, [0x40, a[0], a[1], a[2], 0, 0, 0, 0])[0], 0x41);
    let out = x.handle(0, &req([0x80, a[0], a[1], a[2], 0, 0, 0, 0x08]), &mut NoApp);
    assert!(out.as_slice().is_empty());
    let r = ask(&mut x, [0x60, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(r[0], 0x80);
    // Expedited download without the size indicated takes the object's size.
    let a = addr(cia::PRODUCER_HEARTBEAT);
    assert_eq!(
        ask(&mut x, [0x22, a[0], a[1], a[2], 0x10, 0, 0, 0])[0],
        0x60
    );
    assert_eq!(x.od().get(cia::PRODUCER_HEARTBEAT), Some(16));
}

#[test]
fn foreign_mapping_is_accepted_read_back_and_sent() {
    let mut s = valve();
    map_tpdo1(&mut s, &[0x6041_0010, 0x6381_0110], 1);
    assert_eq!(upload(&mut s, Obj::new(MAP1, 0)).unwrap(), vec![2]);
    assert_eq!(
        upload(&mut s, Obj::new(MAP1, 2)).unwrap(),
        0x6381_0110u32.to_le_bytes()
    );
    s.od_mut().set(cia::STATUS_WORD, 0x0F);
    s.od_mut().set_i64(cia::PRESSURE_ACTUAL, -2);
    nmt(&mut s, 0x01);
    let f = sync(&mut s, MS);
    assert_eq!(f.len(), 1);
    assert_eq!(
        (f[0].cob_id(), f[0].payload()),
        (0x185, &[0x0F, 0, 0xFE, 0xFF][..])
    );
    // Up to the capacity of 8 entries, 64 bits.
    map_tpdo1(
        &mut s,
        &[
            0x6041_0010,
            0x6301_0110,
            0x6381_0110,
            0x1001_0008,
            0x1001_0008,
        ],
        1,
    );
    assert_eq!(sync(&mut s, 2 * MS)[0].len(), 8);
}

#[test]
fn synchronous_every_nth_sync_and_acyclic() {
    let mut s = valve();
    map_tpdo1(&mut s, &[0x6041_0010], 3);
    nmt(&mut s, 0x01);
    let sent: Vec<usize> = (1..=9).map(|k| sync(&mut s, k * MS).len()).collect();
    assert_eq!(sent, [0, 0, 1, 0, 0, 1, 0, 0, 1]);
    // Type 0: at a SYNC, only after a change.
    map_tpdo1(&mut s, &[0x6041_0010], 0);
    assert_eq!(sync(&mut s, 10 * MS).len(), 1, "first");
    assert_eq!(sync(&mut s, 11 * MS).len(), 0);
    s.od_mut().set(cia::STATUS_WORD, 0x0B);
    assert!(
        s.tick(11 * MS + 1, &mut NoApp).as_slice().is_empty(),
        "not between SYNCs"
    );
    assert_eq!(sync(&mut s, 12 * MS).len(), 1);
    assert_eq!(sync(&mut s, 13 * MS).len(), 0);
    s.trigger_tpdo(0);
    assert_eq!(sync(&mut s, 14 * MS).len(), 1);
}

#[test]
fn event_driven_not_on_sync_inhibit_and_event_timer() {
    for ttype in [254u8, 255] {
        let mut s = valve();
        map_tpdo1(&mut s, &[0x6041_0010], ttype);
        // Inhibit time 10 ms (100 µs units), event timer 50 ms.
        download(&mut s, TPDO1, 0x8000_0185, 4).unwrap();
        download(&mut s, Obj::new(0x1800, 3), 100, 2).unwrap();
        download(&mut s, Obj::new(0x1800, 5), 50, 2).unwrap();
        download(&mut s, TPDO1, 0x185, 4).unwrap();
        nmt(&mut s, 0x01);
        assert_eq!(
            s.tick(0, &mut NoApp).as_slice().len(),
            1,
            "once on operational"
        );
        for k in 1..=5 {
            assert!(sync(&mut s, k * MS).is_empty(), "type {ttype} sent on SYNC");
        }
        assert!(
            s.tick(5 * MS, &mut NoApp).as_slice().is_empty(),
            "no change"
        );
        s.od_mut().set(cia::STATUS_WORD, 1);
        assert!(
            s.tick(6 * MS, &mut NoApp).as_slice().is_empty(),
            "inhibited"
        );
        assert_eq!(
            s.tick(10 * MS, &mut NoApp).as_slice().len(),
            1,
            "after inhibit"
        );
        assert!(s.tick(59 * MS, &mut NoApp).as_slice().is_empty());
        assert_eq!(
            s.tick(60 * MS, &mut NoApp).as_slice().len(),
            1,
            "event timer"
        );
    }
}

#[test]
fn sync_counter_and_start_value() {
    let mut s = valve();
    download(&mut s, cia::SYNC_COUNTER_OVERFLOW, 10, 1).unwrap();
    map_tpdo1(&mut s, &[0x6041_0010], 2);
    download(&mut s, TPDO1, 0x8000_0185, 4).unwrap();
    download(&mut s, Obj::new(0x1800, 6), 4, 1).unwrap();
    download(&mut s, TPDO1, 0x185, 4).unwrap();
    nmt(&mut s, 0x01);
    assert_eq!(
        download(&mut s, cia::SYNC_COUNTER_OVERFLOW, 0, 1),
        Err(abort::STATE)
    );
    let mut sent = Vec::new();
    for c in 1..=9u8 {
        let f = CanFrame::classic(0x80, &[c]).unwrap();
        sent.push(s.handle(u64::from(c) * MS, &f, &mut NoApp).as_slice().len());
    }
    // First at counter 4 (start value), then every 2nd.
    assert_eq!(sent, [0, 0, 0, 1, 0, 1, 0, 1, 0]);
    // A SYNC without the counter is a length error: EMCY 0x8240, nothing sent.
    let out = s.handle(10 * MS, &CanFrame::classic(0x80, &[]).unwrap(), &mut NoApp);
    let f = out.as_slice();
    assert_eq!(f.len(), 1);
    assert_eq!(
        (f[0].cob_id(), &f[0].payload()[..2]),
        (0x85, &[0x40, 0x82][..])
    );
}

#[test]
fn rpdo_synchronous_applied_at_next_sync_event_at_once() {
    struct Seen(Vec<Obj>);
    impl App for Seen {
        fn written(&mut self, _: &mut Od, o: Obj) {
            self.0.push(o);
        }
    }
    let mut s = valve();
    nmt(&mut s, 0x01);
    let mut app = Seen(Vec::new());
    let rpdo = CanFrame::classic(0x205, &[0x0F, 0, 0x00, 0x20]).unwrap();
    s.handle(MS, &rpdo, &mut app);
    assert_eq!(
        s.od().get(cia::CONTROL_WORD),
        Some(0),
        "type 1: not before SYNC"
    );
    s.handle(2 * MS, &CanFrame::classic(0x80, &[]).unwrap(), &mut app);
    assert_eq!(s.od().get(cia::CONTROL_WORD), Some(0x0F));
    assert_eq!(s.od().get_i64(cia::SPOOL_SET_POINT), Some(0x2000));
    assert_eq!(app.0, [cia::CONTROL_WORD, cia::SPOOL_SET_POINT]);
    // Too short: EMCY 0x8210, nothing written.
    let out = s.handle(3 * MS, &CanFrame::classic(0x205, &[1]).unwrap(), &mut app);
    assert_eq!(out.as_slice()[0].payload()[..2], [0x10, 0x82]);
    assert_eq!(s.stats.rpdo_short, 1);
    // Event-driven RPDO with a dummy entry: at once.
    nmt(&mut s, 0x80);
    download(&mut s, Obj::new(0x1400, 1), 0x8000_0205, 4).unwrap();
    download(&mut s, Obj::new(0x1600, 0), 0, 1).unwrap();
    download(&mut s, Obj::new(0x1600, 1), 0x0006_0010, 4).unwrap();
    download(&mut s, Obj::new(0x1600, 2), 0x6040_0010, 4).unwrap();
    download(&mut s, Obj::new(0x1600, 0), 2, 1).unwrap();
    download(&mut s, Obj::new(0x1400, 2), 255, 1).unwrap();
    download(&mut s, Obj::new(0x1400, 1), 0x205, 4).unwrap();
    nmt(&mut s, 0x01);
    s.handle(
        4 * MS,
        &CanFrame::classic(0x205, &[9, 9, 0x03, 0]).unwrap(),
        &mut app,
    );
    assert_eq!(s.od().get(cia::CONTROL_WORD), Some(0x03));
    // FD frames are not this device's.
    s.handle(
        5 * MS,
        &CanFrame::fd(0x205, &[9, 9, 0x07, 0]).unwrap(),
        &mut app,
    );
    assert_eq!(s.od().get(cia::CONTROL_WORD), Some(0x03));
}

#[test]
fn heartbeat_producer_and_consumer() {
    struct Lost(Option<u8>);
    impl App for Lost {
        fn heartbeat_lost(&mut self, _: &mut Od, node: u8) {
            self.0 = Some(node);
        }
    }
    let mut s = valve();
    download(&mut s, cia::PRODUCER_HEARTBEAT, 100, 2).unwrap();
    download(&mut s, Obj::new(0x1016, 1), 0x007F_00FA, 4).unwrap();
    let mut app = Lost(None);
    let hb = |s: &mut Slave, t| s.tick(t, &mut NoApp).as_slice().to_vec();
    let f = hb(&mut s, 0);
    assert_eq!((f[0].cob_id(), f[0].payload()), (0x705, &[0x7F][..]));
    assert!(hb(&mut s, 50 * MS).is_empty());
    assert_eq!(hb(&mut s, 100 * MS).len(), 1);
    // Consumer: starts at the first heartbeat of node 127, 250 ms.
    assert!(s
        .tick(1000 * MS, &mut app)
        .as_slice()
        .iter()
        .all(|f| f.cob_id() != 0x85));
    s.handle(
        1000 * MS,
        &CanFrame::classic(0x77F, &[5]).unwrap(),
        &mut app,
    );
    s.tick(1200 * MS, &mut app);
    assert_eq!(app.0, None);
    let out = s.tick(1251 * MS, &mut app);
    let emcy: Vec<_> = out
        .as_slice()
        .iter()
        .filter(|f| f.cob_id() == 0x85)
        .collect();
    assert_eq!(emcy.len(), 1);
    assert_eq!(emcy[0].payload()[..4], [0x30, 0x81, 0x11, 0x7F]);
    assert_eq!(app.0, Some(127));
    assert!(s.heartbeat_lost());
    assert_eq!(s.od().get(cia::ERROR_REGISTER), Some(0x11));
    // Heard again: monitoring resumes.
    s.handle(
        1300 * MS,
        &CanFrame::classic(0x77F, &[5]).unwrap(),
        &mut app,
    );
    assert!(!s.heartbeat_lost());
}

#[test]
fn emcy_producer_and_its_cob_id() {
    let mut s = valve();
    s.od_mut().raise_emcy(0x5000, [1, 2, 3, 4, 5]);
    let out = s.tick(MS, &mut NoApp);
    let f = out.as_slice()[0];
    assert_eq!(
        (f.cob_id(), f.payload()),
        (0x85, &[0, 0x50, 1, 1, 2, 3, 4, 5][..])
    );
    s.od_mut().raise_emcy(emcy_code::RESET, [0; 5]);
    assert_eq!(s.tick(MS, &mut NoApp).as_slice()[0].payload()[2], 0);
    assert_eq!(s.od().get(cia::ERROR_REGISTER), Some(0));
    download(&mut s, Obj::new(0x1014, 0), 0x8000_0085, 4).unwrap();
    s.od_mut().raise_emcy(0x5000, [0; 5]);
    assert!(
        s.tick(2 * MS, &mut NoApp).as_slice().is_empty(),
        "EMCY disabled"
    );
}
