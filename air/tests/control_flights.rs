//! The learning tracker on the sim's rigid body with its inner loop (unknown
//! to the controller), under the flight configuration: `AirConfig::default()`
//! as `rrtqx-air` flies it, nothing overridden but what a comparison names
//! (α_c = α_a = 0 for the PD baseline, the disturbance estimate off for the
//! control that shows why it is there).
//!
//! - The PD baseline (α_c = α_a = 0, disturbance estimate on) and the learner
//!   fly the same scenario (`scenarios/steps-1m-wind.toml`: repeated 1 m
//!   steps along x, y, z with a hold after each) with the same seed, a 30 %
//!   mass error (the thrust curve and inertia are the nominal airframe's),
//!   wind, gusts, battery sag, noise and latency.
//! - Per flight: the realised tracking cost ∫(x̄ᵀMx̄ + uᵀRu) per segment, and
//!   the actor's gain against the Riccati gain of the double-integrator
//!   model (computed here, never by the controller).
//! - The five-flight series carries the learned-weights file from flight to
//!   flight (`--ignored`, ~15 s); a two-flight version runs in CI.
//!
//! Run with `--nocapture` to see the figures.

mod flight_sim;

use flight_sim::{
    gain_error, gain_error_by_tenth, riccati_gains, scenario_path, FlightReport, Truth, World,
};
use rrtqx_air::config::AirConfig;
use rrtqx_air::learned::LoadOutcome;
use rrtqx_common::geometry::Vec3;
use rrtqx_common::scenario::Scenario;
use std::path::{Path, PathBuf};

fn steps_scenario() -> Scenario {
    Scenario::load(&scenario_path("steps-1m-wind.toml")).unwrap()
}

/// The baseline: the same configuration with α_c = α_a = 0.
fn pd_config() -> AirConfig {
    let mut c = AirConfig::default();
    c.control.learning.alpha_c = 0.0;
    c.control.learning.alpha_a = 0.0;
    c
}

/// The scenario's disturbances plus a 30 % mass error.
fn heavy() -> Truth {
    Truth { mass_factor: 1.3, ..Truth::default() }
}

/// A learned-weights file in a folder of its own (this process, this
/// name), removed with the folder when dropped, a failed test included.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> TempFile {
        let dir = std::env::temp_dir().join(format!("rrtqx-flights-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempFile(dir.join(name))
    }
}

impl std::ops::Deref for TempFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if let Some(dir) = self.0.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

fn temp_file(name: &str) -> TempFile {
    TempFile::new(name)
}

struct Flown {
    report: FlightReport,
    /// ∫‖K̂(τ) − K*(τ)‖ / ∫‖K*(τ)‖ of the actor after the flight.
    gain_err: f64,
    /// (k_p, k_d) of the x axis at τ = 0 after the flight.
    gain0: (f64, f64),
    /// The same error of the critic's own greedy gain −Q̂_uu⁻¹Q̂_ux, and its
    /// (k_p, k_d) at τ = 0: what the actor is pulled towards.
    critic_err: f64,
    critic0: (f64, f64),
    /// (τ, K*, actor, greedy) as (k_p, k_d) of the x axis at τ = 0, ⅛, …, 1.
    profile: Vec<(f64, [(f64, f64); 3])>,
}

/// The x axis's (k_p, k_d) of a gain.
fn kp_kd(k: &rrtqx_air::control::qlearning::Gain) -> (f64, f64) {
    (-k[(0, 0)], -k[(0, 3)])
}

/// The actor and the critic's greedy gain against the Riccati gain over the
/// horizon, and the gain error a learner would keep if it matched the
/// Riccati gain on τ < ½ and kept the PD law on τ ≥ ½ (where a settled
/// vehicle gives the critic little data).
fn print_profile(name: &str, f: &Flown, config: &AirConfig) {
    for (tau, [r, a, c]) in &f.profile {
        eprintln!(
            "{name}  τ = {tau:.3}: K* ({:.2}, {:.2})  actor ({:.2}, {:.2})  greedy ({:.2}, {:.2})",
            r.0, r.1, a.0, a.1, c.0, c.1
        );
    }
    let ks = kstar(config);
    let lp = &config.control.learning;
    let n = ks.len() - 1;
    let half = |tau: f64| {
        let (kp, kd) = if tau < 0.5 {
            ks[(tau * n as f64).round() as usize]
        } else {
            (lp.kp_init, lp.kd_init)
        };
        let mut k = rrtqx_air::control::qlearning::Gain::zeros();
        for a in 0..3 {
            k[(a, a)] = -kp;
            k[(a, a + 3)] = -kd;
        }
        k
    };
    eprintln!(
        "{name}  gain error with K* on τ < ½ and the PD law on τ ≥ ½: {:.3}",
        gain_error(half, &ks)
    );
}

