//! What the renderer draws: the scene's table and objects plus robot primitives, flattened
//! into solids with an instance id and a material, prepared once and rendered from any
//! number of cameras.

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::RenderError;
use super::primitives::Solid;
use crate::scene::{Scene, Shape};

/// Segmentation id of pixels that hit nothing.
pub const SEG_BACKGROUND: u16 = 0;
/// Segmentation id of the table.
pub const SEG_TABLE: u16 = 1;
/// Segmentation id of every robot primitive.
pub const SEG_ROBOT: u16 = 2;
/// Segmentation id of the first scene object; object `i` (file order) has `SEG_FIRST_OBJECT + i`.
pub const SEG_FIRST_OBJECT: u16 = 3;

/// A robot link drawn as the points within `radius` of the segment `a`–`b` (world frame).
/// A sphere is a capsule with `a == b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Capsule {
    /// First end of the core segment, metres.
    pub a: [f64; 3],
    /// Second end, metres.
    pub b: [f64; 3],
    /// Radius, metres.
    pub radius: f64,
}

/// An oriented box (a finger pad, the hand's palm), world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OrientedBox {
    /// Centre and orientation.
    pub pose: Isometry3<f64>,
    /// Half extents along the box's own axes, metres.
    pub half_extents: [f64; 3],
}

/// A cylinder about the z axis of `pose`, world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OrientedCylinder {
    /// Centre and orientation (the axis is the pose's z).
    pub pose: Isometry3<f64>,
    /// Radius, metres.
    pub radius: f64,
    /// Half of the height, metres.
    pub half_height: f64,
}

/// The robot as the renderer sees it: primitives already posed in the world (by
/// [`RobotGeometry::posed`] from the robot model, or by any other source). All of it is
/// drawn neutral grey with segmentation id [`SEG_ROBOT`]; the boxes (the fingers) darker.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RobotGeometry {
    /// Link capsules (spheres are capsules with `a == b`).
    pub capsules: Vec<Capsule>,
    /// Boxes such as the fingers.
    pub boxes: Vec<OrientedBox>,
    /// Cylinders, for robot descriptions that use them.
    pub cylinders: Vec<OrientedCylinder>,
}

/// What a segmentation id stands for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum InstanceKind {
    /// Nothing was hit.
    Background,
    /// The table.
    Table,
    /// Any part of the robot.
    Robot,
    /// A scene object.
    Object {
        /// Its index in `Scene::objects`.
        index: usize,
        /// Its id in the scene.
        object: String,
    },
}

/// One segmentation id, what it is and the colour it has in segmentation PNGs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Instance {
    /// The pixel value in [`super::SegImage`].
    pub id: u16,
    /// What it stands for.
    #[serde(flatten)]
    pub kind: InstanceKind,
    /// sRGB colour in the segmentation palette.
    pub color: [u8; 3],
}

/// The id → object mapping of a world, indexed by id.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct InstanceMap {
    entries: Vec<Instance>,
}

impl InstanceMap {
    /// Every id in order (index = id).
    pub fn entries(&self) -> &[Instance] {
        &self.entries
    }

    /// What `id` stands for.
    pub fn get(&self, id: u16) -> Option<&Instance> {
        self.entries.get(id as usize)
    }

    /// The id of the scene object named `object`.
    pub fn id_of(&self, object: &str) -> Option<u16> {
        self.entries.iter().find_map(|e| match &e.kind {
            InstanceKind::Object { object: o, .. } if o == object => Some(e.id),
            _ => None,
        })
    }

    /// The palette for [`super::SegImage::to_png`]: colour of each id, by id.
    pub fn palette(&self) -> Vec<[u8; 3]> {
        self.entries.iter().map(|e| e.color).collect()
    }
}

/// How a surface is coloured.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Material {
    /// One linear RGB albedo.
    Plain([f32; 3]),
    /// The table: a checkerboard of two tints on the top face, so its extent, edges and
    /// perspective read clearly; the sides are a darker plain tint.
    Table {
        /// Origin of the squares (the table centre).
        origin: [f64; 2],
        /// Side of a square in metres.
        square: f64,
    },
}

