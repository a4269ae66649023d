//! Planner tuning ([`PlannerConfig`]) and the caller-supplied work budget
//! ([`Budget`]) that bounds one anytime [`step`](super::Rrtx::step).
//!
//! The planner never reads a clock: a time budget is a closure the caller
//! writes around its own clock (`|_| Instant::now() >= deadline`).

/// Tuning of the RRTˣ replanner. All distances in metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Saturation distance δ: the longest new edge, and the cap on the
    /// shrinking-ball radius.
    pub delta: f64,
    /// ε of ε-consistency: a node is re-propagated to its neighbours only when
    /// its cost-to-goal fell by more than this.
    pub epsilon: f64,
    /// γ of the shrinking ball `r = min(δ, γ (ln(1+n)/n)^(1/3))`. `None`:
    /// the paper's bound from the free volume, γ = γ_factor ·
    /// (2 (1 + 1/d))^(1/d) (μ(X_free)/ζ_d)^(1/d).
    pub gamma: Option<f64>,
    /// Multiplier on the paper's γ bound when `gamma` is `None` (the paper
    /// asks for strictly more than the bound).
    pub gamma_factor: f64,
    /// Probability that a sample is the robot's position. The tree is rooted
    /// at the goal, so biasing towards the robot is RRT's "goal bias".
    pub goal_bias: f64,
    /// Shortcut the returned waypoints (every shortcut segment is checked
    /// against the inflated map).
    pub shortcut: bool,
    /// Samples injected into the region freed by a removed or moved obstacle.
    pub inject_samples: usize,
    /// The robot advances its target node to the target's parent when closer
    /// than this.
    pub robot_reach: f64,
    /// The clearance floor (m) beyond the vehicle radius: every node and
    /// edge keeps vehicle radius + this + the kinodynamic margin, and the
    /// robot's own escape edge (see
    /// [`escape_requirement`](super::obstacles::escape_requirement)) never
    /// less than vehicle radius + this.
    pub min_clearance_m: f64,
    /// A moving obstacle is planned against as the volume it sweeps over
    /// this horizon (s) at its measured velocity. It must outlast the time
    /// between two sends of the obstacle and the time the vehicle takes to
    /// get out of its way (ARCHITECTURE.md: 1 s let lab-crossing's sphere
    /// catch a slowed vehicle at 3–4.5 cm over MAVLink under load).
    pub sweep_horizon_s: f64,
    /// Before the first path, grow a second tree from the robot and march
    /// the two greedily toward each other (RRT-Connect); the branch that
    /// meets the RRTˣ tree joins it as ordinary nodes.
    pub connect: bool,
    /// A seed tree this large without meeting the other is dropped and
    /// grown again: a map with no way through must not grow memory for
    /// ever.
    pub seed_max_nodes: usize,
    /// Once a path is known, the share of samples drawn from its informed
    /// set (the prolate spheroid with foci robot and goal and the path's
    /// cost as diameter: the only points that can shorten it). The rest
    /// stay uniform, so the tree keeps covering the space repairs need.
    pub informed_fraction: f64,
    /// Clearance (m) beyond the inflation that a corner the returned path's
    /// string pulling cuts keeps: the vehicle cuts the inside of a corner,
    /// toward the obstacle the corner wraps (1 cm let lab-tour seed 1 come
    /// to 4.4 cm).
    pub pull_slack_m: f64,
    /// Expansions allowed to the focused repair (`focus.rs`: after an event
    /// that cuts the robot's branch, A* from the robot finds its path, or
    /// proves it has none, before RRTˣ re-propagates the orphans), and
    /// never more than there are orphans; past them, or with 0, the event
    /// repairs as the paper does. The default is the flight's `max_nodes`,
    /// so the orphans' count is the cap: a search given up pays for itself
    /// and the repair (BENCHMARKS.md).
    pub focus_expansions: usize,
    /// The focused search's heuristic weight w ≥ 1: A* orders by
    /// g + w·h and closes each node once (weighted A*), so the path it
    /// hands over is at most w × the graph's shortest for a consistent
    /// heuristic (the old costs are one in practice) and the settling that
    /// follows restores the exact tree. 1.1 by default: on the lab's
    /// detours at 20 000 nodes it expands a quarter of the nodes that
    /// w = 1 does, for repaired paths 0.3–1 % longer on the forest and the
    /// maze and the same on the lab (BENCHMARKS.md). 1 = A* (still without
    /// reopening a node). A proof that the robot has no path visits the
    /// same nodes whatever w.
    pub focus_weight: f64,
    /// Expansions of the focused search after which a flood (no costs, no
    /// heap) first decides whether anything the robot's node reaches has a
    /// path: when nothing does, that proves the robot's node has none (at a
    /// third of the A*'s time per node; the targets near it are searched
    /// next, as without the flood); when something does, the A* goes on.
    /// The flood's nodes count against `focus_expansions`. 0 = no flood.
    pub focus_flood_after: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            delta: 1.0,
            epsilon: 1e-3,
            gamma: None,
            gamma_factor: 1.1,
            goal_bias: 0.1,
            shortcut: true,
            inject_samples: 24,
            robot_reach: 0.1,
            min_clearance_m: 0.05,
            sweep_horizon_s: 2.5,
            connect: true,
            seed_max_nodes: 20_000,
            informed_fraction: 0.0,
            pull_slack_m: 0.02,
            focus_expansions: 20_000,
            focus_weight: 1.1,
            focus_flood_after: 500,
        }
    }
}