fn kstar(config: &AirConfig) -> Vec<(f64, f64)> {
    let lp = &config.control.learning;
    riccati_gains(
        [lp.m_diag[0], lp.m_diag[3]],
        lp.r_diag[0],
        [lp.p_terminal_diag[0], lp.p_terminal_diag[3]],
        lp.horizon_s,
        300,
    )
}

fn fly_with(
    scenario: &Scenario,
    truth: &Truth,
    seed: u64,
    config: &AirConfig,
    learned: Option<&Path>,
    keep_q_hat: bool,
) -> Flown {
    let mut world = World::new(scenario, truth, seed, config, learned);
    if keep_q_hat {
        world.keep_q_hat();
    }
    if let Err(e) = world.fly_script(scenario, 30.0) {
        panic!("seed {seed}: {e} at t = {:.1} s", world.time());
    }
    let learner = world.core.tracker().learner();
    let ks = kstar(config);
    let gain_err = if config.control.learning.learning_off() {
        let k0 = learner.initial_gain();
        gain_error(|_| k0, &ks)
    } else {
        gain_error(|tau| learner.actor_gain(tau), &ks)
    };
    let greedy = |tau| learner.critic_gain(tau).unwrap_or_else(|| learner.actor_gain(tau));
    let critic_err = gain_error(greedy, &ks);
    let profile = (0..=8)
        .map(|i| {
            let tau = i as f64 / 8.0;
            let r = ks[(tau * (ks.len() - 1) as f64).round() as usize];
            (tau, [r, kp_kd(&learner.actor_gain(tau)), kp_kd(&greedy(tau))])
        })
        .collect();
    let (gain0, critic0) = (kp_kd(&learner.actor_gain(0.0)), kp_kd(&greedy(0.0)));
    if let Some(id) = learner.identification() {
        eprintln!("seed {seed}: per node (value, advantage) variance / prior: {id:.3?}");
    }
    Flown { report: world.finish(), gain_err, gain0, critic_err, critic0, profile }
}

fn fly(
    scenario: &Scenario,
    truth: &Truth,
    seed: u64,
    config: &AirConfig,
    learned: Option<&Path>,
) -> Flown {
    fly_with(scenario, truth, seed, config, learned, false)
}

fn print(name: &str, f: &Flown, pd: Option<&Flown>) {
    let r = &f.report;
    let reach: Vec<String> =
        r.segments.iter().map(|s| s.reach_s.map_or("-".into(), |t| format!("{t:.1}"))).collect();
    let ratio = pd.map_or(String::new(), |pd| {
        format!(" (× PD {:.3})", r.goto_cost() / pd.report.goto_cost())
    });
    eprintln!(
        "{name}: goto cost {:.1}{ratio} | gain err {:.3}, x at τ=0 kp {:.2} kd {:.2}, drift {:.2} | critic's greedy gain err {:.3}, kp {:.2} kd {:.2} | trips {} fallback updates {} | collisions {} | margin {:.3} m (deviation {:.3} m) | reach [{}] s",
        r.goto_cost(),
        f.gain_err,
        f.gain0.0,
        f.gain0.1,
        r.telemetry.last().map_or(0.0, |l| l.actor_drift),
        f.critic_err,
        f.critic0.0,
        f.critic0.1,
        r.trips,
        r.fallback_updates,
        r.collisions,
        r.margin_m,
        r.max_edge_deviation_m,
        reach.join(" ")
    );
}

