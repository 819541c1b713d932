//! Runtime feedback for a VLM: the error signal of the first failure.

use serde::Serialize;

/// What went wrong at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorKind {
    /// No joint configuration reaches a target pose.
    IkUnreachable,
    /// No collision-free motion was found.
    NoPath,
    /// The arm would hit (or hit) something.
    Collision,
    /// The fingers closed without holding the object.
    GraspMissed,
    /// The object slid in the grasp.
    GraspSlipped,
    /// The object fell out of the gripper.
    ObjectDropped,
    /// The object was released away from the target region.
    PlacementMisaligned,
    /// The task's success checker is not satisfied at the end.
    TaskNotMet,
    /// A step needs something the world does not offer (an object to place while holding nothing…).
    InvalidState,
}

impl ErrorKind {
    /// The stable spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::IkUnreachable => "ik-unreachable",
            ErrorKind::NoPath => "no-path",
            ErrorKind::Collision => "collision",
            ErrorKind::GraspMissed => "grasp-missed",
            ErrorKind::GraspSlipped => "grasp-slipped",
            ErrorKind::ObjectDropped => "object-dropped",
            ErrorKind::PlacementMisaligned => "placement-misaligned",
            ErrorKind::TaskNotMet => "task-not-met",
            ErrorKind::InvalidState => "invalid-state",
        }
    }
}

/// The error signal: kind, 1-based step, a sentence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorSignal {
    /// What went wrong.
    pub kind: ErrorKind,
    /// The 1-based step.
    pub step: usize,
    /// One sentence for the model.
    pub message: String,
}
