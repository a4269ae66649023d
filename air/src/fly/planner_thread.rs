//! The planner thread (real time): [`PlannerWork`] on wall-clock budgets,
//! between messages from the nav service, the map and the control thread.
//! In lockstep the control thread drives the same work itself.

use super::planner_work::{PlannerMsg, PlannerSink, PlannerWork};
use super::vehicle_clock::VehicleClock;
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};

pub fn run<S: PlannerSink>(
    mut work: PlannerWork<S>,
    step: Duration,
    clock: VehicleClock,
    rx: Receiver<PlannerMsg>,
) {
    loop {
        // Work to do: drain without waiting; idle: wait for a message.
        let msg = if work.busy() {
            match rx.try_recv() {
                Ok(m) => Some(m),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => return,
            }
        } else {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(m) => Some(m),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => return,
            }
        };
        if let Some(m) = msg {
            if work.handle(m, clock.now_s()) {
                continue;
            }
        }
        work.work(clock.now_s(), Instant::now() + step);
    }
}