/// The seed's Fig. 6: Q̂ spikes when a new waypoint is commanded and decays
/// towards zero within the horizon. Per goto segment: the peak within the
/// first 0.2 s; the largest |Q̂| of each quarter of the horizon falls from
/// quarter to quarter; and Q̂ in the horizon's last 0.1 s is below 0.3 of
/// the peak. (A tenth until the learner identified the τ = ½ node: the law
/// it learns there is nearer the Riccati gain and softer than the PD law,
/// and leaves the vehicle 15–22 cm from the waypoint at τ = 1, where
/// ½x̄ᵀP(T)x̄ alone is 10–20 % of the spike; the Riccati law flown on the
/// same vehicle leaves 5–12 cm, the cheapest law measured, Riccati on
/// τ ≤ ½ and the PD law after, 12–17 cm. A quarter until the correlated
/// prior over the nodes, with which the late nodes' advantage is read out,
/// and their weakly identified value with it: the second flight's segments
/// 1–3 end at 23–29 % of their spike, segments 4–12 at 6–17 %, against
/// 12–20 % throughout without it.)
fn q_hat_spikes_and_decays(r: &FlightReport, horizon_s: f64) {
    let mut checked = 0;
    for seg in 1..r.segments.len() {
        let qs: Vec<_> = r.q_hat.iter().filter(|(_, s, _)| *s == seg).collect();
        let Some(&&(t0, _, _)) = qs.first() else { continue };
        let largest = |from: f64, to: f64| {
            qs.iter()
                .filter(|(t, _, _)| *t >= t0 + from && *t < t0 + to)
                .map(|q| q.2.abs())
                .fold(0.0, f64::max)
        };
        let peak = largest(0.0, 0.2);
        let late = largest(horizon_s - 0.1, horizon_s);
        let quarters: Vec<f64> = (0..4)
            .map(|k| largest(horizon_s * k as f64 / 4.0, horizon_s * (k + 1) as f64 / 4.0))
            .collect();
        eprintln!(
            "segment {seg}: Q̂ peak {peak:.2}, by quarters {quarters:.2?}, last 0.1 s {late:.2}"
        );
        assert!(peak > 5.0, "segment {seg}: Q̂ did not spike ({peak:.2})");
        assert!(
            quarters.windows(2).all(|w| w[1] < w[0]),
            "segment {seg}: Q̂ by quarters of the horizon {quarters:.2?}"
        );
        assert!(late < 0.3 * peak, "segment {seg}: Q̂ {late:.2} one horizon after {peak:.2}");
        checked += 1;
    }
    assert!(checked >= 6, "{checked} segments");
}

/// Steady wind of 5 m/s with 0.5 m/s gusts, the 30 % mass error and battery
/// sag: takeoff and every waypoint complete (the navigator's 0.1 m and
/// speed tolerances), the steady error in hold is at most 3 cm — for the PD
/// baseline and for the learner. Without the disturbance estimate the PD law
/// never completes its takeoff (the new-user report, at 1 m/s).
#[test]
fn five_metre_per_second_wind_takeoff_waypoints_and_hold() {
    let mut scenario = steps_scenario();
    // takeoff, three gotos with waits of 8 s (the steady error is taken
    // over the last 5), land
    scenario.steps.drain(7..scenario.steps.len() - 1);
    for s in scenario.steps.iter_mut() {
        if let rrtqx_common::scenario::Command::Wait { seconds } = &mut s.command {
            *seconds = 8.0;
        }
    }
    let truth = Truth { wind: Some(Vec3::new(4.0, 3.0, 0.0)), gust_std: Some(0.5), ..heavy() };
    for (name, config) in [("PD law", pd_config()), ("learner", AirConfig::default())] {
        let mut world = World::new(&scenario, &truth, 5, &config, None);
        world.settle_s = 3.0;
        world.fly_script(&scenario, 30.0).unwrap_or_else(|e| panic!("{name}: {e}"));
        let d = world.core.tracker().disturbance();
        let r = world.finish();
        assert!(r.landed && r.collisions == 0 && r.trips == 0, "{name}: {r:?}");
        for (k, s) in r.segments.iter().enumerate() {
            assert!(s.reach_s.is_some(), "{name}: segment {k} not reached");
            eprintln!(
                "{name} 5 m/s wind, segment {k}: reached after {:.1} s, hold: steady error {:.4} m (mean |e| {:.4}, max {:.4})",
                s.reach_s.unwrap(),
                s.hold_bias_m,
                s.hold_mean_m,
                s.hold_max_m
            );
            if k > 0 {
                assert!(
                    s.hold_bias_m <= 0.03,
                    "{name}: segment {k} steady hold error {}",
                    s.hold_bias_m
                );
            }
        }
        eprintln!("{name}: disturbance estimate at landing {d:.2?} m/s²");
    }
    // the control: no disturbance estimate, 1 m/s of wind, no gusts
    let mut off = pd_config();
    off.control.disturbance.enabled = false;
    let breeze =
        Truth { wind: Some(Vec3::new(1.0, 0.5, 0.0)), gust_std: Some(0.0), ..Truth::default() };
    let mut world = World::new(&scenario, &breeze, 5, &off, None);
    let e = world.fly_script(&scenario, 30.0).unwrap_err();
    assert!(e.contains("takeoff not complete"), "{e}");
}

