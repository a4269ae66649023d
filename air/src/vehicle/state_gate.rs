//! The plausibility gate in front of the controller: a vehicle state that
//! decoded (finite, a unit quaternion) but cannot be the vehicle's next
//! state is dropped and counted by reason, before the navigator, the
//! tracker or the learner see it.
//!
//! Judged against the last accepted state:
//! - `stamp_s` going backwards, or leaping more than `max_stamp_step_s`
//!   ahead (a state from nowhere: a
//!   replay, garbage, a forged future stamp that would make every real
//!   state look old),
//! - `seq` not advancing (a replayed or duplicated state),
//! - `p_world` farther than the vehicle can fly in the time between the two
//!   stamps: ‖Δp‖ > max(‖v‖)·Δt + ½·a_max·Δt² + slack.
//!
//! A lockstep simulator re-sends its last state (same `seq` and stamp) when
//! an answer seems lost; that is [`Verdict::Again`], answered again, not an
//! error. A restarted simulator (a new `alive/sim` token) starts a new
//! stream: [`StateGate::reset`]. Dropped states that are plausible among
//! themselves form a candidate stream; one that lasts `reanchor_s` of its
//! own clock is taken as the vehicle's (a reconnect after a gap, an
//! estimator reset, or a gate anchored on a bad state): the stream that
//! persists wins, a burst does not.
//!
//! Pure: states in, verdicts out.

use rrtqx_common::geometry::Vec3;
use rrtqx_common::msg::VehicleState;

/// Why a state was dropped; `field` names the message field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Implausible {
    StampBackwards { last_s: f64, got_s: f64 },
    StampLeap { last_s: f64, got_s: f64 },
    SequenceRepeats { last: u64, got: u64 },
    PositionJump { jump_m: f64, reachable_m: f64 },
}

impl Implausible {
    /// The field that was implausible.
    pub fn field(&self) -> &'static str {
        match self {
            Implausible::StampBackwards { .. } | Implausible::StampLeap { .. } => "stamp_s",
            Implausible::SequenceRepeats { .. } => "seq",
            Implausible::PositionJump { .. } => "p_world",
        }
    }
    fn index(&self) -> usize {
        match self {
            Implausible::StampBackwards { .. } | Implausible::StampLeap { .. } => 0,
            Implausible::SequenceRepeats { .. } => 1,
            Implausible::PositionJump { .. } => 2,
        }
    }
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Implausible::StampBackwards { last_s, got_s } => {
                write!(f, "stamp_s {got_s:.3} s is not after the last, {last_s:.3} s")
            }
            Implausible::StampLeap { last_s, got_s } => {
                write!(f, "stamp_s {got_s:.3} s leaps {:.3} s past the last", got_s - last_s)
            }
            Implausible::SequenceRepeats { last, got } => {
                write!(f, "seq {got} does not advance on the last, {last}")
            }
            Implausible::PositionJump { jump_m, reachable_m } => write!(
                f,
                "p_world jumped {jump_m:.2} m where the vehicle can fly {reachable_m:.2} m"
            ),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// The vehicle's next state.
    Accept,
    /// The last state again (a lockstep re-send): answer it again.
    Again,
    /// Dropped.
    Reject(Implausible),
}

/// Bounds of the gate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GateParams {
    /// The largest acceleration the vehicle can have (m/s²).
    pub max_accel_mps2: f64,
    /// Noise and rounding allowed on top (m).
    pub slack_m: f64,
    /// The largest step of the vehicle's clock from one state to the next (s).
    pub max_stamp_step_s: f64,
    /// A candidate stream this long (its clock) is taken (s).
    pub reanchor_s: f64,
}

impl Default for GateParams {
    fn default() -> Self {
        // A 0.73 kg quadrotor at full thrust has ~2 g to spare; 4 g with
        // wind and noise leaves room. At 125 Hz, 0.2 s is 25 states lost.
        GateParams { max_accel_mps2: 40.0, slack_m: 0.1, max_stamp_step_s: 0.2, reanchor_s: 0.25 }
    }
}

#[derive(Clone, Copy, Debug)]
struct Anchor {
    seq: u64,
    stamp_s: f64,
    p_world: Vec3,
    v_world: Vec3,
}

