//! The core operations and pose functions that skill bodies are written in.
//!
//! This is the one place their signatures are declared; the declaration checker
//! type-checks bodies against it and the interpreter implements exactly these names.
//! Keep the core small: everything else is a declaration in `skills/*.skill`.

use super::types::Type;

/// Approach directions a grasp can come from, as `one_of` members.
///
/// `top` comes down along −z; `front` moves away from the robot base (+x), `back` towards
/// it (−x); `left` moves along −y, `right` along +y (robot base frame).
pub const DIRECTIONS: [&str; 5] = ["top", "front", "back", "left", "right"];

/// Parameter and return types of core signatures (a `Copy` mirror of [`Type`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoreType {
    /// An object id.
    Object,
    /// Metres.
    Length,
    /// Radians.
    Angle,
    /// Seconds.
    Duration,
    /// A task kind.
    Task,
    /// A pose.
    Pose,
    /// One of [`DIRECTIONS`].
    Direction,
}

impl CoreType {
    /// The full type.
    pub fn to_type(self) -> Type {
        match self {
            CoreType::Object => Type::Object,
            CoreType::Length => Type::Length,
            CoreType::Angle => Type::Angle,
            CoreType::Duration => Type::Duration,
            CoreType::Task => Type::Task,
            CoreType::Pose => Type::Pose,
            CoreType::Direction => Type::OneOf(DIRECTIONS.iter().map(|s| s.to_string()).collect()),
        }
    }
}

/// One core parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoreParam {
    /// Name (used in docs and named arguments).
    pub name: &'static str,
    /// Type.
    pub ty: CoreType,
    /// May be omitted.
    pub optional: bool,
}

/// The signature of a core operation or pose function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoreSig {
    /// Name as called in bodies.
    pub name: &'static str,
    /// Parameters in order.
    pub params: &'static [CoreParam],
    /// `None` for operations (statements), the result type for pose functions.
    pub returns: Option<CoreType>,
    /// What it does, for `vlamotor skills --core` and the docs.
    pub doc: &'static str,
}

const fn p(name: &'static str, ty: CoreType) -> CoreParam {
    CoreParam {
        name,
        ty,
        optional: false,
    }
}

const fn opt(name: &'static str, ty: CoreType) -> CoreParam {
    CoreParam {
        name,
        ty,
        optional: true,
    }
}

use CoreType as T;