/// CI version of the series: two flights with the learned-weights file
/// carried over. Fails when learning is inert: with α_a = 0 the actor never
/// moves, with the weights reset per waypoint every segment starts from the
/// PD law (checked by breaking each, see the commit message).
#[test]
fn learning_carries_over_waypoints_and_flights() {
    let scenario = steps_scenario();
    let truth = heavy();
    let config = AirConfig::default();
    let pd = fly(&scenario, &truth, 7, &pd_config(), None);
    print("PD law", &pd, None);
    let file = temp_file("ci.json");
    let one = fly(&scenario, &truth, 7, &config, Some(&*file));
    print("flight 1", &one, Some(&pd));
    assert_eq!(one.report.load, Some(LoadOutcome::Created));
    let two = fly_with(&scenario, &truth, 7, &config, Some(&*file), true);
    print("flight 2", &two, Some(&pd));
    assert_eq!(two.report.load, Some(LoadOutcome::Loaded { flights: 1 }));
    for f in [&one, &two] {
        assert!(f.report.landed && f.report.collisions == 0, "{:?}", f.report);
        assert_eq!((f.report.trips, f.report.fallback_updates), (0, 0));
    }
    // within a flight: the later segments start from what the earlier ones
    // learned (x axis, τ = 0: the Riccati gain is (0.80, 1.79), PD (2.07, 3.0))
    let starts = &one.report.gain_at_segment_start;
    let (kp_first, kp_last) = (starts[1].0, starts[starts.len() - 1].0);
    eprintln!(
        "flight 1: k_p(τ = 0) at the segment starts {:.2?}",
        starts.iter().map(|g| g.0).collect::<Vec<_>>()
    );
    assert!(kp_last < kp_first - 0.08, "segments start from the PD law: {kp_first} → {kp_last}");
    // across flights: the second starts where the first ended, and improves
    let start_two = two.report.gain_at_segment_start[0];
    assert!((start_two.0 - one.gain0.0).abs() < 1e-9, "{start_two:?} vs {:?}", one.gain0);
    // and the second flight learns on: its actor at τ = 0 moves on
    let moved = (two.gain0.0 - start_two.0).hypot(two.gain0.1 - start_two.1);
    assert!(moved > 0.05, "flight 2 learned nothing: {start_two:?} → {:?}", two.gain0);
    // the gain target already by the second flight (0.286 against
    // the PD law's 0.653; the default before 2026-12-24 stayed at 0.58)
    assert!(two.gain_err <= 0.5 * pd.gain_err, "gain error {} (PD {})", two.gain_err, pd.gain_err);
    assert!(
        two.report.goto_cost() < one.report.goto_cost(),
        "{} → {}",
        one.report.goto_cost(),
        two.report.goto_cost()
    );
    q_hat_spikes_and_decays(&two.report, config.control.learning.horizon_s);
    // the terminal node follows the greedy gain read from the input matrix
    // (K*(1) = (0, 0.5); without the structure or its equalised step it
    // stays near the PD law's (2.07, 3.0))
    let (_, [_, actor_end, _]) = two.profile.last().unwrap();
    eprintln!("flight 2: the actor at τ = 1 {actor_end:.2?}");
    assert!(actor_end.0 < 1.5 && actor_end.1 < 2.0, "the actor at τ = 1: {actor_end:?}");
    // the diagnostics on the `learning` telemetry
    let tel = &two.report.telemetry;
    assert!(tel.len() > 50);
    let last = tel.last().unwrap();
    // the actor moved away from its initial law (the PD law's drift is 0)
    assert!(last.actor_drift > 0.3, "{last:?}");
    assert!(tel.iter().all(|l| l.e_c1_rms.is_finite() && l.e_a_rms.is_finite()));
    assert!(tel.iter().all(|l| l.actor_critic_gap >= 0.0 && l.actor_critic_gap < 1.0));
    assert!(tel.iter().any(|l| l.learning_active && l.excitation_value > 0.0));
    assert!(tel.iter().any(|l| l.hold) && tel.iter().any(|l| l.probe != [0.0; 3]));
    assert!(tel.iter().all(|l| l.fallback_trips == 0 && !l.fallback));
    assert!(tel.iter().any(|l| l.disturbance[0].abs() > 0.1), "the 1 m/s wind is estimated");
    // probing costs clearance, not collisions: the margin follows the
    // measured deviation plus the headroom, rounded up to its step (from its
    // initial value up to its cap; air measures the deviation on its noisy
    // state, the test on the true one: within a centimetre)
    let m = &config.mapping;
    for f in [&pd, &one, &two] {
        let r = &f.report;
        let wanted = r.max_edge_deviation_m + m.margin_headroom_m;
        let (low, high) = (
            (wanted - 0.01).clamp(m.initial_margin_m, m.max_margin_m),
            (wanted + m.margin_step_m + 0.01).clamp(m.initial_margin_m, m.max_margin_m),
        );
        assert!((low..=high).contains(&r.margin_m), "{} not in [{low}, {high}]", r.margin_m);
    }
}

