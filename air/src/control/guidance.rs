//! The position error the law flies on: a waypoint farther than
//! `max_position_error_m` is approached through a point on the line to it.
//!
//! The law of (14) is a point-to-point law: from wherever the vehicle is, it
//! heads straight for the waypoint, so a deviation from the planned edge
//! (the inner loop's lag bends the first metres of a long step towards the
//! vertical, which needs no tilt) is never taken back, and a long step is
//! flown fast. Here the reference the law sees is the point on the edge
//! `from → waypoint` a look-ahead L = `max_position_error_m` beyond the
//! vehicle's projection on it (the waypoint itself within L of it), and the
//! error is capped at L: the cross-track error is corrected, the speed stays
//! near k_p L / k_d, and the last L is flown on the error to the waypoint
//! itself, as before. Without an edge (takeoff, hold) only the cap applies.

use rrtqx_common::geometry::Vec3;

/// `p − p_ref` as the law should see it (see the module doc).
pub fn guided_error(p: &Vec3, from: Option<&Vec3>, p_ref: &Vec3, look_ahead: f64) -> Vec3 {
    let aim = match from {
        Some(a) => {
            let edge = p_ref - a;
            let length = edge.norm();
            if length > 1e-9 {
                let along = (p - a).dot(&edge) / length;
                a + edge * ((along + look_ahead).clamp(0.0, length) / length)
            } else {
                *p_ref
            }
        }
        None => *p_ref,
    };
    (p - aim).cap_magnitude(look_ahead)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_the_waypoint_the_error_is_the_waypoints() {
        let (a, b) = (Vec3::new(0.0, 0.0, 1.0), Vec3::new(5.0, 0.0, 1.0));
        let p = Vec3::new(4.2, 0.3, 1.1);
        assert_eq!(guided_error(&p, Some(&a), &b, 1.5), p - b);
        assert_eq!(guided_error(&p, None, &b, 1.5), p - b);
    }

    #[test]
    fn far_from_it_the_error_pulls_back_to_the_edge_and_is_capped() {
        let (a, b) = (Vec3::new(0.0, 0.0, 1.0), Vec3::new(10.0, 0.0, 1.0));
        // 0.4 m above the edge, 2 m along it
        let e = guided_error(&Vec3::new(2.0, 0.0, 1.4), Some(&a), &b, 1.5);
        assert!((e.norm() - 1.5).abs() < 1e-12, "{e}");
        assert!(e.z > 0.0 && e.x < 0.0, "{e}: towards the edge and ahead");
        // on the edge: straight along it, capped
        let e = guided_error(&Vec3::new(2.0, 0.0, 1.0), Some(&a), &b, 1.5);
        assert!((e - Vec3::new(-1.5, 0.0, 0.0)).norm() < 1e-12, "{e}");
        // a point-to-point law would leave the 0.4 m alone: its error is
        // almost parallel to the edge
        let direct = guided_error(&Vec3::new(2.0, 0.0, 1.4), None, &b, 1.5);
        assert!(direct.z / direct.norm() < 0.06, "{direct}");
        assert!((direct.norm() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn a_point_edge_and_a_vehicle_behind_the_start_are_handled() {
        let b = Vec3::new(1.0, 1.0, 1.0);
        let p = Vec3::new(0.0, 0.0, 1.0);
        assert_eq!(guided_error(&p, Some(&b), &b, 1.5), p - b);
        let a = Vec3::new(2.0, 1.0, 1.0);
        let b = Vec3::new(6.0, 1.0, 1.0);
        let e = guided_error(&p, Some(&a), &b, 1.5);
        assert!(e.norm() <= 1.5 + 1e-12 && e.x < 0.0 && e.y < 0.0, "{e}");
    }
}
