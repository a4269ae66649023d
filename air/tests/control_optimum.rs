//! The learning tracker against the finite-horizon optimum.
//!
//! The TEST knows the model (the controller never does): per-axis
//! ṗ = v, v̇ = b u − d v (double integrator: b = 1, d = 0; "unknown drag and
//! 30 % mass error": b = 1/1.3, d = 0.3 1/s). It solves the Riccati ODE (5)
//! backwards from P(T) with RK4, takes the optimal cost ½x̄₀ᵀP(0)x̄₀, runs the
//! learner over repeated horizons from the same initial error and compares
//! the realised cost φ(T) + ½∫(x̄ᵀMx̄ + uᵀRu) and the learned gains.
//!
//! Run with `--nocapture` to see the figures.

use nalgebra::{Matrix2, Vector2, Vector3};
use rrtqx_air::control::params::{CriticForm, CriticUpdate};
use rrtqx_air::control::qlearning::{Gain, XBar};
use rrtqx_air::control::{LearningParams, QLearner, StepGate};

const DT: f64 = 0.008;
const SUB: usize = 8;

#[derive(Clone, Copy)]
struct Plant {
    b: f64,
    d: f64,
}

impl Plant {
    fn a(&self) -> Matrix2<f64> {
        Matrix2::new(0.0, 1.0, 0.0, -self.d)
    }
    fn bvec(&self) -> Vector2<f64> {
        Vector2::new(0.0, self.b)
    }
    fn f(&self, x: &XBar, u: &Vector3<f64>) -> XBar {
        let mut dx = XBar::zeros();
        for i in 0..3 {
            dx[i] = x[i + 3];
            dx[i + 3] = self.b * u[i] - self.d * x[i + 3];
        }
        dx
    }
}

struct Weights {
    m: [f64; 2],
    r: f64,
    pt: [f64; 2],
}

fn weights(p: &LearningParams) -> Weights {
    Weights {
        m: [p.m_diag[0], p.m_diag[3]],
        r: p.r_diag[0],
        pt: [p.p_terminal_diag[0], p.p_terminal_diag[3]],
    }
}