impl Anchor {
    fn of(s: &VehicleState) -> Anchor {
        Anchor {
            seq: s.seq,
            stamp_s: s.stamp_s,
            p_world: Vec3::from(s.p_world),
            v_world: Vec3::from(s.v_world),
        }
    }
}

#[derive(Clone, Debug, Default)]
pub struct StateGate {
    params: GateParams,
    last: Option<Anchor>,
    /// Dropped states plausible among themselves: the first and the latest.
    candidate: Option<(Anchor, Anchor)>,
    rejected: [u64; 3],
    reanchored: u64,
}

impl StateGate {
    pub fn new(params: GateParams) -> StateGate {
        StateGate { params, ..Default::default() }
    }

    /// Can `next` follow `last`?
    fn judge(&self, last: &Anchor, next: &Anchor) -> Option<Implausible> {
        let dt = next.stamp_s - last.stamp_s;
        // A clock that stands still (a paused simulator, an autopilot that
        // repeats a message with a new sequence) is not going backwards.
        if dt < 0.0 {
            return Some(Implausible::StampBackwards { last_s: last.stamp_s, got_s: next.stamp_s });
        }
        if dt > self.params.max_stamp_step_s {
            return Some(Implausible::StampLeap { last_s: last.stamp_s, got_s: next.stamp_s });
        }
        if next.seq <= last.seq {
            return Some(Implausible::SequenceRepeats { last: last.seq, got: next.seq });
        }
        let speed = last.v_world.norm().max(next.v_world.norm());
        let reachable_m =
            speed * dt + 0.5 * self.params.max_accel_mps2 * dt * dt + self.params.slack_m;
        let jump_m = (next.p_world - last.p_world).norm();
        (jump_m > reachable_m).then_some(Implausible::PositionJump { jump_m, reachable_m })
    }

    /// Judge `s` against the last accepted state; an accepted one becomes
    /// the last.
    pub fn check(&mut self, s: &VehicleState) -> Verdict {
        let next = Anchor::of(s);
        let Some(last) = self.last else {
            self.last = Some(next);
            return Verdict::Accept;
        };
        if s.seq == last.seq && s.stamp_s == last.stamp_s {
            return Verdict::Again;
        }
        let Some(problem) = self.judge(&last, &next) else {
            self.candidate = None;
            self.last = Some(next);
            return Verdict::Accept;
        };
        let candidate = match self.candidate {
            Some((first, latest)) if self.judge(&latest, &next).is_none() => (first, next),
            _ => (next, next),
        };
        if candidate.1.stamp_s - candidate.0.stamp_s >= self.params.reanchor_s {
            self.candidate = None;
            self.reanchored += 1;
            self.last = Some(next);
            return Verdict::Accept;
        }
        self.candidate = Some(candidate);
        self.rejected[problem.index()] += 1;
        Verdict::Reject(problem)
    }

    /// A new stream (a restarted simulator): forget the last state.
    pub fn reset(&mut self) {
        self.last = None;
        self.candidate = None;
    }