/// Calm air, a clean sensor (no wind, gusts, sag, noise or latency; the
/// 30 % mass error stays): the learner goes on learning after its first
/// flight, which pays for its probing (1.05 × the PD law's cost; the
/// dead-zone's part in this, once the cause of every flight flying the PD
/// law, is its unit test `the_dead_zone_keeps_the_information_and_moves_nothing`).
#[test]
fn calm_air_learns_flight_after_flight() {
    let scenario = steps_scenario();
    let truth = Truth { mass_factor: 1.3, calm: true, ..Truth::default() };
    let config = AirConfig::default();
    let pd = fly(&scenario, &truth, 7, &pd_config(), None);
    let file = temp_file("calm.json");
    let costs: Vec<f64> = (1..=3)
        .map(|k| {
            let f = fly(&scenario, &truth, 7, &config, Some(&*file));
            print(&format!("calm air, flight {k}"), &f, Some(&pd));
            assert!(f.report.landed && f.report.collisions == 0, "{:?}", f.report);
            assert_eq!((f.report.trips, f.report.fallback_updates), (0, 0));
            f.report.goto_cost() / pd.report.goto_cost()
        })
        .collect();
    assert!(costs[2] < costs[1] && costs[1] < costs[0], "each flight improves: {costs:?}");
    assert!(costs[2] < 0.85, "{costs:?}");
}

/// The proof: five flights of the steps scenario with the learned-weights
/// file carried over, against the PD law on the same scenario and seed.
/// Targets (issue 9): by the fifth flight tracking cost ≤ 0.85 × the PD
/// law's and a gain error against the Riccati gain at most half the PD
/// law's; 0 collisions, 0 fallbacks (BENCHMARKS.md has the figures and the
/// same series over nine seeds).
#[test]
#[ignore = "five flights per seed (~15 s), run with --ignored --nocapture"]
fn five_flights_with_the_learned_file_beat_the_pd_law() {
    five_flight_series("", &steps_scenario(), &AirConfig::default(), 0.5);
}

