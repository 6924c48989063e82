//! Test support: the counting global allocator behind every allocation-free proof, and the
//! proptest strategies the crates' property tests share ([`strategies`]).
#![doc = include_str!("../README.md")]
// A global allocator is an unsafe trait by definition; this one only forwards to `System`.
#![allow(unsafe_code)]

pub mod strategies;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

/// A global allocator that forwards to [`System`] and counts the allocations (including
/// reallocations) of the thread running [`count_allocations`].
pub struct CountingAllocator;

fn note() {
    // `try_with`: the thread-locals may already be gone while a thread shuts down.
    let on = COUNTING.try_with(Cell::get).unwrap_or(false);
    if on {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
    }
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` and returns its value with the number of allocations this thread made meanwhile.
/// Meaningful only in a binary whose `#[global_allocator]` is a [`CountingAllocator`].
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    COUNT.with(|c| c.set(0));
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, COUNT.with(Cell::get))
}

/// Runs `f` with counting suspended on this thread (inside [`count_allocations`]: work that is
/// not under test, e.g. a simulated peer called back from the code under test).
pub fn paused<R>(f: impl FnOnce() -> R) -> R {
    let was = COUNTING.with(|c| c.replace(false));
    let r = f();
    COUNTING.with(|c| c.set(was));
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[global_allocator]
    static ALLOC: CountingAllocator = CountingAllocator;

    #[test]
    fn counts_this_threads_allocations_only() {
        let (v, n) = count_allocations(|| {
            let v: Vec<u64> = (0..100).collect();
            v.len()
        });
        assert_eq!(v, 100);
        assert!(n >= 1, "a Vec allocates");
        let (_, n) = count_allocations(|| 2 + 2);
        assert_eq!(n, 0);
        let (_, n) = count_allocations(|| paused(|| vec![1u8; 64].len()));
        assert_eq!(n, 0, "paused work is not counted");
        let (_, n) = count_allocations(|| {
            std::thread::spawn(|| vec![0u8; 1024].len())
                .join()
                .map(|_| ())
                .ok()
        });
        // Spawning allocates on this thread; the child's vec is not counted, the spawn is.
        assert!(n >= 1);
    }
}
