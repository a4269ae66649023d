//! Which received MAVLink messages the simulated autopilot acts on, as PX4
//! does: those addressed to its system id (commands also to 0, the
//! broadcast), and only from the one flight stack it serves — the first
//! system that addresses it. A command or set-point that fails either test
//! is counted and dropped, so a stranger on the port can neither fly the
//! vehicle nor answer a lockstep state; messages that ask nothing of the
//! autopilot (heartbeats, telemetry) are dropped uncounted.

use mavlink::dialects::common::MavMessage;

#[derive(Clone, Debug)]
pub struct MavlinkGate {
    system_id: u8,
    controller: Option<u32>,
    /// Commands and set-points not addressed to us, or from another system.
    pub ignored: u64,
}

impl MavlinkGate {
    pub fn new(system_id: u8) -> MavlinkGate {
        MavlinkGate { system_id, controller: None, ignored: 0 }
    }

    /// Act on `msg`, received from system `sender`?
    pub fn admit(&mut self, sender: u32, msg: &MavMessage) -> bool {
        let ours = |target: u8, broadcast_ok: bool| {
            target == self.system_id || (broadcast_ok && target == 0)
        };
        let addressed = match msg {
            MavMessage::SET_ATTITUDE_TARGET(sp) => ours(sp.target_system, false),
            MavMessage::COMMAND_LONG(c) => ours(c.target_system, true),
            MavMessage::TIMESYNC(ts) => ours(ts.target_system, true),
            // Heartbeats and the rest ask nothing of us.
            _ => return false,
        };
        let admitted = addressed && *self.controller.get_or_insert(sender) == sender;
        if !admitted {
            self.ignored += 1;
        }
        admitted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_ATTITUDE_TARGET_DATA};

    fn setpoint(target_system: u8) -> MavMessage {
        MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            target_system,
            ..Default::default()
        })
    }

    #[test]
    fn only_the_first_system_that_addresses_us_is_obeyed() {
        let mut gate = MavlinkGate::new(1);
        assert!(!gate.admit(42, &setpoint(7)), "addressed to system 7");
        assert!(!gate.admit(42, &setpoint(0)), "a set-point is never broadcast");
        assert!(!gate.admit(42, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())));
        assert!(gate.admit(1, &setpoint(1)), "the flight stack");
        assert!(!gate.admit(42, &setpoint(1)), "a stranger, once we serve system 1");
        let broadcast = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA::default());
        assert!(gate.admit(1, &broadcast), "a broadcast command of our flight stack");
        assert!(!gate.admit(42, &broadcast));
        assert_eq!(gate.ignored, 4, "the heartbeat asks nothing and is not counted");
    }
}
