//! The firmware example (examples/firmware_loop.rs) as a test: its loop must not allocate, must
//! keep u within the amplifier range and must reproduce the Python closed loop bit for bit from
//! the exported coefficients. The example's counting allocator becomes this binary's allocator.
#[path = "../examples/firmware_loop.rs"]
mod firmware_loop;

#[test]
fn firmware_loop_is_allocation_free_and_matches_python() {
    let s = firmware_loop::run();
    assert_eq!(s.allocations, 0, "allocations inside the loop");
    assert!(!s.fault);
    firmware_loop::check(&s).unwrap();
    assert!(s.rms_settled.is_finite() && s.rms_settled < 5.0);
}
