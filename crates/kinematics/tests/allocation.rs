//! A counting global allocator proves IK, J, J̇·ẋ, FK and the pose check allocate nothing.
// A global allocator is an unsafe trait by definition; this one only forwards to System.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

use shaketable_kinematics::{FkOptions, Table, Vector6};

#[test]
fn kinematic_kernels_do_not_allocate() {
    let t = Table::reference(); // allocates (TOML parse): before the count starts
    let poses: Vec<_> = (0..50)
        .map(|k| {
            let s = k as f64 / 50.0;
            t.home().offset(&Vector6::new(
                0.1 * s,
                -0.08 * s,
                0.2 * s,
                0.02 * s,
                -0.03 * s,
                0.05 * s,
            ))
        })
        .collect();
    let xd = Vector6::new(0.3, -0.2, 0.5, 0.1, 0.2, -0.3);
    let xdd = Vector6::new(3.0, 2.0, -5.0, 1.0, 2.0, 3.0);
    let opts = FkOptions::default();
    let mut sink = 0.0;
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut prev = t.home();
    for p in &poses {
        let ik = t.ik(p).unwrap();
        let j = t.jacobian(&ik.legs);
        let acc = t.leg_accelerations(&ik.legs, &xd, &xdd);
        let jd = t.jacobian_dot_times_rates(&ik.legs, &xd);
        let fk = t.fk(&ik.lengths, &prev, &opts).unwrap();
        let lam = t.condition_number(&ik.legs);
        let legs = t.check_pose(p).unwrap();
        let s = t.singularities(&legs);
        prev = fk.pose;
        sink += j[(0, 0)] + acc.lengths[3] + jd[1] + lam + s.condition;
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(sink.is_finite());
    assert_eq!(
        after - before,
        0,
        "kinematic kernels allocated {} times",
        after - before
    );
}