/// A solid with what the renderer needs to colour and label it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Item {
    pub solid: Solid,
    pub instance: u16,
    pub material: Material,
    /// Whether it casts shadows (everything but the table: nothing lies below the table).
    pub casts_shadow: bool,
}

/// Albedo of the robot: the Panda's off-white links, a little darker so shading shows.
const ROBOT_ALBEDO: [f32; 3] = [0.55, 0.55, 0.57];
/// Albedo of the robot's boxes (fingers): a darker grey so the gripper reads apart.
const FINGER_ALBEDO: [f32; 3] = [0.25, 0.25, 0.27];

/// Where an object is at some moment: its bounding-box centre and orientation in the scene
/// frame (what a simulator state or a recorded sample holds).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectPose {
    /// The object's id in the scene.
    pub id: String,
    /// Centre of the bounding box, metres.
    pub position: [f64; 3],
    /// Orientation as a quaternion `[x, y, z, w]` (normalised here).
    pub rotation: [f64; 4],
}

impl ObjectPose {
    fn rotation_matrix(&self, what: &str) -> Result<Matrix3<f64>, RenderError> {
        let [x, y, z, w] = self.rotation;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if !(norm.is_finite() && norm > 1e-9) {
            return Err(RenderError::BadGeometry {
                what: what.to_string(),
                problem: format!("orientation {:?} is not a rotation", self.rotation),
            });
        }
        Ok(*UnitQuaternion::from_quaternion(q)
            .to_rotation_matrix()
            .matrix())
    }
}

/// The prepared scene: solids, instance map and lighting, ready to render.
#[derive(Debug, Clone)]
pub struct World {
    pub(crate) items: Vec<Item>,
    pub(crate) instances: InstanceMap,
    /// The scene's lighting intensity (1 = default).
    pub intensity: f64,
    pub(crate) shadow_grid: super::shadow::ShadowGrid,
}

impl World {
    /// Prepare a scene and optional robot primitives for rendering. Non-finite or
    /// non-positive dimensions are errors (a scene loaded from a file has been validated;
    /// one built in code may not have been).
    pub fn new(scene: &Scene, robot: Option<&RobotGeometry>) -> Result<World, RenderError> {
        World::with_poses(scene, robot, &[])
    }

