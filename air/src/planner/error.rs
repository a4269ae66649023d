//! [`PlanError`]: why a planner could not be constructed.

/// A planning problem that cannot be posed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("invalid planner config: {0}")]
    Config(String),
    #[error("vehicle radius plus margin must be finite and non-negative, got {0}")]
    Inflation(f64),
    #[error("{what} {p:?} is not inside the arena with {inflation} m clearance")]
    OutsideArena { what: &'static str, p: [f64; 3], inflation: f64 },
    #[error("{what} {p:?} is inside inflated obstacle '{id}'")]
    InObstacle { what: &'static str, p: [f64; 3], id: String },
    #[error("obstacle '{0}' has an invalid shape")]
    BadObstacle(String),
    #[error("duplicate obstacle id '{0}'")]
    DuplicateObstacle(String),
}
