//! The planner facade the interpreter calls: joint→joint, joint→pose and Cartesian lines,
//! each returning a smoothed, validated, time-parameterised [`PlannedPath`].

use std::time::Instant;

use super::collision::{CollisionWorld, Contact};
use super::linear::{LinearFailure, LinearOptions, linear_path};
use super::rrt::{RrtOptions, edge_free, rrt_connect};
use super::smoothing::shortcut;
use super::trajectory::Trajectory;
use crate::robot::{Ik, IkError, IkOptions, JointConfig, Pose, RobotError};

/// Everything a planning query can be tuned with.
#[derive(Debug, Clone)]
pub struct PlannerOptions {
    /// RRT-Connect parameters (its `resolution` is also the edge resolution everywhere).
    pub rrt: RrtOptions,
    /// IK for pose goals and Cartesian lines.
    pub ik: IkOptions,
    /// Cartesian line steps.
    pub linear: LinearOptions,
    /// Random shortcut attempts after the search.
    pub shortcut_iterations: usize,
    /// IK solutions tried as goals of a pose query.
    pub goal_solutions: usize,
    /// Fraction (0, 1] of the velocity and acceleration limits used for timing.
    pub speed: f64,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        Self {
            rrt: RrtOptions::default(),
            ik: IkOptions::default(),
            linear: LinearOptions::default(),
            shortcut_iterations: 40,
            goal_solutions: 8,
            speed: 1.0,
        }
    }
}

/// Timings and effort of one query, microseconds.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PlanStats {
    /// IK for a pose goal.
    pub ik_us: f64,
    /// The search (or the Cartesian line).
    pub search_us: f64,
    /// Shortcut smoothing.
    pub smooth_us: f64,
    /// Everything, time parameterisation included.
    pub total_us: f64,
    /// RRT iterations (0 when the direct edge was free).
    pub iterations: usize,
    /// Tree nodes.
    pub nodes: usize,
    /// Waypoints before smoothing.
    pub raw_waypoints: usize,
}

/// A collision-free, timed motion.
#[derive(Debug, Clone)]
pub struct PlannedPath {
    /// Waypoints (start first); every edge between them is collision-free at the resolution.
    pub waypoints: Vec<JointConfig>,
    /// The timed motion through the waypoints.
    pub trajectory: Trajectory,
    /// Effort and timings.
    pub stats: PlanStats,
}

/// Why no motion was planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A configuration from the caller is malformed.
    #[error("bad configuration: {0}")]
    BadInput(#[from] RobotError),
    /// The start configuration is already in contact.
    #[error("the start configuration is in collision: {0}")]
    StartInCollision(Contact),
    /// The goal configuration is in contact.
    #[error("the goal configuration is in collision: {0}")]
    GoalInCollision(Contact),
    /// The goal pose has no IK solution.
    #[error("{0}")]
    Ik(IkError),
    /// The goal pose has IK solutions, but all are in collision.
    #[error("every IK solution for the goal pose is in collision (the first: {0})")]
    GoalPoseInCollision(Contact),
    /// The search gave up.
    #[error("no collision-free path found in {iterations} iterations")]
    NoPath {
        /// Iterations spent.
        iterations: usize,
    },
    /// A Cartesian line could not be followed.
    #[error("{}", describe_linear(.0))]
    Linear(LinearFailure),
}

fn describe_linear(f: &LinearFailure) -> String {
    match f {
        LinearFailure::Ik { fraction, error } => {
            format!(
                "the straight line leaves the workspace at {:.0} % ({error})",
                fraction * 100.0
            )
        }
        LinearFailure::Jump { fraction, jump } => format!(
            "the straight line needs a joint jump of {jump:.3} rad at {:.0} % (singularity or joint limit)",
            fraction * 100.0
        ),
        LinearFailure::Collision { fraction, contact } => match contact {
            Some(c) => format!(
                "the straight line collides at {:.0} %: {c}",
                fraction * 100.0
            ),
            None => format!("the straight line collides at {:.0} %", fraction * 100.0),
        },
    }
}

impl PlanError {
    /// Stable error code (`collision`, `ik-unreachable`, `no-path`, `bad-input`).
    pub fn code(&self) -> &'static str {
        match self {
            PlanError::BadInput(_) => "bad-input",
            PlanError::StartInCollision(_)
            | PlanError::GoalInCollision(_)
            | PlanError::GoalPoseInCollision(_) => "collision",
            PlanError::Ik(e) => e.code(),
            PlanError::NoPath { .. } => "no-path",
            PlanError::Linear(LinearFailure::Ik { .. }) => "ik-unreachable",
            PlanError::Linear(LinearFailure::Jump { .. }) => "no-path",
            PlanError::Linear(LinearFailure::Collision { .. }) => "collision",
        }
    }
}

/// Plans motions in one collision world.
#[derive(Debug, Clone)]
pub struct Planner<'w> {
    world: &'w CollisionWorld,
    options: PlannerOptions,
}

impl<'w> Planner<'w> {
    /// A planner for `world`.
    pub fn new(world: &'w CollisionWorld, options: PlannerOptions) -> Self {
        Self { world, options }
    }

    /// The options in use.
    pub fn options(&self) -> &PlannerOptions {
        &self.options
    }

