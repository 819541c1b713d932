//! Grounding and execution: a checked program becomes core operations, poses, IK
//! solutions and collision-free trajectories, carried out by a [`backend::Backend`].
//!
//! The interpreter keeps a [`belief::Belief`] (object poses as last perceived, the grasp
//! plan per object) that skills refine; pose expressions are evaluated against it when the
//! operation runs, so `current()` and `place_pose(x)` see the effect of earlier steps.

pub mod backend;
pub mod belief;
pub mod feedback;
pub mod frames;
pub mod geometry;
pub mod interp;
pub mod physics;
pub mod run;
pub mod value;

pub use backend::{Backend, KinematicBackend};
pub use feedback::{ErrorKind, ErrorSignal};
pub use interp::{Interpreter, RunTrace, StepStatus, StepTrace};
