//! A counting global allocator, so a test can prove a hot loop allocates nothing.
//!
//! Install it in a test binary and measure a closure on the current thread:
//!
//! ```
//! use flowrt_runtime::alloc::{CountingAllocator, count_allocations};
//!
//! #[global_allocator]
//! static ALLOC: CountingAllocator = CountingAllocator;
//!
//! let (n, _) = count_allocations(|| vec![1u8; 64]);
//! assert_eq!(n, 1);
//! let (n, sum) = count_allocations(|| (0..1000u64).sum::<u64>());
//! assert_eq!((n, sum), (0, 499_500));
//! ```
//!
//! Counts are kept per thread, so the test harness's own threads do not disturb a measurement.
//! Reallocations count as allocations; frees are counted apart.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // `const` initialisers: reading them never allocates, so the allocator cannot recurse.
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static FREES: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator with per-thread allocation and free counters.
pub struct CountingAllocator;

fn bump(counter: &'static std::thread::LocalKey<Cell<u64>>) {
    // try_with: the counters may already be gone while a thread is being torn down.
    let _ = counter.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards to `System` unchanged; the counters touch no heap memory.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump(&ALLOCS);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump(&ALLOCS);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump(&ALLOCS);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        bump(&FREES);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations (including reallocations) made by the current thread so far.
pub fn thread_allocations() -> u64 {
    ALLOCS.with(Cell::get)
}

/// Frees made by the current thread so far.
pub fn thread_frees() -> u64 {
    FREES.with(Cell::get)
}

/// Runs `f` and returns how many allocations the current thread made during it.
///
/// Only meaningful when [`CountingAllocator`] is the global allocator; otherwise it returns 0.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (u64, R) {
    let before = thread_allocations();
    let out = f();
    (thread_allocations() - before, out)
}