/// Every core operation and pose function.
pub const CORE: &[CoreSig] = &[
    // ------------------------------------------------------------ operations
    CoreSig {
        name: "locate",
        params: &[p("object", T::Object)],
        returns: None,
        doc: "Refresh the belief of the object's pose from the simulator (perception).",
    },
    CoreSig {
        name: "estimate_region",
        params: &[p("target", T::Object)],
        returns: None,
        doc: "Recompute the target's placement region (its support surface or opening) from the belief.",
    },
    CoreSig {
        name: "set_grasp_point",
        params: &[p("object", T::Object)],
        returns: None,
        doc: "Recompute the grasp point of the object's grasp plan from the freshest belief.",
    },
    CoreSig {
        name: "set_approach",
        params: &[p("object", T::Object), p("direction", T::Direction)],
        returns: None,
        doc: "Make later pre-grasp and grasp motions for the object come from this direction.",
    },
    CoreSig {
        name: "set_opening",
        params: &[p("width", T::Length)],
        returns: None,
        doc: "Set the gripper opening the next grasp approach uses (too narrow for the object makes that grasp fail).",
    },
    CoreSig {
        name: "set_place_offset",
        params: &[
            p("target", T::Object),
            p("dx", T::Length),
            p("dy", T::Length),
            p("dz", T::Length),
        ],
        returns: None,
        doc: "Shift where objects are placed on the target, in the robot base frame.",
    },
    CoreSig {
        name: "move_to",
        params: &[p("pose", T::Pose)],
        returns: None,
        doc: "Collision-free joint-space motion of the end effector to the pose.",
    },
    CoreSig {
        name: "move_linear",
        params: &[p("pose", T::Pose)],
        returns: None,
        doc: "Straight-line Cartesian motion of the end effector to the pose.",
    },
    CoreSig {
        name: "set_gripper",
        params: &[p("width", T::Length)],
        returns: None,
        doc: "Move the fingers to this opening.",
    },
    CoreSig {
        name: "open_gripper",
        params: &[],
        returns: None,
        doc: "Open the fingers fully (8 cm); a held object is released.",
    },
    CoreSig {
        name: "close_gripper",
        params: &[],
        returns: None,
        doc: "Close the fingers until they touch something or meet.",
    },
    CoreSig {
        name: "grasp",
        params: &[p("object", T::Object)],
        returns: None,
        doc: "Close the fingers on the object; fails (grasp-missed) unless both fingers end in contact with it.",
    },
    CoreSig {
        name: "wait",
        params: &[p("time", T::Duration)],
        returns: None,
        doc: "Let the simulation run without moving.",
    },
    CoreSig {
        name: "check",
        params: &[
            p("kind", T::Task),
            p("object", T::Object),
            opt("target", T::Object),
        ],
        returns: None,
        doc: "Evaluate the task's success checker now and record the verdict.",
    },
    // ------------------------------------------------------------ pose functions
    CoreSig {
        name: "pose_of",
        params: &[p("object", T::Object)],
        returns: Some(T::Pose),
        doc: "The believed pose of the object (its bounding-box centre and yaw).",
    },
    CoreSig {
        name: "grasp_pose",
        params: &[p("object", T::Object)],
        returns: Some(T::Pose),
        doc: "The end-effector pose that grasps the object, from its grasp plan (grasp point, approach direction).",
    },
    CoreSig {
        name: "place_pose",
        params: &[p("target", T::Object)],
        returns: Some(T::Pose),
        doc: "The end-effector pose that sets the held object on (or into) the target, including the placement offset.",
    },
    CoreSig {
        name: "opening",
        params: &[p("object", T::Object)],
        returns: Some(T::Length),
        doc: "The planned pre-grasp opening for the object: the width set by set_opening, else the object's width plus a margin.",
    },
    CoreSig {
        name: "approach_dir",
        params: &[p("object", T::Object)],
        returns: Some(T::Direction),
        doc: "The approach direction of the object's grasp plan (top unless changed).",
    },
    CoreSig {
        name: "above",
        params: &[p("pose", T::Pose), p("height", T::Length)],
        returns: Some(T::Pose),
        doc: "The pose raised by height along world z.",
    },
    CoreSig {
        name: "offset",
        params: &[
            p("pose", T::Pose),
            p("dx", T::Length),
            p("dy", T::Length),
            p("dz", T::Length),
        ],
        returns: Some(T::Pose),
        doc: "The pose translated in the robot base frame.",
    },
    CoreSig {
        name: "rotate",
        params: &[
            p("pose", T::Pose),
            p("roll", T::Angle),
            p("pitch", T::Angle),
            p("yaw", T::Angle),
        ],
        returns: Some(T::Pose),
        doc: "The pose rotated about its own x, y and z axes.",
    },
    CoreSig {
        name: "current",
        params: &[],
        returns: Some(T::Pose),
        doc: "The end effector's current pose.",
    },
    CoreSig {
        name: "aligned",
        params: &[p("pose", T::Pose), p("object", T::Object)],
        returns: Some(T::Pose),
        doc: "The pose turned about z so the fingers close across the object's principal axis.",
    },
    CoreSig {
        name: "approach",
        params: &[
            p("pose", T::Pose),
            p("direction", T::Direction),
            p("distance", T::Length),
        ],
        returns: Some(T::Pose),
        doc: "The pose backed off by distance against the approach direction (the pre-grasp of a grasp).",
    },
];

/// The core signature called `name`.
pub fn core(name: &str) -> Option<&'static CoreSig> {
    CORE.iter().find(|c| c.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique() {
        let mut names: Vec<_> = CORE.iter().map(|c| c.name).collect();
        names.sort();
        let n = names.len();
        names.dedup();
        assert_eq!(n, names.len());
        assert!(core("move_to").is_some_and(|c| c.returns.is_none()));
        assert!(core("grasp_pose").is_some_and(|c| c.returns == Some(CoreType::Pose)));
    }
}
