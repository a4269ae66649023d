//! The clock the MAVLink agent's protocol timers run on ([`TimerClock`]):
//! air's wall clock with a real autopilot, or in lockstep the vehicle's
//! own clock, read from the stamps of its states.
//!
//! The stamps arrive before the plausibility gate ([`crate::vehicle::state_gate`])
//! has judged them, so they are not taken as they come. The protocol time
//! moves on by the step from one state's stamp to the next, never
//! backwards and by at most [`MAX_STEP_S`] per state:
//! - a forged or garbled future stamp moves it by at most that much (taken
//!   raw, it would fire every acknowledgement timeout at once, and leave the
//!   real states that follow looking like the past, so that no timer fired
//!   again until the vehicle's clock caught up with the forgery);
//! - a restarted simulator, whose stamps begin again at 0, does not turn it
//!   back: its steps continue from where the last stream left off (taken
//!   raw, every deadline set before the restart would lie far ahead);
//! - a re-sent state (the same stamp), or a stamp a little behind the last
//!   (an autopilot sending both ODOMETRY and LOCAL_POSITION_NED, whose
//!   millisecond stamp trails), does not move it.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Which clock the agent's protocol timers (`Agent::poll_protocol`) run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimerClock {
    /// Air's wall clock, polled at 50 Hz: a real autopilot.
    Wall,
    /// The vehicle's clock, polled at every state (lockstep with a
    /// simulator): the arm-and-control sequence and the acknowledgement
    /// timeouts fire between the same two states on every run, however
    /// fast the machine. Only a link silent for longer than
    /// `heartbeat_lost_s` of wall time, and at least 10 s (a lockstep
    /// simulator waits for us; only a dead one goes quiet so long), moves
    /// the clock on by itself, to report the autopilot lost.
    Vehicle,
}

/// The most the protocol time moves on from one state to the next (s). A
/// lockstep simulator's states are one state period (8 ms) apart; a second
/// leaves room for any slower stream and bounds what a forgery can do.
pub const MAX_STEP_S: f64 = 1.0;

/// The protocol time on the vehicle's clock: the first state's stamp, then
/// the steps between stamps. A step ahead counts up to [`MAX_STEP_S`]; a
/// step back of at most that much (a re-send, or the millisecond stamp of a
/// LOCAL_POSITION_NED between two microsecond ODOMETRY stamps) counts
/// nothing and leaves the last stamp as it was; a step further back is a
/// new stream (a restarted simulator), which continues the time from where
/// it was. Kept as the last stamp plus an offset that only a clamped step
/// or a new stream changes, so on a well-behaved stream it is the stamp
/// exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
struct VehicleTime {
    last_stamp_s: f64,
    offset_s: f64,
}

impl VehicleTime {
    fn start(stamp_s: f64) -> Option<VehicleTime> {
        stamp_s.is_finite().then_some(VehicleTime { last_stamp_s: stamp_s, offset_s: 0.0 })
    }

    fn now_s(&self) -> f64 {
        self.last_stamp_s + self.offset_s
    }

    fn on_stamp(&mut self, stamp_s: f64) {
        if !stamp_s.is_finite() {
            return;
        }
        let step = stamp_s - self.last_stamp_s;
        if step > MAX_STEP_S {
            self.offset_s += MAX_STEP_S - step;
        } else if step < -MAX_STEP_S {
            self.offset_s -= step;
        } else if step <= 0.0 {
            return;
        }
        self.last_stamp_s = stamp_s;
    }
}

/// The agent's clock: the wall clock, or in lockstep the protocol time of
/// the vehicle's states (the wall clock until the first state).
pub struct AgentClock {
    kind: TimerClock,
    epoch: Instant,
    /// The vehicle's time and when its last state arrived.
    vehicle: Mutex<Option<(VehicleTime, Instant)>>,
    silent_after: Duration,
}

impl AgentClock {
    /// `silent_after`: how long a lockstep link may stay silent (wall time)
    /// before the clock moves on by itself.
    pub fn new(kind: TimerClock, silent_after: Duration) -> AgentClock {
        AgentClock { kind, epoch: Instant::now(), vehicle: Mutex::new(None), silent_after }
    }

    pub fn kind(&self) -> TimerClock {
        self.kind
    }