/// The fifth flight over nine seeds (1–8, 11), in the scenario's wind and in
/// calm air (figures: BENCHMARKS.md): per seed the cost ratio and the gain
/// error, and how many seeds meet both targets. Asserts safety only.
#[test]
#[ignore = "90 flights, run with --ignored --nocapture"]
fn five_flights_over_nine_seeds() {
    let scenario = steps_scenario();
    let config = AirConfig::default();
    for (name, truth) in [("wind", heavy()), ("calm", Truth { calm: true, ..heavy() })] {
        let mut both = 0;
        for seed in [1, 2, 3, 4, 5, 6, 7, 8, 11] {
            let pd = fly(&scenario, &truth, seed, &pd_config(), None);
            let (file, label) =
                (format!("nine-{name}-{seed}.json"), format!("{name}, seed {seed} "));
            let flights =
                chained_flights((&scenario, &truth, seed), &config, 5, &file, (&label, &pd));
            let f = &flights[4];
            let (ratio, gain) = (f.report.goto_cost() / pd.report.goto_cost(), f.gain_err);
            both += usize::from(ratio <= 0.85 && gain <= 0.5 * pd.gain_err);
        }
        eprintln!("{name}: both targets on {both} of 9 seeds");
    }
}

/// The gain error of the weights in learned-weights files (`RRTQX_LEARNED`,
/// comma-separated paths, e.g. the file a chain of `rrtqx-ground run`
/// flights carried), against the Riccati gain, as the series measure it.
#[test]
#[ignore = "reads RRTQX_LEARNED; run with --ignored --nocapture"]
fn gain_error_of_learned_files() {
    use rrtqx_air::control::Tracker;
    use rrtqx_air::learned::LearnedStore;
    let config = AirConfig::default();
    let files = std::env::var("RRTQX_LEARNED").expect("RRTQX_LEARNED=FILE[,FILE…]");
    for path in files.split(',') {
        let mut tracker = Tracker::new(config.control.clone()).unwrap();
        let outcome = LearnedStore::new(path).load_into(&mut tracker).unwrap();
        let learner = tracker.learner();
        let ks = kstar(&config);
        let gain_err = gain_error(|tau| learner.actor_gain(tau), &ks);
        let (kp, kd) = kp_kd(&learner.actor_gain(0.0));
        eprintln!("{path}: {outcome:?}, gain error {gain_err:.3}, at τ = 0 ({kp:.2}, {kd:.2})");
        let bands = gain_error_by_tenth(|tau| learner.actor_gain(tau), &ks);
        eprintln!("  per tenth of the horizon (they sum to the gain error): {bands:.3?}");
        let n = ks.len() - 1;
        for i in (0..=n).step_by(n / 6) {
            let tau = i as f64 / n as f64;
            let (kp, kd) = kp_kd(&learner.actor_gain(tau));
            let (gp, gd) = learner.critic_gain(tau).map_or((f64::NAN, f64::NAN), |g| kp_kd(&g));
            let (sp, sd) = ks[i];
            eprintln!(
                "  τ = {tau:.2}: actor ({kp:.2}, {kd:.2})  greedy ({gp:.2}, {gd:.2})  K* ({sp:.2}, {sd:.2})"
            );
        }
    }
}

/// The same series with the default before 2026-12-24: least squares on the
/// residual, the actor's step (21) as written, probing that decays in 1.5 s
/// over 80 % of the horizon, 0.04 s intervals, certainty 0.1 (figures only:
/// its gain error stays near the PD law's).
#[test]
#[ignore = "five flights per seed (~15 s), run with --ignored --nocapture"]
fn five_flights_plain_least_squares() {
    five_flight_series("plain least squares, ", &steps_scenario(), &plain_ls_config(), 1.0);
}

/// The learning configuration of the default before 2026-12-24.
fn plain_ls_config() -> AirConfig {
    let mut config = AirConfig::default();
    let l = &mut config.control.learning;
    (l.probing_decay_s, l.probing_fraction, l.irl_interval_s) = (1.5, 0.8, 0.04);
    let ls = &mut l.least_squares;
    (ls.instrument, ls.actor_whitening, ls.actor_certainty) = (false, 0.0, 0.1);
    config
}

/// The same series with the sensor's noise off (wind, gusts, sag, latency
/// and the mass error kept), the default and plain least squares (figures:
/// BENCHMARKS.md): what the noise does to the critic's greedy gain.
#[test]
#[ignore = "30 flights, run with --ignored --nocapture"]
fn five_flights_without_sensor_noise() {
    let mut scenario = steps_scenario();
    scenario.file.sim.position_noise_m = 0.0;
    scenario.file.sim.velocity_noise_mps = 0.0;
    five_flight_series("noiseless, ", &scenario, &AirConfig::default(), 1.0);
    five_flight_series("noiseless, plain least squares, ", &scenario, &plain_ls_config(), 1.0);
}

