//! Points along a planned path, shared by the planner tests and the planner
//! bench: where to drop an obstacle on or beside it.

use rrtqx_common::geometry::Vec3;

/// The point at arc length `s_m` along a polyline, and the direction of
/// the segment it lies on.
pub fn along(w: &[Vec3], s_m: f64) -> (Vec3, Vec3) {
    let mut left = s_m;
    for seg in w.windows(2) {
        let l = (seg[1] - seg[0]).norm();
        if l > 0.0 && left <= l {
            return (seg[0] + (seg[1] - seg[0]) * (left / l), (seg[1] - seg[0]) / l);
        }
        left -= l;
    }
    let n = w.len();
    (w[n - 1], (w[n - 1] - w[n - 2]).normalize())
}

/// A horizontal unit vector across `dir` (the x axis for a vertical one).
pub fn across(dir: &Vec3) -> Vec3 {
    let h = Vec3::new(-dir.y, dir.x, 0.0);
    if h.norm() < 1e-6 {
        Vec3::x()
    } else {
        h.normalize()
    }
}

/// Drop number `i` of `n` for a sphere of `radius` on the path
/// `waypoints` of length `cost`: spread along it, kept `radius + 0.3 m`
/// from both ends, every third on the path and the others beside it (0.7
/// radii to either side), so no two land on the same spot.
pub fn drop_spot(waypoints: &[Vec3], cost: f64, radius: f64, i: usize, n: usize) -> Vec3 {
    let end = radius + 0.3;
    let span = (cost - 2.0 * end).max(0.0);
    let (c, dir) = along(waypoints, end + span * (i as f64 + 0.5) / n as f64);
    let side = [0.0, 0.7, -0.7][i % 3] * radius;
    c + across(&dir) * side
}
