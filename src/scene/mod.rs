//! The scene file (`*.scene.json`): a tabletop, the robot's placement, the objects and the task.
//!
//! This module is pure data plus validation; it knows nothing of physics or rendering.
//! Every length is in metres and every angle in radians, in the robot base frame (z up).
//! An object's `position` is the centre of its shape's axis-aligned bounding box in the
//! object's own frame, so a box of height h resting on the table has `z = top_z + h/2`.
//! Cylinders and containers stand upright along z; only `yaw` rotates an object.

mod load;

pub use load::{MAX_SCENE_BYTES, SceneError, is_identifier};

use serde::{Deserialize, Serialize};

use crate::task::TaskKind;

/// The only scene format version this build reads and writes.
pub const SCENE_FORMAT: u32 = 1;

/// The Panda's ready configuration (radians), the default start of every scene.
pub const READY_JOINTS: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// A whole scene as read from a `*.scene.json` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// File format version; must be [`SCENE_FORMAT`].
    #[schemars(extend("const" = SCENE_FORMAT))]
    pub format: u32,
    /// What the robot is asked to do; optional so obstacle-only scenes can be planned in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskSpec>,
    /// Every object on the table, movable or fixed.
    #[serde(default)]
    pub objects: Vec<SceneObject>,
    /// The table; defaults to a 1.3 m × 1.6 m table whose top is the plane z = 0.
    #[serde(default)]
    pub table: Table,
    /// Where the robot stands and how it starts.
    #[serde(default)]
    pub robot: RobotPlacement,
    /// The scene camera, if the scene names one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<Camera>,
    /// Global lighting.
    #[serde(default)]
    pub lighting: Lighting,
}

/// The task of a scene: kind, manipulated object, target and the instruction given to the policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Which of the four tasks.
    pub kind: TaskKind,
    /// Id of the object to manipulate (A).
    pub object: String,
    /// Id of the target object (B); required for every task but `pick_up`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// The natural-language instruction, e.g. "put the coke can on the blue plate".
    #[serde(default)]
    pub instruction: String,
}

/// One object of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Unique identifier used by programs (`coke_can`): letters, digits and `_`, not starting with a digit.
    pub id: String,
    /// Catalog kind (`can`, `plate`, `cube`…); free text used for instructions and rendering.
    #[serde(default)]
    pub kind: String,
    /// Collision and visual geometry.
    pub shape: Shape,
    /// Where it stands.
    pub pose: ObjectPose,
    /// Linear RGB colour in 0..=1.
    #[serde(default = "default_color")]
    pub color: [f64; 3],
    /// Mass in kilograms (ignored for fixed objects).
    #[serde(default = "default_mass")]
    pub mass: f64,
    /// Coulomb friction coefficient.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Static obstacle (walls, shelves) that never moves.
    #[serde(default)]
    pub fixed: bool,
}

/// Object geometry, upright along z in the object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// A cuboid with full extents `size` = [x, y, z].
    Box {
        /// Full extents in metres.
        size: [f64; 3],
    },
    /// An upright cylinder (cans, bottles, plates).
    Cylinder {
        /// Radius in metres.
        radius: f64,
        /// Full height in metres.
        height: f64,
    },
    /// A sphere (fruit, balls).
    Sphere {
        /// Radius in metres.
        radius: f64,
    },
    /// An open-top box: a floor and four walls of thickness `wall`, outer extents `size`.
    Container {
        /// Outer full extents in metres.
        size: [f64; 3],
        /// Wall and floor thickness in metres.
        wall: f64,
    },
}

impl Shape {
    /// Half extents of the axis-aligned bounding box in the object frame.
    pub fn half_extents(&self) -> [f64; 3] {
        match *self {
            Shape::Box { size } | Shape::Container { size, .. } => {
                [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0]
            }
            Shape::Cylinder { radius, height } => [radius, radius, height / 2.0],
            Shape::Sphere { radius } => [radius, radius, radius],
        }
    }