/// `n` flights with `config` on `truth` and `seed`, the learned file
/// `name` carried from one to the next, each printed under `label` against
/// `pd` and asserted to land with no collision and no fallback.
fn chained_flights(
    (scenario, truth, seed): (&Scenario, &Truth, u64),
    config: &AirConfig,
    n: usize,
    name: &str,
    (label, pd): (&str, &Flown),
) -> Vec<Flown> {
    let file = temp_file(name);
    let flights = (1..=n)
        .map(|k| {
            let f = fly(scenario, truth, seed, config, Some(&*file));
            print(&format!("{label}flight {k}"), &f, Some(pd));
            assert!(f.report.landed && f.report.collisions == 0, "{label}flight {k}");
            assert_eq!((f.report.trips, f.report.fallback_updates), (0, 0), "{label}flight {k}");
            f
        })
        .collect();
    flights
}

/// Five flights per seed with `config`, the learned file carried: each
/// lands without a collision or a fallback, and the fifth costs ≤ 0.85 ×
/// the PD law's with a gain error below `max_gain_ratio` × the PD law's.
fn five_flight_series(label: &str, scenario: &Scenario, config: &AirConfig, max_gain_ratio: f64) {
    let truth = heavy();
    for seed in [7, 3, 11] {
        let pd = fly(scenario, &truth, seed, &pd_config(), None);
        print(&format!("seed {seed} PD law"), &pd, None);
        // one file per series: the ignored series run in parallel threads
        let slug: String = label.chars().filter(char::is_ascii_alphanumeric).collect();
        let name = format!("series-{slug}-{seed}.json");
        let at = format!("{label}seed {seed} ");
        let flights = chained_flights((scenario, &truth, seed), config, 5, &name, (&at, &pd));
        let fifth = &flights[4];
        print_profile(&format!("{label}seed {seed} flight 5"), fifth, config);
        let ratio = fifth.report.goto_cost() / pd.report.goto_cost();
        assert!(ratio <= 0.85, "seed {seed}: fifth flight {ratio:.3} × the PD law's cost");
        assert!(
            fifth.gain_err <= max_gain_ratio * pd.gain_err,
            "seed {seed}: gain error {} vs PD {}",
            fifth.gain_err,
            pd.gain_err
        );
    }
}

/// The same five flights with the seed's gradient critic (20)
/// (`critic_update = "gradient"`, on every sample, where it flew best;
/// figures only, BENCHMARKS.md): asserts safety (no collision, no fallback)
/// and prints the cost and gain figures beside the default's.
#[test]
#[ignore = "five flights per seed (~15 s), run with --ignored --nocapture"]
fn five_flights_gradient_critic() {
    use rrtqx_air::control::params::CriticUpdate;
    let scenario = steps_scenario();
    let truth = heavy();
    let mut config = AirConfig::default();
    config.control.learning.critic_update = CriticUpdate::Gradient;
    config.control.learning.irl_interval_s = 0.0;
    for seed in [7, 3, 11] {
        let pd = fly(&scenario, &truth, seed, &pd_config(), None);
        let (name, label) =
            (format!("gradient-series-{seed}.json"), format!("seed {seed} gradient, "));
        chained_flights((&scenario, &truth, seed), &config, 5, &name, (&label, &pd));
    }
}

/// The trend past five flights (figures only; BENCHMARKS.md): twelve flights
/// with the file carried, in the scenario's wind with the mass error and in
/// calm air. Asserts safety only (no collision, no fallback): in wind the
/// cost stays at 0.80–0.81 × the PD law's from the second flight to the
/// twelfth, the gain error 0.29 to the fifth and 0.32–0.37 after (k_d at
/// τ = 0 goes on softening, 1.91 → 1.71; Riccati 1.79); in calm air the
/// cost levels off at 0.82–0.85 × and the gain error falls to 0.29.
#[test]
#[ignore = "24 flights, run with --ignored --nocapture"]
fn twelve_flights_trend() {
    let scenario = steps_scenario();
    let config = AirConfig::default();
    for (name, truth) in
        [("wind, 30 % mass error", heavy()), ("calm", Truth { calm: true, ..Truth::default() })]
    {
        let pd = fly(&scenario, &truth, 7, &pd_config(), None);
        print(&format!("{name}: PD law"), &pd, None);
        let label = format!("{name}: ");
        chained_flights((&scenario, &truth, 7), &config, 12, "trend.json", (&label, &pd));
    }
}