/// Integrate dP/ds = rhs(P), s = T − t, backwards from P(T) with RK4 (step
/// DT/SUB); P on the grid t_i = i·DT, i = 0..=n.
fn backwards_from_terminal(
    w: &Weights,
    n: usize,
    rhs: impl Fn(&Matrix2<f64>) -> Matrix2<f64>,
) -> Vec<Matrix2<f64>> {
    let mut p = Matrix2::new(w.pt[0], 0.0, 0.0, w.pt[1]);
    let mut out = vec![Matrix2::zeros(); n + 1];
    out[n] = p;
    let h = DT / SUB as f64;
    for i in (0..n).rev() {
        for _ in 0..SUB {
            let k1 = rhs(&p);
            let k2 = rhs(&(p + k1 * (h / 2.0)));
            let k3 = rhs(&(p + k2 * (h / 2.0)));
            let k4 = rhs(&(p + k3 * h));
            p += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        out[i] = p;
    }
    out
}

/// P(t) on the grid t_i = i·DT, i = 0..=N, from RK4 backwards (step DT/SUB).
fn riccati(plant: &Plant, w: &Weights, horizon: f64) -> Vec<Matrix2<f64>> {
    let n = (horizon / DT).round() as usize;
    let a = plant.a();
    let b = plant.bvec();
    let m = Matrix2::new(w.m[0], 0.0, 0.0, w.m[1]);
    // dP/ds with s = T − t: dP/ds = PA + AᵀP + M − P B R⁻¹ Bᵀ P
    let rhs = |p: &Matrix2<f64>| p * a + a.transpose() * p + m - p * b * b.transpose() * p / w.r;
    backwards_from_terminal(w, n, rhs)
}

/// Optimal gain u = K(t) x̄ on the 6-state (3 decoupled axes).
fn optimal_gain(plant: &Plant, w: &Weights, p: &Matrix2<f64>) -> Gain {
    let k = -(plant.bvec().transpose() * p) / w.r; // 1 × 2
    let mut g = Gain::zeros();
    for i in 0..3 {
        g[(i, i)] = k[0];
        g[(i, i + 3)] = k[1];
    }
    g
}

fn quad6(x: &XBar, d: [f64; 2]) -> f64 {
    (0..3).map(|i| d[0] * x[i] * x[i] + d[1] * x[i + 3] * x[i + 3]).sum()
}

/// Run one horizon [0, T] with `policy(i, x̄) -> u` (held over each DT);
/// returns the cost φ(T) + ½∫(x̄ᵀMx̄ + uᵀRu).
fn run(
    plant: &Plant,
    w: &Weights,
    x0: &XBar,
    horizon: f64,
    mut policy: impl FnMut(usize, &XBar) -> Vector3<f64>,
) -> f64 {
    let n = (horizon / DT).round() as usize;
    let mut x = *x0;
    let mut cost = 0.0;
    let h = DT / SUB as f64;
    for i in 0..n {
        let u = policy(i, &x);
        for _ in 0..SUB {
            let l0 = quad6(&x, w.m);
            let k1 = plant.f(&x, &u);
            let k2 = plant.f(&(x + k1 * (h / 2.0)), &u);
            let k3 = plant.f(&(x + k2 * (h / 2.0)), &u);
            let k4 = plant.f(&(x + k3 * h), &u);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            let l1 = quad6(&x, w.m);
            cost += 0.5 * h * (0.5 * (l0 + l1) + w.r * u.norm_squared());
        }
    }
    cost + 0.5 * quad6(&x, w.pt)
}

fn x0() -> XBar {
    XBar::from_column_slice(&[1.0, -0.6, 0.4, 0.0, 0.3, -0.2])
}

struct Outcome {
    ratio_pd: f64,
    ratio_riccati_zoh: f64,
    ratio_learned: f64,
    gain_err_actor_mean: f64,
    gain_err_actor_max: f64,
    gain_err_critic_mean: f64,
    gain_err_pd_mean: f64,
    fallback: bool,
}

fn rel(a: &Gain, b: &Gain) -> f64 {
    (a - b).norm() / b.norm()
}

fn evaluate(plant: Plant, params: LearningParams, episodes: usize) -> Outcome {
    let w = weights(&params);
    let horizon = params.horizon_s;
    let n = (horizon / DT).round() as usize;
    let ps = riccati(&plant, &w, horizon);
    let x0 = x0();
    let j_opt: f64 = 0.5
        * (0..3)
            .map(|i| {
                let xi = Vector2::new(x0[i], x0[i + 3]);
                (xi.transpose() * ps[0] * xi)[0]
            })
            .sum::<f64>();
    let mut learner = QLearner::new(&params).unwrap();
    let g0 = learner.initial_gain();
    let j_pd = run(&plant, &w, &x0, horizon, |_, x| g0 * x);
    let j_ric = run(&plant, &w, &x0, horizon, |i, x| optimal_gain(&plant, &w, &ps[i]) * x);

    let mut t = 0.0;
    for _ in 0..episodes {
        learner.new_horizon(t);
        let t_k = t;
        run(&plant, &w, &x0, horizon, |i, x| {
            let s = learner.step(t_k + i as f64 * DT, x, StepGate::SEGMENT, |u| u);
            s.u
        });
        t = t_k + horizon;
    }
    learner.set_learning_enabled(false);
    learner.set_probing_enabled(false);
    learner.new_horizon(t);
    let t_k = t;
    let j_learned = run(&plant, &w, &x0, horizon, |i, x| {
        learner.step(t_k + i as f64 * DT, x, StepGate::SEGMENT, |u| u).u
    });

    let (mut ea, mut ea_max, mut ec, mut epd, mut nk) = (0.0, 0.0_f64, 0.0, 0.0, 0.0);
    let samples = 31;
    for k in 0..samples {
        let tau = k as f64 / (samples - 1) as f64;
        let i = ((tau * n as f64).round() as usize).min(n);
        let kstar = optimal_gain(&plant, &w, &ps[i]);
        ea += (learner.actor_gain(tau) - kstar).norm();
        ea_max = ea_max.max(rel(&learner.actor_gain(tau), &kstar));
        ec += learner.critic_gain(tau).map_or(f64::INFINITY, |g| (g - kstar).norm());
        epd += (g0 - kstar).norm();
        nk += kstar.norm();
    }
    // relative errors over the horizon: ∫‖K̂ − K*‖ / ∫‖K*‖
    let (ea, ec, epd) = (ea / nk, ec / nk, epd / nk);
    Outcome {
        ratio_pd: j_pd / j_opt,
        ratio_riccati_zoh: j_ric / j_opt,
        ratio_learned: j_learned / j_opt,
        gain_err_actor_mean: ea,
        gain_err_actor_max: ea_max,
        gain_err_critic_mean: ec,
        gain_err_pd_mean: epd,
        fallback: learner.fallback(),
    }
}

fn report(name: &str, o: &Outcome) {
    eprintln!(
        "{name}: cost ratio PD {:.4}  Riccati@125Hz {:.4}  learned {:.4} | gain rel. err actor mean {:.3} max {:.3}, critic mean {:.3}, PD {:.3} | fallback {}",
        o.ratio_pd, o.ratio_riccati_zoh, o.ratio_learned, o.gain_err_actor_mean, o.gain_err_actor_max,
        o.gain_err_critic_mean, o.gain_err_pd_mean, o.fallback
    );
}

/// The tracker's defaults plus strong probing over the whole horizon
/// (persistence of excitation; the flight default is 0.3 m/s², decaying,
/// in the first 80 % of each horizon).
fn learning_params() -> LearningParams {
    LearningParams {
        // the seed's gradient law (20) on every sample; the least-squares
        // critic (the flight default) is compared with it below
        critic_update: CriticUpdate::Gradient,
        irl_interval_s: 0.0,
        probing_amplitude: 2.0,
        probing_fraction: 1.0,
        probing_decay_s: 1e9,
        probing_min_hz: 0.3,
        probing_max_hz: 2.5,
        ..LearningParams::default()
    }
}

const EPISODES: usize = 600;

#[test]
fn double_integrator_learns_towards_the_optimum() {
    let o = evaluate(Plant { b: 1.0, d: 0.0 }, learning_params(), EPISODES);
    report("double integrator", &o);
    assert!(!o.fallback);
    assert!(o.ratio_riccati_zoh < 1.01, "the test's own optimum is off");
    assert!(o.ratio_learned < o.ratio_pd);
    assert!(o.ratio_learned <= 1.10);
    assert!(o.gain_err_actor_mean < 0.6 * o.gain_err_pd_mean);
    assert!(o.gain_err_critic_mean < 0.35);
}

#[test]
fn drag_and_mass_error_learns_towards_the_optimum() {
    let o = evaluate(Plant { b: 1.0 / 1.3, d: 0.3 }, learning_params(), EPISODES);
    report("drag 0.3/s, mass +30 %", &o);
    assert!(!o.fallback);
    assert!(o.ratio_riccati_zoh < 1.01);
    assert!(o.ratio_learned < o.ratio_pd);
    assert!(o.ratio_learned <= 1.10);
    assert!(o.gain_err_actor_mean < 0.6 * o.gain_err_pd_mean);
    assert!(o.gain_err_critic_mean < 0.35);
}

/// Figures for the other readings (report only; `--ignored`, ~10 s).
#[test]
#[ignore = "comparison figures, run with --ignored --nocapture"]
fn other_critic_readings_for_comparison() {
    for (name, p, eps) in [
        (
            "paper literal (16), Δ-form",
            LearningParams {
                ec1_rate_form: false,
                critic_form: CriticForm::Paper,
                critic_update: CriticUpdate::Gradient,
                hold_quu: false,
                ..learning_params()
            },
            EPISODES,
        ),
        (
            "paper (16), rate form",
            LearningParams {
                critic_form: CriticForm::Paper,
                critic_update: CriticUpdate::Gradient,
                hold_quu: false,
                ..learning_params()
            },
            EPISODES,
        ),
        (
            "off-policy in Q̄ coordinates",
            LearningParams {
                critic_form: CriticForm::OffPolicy,
                critic_update: CriticUpdate::Gradient,
                ..learning_params()
            },
            EPISODES,
        ),
        (
            "value-advantage, Δ-form",
            LearningParams { ec1_rate_form: false, ..learning_params() },
            EPISODES,
        ),
        (
            "value-advantage, (20) squared normaliser, s = 0.3",
            LearningParams {
                critic_normalisation_power: 2,
                critic_basis_scale: 0.3,
                ..learning_params()
            },
            EPISODES,
        ),
        ("value-advantage, 100 horizons", learning_params(), 100),
        ("value-advantage, 300 horizons", learning_params(), 300),
        (
            "value-advantage, probing only in the first half",
            LearningParams { probing_fraction: 0.5, ..learning_params() },
            EPISODES,
        ),
    ] {
        let o = evaluate(Plant { b: 1.0, d: 0.0 }, p, eps);
        report(name, &o);
    }
}

/// Value P_π(t) of the fixed per-axis law u = −k x (Lyapunov ODE backwards).
fn policy_value(plant: &Plant, w: &Weights, k: [f64; 2], horizon: f64) -> Vec<Matrix2<f64>> {
    let n = (horizon / DT).round() as usize;
    let kk = nalgebra::RowVector2::new(k[0], k[1]);
    let acl = plant.a() - plant.bvec() * kk;
    let m = Matrix2::new(w.m[0], 0.0, 0.0, w.m[1]) + kk.transpose() * kk * w.r;
    let rhs = |p: &Matrix2<f64>| p * acl + acl.transpose() * p + m;
    backwards_from_terminal(w, n, rhs)
}

/// Critic weights ½svec(Q̄_π(τ_j)) of the law u = −k x at the nodes.
fn critic_of_policy(
    plant: &Plant,
    w: &Weights,
    k: [f64; 2],
    pv: &[Matrix2<f64>],
) -> rrtqx_air::control::qlearning::CriticWeights {
    use rrtqx_air::control::bases::NODE_TAU;
    use rrtqx_air::control::svec::svec;
    let n = pv.len() - 1;
    let mut wc = rrtqx_air::control::qlearning::CriticWeights::zeros();
    for (j, &tau) in NODE_TAU.iter().enumerate() {
        let p2 = pv[((tau * n as f64).round() as usize).min(n)];
        let mut p = nalgebra::Matrix6::<f64>::zeros();
        let mut bt = nalgebra::SMatrix::<f64, 3, 6>::zeros(); // BᵀP
        let mut kk = Gain::zeros();
        for i in 0..3 {
            p[(i, i)] = p2[(0, 0)];
            p[(i, i + 3)] = p2[(0, 1)];
            p[(i + 3, i)] = p2[(1, 0)];
            p[(i + 3, i + 3)] = p2[(1, 1)];
            bt[(i, i)] = plant.b * p2[(1, 0)];
            bt[(i, i + 3)] = plant.b * p2[(1, 1)];
            kk[(i, i)] = k[0];
            kk[(i, i + 3)] = k[1];
        }
        let r = nalgebra::Matrix3::<f64>::identity() * w.r;
        let qxx = p + kk.transpose() * bt + bt.transpose() * kk - kk.transpose() * r * kk;
        let mut q = nalgebra::SMatrix::<f64, 9, 9>::zeros();
        q.fixed_view_mut::<6, 6>(0, 0).copy_from(&qxx);
        q.fixed_view_mut::<3, 6>(6, 0).copy_from(&bt);
        q.fixed_view_mut::<6, 3>(0, 6).copy_from(&bt.transpose());
        q.fixed_view_mut::<3, 3>(6, 6).copy_from(&r);
        let col: nalgebra::SVector<f64, 45> = svec(&q) * 0.5;
        wc.set_column(j, &col);
    }
    wc
}

#[test]
fn true_policy_critic_is_a_fixed_point() {
    let plant = Plant { b: 1.0, d: 0.0 };
    let params = LearningParams { alpha_a: 0.0, ..learning_params() };
    let w = weights(&params);
    let k = [params.kp_init, params.kd_init];
    let pv = policy_value(&plant, &w, k, params.horizon_s);
    let n = pv.len() - 1;
    let mut learner = QLearner::new(&params).unwrap();
    let wa = *learner.actor_weights();
    learner.set_weights(&critic_of_policy(&plant, &w, k, &pv), &wa).unwrap();
    let x0 = x0();
    let mut t = 0.0;
    // ∫‖K̂ − K_PI‖ / ∫‖K_PI‖ over the horizon, K_PI = −R⁻¹BᵀP_π(t) the
    // policy-improvement gain the critic's greedy gain should equal
    let err = |l: &QLearner| -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..=30 {
            let tau = k as f64 / 30.0;
            let kpi = optimal_gain(&plant, &w, &pv[((tau * n as f64).round() as usize).min(n)]);
            num += l.critic_gain(tau).map_or(9.0, |g| (g - kpi).norm());
            den += kpi.norm();
        }
        num / den
    };
    let e_start = err(&learner);
    let mut line = format!("{e_start:.3}");
    let mut ec1 = 0.0;
    for ep in 0..100 {
        learner.new_horizon(t);
        let t_k = t;
        let mut e = 0.0;
        run(&plant, &w, &x0, params.horizon_s, |i, x| {
            let s = learner.step(t_k + i as f64 * DT, x, StepGate::SEGMENT, |u| u);
            e += s.e_c1 * s.e_c1;
            s.u
        });
        if ep == 0 {
            ec1 = (e / n as f64).sqrt();
        }
        t = t_k + params.horizon_s;
        if ep % 20 == 19 {
            line += &format!(" {:.3}", err(&learner));
        }
    }
    eprintln!("from the true Q_π: greedy-gain err {line}; first-episode rms e_c1 {ec1:.3}");
    // the start is not exactly 0 (P_π(t) between the nodes is interpolated);
    // from there the critic must stay put
    assert!(
        err(&learner) < e_start + 0.03 && err(&learner) < 0.1,
        "Q_π is not (nearly) a fixed point of the critic"
    );
}