impl PlannerConfig {
    /// Defaults with δ scaled to the arena: a tenth of its largest extent,
    /// clamped to [0.5, 4] m.
    pub fn for_arena(arena: &rrtqx_common::geometry::Arena) -> Self {
        let extent = (0..3).map(|i| arena.max[i] - arena.min[i]).fold(0.0, f64::max);
        PlannerConfig { delta: (0.1 * extent).clamp(0.5, 4.0), ..Default::default() }
    }

    /// The first invalid field and why, if any.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.delta) {
            return Err(format!("delta must be positive, got {}", self.delta));
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(format!("epsilon must be non-negative, got {}", self.epsilon));
        }
        if let Some(g) = self.gamma {
            if !pos(g) {
                return Err(format!("gamma must be positive, got {g}"));
            }
        }
        if !pos(self.gamma_factor) {
            return Err(format!("gamma_factor must be positive, got {}", self.gamma_factor));
        }
        if !(0.0..=1.0).contains(&self.goal_bias) {
            return Err(format!("goal_bias must be in [0, 1], got {}", self.goal_bias));
        }
        if !(self.robot_reach.is_finite() && self.robot_reach >= 0.0) {
            return Err(format!("robot_reach must be non-negative, got {}", self.robot_reach));
        }
        if !(self.min_clearance_m.is_finite() && self.min_clearance_m >= 0.0) {
            return Err(format!(
                "min_clearance_m must be non-negative, got {}",
                self.min_clearance_m
            ));
        }
        if !(0.0..=1.0).contains(&self.informed_fraction) {
            return Err(format!(
                "informed_fraction must be in [0, 1], got {}",
                self.informed_fraction
            ));
        }
        if !(self.pull_slack_m.is_finite() && self.pull_slack_m >= 0.0) {
            return Err(format!("pull_slack_m must be non-negative, got {}", self.pull_slack_m));
        }
        if !(self.focus_weight.is_finite() && self.focus_weight >= 1.0) {
            return Err(format!("focus_weight must be at least 1, got {}", self.focus_weight));
        }
        if self.seed_max_nodes == 0 {
            return Err("seed_max_nodes must be positive".into());
        }
        if !(self.sweep_horizon_s.is_finite() && self.sweep_horizon_s >= 0.0) {
            return Err(format!(
                "sweep_horizon_s must be non-negative, got {}",
                self.sweep_horizon_s
            ));
        }
        Ok(())
    }
}

/// What a [`Budget`] sees before each iteration of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepProgress {
    /// Iterations (samples) done so far in this step.
    pub iterations: usize,
    /// Nodes in the tree.
    pub nodes: usize,
    /// Is a robot → goal path known?
    pub has_path: bool,
}

/// Bounds the work of one [`step`](super::Rrtx::step): asked before every
/// iteration, `true` stops the step.
pub trait Budget {
    fn exhausted(&mut self, progress: &StepProgress) -> bool;
}

/// Any `FnMut(&StepProgress) -> bool` is a budget (e.g. a deadline check).
impl<F: FnMut(&StepProgress) -> bool> Budget for F {
    fn exhausted(&mut self, progress: &StepProgress) -> bool {
        self(progress)
    }
}

/// A fixed number of iterations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Iterations(pub usize);

impl Budget for Iterations {
    fn exhausted(&mut self, progress: &StepProgress) -> bool {
        progress.iterations >= self.0
    }
}

/// Grow until the tree holds this many nodes (or `max_iterations` ran).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UntilNodes {
    pub nodes: usize,
    pub max_iterations: usize,
}

impl Budget for UntilNodes {
    fn exhausted(&mut self, progress: &StepProgress) -> bool {
        progress.nodes >= self.nodes || progress.iterations >= self.max_iterations
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    pub iterations: usize,
    pub nodes_added: usize,
    pub nodes: usize,
    /// Cost of the best robot → goal path after the step (tree cost, before
    /// shortcutting), `None` when there is no path.
    pub cost: Option<f64>,
}
