//! The dynamic RRTˣ replanner (Otte & Frazzoli, IJRR 2016) in 3-D position
//! space. Pure: no threads, no clocks — the caller supplies budgets
//! ([`Budget`]) and the robot's position; obstacle events are method calls.
//!
//! - [`config`]: tuning and budgets;
//! - [`obstacles`]: the inflated obstacle map (parry BVH + exact tests);
//! - [`goal_cap`]: nothing inflated past the goal;
//! - [`graph`]: nodes, tree and neighbour sets;
//! - [`queue`]: the `(min(g, lmc), g)` inconsistency queue;
//! - [`rrtx`]: the growth loop, UpdateLMC, Rewire, ReduceInconsistency;
//! - `events`: obstacle add / remove / move, margin changes;
//! - `dead`: nodes an obstacle covers, out of the kd-tree until freed;
//! - `focus`: after an event that cuts the robot's branch, its new path
//!   found first by A* from the robot (the orphans' old costs as heuristic);
//! - `robot`: the robot's node; `path`: path extraction and views;
//! - `connect`: before the first path, a tree from the robot that meets
//!   the RRTˣ tree greedily (RRT-Connect) and joins it;
//! - `informed`: once a path is known, samples from the set that could
//!   still shorten it (the robot–goal prolate spheroid).
//!
//! A new goal means a new tree: construct a new [`Rrtx`].

pub mod config;
mod connect;
mod dead;
pub mod error;
mod events;
mod focus;
pub mod goal_cap;
pub mod graph;
mod informed;
pub mod obstacles;
mod path;
pub mod queue;
mod robot;
pub mod rrtx;

pub use config::{Budget, Iterations, PlannerConfig, StepProgress, StepReport, UntilNodes};
pub use error::PlanError;
pub use events::MAX_PENDING_EVENTS;
pub use focus::{FocusOutcome, FocusReport};
pub use path::{polyline_length, NodeInfo, PlannedPath};
pub use rrtx::Rrtx;
