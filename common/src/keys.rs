//! The key-expression catalogue (../shared/DESIGN.md §3): every key lives
//! under `rrtqx/<vehicle-id>/`, so several vehicles share one Zenoh network.

/// A vehicle id that is safe inside a key expression.
#[derive(Debug, thiserror::Error)]
#[error("vehicle id '{0}' must be 1-64 characters of A-Z, a-z, 0-9, '_' or '-'")]
pub struct BadVehicleId(pub String);

/// The keys of one vehicle.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    vehicle_id: String,
    prefix: String,
}

/// Process roles that declare a liveliness token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Air,
    Ground,
    Sim,
}

impl Role {
    pub fn as_str(&self) -> &'static str {
        match self {
            Role::Air => "air",
            Role::Ground => "ground",
            Role::Sim => "sim",
        }
    }
}

impl Keys {
    pub fn new(vehicle_id: &str) -> Result<Keys, BadVehicleId> {
        let ok = !vehicle_id.is_empty()
            && vehicle_id.len() <= 64
            && vehicle_id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err(BadVehicleId(vehicle_id.to_string()));
        }
        Ok(Keys { vehicle_id: vehicle_id.to_string(), prefix: format!("rrtqx/{vehicle_id}") })
    }
    pub fn vehicle_id(&self) -> &str {
        &self.vehicle_id
    }
    fn key(&self, suffix: &str) -> String {
        format!("{}/{}", self.prefix, suffix)
    }
    pub fn nav(&self) -> String {
        self.key("nav")
    }
    pub fn map_edit(&self) -> String {
        self.key("map/edit")
    }
    pub fn map_tracked(&self) -> String {
        self.key("map/tracked")
    }
    pub fn map_state(&self) -> String {
        self.key("map/state")
    }
    pub fn vehicle_state(&self) -> String {
        self.key("vehicle/state")
    }
    pub fn vehicle_setpoint(&self) -> String {
        self.key("vehicle/setpoint")
    }
    pub fn vehicle_command(&self) -> String {
        self.key("vehicle/command")
    }
    pub fn status(&self) -> String {
        self.key("status")
    }
    pub fn plan(&self) -> String {
        self.key("plan")
    }
    pub fn tree(&self) -> String {
        self.key("tree")
    }
    pub fn learning(&self) -> String {
        self.key("learning")
    }
    pub fn learning_weights(&self) -> String {
        self.key("learning/weights")
    }
    /// Ground → air: [`Release`](crate::msg::Release) of a held status.
    pub fn pace(&self) -> String {
        self.key("pace")
    }
    /// Every key of this vehicle (`rrtqx/<id>/**`), for traffic accounting.
    pub fn all(&self) -> String {
        self.key("**")
    }
    pub fn alive(&self, role: Role) -> String {
        self.key(&format!("alive/{}", role.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_under_the_vehicle() {
        let k = Keys::new("uav1").unwrap();
        assert_eq!(k.vehicle_state(), "rrtqx/uav1/vehicle/state");
        assert_eq!(k.alive(Role::Ground), "rrtqx/uav1/alive/ground");
        assert_eq!(k.map_edit(), "rrtqx/uav1/map/edit");
    }

    #[test]
    fn rejects_ids_that_break_key_expressions() {
        for bad in ["", "a/b", "*", "uav 1", "$x"] {
            assert!(Keys::new(bad).is_err(), "{bad}");
        }
    }
}
