//! The per-step loop allocates nothing: a counting allocator (per thread)
//! around 10 s of a gusty, noisy, delayed flight through the 21-box lab.

use nalgebra::UnitQuaternion;
use rrtqx_common::scenario::Scenario;
use rrtqx_sim::{SimParams, Simulator, VehicleCommand};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

#[test]
fn stepping_allocates_nothing() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let s = Scenario::load(&path).expect("lab scenario");
    let mut params = SimParams::from_scenario(&s);
    params.wind.gust_std_mps = 0.3;
    params.sensing.position_noise_m = 0.01;
    params.sensing.latency_s = 0.02;
    let mut sim = Simulator::with_params(&s, params, 5);
    sim.command(VehicleCommand::Arm).unwrap();
    let (mass, thrust) = (sim.params().vehicle.mass_kg, sim.params().vehicle.thrust);
    let hold = nalgebra::Vector3::new(0.0, 0.0, 1.0);
    let before = allocs();
    for _ in 0..1250 {
        let m = sim.measured_state();
        // Position hold on the measured state (PD → tilt + thrust).
        let a = (hold - m.p_world) * 2.0 - m.v_world * 2.5 + nalgebra::Vector3::new(0.0, 0.0, 9.81);
        let q = UnitQuaternion::rotation_between(&nalgebra::Vector3::z(), &a.normalize())
            .unwrap_or_else(UnitQuaternion::identity);
        let u = thrust.throttle_for_force(mass * a.norm(), m.battery_fraction);
        sim.apply_setpoint(*q.quaternion(), u).unwrap();
        sim.advance(0.008);
    }
    let n = allocs() - before;
    let summary = sim.summary();
    assert_eq!(summary.collisions, 0);
    assert!(!sim.is_landed(), "it flew");
    assert_eq!(summary.boundary_violations, 0, "{:?}", sim.contacts());
    assert_eq!(n, 0, "allocations in 10 s of stepping");
}
