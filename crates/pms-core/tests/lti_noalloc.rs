//! The LTI step functions never allocate (a global allocator that counts the allocations of the
//! test thread only).
use pms_core::lti::{Lookahead, Lti, Sos, StateSpace};
use pms_core::Process;
mod alloc_counter;

#[global_allocator]
static GLOBAL: alloc_counter::Counting = alloc_counter::Counting;

#[test]
fn steps_do_not_allocate() {
    let mut sos = Sos::new(&[[1.0, 0.5, 0.1, 1.0, -0.9, 0.2]; 4]).unwrap();
    let mut ss = StateSpace::new(&[0.9, 0.1, 0.0, 0.5], &[1.0, 0.0], &[1.0, 1.0], 0.0).unwrap();
    let mut any = Lti::StateSpace(ss);
    let x = [0.5; 256];
    let mut y = [0.0; 256];
    alloc_counter::start();
    let before = alloc_counter::allocations();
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
    assert_eq!(alloc_counter::allocations(), before);
}
