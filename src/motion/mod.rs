//! Collision-free motion for the robot: collision model, planner, time parameterisation.
//!
//! - [`CollisionWorld`]: the robot's capsules and finger boxes against scene obstacles and
//!   themselves, with a held object that moves with the hand; `is_free(q)` is the fast
//!   boolean path for planners, `check(q)` returns a named [`Contact`]
//!   `{ link, other, kind, distance }`.
//! - [`Planner`]: `plan` (joint→joint), `plan_to_pose` (joint→pose, IK solutions as goals)
//!   by RRT-Connect with shortcut smoothing, and `move_linear` (a straight tip line for
//!   approach and retreat). Failures are [`PlanError`]s with stable codes (`collision`,
//!   `ik-unreachable`, `no-path`).
//! - [`Trajectory`]: the waypoints timed within the joints' velocity and acceleration limits;
//!   `sample(t)` gives positions, velocities and accelerations.
//!
//! Everything is deterministic for the seeds in [`PlannerOptions`]. Kinematics is f64
//! nalgebra; parry (f32 glam) is reached only through [`convert`].

pub mod bench;
pub mod collision;
pub mod convert;
pub mod geometry;
pub mod linear;
pub mod planner;
pub mod rrt;
pub mod scene;
pub mod smoothing;
pub mod trajectory;

pub use collision::{
    CollisionError, CollisionWorld, Contact, ContactKind, Obstacle, ObstacleShape,
};
pub use linear::{LinearFailure, LinearOptions};
pub use planner::{PlanError, PlanStats, PlannedPath, Planner, PlannerOptions};
pub use rrt::RrtOptions;
pub use trajectory::{Trajectory, TrajectoryPoint};
