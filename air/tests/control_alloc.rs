//! No heap allocation per tracker update: a counting global allocator in a
//! test binary of its own.

use nalgebra::{UnitQuaternion, Vector3};
use rrtqx_air::control::{StateEstimate, Tracker, TrackerParams};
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
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn update_does_not_allocate() {
    let mut params = TrackerParams::default();
    params.learning.probing_amplitude = 0.3; // exercise every branch
    let mut tr = Tracker::new(params).unwrap();
    tr.set_reference(Vector3::new(1.0, 2.0, 1.5), 0.0);
    let mut state = StateEstimate {
        p_world: Vector3::new(0.0, 0.0, 1.0),
        v_world: Vector3::new(0.1, 0.0, 0.0),
        q_world_from_body: UnitQuaternion::from_euler_angles(0.05, -0.02, 0.1),
    };
    // warm-up (first update, lazy statics)
    let _ = tr.update(0.0, &state);
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut acc = 0.0;
    for i in 1..5000 {
        let t = i as f64 * 0.008;
        state.p_world.x = (t * 0.7).sin();
        state.v_world.y = (t * 0.3).cos();
        let (cmd, st) = tr.update(t, &state);
        acc += cmd.thrust_normalised + st.q_hat;
        if i == 2500 {
            tr.set_reference(Vector3::new(-1.0, 0.0, 2.0), t);
        }
    }
    // an invalid input path too
    let bad = StateEstimate { p_world: Vector3::new(f64::NAN, 0.0, 0.0), ..state };
    let _ = tr.update(41.0, &bad);
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(acc.is_finite());
    assert_eq!(after - before, 0, "tracker updates allocated {} times", after - before);
}
