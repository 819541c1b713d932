//! Collision-free motion for the robot: collision model, planner, time parameterisation.
//!
//! - [`CollisionWorld`]: the robot's capsules and finger boxes against scene obstacles and
//!   themselves, with a held object that moves with the hand; `is_free(q)` for planners,
//!   `check(q)` for a named [`Contact`].
//! - [`Planner`]: RRT-Connect joint→joint and joint→pose, shortcut smoothing, and
//!   straight-line Cartesian motion (`move_linear`).
//! - [`Trajectory`]: a path timed within the joints' velocity and acceleration limits;
//!   `sample(t)` gives positions and velocities.
//!
//! `robot` is f64 nalgebra; parry (f32 glam) is reached only through [`convert`].

pub mod collision;
pub mod convert;
pub mod geometry;

pub use collision::{
    CollisionError, CollisionWorld, Contact, ContactKind, Obstacle, ObstacleShape,
};