    /// States dropped so far, by field: `stamp_s`, `seq`, `p_world`.
    pub fn rejected(&self) -> [(&'static str, u64); 3] {
        [("stamp_s", self.rejected[0]), ("seq", self.rejected[1]), ("p_world", self.rejected[2])]
    }

    /// Times a candidate stream was taken as the vehicle's.
    pub fn reanchored(&self) -> u64 {
        self.reanchored
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64, t: f64, x: f64, vx: f64) -> VehicleState {
        VehicleState {
            seq,
            stamp_s: t,
            p_world: [x, 0.0, 1.0],
            v_world: [vx, 0.0, 0.0],
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            omega_body: [0.0; 3],
            armed: true,
            landed: false,
            offboard_loss: false,
            battery: 1.0,
        }
    }

    #[test]
    fn a_flown_track_passes_and_a_resend_is_again() {
        let mut g = StateGate::new(GateParams::default());
        // 2 m/s, accelerating at 10 m/s², at 125 Hz.
        let (mut x, mut v) = (0.0, 2.0);
        for k in 0..500u64 {
            let t = k as f64 * 0.008;
            assert_eq!(g.check(&state(k, t, x, v)), Verdict::Accept, "state {k}");
            x += v * 0.008 + 0.5 * 10.0 * 0.008 * 0.008;
            v += 10.0 * 0.008;
        }
        assert_eq!(g.check(&state(499, 499.0 * 0.008, 0.0, 0.0)), Verdict::Again);
        assert_eq!(g.rejected().iter().map(|(_, n)| n).sum::<u64>(), 0);
    }

    #[test]
    fn backwards_stamps_repeated_sequences_and_jumps_are_dropped_by_field() {
        let mut g = StateGate::new(GateParams::default());
        assert_eq!(g.check(&state(10, 1.0, 0.0, 0.0)), Verdict::Accept);
        let Verdict::Reject(r) = g.check(&state(11, 0.9, 0.0, 0.0)) else { panic!() };
        assert_eq!(r.field(), "stamp_s");
        let Verdict::Reject(r) = g.check(&state(10, 1.008, 0.0, 0.0)) else { panic!() };
        assert_eq!(r.field(), "seq");
        // The clock standing still, the sequence advancing: a re-send.
        assert_eq!(g.check(&state(11, 1.0, 0.0, 0.0)), Verdict::Accept);
        let Verdict::Reject(r) = g.check(&state(12, 1.0, 0.5, 0.0)) else { panic!() };
        assert_eq!(r.field(), "p_world", "no time to move in");
        let Verdict::Reject(r) = g.check(&state(12, 1.008, 3.0, 0.0)) else { panic!() };
        assert_eq!(r.field(), "p_world");
        assert!(r.to_string().contains("jumped 3.00 m"), "{r}");
        // The real next state still passes: the anchor did not move.
        assert_eq!(g.check(&state(13, 1.016, 0.01, 0.5)), Verdict::Accept);
        assert_eq!(g.rejected(), [("stamp_s", 1), ("seq", 1), ("p_world", 2)]);
    }

    #[test]
    fn a_forged_future_state_cannot_make_the_real_stream_look_old() {
        let mut g = StateGate::new(GateParams::default());
        g.check(&state(0, 0.0, 0.0, 0.0));
        let Verdict::Reject(r) = g.check(&state(u64::MAX / 2, 1.0e4, 3.0, 0.0)) else { panic!() };
        assert!(matches!(r, Implausible::StampLeap { .. }), "{r:?}");
        for k in 1..200u64 {
            assert_eq!(g.check(&state(k, k as f64 * 0.008, 0.0, 0.0)), Verdict::Accept);
            // Garbage between the real states: each dropped, none taken.
            let junk = state(k * 7919 % 1000, (k * 104_729 % 1000) as f64, 5.0, 0.0);
            assert!(!matches!(g.check(&junk), Verdict::Accept), "{junk:?}");
        }
        assert_eq!(g.reanchored(), 0);
    }

    #[test]
    fn a_reset_starts_a_new_stream_and_a_stream_that_keeps_jumping_is_taken() {
        let mut g = StateGate::new(GateParams::default());
        g.check(&state(500, 4.0, 2.0, 0.0));
        // A restarted sim: seq and stamp from zero, elsewhere.
        assert!(matches!(g.check(&state(0, 0.0, 0.0, 0.0)), Verdict::Reject(_)));
        g.reset();
        assert_eq!(g.check(&state(0, 0.0, 0.0, 0.0)), Verdict::Accept);
        // An estimator reset moves the vehicle 20 m for good: dropped for
        // 0.25 s of its clock, then taken.
        let mut k = 1;
        while matches!(g.check(&state(k, k as f64 * 0.008, 20.0, 0.0)), Verdict::Reject(_)) {
            k += 1;
            assert!(k < 100, "never re-anchored");
        }
        assert!((k as f64 * 0.008 - 0.258).abs() < 0.01, "re-anchored after {k} states");
        assert_eq!(g.reanchored(), 1);
        assert_eq!(g.check(&state(k + 1, (k + 1) as f64 * 0.008, 20.0, 0.0)), Verdict::Accept);
    }
}
