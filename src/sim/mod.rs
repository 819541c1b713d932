//! The simulator: a scene in rapier with the Panda, and the task success checkers.
//!
//! - [`World`] builds a [`Scene`](crate::scene::Scene) into rapier (table, objects, the arm
//!   as kinematic links posed from forward kinematics, force-limited fingers) and steps it
//!   at 240 Hz: commands [`World::set_arm_target`] and [`World::set_gripper`], stepping
//!   [`World::step`] / [`World::run_for`] / [`World::settle`], queries of object poses,
//!   grasps and arm contacts, and [`World::snapshot`] / [`World::from_state`].
//! - [`tasks::Checker`] judges a run against VLATest's success predicates.
//! - [`catalog`] is the embedded object catalog; [`checks::scene_warnings`] lists what is
//!   physically odd about a scene (overlaps, floating objects, out of reach).
//!
//! Invariants: kinematics stays f64 nalgebra (from `robot`); rapier is f32 glam; every
//! conversion goes through [`crate::motion::convert`]. Deterministic: one thread, no
//! randomness, no hash-map iteration.

mod arm;
pub mod catalog;
pub mod checks;
mod contacts;
pub mod gripper;
pub mod shapes;
pub mod state;
pub mod tasks;
pub mod world;

pub use checks::{SceneWarning, WarningKind, scene_warnings};
pub use gripper::Gripper;
pub use state::{ObjectState, SimState};
pub use tasks::{Checker, Predicate, TaskReport, TaskSnapshot};
pub use world::{ArmContact, ArmContactEvent, ObjectMove, SettleReport, World, WorldOptions};

use crate::robot::RobotError;

/// Version of the simulation's behaviour: bumped when a change to the physics, the gripper
/// or the checkers changes what an episode does, so records of an earlier simulator are run
/// again instead of resumed. 1: kinematic pads; 2: force-limited fingers; 3: rolling
/// resistance (angular damping 5 s⁻¹ instead of 0.1).
pub const SIM_VERSION: u32 = 3;

/// Why a world could not be built, restored or commanded.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum SimError {
    /// The scene fails its own validation.
    #[error("the scene is invalid:\n{}", problems.iter().map(|p| format!("  - {p}")).collect::<Vec<_>>().join("\n"))]
    #[diagnostic(code(sim::scene), help("fix every listed field of the scene"))]
    InvalidScene {
        /// One sentence per problem.
        problems: Vec<String>,
    },
    /// A simulation option is out of range.
    #[error("{0}")]
    #[diagnostic(code(sim::options))]
    Options(String),
    /// Joint positions were rejected (length, NaN, limits).
    #[error(transparent)]
    #[diagnostic(code(sim::joints))]
    Joints(RobotError),
    /// A command value is NaN or infinite.
    #[error("{what} is not a finite number ({value})")]
    #[diagnostic(code(sim::not_finite))]
    NotFinite {
        /// What was given.
        what: String,
        /// The value.
        value: f64,
    },
    /// The scene names a robot of its own (`robot.urdf`): the simulator's gripper is the
    /// Franka Hand's (two force-limited fingers on prismatic joints, their pads, masses and
    /// reflected inertia), and the episode and the expert drive the Panda's TCP, so another
    /// arm cannot be simulated with the meaning a run claims.
    #[error(
        "the scene's robot.urdf `{urdf}` cannot be simulated: the simulator models the Panda with the Franka Hand only (its force-limited fingers, pads and inertia)"
    )]
    #[diagnostic(
        code(sim::unsupported_robot),
        help(
            "remove robot.urdf to run on the Panda; `plan`, `ground` and `render` use the scene's URDF"
        )
    )]
    UnsupportedRobot {
        /// The URDF path, resolved against the scene file's directory.
        urdf: String,
    },
    /// A saved state does not fit the scene or is malformed.
    #[error("the saved state cannot be restored:\n{}", problems.iter().map(|p| format!("  - {p}")).collect::<Vec<_>>().join("\n"))]
    #[diagnostic(
        code(sim::state),
        help("restore a state saved from a run of this very scene")
    )]
    State {
        /// One sentence per problem.
        problems: Vec<String>,
    },
}