    /// Like [`World::new`], with the objects named in `poses` drawn where those say (a
    /// moment of a simulation: objects may have tipped over) instead of at the scene's
    /// start poses. A pose for an object the scene does not have is an error, since it
    /// means the poses come from another scene.
    pub fn with_poses(
        scene: &Scene,
        robot: Option<&RobotGeometry>,
        poses: &[ObjectPose],
    ) -> Result<World, RenderError> {
        if let Some(stray) = poses.iter().find(|p| scene.object(&p.id).is_none()) {
            return Err(RenderError::BadGeometry {
                what: format!("object `{}`", stray.id),
                problem: "is posed but the scene has no such object".into(),
            });
        }
        let count = scene.objects.len();
        if count > usize::from(u16::MAX - SEG_FIRST_OBJECT) {
            return Err(RenderError::TooManyObjects { count });
        }
        if !(scene.lighting.intensity.is_finite() && scene.lighting.intensity >= 0.0) {
            return Err(RenderError::BadGeometry {
                what: "lighting intensity".into(),
                problem: format!(
                    "{} is not a finite non-negative number",
                    scene.lighting.intensity
                ),
            });
        }
        let mut items = Vec::new();
        let mut entries = vec![
            Instance {
                id: SEG_BACKGROUND,
                kind: InstanceKind::Background,
                color: [0, 0, 0],
            },
            Instance {
                id: SEG_TABLE,
                kind: InstanceKind::Table,
                color: seg_color(SEG_TABLE),
            },
            Instance {
                id: SEG_ROBOT,
                kind: InstanceKind::Robot,
                color: seg_color(SEG_ROBOT),
            },
        ];

        let t = &scene.table;
        let table_dims = [
            t.center[0],
            t.center[1],
            t.size[0],
            t.size[1],
            t.top_z,
            t.thickness,
        ];
        check_dims("table", &table_dims, &[2, 3, 5])?;
        items.push(Item {
            solid: Solid::yawed_box(
                Vector3::new(t.center[0], t.center[1], t.top_z - t.thickness / 2.0),
                0.0,
                Vector3::new(t.size[0] / 2.0, t.size[1] / 2.0, t.thickness / 2.0),
            ),
            instance: SEG_TABLE,
            material: Material::Table {
                origin: t.center,
                square: 0.1,
            },
            casts_shadow: false,
        });

        for (index, object) in scene.objects.iter().enumerate() {
            let id = SEG_FIRST_OBJECT + index as u16;
            entries.push(Instance {
                id,
                kind: InstanceKind::Object {
                    index,
                    object: object.id.clone(),
                },
                color: seg_color(id),
            });
            let what = format!("object `{}`", object.id);
            let (p, rotation) = match poses.iter().find(|p| p.id == object.id) {
                Some(pose) => (pose.position, pose.rotation_matrix(&what)?),
                None => (
                    object.pose.position,
                    *Rotation3::from_axis_angle(&Vector3::z_axis(), object.pose.yaw).matrix(),
                ),
            };
            check_dims(&what, &[p[0], p[1], p[2], object.pose.yaw], &[])?;
            let albedo = object.color.map(|c| c.clamp(0.0, 1.0) as f32);
            if object.color.iter().any(|c| !c.is_finite()) {
                return Err(RenderError::BadGeometry {
                    what,
                    problem: "colour is not finite".into(),
                });
            }
            let centre = Vector3::from(p);
            let world_to_local = rotation.transpose();
            let mut push = |solid| {
                items.push(Item {
                    solid,
                    instance: id,
                    material: Material::Plain(albedo),
                    casts_shadow: true,
                })
            };
            match object.shape {
                Shape::Box { size } => {
                    check_dims(&what, &size, &[0, 1, 2])?;
                    push(Solid::Box {
                        center: centre,
                        world_to_local,
                        half: Vector3::from(size) / 2.0,
                    });
                }
                Shape::Cylinder { radius, height } => {
                    check_dims(&what, &[radius, height], &[0, 1])?;
                    push(Solid::Cylinder {
                        center: centre,
                        world_to_local,
                        radius,
                        half_height: height / 2.0,
                    });
                }
                Shape::Sphere { radius } => {
                    check_dims(&what, &[radius], &[0])?;
                    push(Solid::Sphere {
                        center: centre,
                        radius,
                    });
                }
                Shape::Container { size, wall } => {
                    check_dims(&what, &[size[0], size[1], size[2], wall], &[0, 1, 2, 3])?;
                    for (offset, half) in container_boxes(size, wall) {
                        push(Solid::Box {
                            center: centre + rotation * offset,
                            world_to_local,
                            half,
                        });
                    }
                }
            }
        }

        if let Some(robot) = robot {
            for (i, c) in robot.capsules.iter().enumerate() {
                let what = format!("robot capsule {i}");
                check_dims(
                    &what,
                    &[c.a[0], c.a[1], c.a[2], c.b[0], c.b[1], c.b[2], c.radius],
                    &[6],
                )?;
                items.push(Item {
                    solid: Solid::Capsule {
                        a: Vector3::from(c.a),
                        b: Vector3::from(c.b),
                        radius: c.radius,
                    },
                    instance: SEG_ROBOT,
                    material: Material::Plain(ROBOT_ALBEDO),
                    casts_shadow: true,
                });
            }
            for (i, b) in robot.boxes.iter().enumerate() {
                let what = format!("robot box {i}");
                check_dims(&what, &b.half_extents, &[0, 1, 2])?;
                let tr = b.pose.translation.vector;
                check_dims(&what, &[tr.x, tr.y, tr.z], &[])?;
                let m = b.pose.rotation.to_rotation_matrix().into_inner();
                if !m.iter().all(|v| v.is_finite()) {
                    return Err(RenderError::BadGeometry {
                        what,
                        problem: "orientation is not finite".into(),
                    });
                }
                items.push(Item {
                    solid: Solid::Box {
                        center: tr,
                        world_to_local: m.transpose(),
                        half: Vector3::from(b.half_extents),
                    },
                    instance: SEG_ROBOT,
                    material: Material::Plain(FINGER_ALBEDO),
                    casts_shadow: true,
                });
            }
            for (i, c) in robot.cylinders.iter().enumerate() {
                let what = format!("robot cylinder {i}");
                let tr = c.pose.translation.vector;
                check_dims(&what, &[c.radius, c.half_height, tr.x, tr.y, tr.z], &[0, 1])?;
                let m = c.pose.rotation.to_rotation_matrix().into_inner();
                if !m.iter().all(|v| v.is_finite()) {
                    return Err(RenderError::BadGeometry {
                        what,
                        problem: "orientation is not finite".into(),
                    });
                }
                items.push(Item {
                    solid: Solid::Cylinder {
                        center: tr,
                        world_to_local: m.transpose(),
                        radius: c.radius,
                        half_height: c.half_height,
                    },
                    instance: SEG_ROBOT,
                    material: Material::Plain(ROBOT_ALBEDO),
                    casts_shadow: true,
                });
            }
        }

        let shadow_grid = super::shadow::ShadowGrid::build(&items);
        Ok(World {
            items,
            instances: InstanceMap { entries },
            intensity: scene.lighting.intensity,
            shadow_grid,
        })
    }