/// The off-policy correction −∫(u − û)ᵀQ̂_ux x̄ dτ is a trapezoid (½Δt per
/// end): from the true Q_π of the PD law, with probing, the Bellman residual
/// e_c1 in Q̄ coordinates is what it is in value–advantage coordinates (the
/// same error, two parametrisations), and small. With the correction counted
/// twice it is the size of (u − û)ᵀQ_ux x̄.
#[test]
fn off_policy_correction_is_a_trapezoid() {
    let plant = Plant { b: 1.0, d: 0.0 };
    let rms_e_c1 = |form: CriticForm| {
        let params = LearningParams {
            alpha_a: 1e-12,
            alpha_c: 1e-12,
            critic_form: form,
            critic_update: CriticUpdate::Gradient,
            ..learning_params()
        };
        let w = weights(&params);
        let k = [params.kp_init, params.kd_init];
        let pv = policy_value(&plant, &w, k, params.horizon_s);
        let mut learner = QLearner::new(&params).unwrap();
        let wa = *learner.actor_weights();
        learner.set_weights(&critic_of_policy(&plant, &w, k, &pv), &wa).unwrap();
        learner.new_horizon(0.0);
        let (mut sum, mut n) = (0.0, 0);
        run(&plant, &w, &x0(), params.horizon_s, |i, x| {
            let s = learner.step(i as f64 * DT, x, StepGate::SEGMENT, |u| u);
            if s.learned {
                sum += s.e_c1 * s.e_c1;
                n += 1;
            }
            s.u
        });
        (sum / n as f64).sqrt()
    };
    let off = rms_e_c1(CriticForm::OffPolicy);
    let va = rms_e_c1(CriticForm::ValueAdvantage);
    eprintln!(
        "rms e_c1 from the true Q_π with probing: Q̄ coordinates {off:.4}, value–advantage {va:.4}"
    );
    assert!((off - va).abs() < 0.05 * va.max(0.1), "{off} vs {va}");
    assert!(va < 2.0, "{va}");
}

