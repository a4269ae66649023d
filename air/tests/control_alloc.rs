//! No heap allocation per tracker update: a counting global allocator in a
//! test binary of its own. It counts the allocations of the calling thread
//! only (a thread-local counter), so the test harness's other threads —
//! other tests, output capture — never make it fail.

use nalgebra::{UnitQuaternion, Vector3};
use rrtqx_air::control::params::CriticUpdate;
use rrtqx_air::control::{StateEstimate, Tracker, TrackerParams, TrackingMode};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // try_with: the allocator also runs while a thread's locals are torn down
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_counter_sees_this_threads_allocations_only() {
    let before = allocations();
    let v: Vec<u64> = (0..100).collect();
    assert!(allocations() > before, "an allocation here is counted");
    let before = allocations();
    let total =
        std::thread::spawn(|| (0..1000).map(|i| vec![i; 10]).map(|v| v.len()).sum::<usize>())
            .join()
            .unwrap();
    assert_eq!(total, 10_000);
    // spawning and joining allocate on this thread too; the 1000 vectors of
    // the other thread are not counted
    assert!(allocations() - before < 100, "{}", allocations() - before);
    assert_eq!(v.len(), 100);
}

#[test]
fn update_does_not_allocate() {
    let params = TrackerParams::default();
    assert_eq!(params.learning.critic_update, CriticUpdate::LeastSquares, "the default");
    updates_do_not_allocate(params);
}

#[test]
fn update_with_the_gradient_critic_does_not_allocate() {
    let mut params = TrackerParams::default();
    params.learning.critic_update = CriticUpdate::Gradient;
    params.learning.irl_interval_s = 0.0;
    updates_do_not_allocate(params);
}

fn updates_do_not_allocate(mut params: TrackerParams) {
    params.learning.probing_amplitude = 0.5; // exercise every branch
    params.learning.learned_file = "a/path/that/is/never/read.json".into();
    let mut tr = Tracker::new(params).unwrap();
    tr.set_reference(Vector3::new(1.0, 2.0, 1.5), 0.0);
    let mut state = StateEstimate {
        p_world: Vector3::new(0.0, 0.0, 1.0),
        v_world: Vector3::new(0.1, 0.0, 0.0),
        q_world_from_body: UnitQuaternion::from_euler_angles(0.05, -0.02, 0.1),
    };
    // warm-up (first update, lazy statics)
    let _ = tr.update(0.0, &state);
    let before = allocations();
    let mut acc = 0.0;
    let mut learned = 0;
    let mut fallback = false;
    for i in 1..8000 {
        let t = i as f64 * 0.008;
        state.p_world.x = (t * 0.7).sin();
        state.v_world.y = (t * 0.3).cos();
        let (cmd, st) = tr.update(t, &state);
        acc += cmd.thrust_normalised + st.q_hat;
        learned += st.learned as usize;
        fallback |= st.fallback;
        match i {
            // a new segment (checkpoint), hold (receding law), land
            2500 => tr.set_reference(Vector3::new(-1.0, 0.0, 2.0), t),
            4000 => tr.set_mode(TrackingMode::Hold),
            4500 => tr.set_mode(TrackingMode::Land),
            // a large jump of the reference: the supervisor trips
            5000 => {
                tr.set_mode(TrackingMode::Segment);
                tr.set_reference(Vector3::new(-1.0, 0.0, 2.2), t);
            }
            // (the position error the law sees is capped, so a vehicle
            // running away shows in its velocity)
            5001 => state.v_world.z = 30.0,
            _ => {}
        }
    }
    // an invalid input path too
    let bad = StateEstimate { p_world: Vector3::new(f64::NAN, 0.0, 0.0), ..state };
    let _ = tr.update(70.0, &bad);
    let after = allocations();
    assert!(acc.is_finite());
    assert!(learned > 100, "the learning path ran ({learned} intervals)");
    assert!(fallback, "the fallback path ran");
    assert_eq!(after - before, 0, "tracker updates allocated {} times", after - before);
}
