//! The `sim` backend: the simulated vehicle over Zenoh.

use super::{StateSink, VehicleError, VehicleInterface};
use rrtqx_common::link::{Link, Publisher, Qos, Subscription};
use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};

pub struct SimVehicle {
    setpoints: Publisher<AttitudeThrust>,
    commands: Publisher<VehicleCommand>,
    _states: Subscription,
}

impl SimVehicle {
    pub fn open(link: &Link, on_state: StateSink) -> Result<SimVehicle, VehicleError> {
        let keys = link.keys();
        let err = |e: rrtqx_common::link::LinkError| VehicleError::Link(e.to_string());
        Ok(SimVehicle {
            setpoints: link.publisher(&keys.vehicle_setpoint(), Qos::Control).map_err(err)?,
            commands: link.publisher(&keys.vehicle_command(), Qos::VehicleCommand).map_err(err)?,
            _states: link
                .subscribe::<VehicleState, _>(&keys.vehicle_state(), on_state)
                .map_err(err)?,
        })
    }
}

impl VehicleInterface for SimVehicle {
    fn send_setpoint(&self, setpoint: &AttitudeThrust) -> Result<(), VehicleError> {
        self.setpoints.put(setpoint).map_err(|e| VehicleError::Link(e.to_string()))
    }
    fn send_command(&self, command: VehicleCommand) -> Result<(), VehicleError> {
        self.commands.put(&command).map_err(|e| VehicleError::Link(e.to_string()))
    }
    fn answer_idle(&self, state: &VehicleState) -> Result<(), VehicleError> {
        // Motors at zero on the ground the vehicle stands on: what an idle
        // stack commands anyway.
        self.send_setpoint(&AttitudeThrust {
            seq: state.seq,
            stamp_s: state.stamp_s,
            q_world_from_body: state.q_world_from_body,
            thrust: 0.0,
        })
    }
    fn name(&self) -> &'static str {
        "sim"
    }
}