    pub fn wall_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// A state with `stamp_s` arrived: the protocol time it is at.
    pub fn on_state(&self, stamp_s: f64) -> f64 {
        let mut vehicle = lock(&self.vehicle);
        let now = Instant::now();
        match vehicle.as_mut() {
            Some((time, at)) => {
                time.on_stamp(stamp_s);
                *at = now;
            }
            None => *vehicle = VehicleTime::start(stamp_s).map(|t| (t, now)),
        }
        match (self.kind, vehicle.as_ref()) {
            (TimerClock::Vehicle, Some((time, _))) => time.now_s(),
            _ => self.wall_s(),
        }
    }

    /// The time of what happens now: a message, a command.
    pub fn now_s(&self) -> f64 {
        match (self.kind, *lock(&self.vehicle)) {
            (TimerClock::Vehicle, Some((time, _))) => time.now_s(),
            _ => self.wall_s(),
        }
    }

    /// The time the timer thread runs the protocol timers at, if it does.
    pub fn timer_now_s(&self) -> Option<f64> {
        match (self.kind, *lock(&self.vehicle)) {
            (TimerClock::Vehicle, Some((time, at))) => {
                let silent = at.elapsed();
                (silent > self.silent_after).then_some(time.now_s() + silent.as_secs_f64())
            }
            _ => Some(self.wall_s()),
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lockstep() -> AgentClock {
        AgentClock::new(TimerClock::Vehicle, Duration::from_secs(10))
    }

    /// The stamps of `n` states one period apart from `t0`.
    fn stream(clock: &AgentClock, t0: f64, n: usize) -> f64 {
        (0..n).map(|k| clock.on_state(t0 + 0.008 * k as f64)).last().unwrap()
    }

    #[test]
    fn a_lockstep_clock_is_the_vehicle_s_once_a_state_came() {
        let clock = lockstep();
        assert!(clock.now_s() < 1.0, "the wall clock until the first state");
        assert_eq!(clock.on_state(12.5), 12.5);
        assert_eq!(stream(&clock, 12.5, 126), 13.5);
        assert_eq!(clock.now_s(), 13.5);
        assert_eq!(clock.timer_now_s(), None, "the states drive the timers");
        // a re-send does not move it
        assert_eq!(clock.on_state(13.5), 13.5);
    }

    #[test]
    fn a_forged_future_stamp_moves_the_clock_by_one_step_at_most() {
        let clock = lockstep();
        let before = stream(&clock, 0.0, 100);
        let forged = clock.on_state(1.0e9);
        assert!((forged - before - MAX_STEP_S).abs() < 1e-6, "{before} → {forged}");
        // the real states that follow move it on again, one period each
        let after = stream(&clock, 0.8, 126);
        assert!((after - forged - 1.0).abs() < 1e-6, "{forged} → {after}");
    }

    #[test]
    fn a_restarted_stream_continues_the_clock_instead_of_turning_it_back() {
        let clock = lockstep();
        let before = stream(&clock, 0.0, 1000);
        assert!((before - 7.992).abs() < 1e-9);
        // the simulator restarts: its stamps begin again at 0
        assert_eq!(clock.on_state(0.0), before);
        let after = stream(&clock, 0.0, 126);
        assert!((after - before - 1.0).abs() < 1e-6, "{before} → {after}");
    }

    #[test]
    fn a_stamp_a_little_behind_the_last_does_not_move_the_clock() {
        let clock = lockstep();
        // ODOMETRY in µs and LOCAL_POSITION_NED in ms, interleaved
        let mut now = 0.0;
        for k in 0..1000 {
            let t = 10.0 + 0.008 * k as f64;
            now = clock.on_state(t + 0.000_4);
            clock.on_state(t);
        }
        assert_eq!(now, 10.0 + 0.008 * 999.0 + 0.000_4, "the µs stamps exactly, no drift");
        assert_eq!(clock.now_s(), now);
    }

    #[test]
    fn a_stamp_that_is_not_a_number_is_ignored() {
        let clock = lockstep();
        assert!(clock.on_state(f64::NAN) < 1.0, "no vehicle time yet: the wall clock");
        assert_eq!(clock.on_state(3.0), 3.0);
        assert_eq!(clock.on_state(f64::INFINITY), 3.0);
        assert_eq!(clock.on_state(3.008), 3.008);
    }

    #[test]
    fn with_a_real_autopilot_the_timers_run_on_the_wall_clock() {
        let clock = AgentClock::new(TimerClock::Wall, Duration::from_secs(10));
        let now = clock.on_state(5000.0);
        assert!(now < 1.0, "{now}");
        assert!(clock.now_s() < 1.0 && clock.timer_now_s().is_some_and(|t| t < 1.0));
    }
}