/// The outside reference for the learned law: the Riccati gain of the
/// double-integrator model (computed here) at the actor's nodes, flown as a
/// fixed law (learning and probing off) on the same scenario, truth and
/// seeds as the five-flight series, beside the PD law. Also with the Riccati
/// gain on τ ≤ ½ only (the PD law after) and at τ = 0 only, with each law's
/// gain error. What a learner that converged would fly; the optimum of the
/// model beats the PD law on the rigid body with its inner loop too.
#[test]
#[ignore]
fn the_riccati_law_flown_as_a_fixed_law() {
    // RRTQX_RICCATI_SCENARIO (a file in scenarios/, nominal mass) and
    // RRTQX_RICCATI_SEEDS (comma-separated) fly another scenario
    // (prints only: the assertions are the steps' series)
    let (scenario, truth, strict) = match std::env::var("RRTQX_RICCATI_SCENARIO") {
        Ok(name) => (Scenario::load(&scenario_path(&name)).unwrap(), Truth::default(), false),
        Err(_) => (steps_scenario(), heavy(), true),
    };
    let seeds: Vec<u64> = std::env::var("RRTQX_RICCATI_SEEDS")
        .map(|s| s.split(',').map(|v| v.parse().unwrap()).collect())
        .unwrap_or_else(|_| vec![7, 3, 11]);
    let config = AirConfig::default();
    let ks = kstar(&config);
    let n = ks.len() - 1;
    let lp = &config.control.learning;
    let pd_gain = (lp.kp_init, lp.kd_init);
    // (name, the last node τ with the Riccati gain)
    let variants = [("every node", 1.0), ("τ ≤ ½, PD law after", 0.5), ("τ = 0 only", 0.0)];
    for seed in seeds {
        let pd = fly(&scenario, &truth, seed, &pd_config(), None);
        eprintln!(
            "seed {seed}, the PD law: goto cost {:.1}, collisions {}",
            pd.report.goto_cost(),
            pd.report.collisions
        );
        for (name, last_tau) in variants {
            let mut world = World::new(&scenario, &truth, seed, &config, None);
            let learner = world.core.tracker_mut().learner_mut();
            let mut wa = *learner.initial_actor_weights();
            for (j, &tau) in rrtqx_air::control::bases::NODE_TAU.iter().enumerate() {
                let (kp, kd) =
                    if tau <= last_tau { ks[(tau * n as f64).round() as usize] } else { pd_gain };
                for a in 0..3 {
                    wa[j][(a, a)] = -kp;
                    wa[j][(a + 3, a)] = -kd;
                }
            }
            learner.set_weights(&learner.critic_weights(), &wa).unwrap();
            learner.set_learning_enabled(false);
            learner.set_probing_enabled(false);
            let gain_err = gain_error(|tau| learner.actor_gain(tau), &ks);
            if let Err(e) = world.fly_script(&scenario, 30.0) {
                assert!(!strict, "{name}: {e}");
                eprintln!("seed {seed}, the Riccati law at {name}: {e}");
            }
            let r = world.finish();
            let ratio = r.goto_cost() / pd.report.goto_cost();
            eprintln!(
                "seed {seed}, the Riccati law at {name}: goto cost {:.1} (× PD {ratio:.3}), gain error {gain_err:.3} (PD {:.3}), collisions {}, largest deviation {:.3} m",
                r.goto_cost(),
                pd.gain_err,
                r.collisions,
                r.max_edge_deviation_m
            );
            if strict {
                assert!(r.landed && r.collisions == 0, "{name}: {r:?}");
                assert!(ratio < 1.0, "{name}: the model's optimum costs {ratio:.3} × the PD law's");
            }
        }
    }
}
