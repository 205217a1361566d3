//! Per-thread heap-allocation counts, so a run can show that its loop path allocates nothing.
//! The `pendubot` binary's global allocator calls [`record`] (and [`set_installed`] at start);
//! elsewhere the counts stay 0 and [`installed`] says they mean nothing.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

thread_local! {
    // Const-initialized, no destructor: safe to touch from inside the allocator.
    static COUNT: Cell<u64> = const { Cell::new(0) };
}
static INSTALLED: AtomicBool = AtomicBool::new(false);

/// One allocation on the calling thread (called by the global allocator).
#[inline]
pub fn record() {
    let _ = COUNT.try_with(|c| c.set(c.get() + 1));
}

/// Allocations made by the calling thread so far.
pub fn this_thread() -> u64 {
    COUNT.try_with(|c| c.get()).unwrap_or(0)
}

/// The process's allocator counts (see the module docs).
pub fn set_installed() {
    INSTALLED.store(true, Ordering::Relaxed);
}

pub fn installed() -> bool {
    INSTALLED.load(Ordering::Relaxed)
}