    /// The segmentation id → object mapping.
    pub fn instances(&self) -> &InstanceMap {
        &self.instances
    }

    /// Labels of the instances whose solids contain `p` (for the camera-inside warning).
    pub(crate) fn instances_containing(&self, p: Vector3<f64>) -> Vec<u16> {
        let mut ids: Vec<u16> = self
            .items
            .iter()
            .filter(|it| it.solid.contains(p))
            .map(|it| it.instance)
            .collect();
        ids.dedup();
        ids
    }
}

/// A container as five boxes in its own frame: (centre offset from the bounding-box
/// centre, half extents). The walls along y are shortened so no two boxes overlap, which
/// keeps the shadows and the segmentation crisp at the corners.
fn container_boxes(size: [f64; 3], wall: f64) -> [(Vector3<f64>, Vector3<f64>); 5] {
    let [sx, sy, sz] = size;
    let (hx, hy, hz) = (sx / 2.0, sy / 2.0, sz / 2.0);
    let w = wall.min(hx).min(hy).min(hz);
    let hw = w / 2.0;
    let wall_hz = (sz - w) / 2.0;
    let wall_cz = w / 2.0;
    [
        (Vector3::new(0.0, 0.0, -hz + hw), Vector3::new(hx, hy, hw)),
        (
            Vector3::new(hx - hw, 0.0, wall_cz),
            Vector3::new(hw, hy, wall_hz),
        ),
        (
            Vector3::new(-hx + hw, 0.0, wall_cz),
            Vector3::new(hw, hy, wall_hz),
        ),
        (
            Vector3::new(0.0, hy - hw, wall_cz),
            Vector3::new(hx - w, hw, wall_hz),
        ),
        (
            Vector3::new(0.0, -hy + hw, wall_cz),
            Vector3::new(hx - w, hw, wall_hz),
        ),
    ]
}

/// Reject non-finite values, and non-positive values at the `positive` indices.
fn check_dims(what: &str, values: &[f64], positive: &[usize]) -> Result<(), RenderError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(RenderError::BadGeometry {
                what: what.to_string(),
                problem: format!("a dimension or coordinate is {v}"),
            });
        }
        if positive.contains(&i) && *v <= 0.0 {
            return Err(RenderError::BadGeometry {
                what: what.to_string(),
                problem: format!("a size is {v}, but sizes must be positive"),
            });
        }
    }
    Ok(())
}

/// A distinct, stable colour per id: hues spaced by the golden angle so neighbouring ids
/// differ strongly; the table and robot get fixed, muted colours.
fn seg_color(id: u16) -> [u8; 3] {
    match id {
        SEG_BACKGROUND => [0, 0, 0],
        SEG_TABLE => [120, 110, 90],
        SEG_ROBOT => [200, 200, 200],
        _ => {
            let h = (f64::from(id - SEG_FIRST_OBJECT) * 0.618_033_988_749_895).fract();
            hsv_to_rgb(h, 0.85, 0.95)
        }
    }
}

fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [u8; 3] {
    let h6 = h * 6.0;
    let i = h6.floor() as i32 % 6;
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|c| (c * 255.0).round() as u8)
}
