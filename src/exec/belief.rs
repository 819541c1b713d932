//! What the interpreter believes about the world, and the grasp plans skills refine.
//!
//! Object poses are as last perceived (`locate` refreshes them from the world). The grasp
//! plan per object holds what repair skills change: the grasp point (an offset from the
//! object's centre in its own frame), the approach direction, and per target the
//! placement offset and region. The next grasp's opening is one value for the hand.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::robot::Pose;
use crate::scene::{Scene, Shape};

/// Where an object is believed to be and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectBelief {
    /// Its id.
    pub id: String,
    /// Its geometry.
    pub shape: Shape,
    /// Bounding-box centre, base frame.
    pub position: Vector3<f64>,
    /// Heading about z.
    pub yaw: f64,
}

impl ObjectBelief {
    /// The object's pose (centre, yaw).
    pub fn pose(&self) -> Pose {
        Isometry3::from_parts(
            Translation3::from(self.position),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw),
        )
    }

    /// Half extents of the bounding box in the object frame.
    pub fn half_extents(&self) -> Vector3<f64> {
        let h = self.shape.half_extents();
        Vector3::new(h[0], h[1], h[2])
    }

    /// Height of the top face.
    pub fn top(&self) -> f64 {
        self.position.z + self.half_extents().z
    }

    /// Height of the surface something placed on (or into) it rests on.
    pub fn support_height(&self) -> f64 {
        match self.shape {
            Shape::Container { wall, .. } => self.position.z - self.half_extents().z + wall,
            _ => self.top(),
        }
    }
}

/// One of the approach directions of `skills::core::DIRECTIONS`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Approach {
    /// Down along −z.
    Top,
    /// Along +x (away from the robot).
    Front,
    /// Along −x.
    Back,
    /// Along −y.
    Left,
    /// Along +y.
    Right,
}

impl Approach {
    /// Parse a direction word.
    pub fn from_word(w: &str) -> Option<Approach> {
        Some(match w {
            "top" => Approach::Top,
            "front" => Approach::Front,
            "back" => Approach::Back,
            "left" => Approach::Left,
            "right" => Approach::Right,
            _ => return None,
        })
    }

    /// The word.
    pub fn as_str(self) -> &'static str {
        match self {
            Approach::Top => "top",
            Approach::Front => "front",
            Approach::Back => "back",
            Approach::Left => "left",
            Approach::Right => "right",
        }
    }

    /// Unit vector the gripper moves along when approaching.
    pub fn vector(self) -> Vector3<f64> {
        match self {
            Approach::Top => Vector3::new(0.0, 0.0, -1.0),
            Approach::Front => Vector3::new(1.0, 0.0, 0.0),
            Approach::Back => Vector3::new(-1.0, 0.0, 0.0),
            Approach::Left => Vector3::new(0.0, -1.0, 0.0),
            Approach::Right => Vector3::new(0.0, 1.0, 0.0),
        }
    }
}

/// What skills have refined about grasping one object.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPlan {
    /// Grasp point offset from the object's centre, object frame.
    pub point: Vector3<f64>,
    /// Where the gripper comes from.
    pub approach: Approach,
}

impl Default for GraspPlan {
    fn default() -> Self {
        GraspPlan {
            point: Vector3::zeros(),
            approach: Approach::Top,
        }
    }
}

/// The interpreter's belief.
#[derive(Debug, Clone, PartialEq)]
pub struct Belief {
    /// Objects by id.
    pub objects: BTreeMap<String, ObjectBelief>,
    /// Grasp plans by object id.
    pub grasps: BTreeMap<String, GraspPlan>,
    /// The opening the next grasp approach uses (`set_opening`), if set.
    pub next_opening: Option<f64>,
    /// Placement offsets by target id, base frame.
    pub place_offsets: BTreeMap<String, Vector3<f64>>,
    /// The held object and the TCP's pose in the object's frame at grasp time.
    pub held: Option<(String, Pose)>,
}

impl Belief {
    /// The belief at the start: every object where the scene says.
    pub fn from_scene(scene: &Scene) -> Belief {
        Belief {
            objects: scene
                .objects
                .iter()
                .map(|o| {
                    (
                        o.id.clone(),
                        ObjectBelief {
                            id: o.id.clone(),
                            shape: o.shape.clone(),
                            position: Vector3::from(o.pose.position),
                            yaw: o.pose.yaw,
                        },
                    )
                })
                .collect(),
            grasps: BTreeMap::new(),
            next_opening: None,
            place_offsets: BTreeMap::new(),
            held: None,
        }
    }

    /// The grasp plan of `id` (the default one until a skill changes it).
    pub fn grasp(&self, id: &str) -> GraspPlan {
        self.grasps.get(id).cloned().unwrap_or_default()
    }
}
