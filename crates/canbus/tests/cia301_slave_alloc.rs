//! The CiA 301 slave's frame handler and tick allocate nothing once built (SDO expedited and
//! segmented, RPDO, SYNC with TPDOs, heartbeat, EMCY), counted by a global allocator.

use std::path::Path;

use shaketable_canbus::standard::cia::{self, Obj};
use shaketable_canbus::standard::eds::Eds;
use shaketable_canbus::standard::slave::{NoApp, Slave};
use shaketable_canbus::CanFrame;

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

#[test]
fn handle_and_tick_allocate_nothing() {
    let text = include_str!("../../../configs/eds/valve-408.eds");
    let eds = Eds::parse(text, Path::new("valve-408.eds")).unwrap();
    let mut s = Slave::new(&eds, 5).unwrap();
    s.boot(0);
    s.od_mut().set(cia::PRODUCER_HEARTBEAT, 10);
    s.od_mut().set(Obj::new(0x1016, 1), 0x007F_0064);
    let f = |id: u16, d: &[u8]| CanFrame::classic(id, d).unwrap();
    let start = f(0, &[1, 5]);
    let sync = f(0x80, &[]);
    let rpdo = f(0x205, &[0x0F, 0, 0x00, 0x20]);
    let up = f(0x605, &[0x40, 0x08, 0x10, 0, 0, 0, 0, 0]);
    let seg = f(0x605, &[0x60, 0, 0, 0, 0, 0, 0, 0]);
    let write = f(0x605, &[0x2B, 0x14, 0x63, 1, 0x10, 0, 0, 0]);
    let hb = f(0x77F, &[5]);
    let (_, n) = shaketable_testkit::count_allocations(|| {
        let mut sent = 0;
        s.handle(0, &start, &mut NoApp);
        for k in 0..200u64 {
            let t = k * 1_000_000;
            for fr in [&rpdo, &sync, &up, &seg, &write, &hb] {
                sent += s.handle(t, fr, &mut NoApp).as_slice().len();
            }
            s.od_mut().raise_emcy(0x5000, [0; 5]);
            sent += s.tick(t, &mut NoApp).as_slice().len();
        }
        assert!(sent > 1000, "{sent}");
    });
    assert_eq!(n, 0);
}
