//! When the flight stack switches to the planner's latest path.
//!
//! RRTˣ keeps repairing and rewiring its tree, so the best path changes a
//! little after almost every event (a tracked obstacle moving 5 cm is one).
//! Handing every such variant to the navigator would make the vehicle dither
//! between near-equal routes. The path being flown is kept while it stays
//! free; it is replaced when it is blocked, when there was none, or when the
//! new one is shorter by a clear margin. Pure: the collision check comes in
//! as a closure.

use crate::mapping::point_segment_distance;
use rrtqx_common::geometry::Vec3;

/// What to tell the navigator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Switch {
    /// Keep flying the current path.
    Keep,
    /// Fly the new path.
    Take,
    /// The planner has no path (and the vehicle had one): hold.
    Lost,
}

/// Index of the segment of `path` (≥ 2 waypoints) nearest to `p_world`.
fn nearest_segment(path: &[Vec3], p_world: &Vec3) -> usize {
    (0..path.len() - 1)
        .min_by(|&i, &j| {
            let di = point_segment_distance(p_world, &path[i], &path[i + 1]);
            let dj = point_segment_distance(p_world, &path[j], &path[j + 1]);
            di.total_cmp(&dj)
        })
        .unwrap_or(0)
}

/// What is still to fly of `path` from `p_world`: the vehicle, then the
/// waypoints after its nearest segment.
fn remaining(path: &[Vec3], p_world: &Vec3) -> Vec<Vec3> {
    let mut rest = vec![*p_world];
    if path.len() >= 2 {
        rest.extend_from_slice(&path[nearest_segment(path, p_world) + 1..]);
    } else {
        rest.extend_from_slice(path);
    }
    rest
}

/// Length still to fly along `path` from `p_world`.
pub fn remaining_length(path: &[Vec3], p_world: &Vec3) -> f64 {
    remaining(path, p_world).windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Decide between the path being flown (`current`) and the planner's
/// `candidate` (its waypoints, robot first). `improvement` is the fraction
/// by which the candidate must be shorter than what remains of the current
/// path to replace a still-free one.
pub fn decide(
    current: Option<&[Vec3]>,
    p_world: &Vec3,
    candidate: Option<(&[Vec3], f64)>,
    improvement: f64,
    segment_free: impl Fn(&Vec3, &Vec3) -> bool,
) -> Switch {
    match (current, candidate) {
        (None, None) => Switch::Keep,
        (Some(_), None) => Switch::Lost,
        (None, Some(_)) => Switch::Take,
        (Some(cur), Some((_, cost))) => {
            let rest = remaining(cur, p_world);
            let free = rest.windows(2).all(|w| segment_free(&w[0], &w[1]));
            let left: f64 = rest.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            if !free || cost < (1.0 - improvement) * left {
                Switch::Take
            } else {
                Switch::Keep
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec3 {
        Vec3::new(x, y, 1.0)
    }

    #[test]
    fn remaining_length_follows_the_projection() {
        let path = [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0)];
        assert!((remaining_length(&path, &v(1.0, 0.0)) - 3.0).abs() < 1e-12);
        assert!((remaining_length(&path, &v(2.0, 1.0)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_free_path_is_kept_unless_clearly_beaten() {
        let cur = [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0)];
        let p = v(0.0, 0.0);
        let near_equal = [v(0.0, 0.0), v(2.0, 2.0)];
        let free = |_: &Vec3, _: &Vec3| true;
        assert_eq!(decide(Some(&cur), &p, Some((&near_equal, 3.9)), 0.1, free), Switch::Keep);
        assert_eq!(decide(Some(&cur), &p, Some((&near_equal, 2.83)), 0.1, free), Switch::Take);
    }

    #[test]
    fn a_blocked_path_is_replaced_and_no_path_is_lost() {
        let cur = [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0)];
        let p = v(0.0, 0.0);
        let other = [v(0.0, 0.0), v(0.0, 2.0), v(2.0, 2.0)];
        let blocked = |a: &Vec3, b: &Vec3| !(a.x < 1.5 && b.x > 1.5);
        assert_eq!(decide(Some(&cur), &p, Some((&other, 4.5)), 0.1, blocked), Switch::Take);
        assert_eq!(decide(Some(&cur), &p, None, 0.1, blocked), Switch::Lost);
        assert_eq!(decide(None, &p, Some((&other, 4.0)), 0.1, blocked), Switch::Take);
        assert_eq!(decide(None, &p, None, 0.1, blocked), Switch::Keep);
    }
}
