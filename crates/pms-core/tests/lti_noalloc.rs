//! The LTI step functions never allocate (a global allocator that counts the allocations of the
//! test thread only).
use pms_core::lti::{Lookahead, Lti, Sos, StateSpace};
use pms_core::Process;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only the test's own thread is counted (the harness may allocate on its threads).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTED.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steps_do_not_allocate() {
    let mut sos = Sos::new(&[[1.0, 0.5, 0.1, 1.0, -0.9, 0.2]; 4]).unwrap();
    let mut ss = StateSpace::new(&[0.9, 0.1, 0.0, 0.5], &[1.0, 0.0], &[1.0, 1.0], 0.0).unwrap();
    let mut any = Lti::StateSpace(ss);
    let x = [0.5; 256];
    let mut y = [0.0; 256];
    COUNTED.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    for k in 0..1000 {
        let v = k as f64;
        let _ = sos.process(v);
        let _ = ss.process(v);
        let _ = any.process(v);
        let s = any.save();
        any.advance(v);
        any.restore(&s);
        let _ = ss.output_peek();
        ss.advance(v);
        let _ = sos.peek(v);
    }
    sos.block(&x, &mut y);
    ss.block(&x, &mut y);
    assert_eq!(ALLOCS.load(Ordering::SeqCst), before);
}