    /// Every length that defines the shape, with its field name, for validation.
    fn dimensions(&self) -> Vec<(&'static str, f64)> {
        match *self {
            Shape::Box { size } => vec![
                ("size[0]", size[0]),
                ("size[1]", size[1]),
                ("size[2]", size[2]),
            ],
            Shape::Cylinder { radius, height } => vec![("radius", radius), ("height", height)],
            Shape::Sphere { radius } => vec![("radius", radius)],
            Shape::Container { size, wall } => vec![
                ("size[0]", size[0]),
                ("size[1]", size[1]),
                ("size[2]", size[2]),
                ("wall", wall),
            ],
        }
    }
}

/// Position and heading of an object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectPose {
    /// Centre of the bounding box, metres, robot base frame.
    pub position: [f64; 3],
    /// Rotation about z in radians.
    #[serde(default)]
    pub yaw: f64,
}

/// The table top: a box whose upper face is the plane `z = top_z`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Table {
    /// Centre of the top face in x, y.
    #[serde(default = "default_table_center")]
    pub center: [f64; 2],
    /// Full extents of the top face in x, y.
    #[serde(default = "default_table_size")]
    pub size: [f64; 2],
    /// Height of the top face.
    #[serde(default)]
    pub top_z: f64,
    /// Thickness of the table slab below the top face.
    #[serde(default = "default_table_thickness")]
    pub thickness: f64,
}

impl Default for Table {
    fn default() -> Self {
        Table {
            center: default_table_center(),
            size: default_table_size(),
            top_z: 0.0,
            thickness: default_table_thickness(),
        }
    }
}

/// Where the robot stands and how it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotPlacement {
    /// A URDF path to use instead of the embedded Panda, relative to the scene file's
    /// directory (resolved on load by [`Scene::resolve_paths`]). The planner, the renderer
    /// and `ground` use it; the simulator models the Panda and its Franka Hand only and
    /// refuses a scene that names another robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub urdf: Option<String>,
    /// Base position in the scene frame (the default is the origin).
    #[serde(default)]
    pub base: [f64; 3],
    /// Start configuration in radians; the ready pose [`READY_JOINTS`] when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<[f64; 7]>,
}

impl RobotPlacement {
    /// The start configuration: the scene's, or the ready pose.
    pub fn start_joints(&self) -> [f64; 7] {
        self.joints.unwrap_or(READY_JOINTS)
    }
}

/// A pinhole camera looking at a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Eye position, metres.
    pub position: [f64; 3],
    /// The point the optical axis passes through.
    pub look_at: [f64; 3],
    /// Vertical field of view in degrees.
    #[serde(default = "default_fov")]
    pub fov_deg: f64,
    /// Image width in pixels.
    #[serde(default = "default_image_size")]
    pub width: u32,
    /// Image height in pixels.
    #[serde(default = "default_image_size")]
    pub height: u32,
}

/// Global lighting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Lighting {
    /// Multiplier on the default light intensity (VLATest samples it in [1/20, 20]).
    #[serde(default = "default_intensity")]
    pub intensity: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            intensity: default_intensity(),
        }
    }
}

fn default_color() -> [f64; 3] {
    [0.6, 0.6, 0.6]
}
fn default_mass() -> f64 {
    0.1
}
fn default_friction() -> f64 {
    0.8
}
fn default_table_center() -> [f64; 2] {
    [0.35, 0.0]
}
fn default_table_size() -> [f64; 2] {
    [1.3, 1.6]
}
fn default_table_thickness() -> f64 {
    0.05
}
fn default_fov() -> f64 {
    60.0
}
fn default_image_size() -> u32 {
    224
}
fn default_intensity() -> f64 {
    1.0
}

impl Scene {
    /// A scene of `objects` with every optional block at its default: the standard table,
    /// the Panda at the origin in its ready pose, no task, no camera, default lighting.
    pub fn with_objects(objects: Vec<SceneObject>) -> Scene {
        Scene {
            format: SCENE_FORMAT,
            task: None,
            objects,
            table: Default::default(),
            robot: Default::default(),
            camera: None,
            lighting: Default::default(),
        }
    }

    /// The object with this id.
    pub fn object(&self, id: &str) -> Option<&SceneObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Ids of every object, in file order.
    pub fn object_ids(&self) -> impl Iterator<Item = &str> {
        self.objects.iter().map(|o| o.id.as_str())
    }
}
