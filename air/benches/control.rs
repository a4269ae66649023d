//! One full tracker update (disturbance observer + critic + excitation
//! monitor + actor + projection + supervisor + limits + Mellinger + thrust
//! map) on a moving state, learning and probing active (the flight
//! defaults: the least-squares critic), and the same with the seed's
//! gradient critic (20) on every sample; and one in hold (the
//! receding-horizon law, learning paused).

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};
use rrtqx_air::control::params::CriticUpdate;
use rrtqx_air::control::{StateEstimate, Tracker, TrackerParams};
use std::hint::black_box;

fn bench_update(c: &mut Criterion) {
    bench_segment(c, "tracker_update", TrackerParams::default());
    let mut gradient = TrackerParams::default();
    gradient.learning.critic_update = CriticUpdate::Gradient;
    gradient.learning.irl_interval_s = 0.0;
    bench_segment(c, "tracker_update_gradient", gradient);
}

fn bench_segment(c: &mut Criterion, name: &str, params: TrackerParams) {
    let mut tr = Tracker::new(params).unwrap();
    tr.set_reference(Vector3::new(1.0, 2.0, 1.5), 0.0);
    let mut i: u64 = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            i += 1;
            let t = i as f64 * 0.008;
            let s = (t * 0.7).sin();
            let state = StateEstimate {
                p_world: Vector3::new(0.3 * s, 1.0, 1.2 + 0.1 * s),
                v_world: Vector3::new(0.2, -0.1 * s, 0.05),
                q_world_from_body: UnitQuaternion::from_euler_angles(0.05 * s, -0.02, 0.1),
            };
            black_box(tr.update(black_box(t), black_box(&state)))
        })
    });
}

fn bench_hold(c: &mut Criterion) {
    let mut tr = Tracker::new(TrackerParams::default()).unwrap();
    tr.hold(Vector3::new(1.0, 2.0, 1.5), 0.0);
    let mut i: u64 = 0;
    c.bench_function("tracker_update_hold", |b| {
        b.iter(|| {
            i += 1;
            let t = i as f64 * 0.008;
            let s = (t * 0.7).sin();
            let state = StateEstimate {
                p_world: Vector3::new(1.0 + 0.02 * s, 2.0, 1.5),
                v_world: Vector3::new(0.02, -0.01 * s, 0.0),
                q_world_from_body: UnitQuaternion::from_euler_angles(0.01 * s, -0.02, 0.0),
            };
            black_box(tr.update(black_box(t), black_box(&state)))
        })
    });
}

criterion_group! {
    name = benches;
    // No plots: criterion's plotters backend needs system fonts, and
    // panicked without them on this VM (FontUnavailable).
    config = Criterion::default().without_plots();
    targets = bench_update, bench_hold
}
criterion_main!(benches);