/// The critic by recursive least squares (`critic_update =
/// "least_squares"`) against the seed's gradient (20), on the same data:
/// the double integrator with strong probing. Least squares weighs each
/// direction of the regressor by the information in it, so the velocity
/// column of Q_ux, which the gradient leaves behind, is identified too.
#[test]
fn least_squares_critic_identifies_the_optimum_closer_than_the_gradient() {
    let plant = Plant { b: 1.0, d: 0.0 };
    let flight = LearningParams::default();
    let ls = LearningParams {
        critic_update: flight.critic_update,
        irl_interval_s: flight.irl_interval_s,
        ..learning_params()
    };
    assert_eq!(ls.critic_update, CriticUpdate::LeastSquares);
    let o_ls = evaluate(plant, ls, EPISODES);
    let o_grad = evaluate(plant, learning_params(), EPISODES);
    report("double integrator, least squares", &o_ls);
    report("double integrator, gradient", &o_grad);
    assert!(!o_ls.fallback);
    assert!(o_ls.ratio_learned <= 1.03, "{}", o_ls.ratio_learned);
    assert!(o_ls.gain_err_critic_mean < 0.15, "{}", o_ls.gain_err_critic_mean);
    assert!(o_ls.gain_err_critic_mean < 0.5 * o_grad.gain_err_critic_mean);
    assert!(o_ls.gain_err_actor_mean < o_grad.gain_err_actor_mean);
    assert!(o_ls.gain_err_actor_max < 0.5 * o_grad.gain_err_actor_max);
}

/// The flight's probing (0.3 m/s², decaying, in the first 80 % of each
/// horizon) on the double integrator, both critic updates (figures only;
/// BENCHMARKS.md).
#[test]
#[ignore = "figures, run with --ignored --nocapture"]
fn flight_probing_figures() {
    for eps in [20, 100, 600] {
        for update in [CriticUpdate::LeastSquares, CriticUpdate::Gradient] {
            let p = LearningParams { critic_update: update, ..LearningParams::default() };
            let o = evaluate(Plant { b: 1.0, d: 0.0 }, p, eps);
            report(&format!("flight probing, {update:?}, {eps} horizons"), &o);
        }
    }
}
