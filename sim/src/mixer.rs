//! The X-quadrotor mixer: collective thrust and body torques ↔ the four
//! rotor forces, with PX4-like desaturation (airmode off): rotors can neither
//! push below zero nor above their (battery-limited) maximum; roll and pitch
//! are scaled down at the bottom of the throttle range, collective is given
//! up at the top to keep roll/pitch authority, and yaw gets what is left.
//! So at zero throttle there is no torque either — like a real quadrotor.
//!
//! Layout (body FLU): rotor i at (x_i, y_i) = (±l, ±l), spinning so that its
//! reaction torque about body z is s_i·κ·f_i:
//! 0 front-right (+l, −l, s = +1), 1 back-left (−l, +l, s = +1),
//! 2 front-left (+l, +l, s = −1), 3 back-right (−l, −l, s = −1).

use crate::rigid_body::BodyWrench;
use rrtqx_common::geometry::Vec3;

const X: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
const Y: [f64; 4] = [-1.0, 1.0, 1.0, -1.0];
const S: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// Rotor geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mixer {
    /// Rotor offset from the roll and pitch axes (m): arm length / √2.
    pub lever_m: f64,
    /// Reaction (drag) torque about body z per newton of rotor thrust (m).
    pub yaw_moment_m: f64,
}

impl Mixer {
    /// The wrench four rotor forces produce.
    pub fn wrench(&self, f: &[f64; 4]) -> BodyWrench {
        let (l, k) = (self.lever_m, self.yaw_moment_m);
        BodyWrench {
            // Pairwise, so four equal forces sum exactly.
            thrust_n: (f[0] + f[1]) + (f[2] + f[3]),
            torque_body: Vec3::new(
                l * ((f[1] + f[2]) - (f[0] + f[3])),
                l * ((f[1] + f[3]) - (f[0] + f[2])),
                k * ((f[0] + f[1]) - (f[2] + f[3])),
            ),
        }
    }

    /// Largest torque about each body axis with rotors in [0, rotor_max_n].
    pub fn torque_max_nm(&self, rotor_max_n: f64) -> Vec3 {
        Vec3::new(2.0 * self.lever_m, 2.0 * self.lever_m, 2.0 * self.yaw_moment_m) * rotor_max_n
    }

