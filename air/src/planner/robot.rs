//! The robot in the tree: its position and its target node v_bot (the node
//! it flies to; the path is robot → v_bot → parent → … → goal). The target
//! follows the vehicle along the tree, and a new one is found when the
//! robot's edge is invalidated or the target lost its path.

use super::graph::{INF, NONE};
use super::rrtx::Rrtx;
use rrtqx_common::geometry::Vec3;

impl Rrtx {
    /// The vehicle is at `p_world`: advance the target along the tree when it
    /// is reached, find a new one when the robot's edge is blocked or the
    /// target has no path, and repair up to the robot's key.
    pub fn update_robot(&mut self, p_world: Vec3) {
        self.pull_deferred();
        self.robot_world = p_world;
        let inflation = self.inflation();
        let mut moved = false;
        while self.robot != NONE {
            let t = self.graph.get(self.robot);
            let parent = self.graph.cost(self.robot).parent;
            if parent == NONE
                || self.graph.cost(self.robot).lmc == INF
                || (p_world - t.p_world).norm() > self.cfg.robot_reach
                || !self.obstacles.segment_free(
                    &p_world,
                    &self.graph.get(parent).p_world,
                    inflation,
                )
            {
                break;
            }
            self.robot = parent;
            moved = true;
        }
        if moved {
            self.reduce_inconsistency();
        }
        self.refresh_robot();
    }

    /// Is the straight flight from the robot to `p_world` free? The robot's
    /// own edge is checked with [`ObstacleStore::escape_free`]: when the
    /// vehicle is already inside the kinodynamic margin (it deviated, or the
    /// margin just grew) it may fly out — never closer to what it is near,
    /// never below the clearance floor — instead of holding "no path" for
    /// ever. Every other edge keeps the full inflation (capped at the
    /// goal's clearance, `goal_cap.rs`).
    ///
    /// [`ObstacleStore::escape_free`]: super::obstacles::ObstacleStore::escape_free
    pub fn is_robot_edge_free(&self, p_world: &Vec3) -> bool {
        self.obstacles.escape_free(&self.robot_world, p_world, self.inflation(), self.floor())
    }

    /// The robot's position as last reported.
    pub fn robot_world(&self) -> Vec3 {
        self.robot_world
    }

    /// The robot's target node, if any.
    pub fn robot_node(&self) -> Option<u32> {
        (self.robot != NONE).then_some(self.robot)
    }

    /// Keep the robot's target valid: when its edge is blocked or it has no
    /// path, pick the best reachable node near the robot.
    pub(crate) fn refresh_robot(&mut self) {
        let ok = self.robot != NONE
            && self.graph.cost(self.robot).lmc < INF
            && self.is_robot_edge_free(&self.graph.get(self.robot).p_world);
        if !ok && self.find_new_target() {
            self.reduce_inconsistency();
        }
    }

    /// How far from the robot a new target may be.
    pub(crate) fn target_radius(&self) -> f64 {
        2.0 * self.cfg.delta.max(self.r)
    }

    /// Find a new target: the node near the robot minimising
    /// |robot − u| + lmc(u) over free robot edges. Without one, keep a target
    /// the robot can still reach (its cost returns when the map reopens), or
    /// add the robot's position as a node. Returns whether the target changed.
    fn find_new_target(&mut self) -> bool {
        let inflation = self.inflation();
        let inside_margin = !self.obstacles.point_free(&self.robot_world, inflation);
        let p = self.robot_world;
        let mut region = std::mem::take(&mut self.region);
        self.within(&p, self.target_radius(), &mut region);
        let mut cands: Vec<(f64, u32)> = region
            .iter()
            .filter_map(|&u| {
                let lmc = self.graph.cost(u).lmc;
                (lmc < INF).then(|| ((p - self.graph.get(u).p_world).norm() + lmc, u))
            })
            .collect();
        cands.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let best = cands
            .iter()
            .find(|(_, u)| self.is_robot_edge_free(&self.graph.get(*u).p_world))
            .map(|&(_, u)| u);
        let old = self.robot;
        let reachable =
            |s: &Self, u: u32| u != NONE && s.is_robot_edge_free(&s.graph.get(u).p_world);
        self.robot = match best {
            Some(u) => u,
            None if reachable(self, old) => old,
            None => {
                // Reuse an unconnected node the robot can reach, else add one.
                let near =
                    region.iter().copied().filter(|&u| reachable(self, u)).min_by(|&a, &b| {
                        let da = (self.graph.get(a).p_world - p).norm();
                        let db = (self.graph.get(b).p_world - p).norm();
                        da.total_cmp(&db).then(a.cmp(&b))
                    });
                match near {
                    Some(u) if (self.graph.get(u).p_world - p).norm() < 1e-6 => u,
                    // A node inside the margin could never connect: no insert.
                    _ if !inside_margin => {
                        let (nearest, _) = self.nearest(&p);
                        self.r = self.ball_radius(self.graph.len());
                        match self.insert_node(p, nearest, true) {
                            Some(v) => {
                                self.rewire_new(v);
                                v
                            }
                            None => NONE,
                        }
                    }
                    Some(u) => u,
                    None => NONE,
                }
            }
        };
        self.region = region;
        self.robot != old
    }
}
