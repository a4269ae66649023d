//! PX4's flight modes as they travel in MAVLink's `HEARTBEAT.custom_mode`
//! (`main << 16 | sub << 24`), and ArduPilot's copter modes (the mode
//! number itself). Air decodes them; the sim, playing PX4, encodes them.

/// PX4 main modes (`px4_custom_mode.h`).
pub mod main {
    pub const MANUAL: u8 = 1;
    pub const ALTCTL: u8 = 2;
    pub const POSCTL: u8 = 3;
    pub const AUTO: u8 = 4;
    pub const ACRO: u8 = 5;
    pub const OFFBOARD: u8 = 6;
    pub const STABILIZED: u8 = 7;
}

/// PX4 AUTO sub-modes.
pub mod auto {
    pub const READY: u8 = 1;
    pub const TAKEOFF: u8 = 2;
    pub const LOITER: u8 = 3;
    pub const MISSION: u8 = 4;
    pub const RTL: u8 = 5;
    pub const LAND: u8 = 6;
}

/// ArduPilot copter's GUIDED_NOGPS: attitude + thrust from a companion.
pub const ARDUPILOT_GUIDED_NOGPS: u32 = 20;

/// `custom_mode` of a PX4 main / sub mode.
pub const fn custom_mode(main: u8, sub: u8) -> u32 {
    ((main as u32) << 16) | ((sub as u32) << 24)
}

/// PX4's OFFBOARD as `custom_mode`.
pub const OFFBOARD: u32 = custom_mode(main::OFFBOARD, 0);

/// The main mode of a PX4 `custom_mode`.
pub const fn main_mode(custom: u32) -> u8 {
    ((custom >> 16) & 0xff) as u8
}

/// The sub-mode of a PX4 `custom_mode`.
pub const fn sub_mode(custom: u32) -> u8 {
    ((custom >> 24) & 0xff) as u8
}

/// A PX4 mode's name as QGroundControl shows it, e.g. "OFFBOARD", "AUTO.LAND".
pub fn name(custom: u32) -> String {
    let main = match main_mode(custom) {
        main::MANUAL => "MANUAL",
        main::ALTCTL => "ALTCTL",
        main::POSCTL => "POSCTL",
        main::AUTO => "AUTO",
        main::ACRO => "ACRO",
        main::OFFBOARD => "OFFBOARD",
        main::STABILIZED => "STABILIZED",
        other => return format!("mode {other}/{}", sub_mode(custom)),
    };
    if main_mode(custom) != main::AUTO {
        return main.to_string();
    }
    let sub = match sub_mode(custom) {
        auto::READY => "READY",
        auto::TAKEOFF => "TAKEOFF",
        auto::LOITER => "LOITER",
        auto::MISSION => "MISSION",
        auto::RTL => "RTL",
        auto::LAND => "LAND",
        other => return format!("AUTO.{other}"),
    };
    format!("AUTO.{sub}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offboard_is_six_shifted_sixteen() {
        assert_eq!(OFFBOARD, 6 << 16);
        assert_eq!(custom_mode(main::AUTO, auto::LAND), (4 << 16) | (6 << 24));
        assert_eq!(main_mode(OFFBOARD), main::OFFBOARD);
        assert_eq!(name(OFFBOARD), "OFFBOARD");
        assert_eq!(name(custom_mode(main::AUTO, auto::LAND)), "AUTO.LAND");
        assert_eq!(name(custom_mode(9, 1)), "mode 9/1");
    }
}
