//! The `mavlink` backend: PX4, ArduPilot or `rrtqx-sim --mavlink` over a
//! MAVLink link. The protocol is the pure [`agent::Agent`]; this file only
//! moves its messages: a reader thread feeds it what arrives, a 50 Hz timer
//! thread runs its timers (in lockstep, the reader runs them at each state,
//! on the vehicle's clock: [`TimerClock`]), and set-points go out from the
//! control thread.
//!
//! ArduPilot note: ArduPilot copter reads SET_ATTITUDE_TARGET's `thrust` as
//! a thrust (not a climb rate) only with `GUID_OPTIONS` bit 3 set; set it
//! before flying rrtqx in GUIDED_NOGPS.

pub mod agent;
mod clock;
mod params;

pub use clock::TimerClock;
pub use params::MavlinkParams;

use super::{EventSink, StateSink, VehicleError, VehicleInterface};
use agent::Agent;
use clock::AgentClock;
use rrtqx_common::mavlink_link::{MavAddress, MavCounters, MavLink};
use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

pub struct MavlinkVehicle {
    link: Arc<MavLink>,
    agent: Arc<Mutex<Agent>>,
    clock: Arc<AgentClock>,
    stop: Arc<AtomicBool>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn send_all(link: &MavLink, messages: Vec<mavlink::dialects::common::MavMessage>) {
    for m in messages {
        if let Err(e) = link.send(&m) {
            tracing::warn!(error = %e, "MAVLink send failed");
        }
    }
}

impl MavlinkVehicle {
    /// Open the link and start its threads (`tcpin` waits for a client).
    pub fn open(
        address: &MavAddress,
        params: MavlinkParams,
        timers: TimerClock,
        on_state: StateSink,
        on_event: EventSink,
    ) -> Result<MavlinkVehicle, VehicleError> {
        let link = Arc::new(
            MavLink::open(address, params.system_id, params.component_id)
                .map_err(|e| VehicleError::Link(format!("MAVLink {address}: {e}")))?,
        );
        let clock = Arc::new(AgentClock::new(
            timers,
            Duration::from_secs_f64(params.heartbeat_lost_s.max(10.0)),
        ));
        let agent = Arc::new(Mutex::new(Agent::new(params)));
        let stop = Arc::new(AtomicBool::new(false));
        let on_event = Arc::new(on_event);
        {
            let (link, agent, clock, stop, on_event) =
                (link.clone(), agent.clone(), clock.clone(), stop.clone(), on_event.clone());
            std::thread::Builder::new()
                .name("mavlink-rx".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let Some(r) = link.recv() else { continue };
                        let (incoming, out, events) = {
                            let mut a = lock(&agent);
                            let incoming = a.on_message(&r.header, &r.message, clock.now_s());
                            if let Some(s) = &incoming.state {
                                let now = clock.on_state(s.stamp_s);
                                if clock.kind() == TimerClock::Vehicle {
                                    a.poll_protocol(now);
                                }
                            }
                            (incoming, a.take_outbox(), a.take_events())
                        };
                        if incoming.new_peer {
                            if let Some(from) = r.from {
                                link.set_peer(from);
                            }
                            tracing::info!(
                                system = r.header.system_id,
                                from = ?r.from,
                                firmware = ?lock(&agent).firmware(),
                                "autopilot found"
                            );
                        }
                        // What the state made us send goes out before the
                        // state's answer: a lockstep simulator applies both
                        // at the same step.
                        send_all(&link, out);
                        events.into_iter().for_each(|e| on_event(e));
                        if let Some(s) = incoming.state {
                            on_state(s);
                        }
                    }
                })
                .map_err(|e| VehicleError::Link(e.to_string()))?;
        }
        {
            let (link, agent, clock, stop) =
                (link.clone(), agent.clone(), clock.clone(), stop.clone());
            std::thread::Builder::new()
                .name("mavlink-timer".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let (out, events) = {
                            let mut a = lock(&agent);
                            a.poll_heartbeat(clock.wall_s());
                            if let Some(now) = clock.timer_now_s() {
                                a.poll_protocol(now);
                            }
                            (a.take_outbox(), a.take_events())
                        };
                        send_all(&link, out);
                        events.into_iter().for_each(|e| on_event(e));
                        std::thread::sleep(Duration::from_millis(20));
                    }
                })
                .map_err(|e| VehicleError::Link(e.to_string()))?;
        }
        Ok(MavlinkVehicle { link, agent, clock, stop })
    }

    pub fn counters(&self) -> &MavCounters {
        &self.link.counters
    }
}

impl Drop for MavlinkVehicle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl VehicleInterface for MavlinkVehicle {
    fn send_setpoint(&self, setpoint: &AttitudeThrust) -> Result<(), VehicleError> {
        let m = lock(&self.agent).setpoint(setpoint);
        self.link.send(&m).map_err(|e| VehicleError::Link(e.to_string()))
    }
    fn send_command(&self, command: VehicleCommand) -> Result<(), VehicleError> {
        let out = {
            let mut a = lock(&self.agent);
            a.command(command, self.clock.now_s());
            a.take_outbox()
        };
        send_all(&self.link, out);
        Ok(())
    }
    fn answer_idle(&self, state: &VehicleState) -> Result<(), VehicleError> {
        let m = lock(&self.agent).idle_answer(state.stamp_s);
        self.link.send(&m).map_err(|e| VehicleError::Link(e.to_string()))
    }
    fn name(&self) -> &'static str {
        "mavlink"
    }
    fn figures(&self) -> String {
        let c = &self.link.counters;
        let a = lock(&self.agent).counters.clone();
        format!(
            "MAVLink: {} frames in ({} B), {} B out, ignored: {} garbage, {} MAVLink 1, {} from other systems, {} from other components, {} unsupported; {} states, {} set-points, {} commands",
            MavCounters::get(&c.frames),
            MavCounters::get(&c.bytes_in),
            MavCounters::get(&c.bytes_out),
            MavCounters::get(&c.garbage),
            MavCounters::get(&c.mavlink1_frames),
            a.other_systems,
            a.other_components,
            a.unsupported_frames,
            a.states,
            a.setpoints,
            a.commands_sent
        )
    }
}
