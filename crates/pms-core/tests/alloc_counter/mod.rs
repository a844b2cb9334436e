//! A global allocator that counts the allocations (and reallocations) of threads that opted in,
//! shared by the no-allocation tests. Only the test's own thread is counted: the harness may
//! allocate on its threads meanwhile. Each test file installs it with
//! `#[global_allocator] static GLOBAL: alloc_counter::Counting = alloc_counter::Counting;`.
#![allow(dead_code)]
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

pub struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTED.try_with(|c| c.get()).unwrap_or(false) {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, s: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, s) }
    }
}

/// Start counting on this thread.
pub fn start() {
    COUNTED.with(|c| c.set(true));
}

/// Stop counting on this thread.
pub fn stop() {
    COUNTED.with(|c| c.set(false));
}

/// Allocations counted so far (all opted-in threads).
pub fn allocations() -> usize {
    ALLOCS.load(Ordering::SeqCst)
}