    /// Rotor forces in [0, rotor_max_n] realising `cmd` as well as they can
    /// (exactly when nothing saturates).
    pub fn mix(&self, cmd: &BodyWrench, rotor_max_n: f64) -> [f64; 4] {
        let fmax = rotor_max_n.max(0.0);
        let (l, k) = (self.lever_m, self.yaw_moment_m);
        let tau = &cmd.torque_body;
        // Roll/pitch share of each rotor (τ = r × f·z: τx = Σ y·f, τy = −Σ x·f).
        let rp: [f64; 4] = std::array::from_fn(|i| (tau.x * Y[i] - tau.y * X[i]) / (4.0 * l));
        let yaw: [f64; 4] = std::array::from_fn(|i| tau.z * S[i] / (4.0 * k));
        // The whole command fits: realise it exactly (yaw may be what keeps
        // a rotor that roll/pitch alone would push below zero in range).
        let exact: [f64; 4] = std::array::from_fn(|i| cmd.thrust_n / 4.0 + rp[i] + yaw[i]);
        if exact.iter().all(|&f| (0.0..=fmax).contains(&f)) {
            return exact;
        }
        let t = (cmd.thrust_n / 4.0).clamp(0.0, fmax);
        let (rp_min, rp_max) = rp.iter().fold((0.0f64, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
        // Bottom: no rotor below zero — scale roll/pitch (airmode off).
        let mut g = 1.0f64;
        if rp_min < 0.0 && t + rp_min < 0.0 {
            g = t / -rp_min;
        }
        // Span: roll/pitch alone must fit in [0, fmax].
        let span = g * (rp_max - rp_min);
        if span > fmax && span > 0.0 {
            g *= fmax / span;
        }
        // Top: give up collective to keep roll/pitch.
        let t = t.min(fmax - g * rp_max).max(-g * rp_min);
        // Yaw: as much as fits.
        let mut h = 1.0f64;
        for i in 0..4 {
            let base = t + g * rp[i];
            if yaw[i] > 0.0 && base + yaw[i] > fmax {
                h = h.min((fmax - base).max(0.0) / yaw[i]);
            } else if yaw[i] < 0.0 && base + yaw[i] < 0.0 {
                h = h.min(base.max(0.0) / -yaw[i]);
            }
        }
        std::array::from_fn(|i| (t + g * rp[i] + h * yaw[i]).clamp(0.0, fmax))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mixer() -> Mixer {
        Mixer { lever_m: 0.085, yaw_moment_m: 0.016 }
    }

    /// Roll/pitch alone would push rotor 0 below zero, yaw brings it back
    /// in range: the whole command fits, so it is realised exactly (the
    /// property test's shrunk case; desaturating roll/pitch first lost it).
    #[test]
    fn a_command_that_fits_only_with_its_yaw_is_exact() {
        let m = mixer();
        let cmd = BodyWrench {
            thrust_n: 4.708318556266964,
            torque_body: Vec3::new(0.24977271426245104, 0.22640469854684397, 0.06965601256556041),
        };
        let w = m.wrench(&m.mix(&cmd, 4.4750135406437295));
        assert!((w.thrust_n - cmd.thrust_n).abs() < 1e-9);
        assert!((w.torque_body - cmd.torque_body).norm() < 1e-9, "{w:?}");
    }

    #[test]
    fn unsaturated_mix_is_exact() {
        let m = mixer();
        let cmd = BodyWrench { thrust_n: 7.0, torque_body: Vec3::new(0.05, -0.03, 0.01) };
        let f = m.mix(&cmd, 4.0);
        let w = m.wrench(&f);
        assert!((w.thrust_n - 7.0).abs() < 1e-12);
        assert!((w.torque_body - cmd.torque_body).norm() < 1e-12, "{:?}", w);
    }

    #[test]
    fn equal_rotors_sum_exactly() {
        let m = mixer();
        let cmd = BodyWrench { thrust_n: 7.159_111_3, torque_body: Vec3::zeros() };
        let w = m.wrench(&m.mix(&cmd, 4.0));
        assert_eq!(w.thrust_n, cmd.thrust_n);
        assert_eq!(w.torque_body, Vec3::zeros());
    }

    #[test]
    fn no_torque_at_zero_throttle_and_limits_hold() {
        let m = mixer();
        let cmd = BodyWrench { thrust_n: 0.0, torque_body: Vec3::new(0.3, 0.3, 0.1) };
        let f = m.mix(&cmd, 4.0);
        assert_eq!(f, [0.0; 4]);
        // Huge roll at mid throttle: forces stay in range, the roll sign is kept.
        let cmd = BodyWrench { thrust_n: 8.0, torque_body: Vec3::new(5.0, 0.0, 0.0) };
        let f = m.mix(&cmd, 4.0);
        assert!(f.iter().all(|&x| (0.0..=4.0).contains(&x)));
        let w = m.wrench(&f);
        assert!((w.torque_body.x - m.torque_max_nm(4.0).x).abs() < 1e-12, "{w:?}");
        // Full throttle with a roll demand gives up collective, keeps roll.
        let cmd = BodyWrench { thrust_n: 16.0, torque_body: Vec3::new(0.1, 0.0, 0.0) };
        let w = m.wrench(&m.mix(&cmd, 4.0));
        assert!((w.torque_body.x - 0.1).abs() < 1e-12 && w.thrust_n < 16.0);
    }

    #[test]
    fn torque_signs_follow_the_body_axes() {
        let m = mixer();
        let w = m.wrench(&[0.0, 1.0, 1.0, 0.0]); // left rotors push: right side down = +x
        assert!(w.torque_body.x > 0.0);
        let w = m.wrench(&[0.0, 1.0, 0.0, 1.0]); // back rotors up → nose down = +y (FLU)
        assert!(w.torque_body.y > 0.0);
    }
}