    fn checked(&self, q: &JointConfig) -> Result<JointConfig, PlanError> {
        Ok(self.world.robot().check_joints(q.as_slice())?)
    }

    /// A collision-free motion from `start` to the configuration `goal`.
    pub fn plan(&self, start: &JointConfig, goal: &JointConfig) -> Result<PlannedPath, PlanError> {
        let t0 = Instant::now();
        let start = self.checked(start)?;
        let goal = self.checked(goal)?;
        if let Some(c) = self.world.check(&start) {
            return Err(PlanError::StartInCollision(c));
        }
        if let Some(c) = self.world.check(&goal) {
            return Err(PlanError::GoalInCollision(c));
        }
        self.search(t0, &start, &[goal], PlanStats::default())
    }

    /// A collision-free motion from `start` to any configuration putting the tip at `goal`
    /// (the IK solutions nearest `start` are tried as goals).
    pub fn plan_to_pose(&self, start: &JointConfig, goal: &Pose) -> Result<PlannedPath, PlanError> {
        let t0 = Instant::now();
        let start = self.checked(start)?;
        if let Some(c) = self.world.check(&start) {
            return Err(PlanError::StartInCollision(c));
        }
        let solutions = Ik::new(self.world.robot())
            .solutions(goal, &start, &self.options.ik, self.options.goal_solutions)
            .map_err(PlanError::Ik)?;
        let mut first_contact = None;
        let goals: Vec<JointConfig> = solutions
            .into_iter()
            .filter_map(|s| match self.world.check(&s.joints) {
                None => Some(s.joints),
                Some(c) => {
                    first_contact.get_or_insert(c);
                    None
                }
            })
            .collect();
        if goals.is_empty() {
            return Err(match first_contact {
                Some(c) => PlanError::GoalPoseInCollision(c),
                None => PlanError::NoPath { iterations: 0 },
            });
        }
        let stats = PlanStats {
            ik_us: t0.elapsed().as_secs_f64() * 1e6,
            ..PlanStats::default()
        };
        self.search(t0, &start, &goals, stats)
    }

    fn search(
        &self,
        t0: Instant,
        start: &JointConfig,
        goals: &[JointConfig],
        mut stats: PlanStats,
    ) -> Result<PlannedPath, PlanError> {
        let o = &self.options;
        let ts = Instant::now();
        let Some(found) = rrt_connect(self.world, start, goals, &o.rrt) else {
            return Err(PlanError::NoPath {
                iterations: o.rrt.max_iterations,
            });
        };
        stats.search_us = ts.elapsed().as_secs_f64() * 1e6;
        stats.iterations = found.iterations;
        stats.nodes = found.nodes;
        stats.raw_waypoints = found.path.len();
        let tm = Instant::now();
        let waypoints = shortcut(
            self.world,
            &found.path,
            o.shortcut_iterations,
            o.rrt.resolution,
            o.rrt.edge_pad,
            o.rrt.seed ^ 0x5107,
        );
        stats.smooth_us = tm.elapsed().as_secs_f64() * 1e6;
        let trajectory = Trajectory::from_path(&waypoints, self.world.robot().limits(), o.speed);
        stats.total_us = t0.elapsed().as_secs_f64() * 1e6;
        Ok(PlannedPath {
            waypoints,
            trajectory,
            stats,
        })
    }

    /// Move the tip along the straight line from its pose at `start` to `goal`.
    pub fn move_linear(&self, start: &JointConfig, goal: &Pose) -> Result<PlannedPath, PlanError> {
        let t0 = Instant::now();
        let start = self.checked(start)?;
        if let Some(c) = self.world.check(&start) {
            return Err(PlanError::StartInCollision(c));
        }
        let o = &self.options;
        let waypoints = linear_path(self.world, &start, goal, &o.linear, &o.ik, o.rrt.resolution)
            .map_err(PlanError::Linear)?;
        let search_us = t0.elapsed().as_secs_f64() * 1e6;
        let trajectory = Trajectory::from_path(&waypoints, self.world.robot().limits(), o.speed);
        Ok(PlannedPath {
            stats: PlanStats {
                search_us,
                total_us: t0.elapsed().as_secs_f64() * 1e6,
                raw_waypoints: waypoints.len(),
                ..PlanStats::default()
            },
            waypoints,
            trajectory,
        })
    }

    /// The first waypoint index whose outgoing edge is in collision when checked at
    /// `resolution`, with the contact found there; `None` when the path is valid.
    pub fn validate(
        &self,
        path: &[JointConfig],
        resolution: f64,
    ) -> Option<(usize, Option<Contact>)> {
        if let Some(first) = path.first()
            && let Some(c) = self.world.check(first)
        {
            return Some((0, Some(c)));
        }
        for (i, w) in path.windows(2).enumerate() {
            if !edge_free(
                self.world,
                w[0].as_slice(),
                w[1].as_slice(),
                resolution,
                0.0,
            ) {
                let span = (&w[1] - &w[0]).amax();
                let n = (span / resolution).ceil().max(1.0) as usize;
                let contact = (0..=n).find_map(|k| {
                    self.world
                        .check(&(&w[0] + (&w[1] - &w[0]) * (k as f64 / n as f64)))
                });
                return Some((i, contact));
            }
        }
        None
    }
}
