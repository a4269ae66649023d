//! The realised tracking figures of a flight, accumulated at every state:
//! the cost ∫(x̄ᵀMx̄ + uᵀRu) dt with the tracker's own M and R (the seed's
//! (7)), and ∫|p − p_r|² dt for an RMS of the position error to the current
//! waypoint. Pure: states come in with their stamps.

use nalgebra::{SVector, Vector3};

/// Sums over the tracked part of a flight.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackingFigures {
    /// ∫(x̄ᵀMx̄ + uᵀRu) dt.
    pub cost: f64,
    /// ∫|p − p_r|² dt (m²·s).
    pub position_err_sq_s: f64,
    /// Tracked time (s).
    pub tracked_s: f64,
    last_stamp_s: Option<f64>,
}

impl TrackingFigures {
    /// One tracker update at `stamp_s`; intervals longer than `max_dt_s`
    /// (a gap in the states) are not integrated.
    pub fn add(
        &mut self,
        stamp_s: f64,
        xbar: &SVector<f64, 6>,
        u: &Vector3<f64>,
        m_diag: &[f64; 6],
        r_diag: &[f64; 3],
        max_dt_s: f64,
    ) {
        if let Some(last) = self.last_stamp_s {
            let dt = stamp_s - last;
            if dt > 0.0 && dt <= max_dt_s {
                let x_cost: f64 = (0..6).map(|i| m_diag[i] * xbar[i] * xbar[i]).sum();
                let u_cost: f64 = (0..3).map(|i| r_diag[i] * u[i] * u[i]).sum();
                self.cost += (x_cost + u_cost) * dt;
                self.position_err_sq_s += xbar.fixed_rows::<3>(0).norm_squared() * dt;
                self.tracked_s += dt;
            }
        }
        self.last_stamp_s = Some(stamp_s);
    }

    /// Not tracking: the next update starts a new interval.
    pub fn pause(&mut self) {
        self.last_stamp_s = None;
    }

    /// RMS of |p − p_r| over the tracked time (m).
    pub fn position_rms_m(&self) -> f64 {
        if self.tracked_s > 0.0 {
            (self.position_err_sq_s / self.tracked_s).sqrt()
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_error_integrates_to_its_cost_and_rms() {
        let mut f = TrackingFigures::default();
        let xbar = SVector::<f64, 6>::from_column_slice(&[0.3, 0.0, 0.4, 0.0, 0.0, 0.0]);
        let u = Vector3::new(1.0, 0.0, 0.0);
        let (m, r) = ([10.0; 6], [20.0; 3]);
        for k in 0..=125 {
            f.add(k as f64 * 0.008, &xbar, &u, &m, &r, 0.1);
        }
        assert!((f.tracked_s - 1.0).abs() < 1e-9);
        assert!((f.position_rms_m() - 0.5).abs() < 1e-9);
        assert!((f.cost - (10.0 * 0.25 + 20.0)).abs() < 1e-9, "{}", f.cost);
        // A gap is not integrated.
        f.add(5.0, &xbar, &u, &m, &r, 0.1);
        assert!((f.tracked_s - 1.0).abs() < 1e-9);
    }
}
