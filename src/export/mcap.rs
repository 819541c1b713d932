//! MCAP recordings of runs, with JSON-encoded messages, in Foxglove's schemas where one fits
//! so they open in Foxglove's 3D panel:
//!
//! - `/tf` (`foxglove.FrameTransforms`): every robot link as a tree `world → panda_link0 →
//!   … → panda_hand → fingers` (each link in its URDF parent), the end effector and every
//!   object in `world`, at every sample; and, at each image's time, the camera in `world`.
//! - `/scene` (`foxglove.SceneUpdate`), once at the start: the table in `world`, each object's
//!   shape in its own frame and each link's collision shapes in the link's frame, those two
//!   frame-locked, so they move with `/tf` and one update suffices.
//! - `/camera/image` (`foxglove.CompressedImage`, PNG, base64 as JSON requires), when frames
//!   were rendered.
//! - vlamotor's own: `/joint_states` (names and positions), `/gripper` (opening) and
//!   `/steps` (one annotation per step: skill and status, stamped when the step ended).
//!
//! Chunks are uncompressed or zstd-compressed ([`Compression`]).

use std::collections::BTreeMap;
use std::io::{Cursor, Seek, Write};
use std::path::Path;

use base64::Engine as _;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use crate::exec::StepTrace;
use crate::exec::physics::Sample;
use crate::fsio::{FileError, write_atomic_with};
use crate::robot::{JointConfig, LinkShape, Pose, Robot};
use crate::scene::Scene;
use crate::sim::shapes::{Part, parts};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum RecordError {
    /// The MCAP writer failed.
    #[error("cannot encode the MCAP recording: {0}")]
    #[diagnostic(code(export::mcap))]
    Mcap(#[from] ::mcap::McapError),
    /// The file could not be written.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
}

const FRAME_TRANSFORMS_SCHEMA: &str = r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#;
const JOINT_STATE_SCHEMA: &str = r#"{"title":"vlamotor.JointState","type":"object","properties":{"timestamp":{"type":"object"},"name":{"type":"array","items":{"type":"string"}},"position":{"type":"array","items":{"type":"number"}}}}"#;
const GRIPPER_SCHEMA: &str = r#"{"title":"vlamotor.Gripper","type":"object","properties":{"timestamp":{"type":"object"},"width":{"type":"number"}}}"#;
const COMPRESSED_IMAGE_SCHEMA: &str = r#"{"title":"foxglove.CompressedImage","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"data":{"type":"string","contentEncoding":"base64"},"format":{"type":"string"}}}"#;
const STEP_SCHEMA: &str = r#"{"title":"vlamotor.Step","type":"object","properties":{"timestamp":{"type":"object"},"step":{"type":"integer"},"skill":{"type":"string"},"status":{"type":"string"}}}"#;

/// `foxglove.SceneUpdate` as a JSON schema, with the field names of Foxglove's own (the
/// primitives this writer uses spelled out, the others as plain arrays).
fn scene_update_schema() -> String {
    let number = json!({"type": "number"});
    let xyz = json!({"type": "object", "properties": {"x": number, "y": number, "z": number}});
    let time = json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    let pose = json!({"type": "object", "properties": {"position": xyz, "orientation":
        {"type": "object", "properties": {"x": number, "y": number, "z": number, "w": number}}}});
    let color = json!({"type": "object", "properties": {"r": number, "g": number, "b": number, "a": number}});
    let primitive = |title: &str, extra: Value| {
        let mut properties = json!({"pose": pose, "size": xyz, "color": color});
        if let (Some(p), Value::Object(extra)) = (properties.as_object_mut(), extra) {
            p.extend(extra);
        }
        json!({"type": "array", "items": {"title": title, "type": "object", "properties": properties}})
    };
    let array = json!({"type": "array"});
    json!({
        "title": "foxglove.SceneUpdate",
        "type": "object",
        "properties": {
            "deletions": array,
            "entities": {"type": "array", "items": {"title": "foxglove.SceneEntity", "type": "object", "properties": {
                "timestamp": time,
                "frame_id": {"type": "string"},
                "id": {"type": "string"},
                "lifetime": time,
                "frame_locked": {"type": "boolean"},
                "metadata": array,
                "arrows": array,
                "cubes": primitive("foxglove.CubePrimitive", json!({})),
                "spheres": primitive("foxglove.SpherePrimitive", json!({})),
                "cylinders": primitive("foxglove.CylinderPrimitive",
                    json!({"bottom_scale": number, "top_scale": number})),
                "lines": array,
                "triangles": array,
                "texts": array,
                "models": array,
            }}},
        },
    })
    .to_string()
}

/// How a recording's chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Stored as written: any MCAP reader opens it, with or without codecs.
    #[default]
    None,
    /// zstd, which every Foxglove and MCAP reader supports: base64 PNGs shrink by about a
    /// third and the repetitive JSON of `/tf` and `/joint_states` about eightfold.
    Zstd,
}

fn stamp(t: f64) -> Value {
    let ns = nanos(t);
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A `foxglove.FrameTransform` of `child` in `parent`.
fn transform(t: f64, parent: &str, child: &str, p: [f64; 3], q: [f64; 4]) -> Value {
    json!({"timestamp": stamp(t), "parent_frame_id": parent, "child_frame_id": child,
           "translation": {"x": p[0], "y": p[1], "z": p[2]},
           "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}})
}

/// A `foxglove.Pose`.
fn pose_json(pose: &Pose) -> Value {
    let p = pose.translation.vector;
    let q = pose.rotation.coords;
    json!({"position": {"x": p.x, "y": p.y, "z": p.z},
           "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}})
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Every link of `robot` at sample `s` as a transform from its URDF parent (the root from
/// `world`, where the robot stands at `base`): a tree Foxglove draws without the URDF.
fn link_transforms(robot: &Robot, base: [f64; 3], s: &Sample) -> Vec<Value> {
    let q = JointConfig::from_column_slice(&s.joints);
    let poses = robot.link_poses(&q, s.gripper);
    let stand = Pose::from_parts(
        Translation3::from(Vector3::from(base)),
        UnitQuaternion::identity(),
    );
    let links = &robot.chain().links;
    poses
        .iter()
        .zip(links)
        .map(|((name, pose), link)| {
            let (parent, local) = match link.parent.and_then(|p| poses.get(p)) {
                Some((parent, parent_pose)) => (parent.as_str(), parent_pose.inverse() * pose),
                None => ("world", stand * pose),
            };
            let v = local.translation.vector;
            let r = local.rotation.coords;
            transform(s.time, parent, name, [v.x, v.y, v.z], [r.x, r.y, r.z, r.w])
        })
        .collect()
}

/// The primitives of one `foxglove.SceneEntity`.
#[derive(Default)]
struct Primitives {
    cubes: Vec<Value>,
    spheres: Vec<Value>,
    cylinders: Vec<Value>,
}

impl Primitives {
    fn cube(&mut self, pose: &Pose, size: [f64; 3], color: &Value) {
        self.cubes.push(json!({"pose": pose_json(pose),
            "size": {"x": size[0], "y": size[1], "z": size[2]}, "color": color}));
    }

    fn sphere(&mut self, center: Point3<f64>, radius: f64, color: &Value) {
        let d = 2.0 * radius;
        self.spheres.push(
            json!({"pose": pose_json(&Pose::translation(center.x, center.y, center.z)),
            "size": {"x": d, "y": d, "z": d}, "color": color}),
        );
    }

    /// A cylinder about the z axis of `pose`; `bottom_scale` and `top_scale` are written out,
    /// since a reader that defaults them to 0 would draw a double cone.
    fn cylinder(&mut self, pose: &Pose, radius: f64, height: f64, color: &Value) {
        let d = 2.0 * radius;
        self.cylinders.push(json!({"pose": pose_json(pose),
            "size": {"x": d, "y": d, "z": height}, "bottom_scale": 1.0, "top_scale": 1.0,
            "color": color}));
    }

    /// A capsule as Foxglove has none: a cylinder between the ends and a sphere on each.
    fn capsule(&mut self, a: Point3<f64>, b: Point3<f64>, radius: f64, color: &Value) {
        let axis = b - a;
        let length = axis.norm();
        if length > 1e-9 {
            // Turning z onto the axis; only a reversed z has no shortest rotation.
            let rotation =
                UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
            let center = nalgebra::center(&a, &b);
            let pose = Pose::from_parts(Translation3::from(center.coords), rotation);
            self.cylinder(&pose, radius, length, color);
            self.sphere(b, radius, color);
        }
        self.sphere(a, radius, color);
    }

    fn entity(self, t: f64, id: &str, frame: &str, frame_locked: bool) -> Value {
        json!({"timestamp": stamp(t), "frame_id": frame, "id": id,
               "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked,
               "metadata": [], "arrows": [], "cubes": self.cubes, "spheres": self.spheres,
               "cylinders": self.cylinders, "lines": [], "triangles": [], "texts": [],
               "models": []})
    }
}

/// A `foxglove.Color` from the scene's linear RGB, encoded as sRGB as displays expect.
fn color(linear: [f64; 3], alpha: f64) -> Value {
    let srgb = linear.map(|c| {
        let c = if c.is_finite() {
            c.clamp(0.0, 1.0)
        } else {
            0.5
        };
        let encoded = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        // Four decimals are finer than any display, and keep 1 from reading 0.9999999999999999.
        (encoded * 1e4).round() / 1e4
    });
    json!({"r": srgb[0], "g": srgb[1], "b": srgb[2], "a": alpha})
}

/// Linear RGB of the table top in the 3D view.
const TABLE_COLOR: [f64; 3] = [0.45, 0.32, 0.2];
/// Linear RGB of the arm's collision shapes: light grey, a little see-through so a grasped
/// object stays visible.
const ARM_COLOR: [f64; 3] = [0.7, 0.7, 0.72];

/// The `foxglove.SceneUpdate` of a recording, at time `t`: the table in `world` (entity
/// `table`), each object's shape in its own frame (`object/ID`) and each link's collision
/// shapes in the link's frame (`robot/LINK`), the latter two frame-locked so they follow
/// `/tf`.
fn scene_update(scene: &Scene, robot: &Robot, t: f64) -> Value {
    let mut entities = Vec::new();
    let table = &scene.table;
    let mut top = Primitives::default();
    top.cube(
        &Pose::translation(
            table.center[0],
            table.center[1],
            table.top_z - table.thickness / 2.0,
        ),
        [table.size[0], table.size[1], table.thickness],
        &color(TABLE_COLOR, 1.0),
    );
    entities.push(top.entity(t, "table", "world", false));
    for object in &scene.objects {
        let c = color(object.color, 1.0);
        let mut shape = Primitives::default();
        for part in parts(&object.shape) {
            match part {
                Part::Box { center, half } => shape.cube(
                    &Pose::translation(center[0], center[1], center[2]),
                    half.map(|h| 2.0 * h),
                    &c,
                ),
                Part::Cylinder {
                    radius,
                    half_height,
                } => shape.cylinder(&Pose::identity(), radius, 2.0 * half_height, &c),
                Part::Sphere { radius } => shape.sphere(Point3::origin(), radius, &c),
            }
        }
        entities.push(shape.entity(t, &format!("object/{}", object.id), &object.id, true));
    }
    let arm = color(ARM_COLOR, 0.8);
    let links = &robot.chain().links;
    let mut by_link: BTreeMap<usize, Primitives> = BTreeMap::new();
    for g in robot.geometry() {
        let shapes = by_link.entry(g.link).or_default();
        match &g.shape {
            LinkShape::Capsule { a, b, radius } => shapes.capsule(*a, *b, *radius, &arm),
            LinkShape::Sphere { center, radius } => shapes.sphere(*center, *radius, &arm),
            LinkShape::Box { pose, half_extents } => {
                shapes.cube(pose, (2.0 * half_extents).into(), &arm)
            }
            LinkShape::Cylinder {
                pose,
                radius,
                half_height,
            } => shapes.cylinder(pose, *radius, 2.0 * half_height, &arm),
        }
    }
    for (link, shapes) in by_link {
        let Some(name) = links.get(link).map(|l| l.name.as_str()) else {
            continue;
        };
        entities.push(shapes.entity(t, &format!("robot/{name}"), name, true));
    }
    json!({"deletions": [], "entities": entities})
}

/// One camera frame of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraImage {
    /// Simulated time, seconds.
    pub time: f64,
    /// The frame, PNG-encoded.
    pub png: Vec<u8>,
    /// Where the camera was: position and orientation `[x, y, z, w]` of its optical frame
    /// (x right, y down, z forward) in the world. Published on `/tf` so Foxglove can place
    /// the image in 3D.
    pub camera_pose: ([f64; 3], [f64; 4]),
}

/// Everything a recording holds.
#[derive(Debug, Clone, Copy)]
pub struct Recording<'a> {
    /// The world sampled over time.
    pub samples: &'a [Sample],
    /// The steps' outcomes, each stamped at its end.
    pub steps: &'a [StepTrace],
    /// The scene the run was in: the table and the objects' shapes on `/scene`, and where
    /// the robot stands.
    pub scene: &'a Scene,
    /// The robot that ran: joint names on `/joint_states` (in the samples' order), link
    /// frames on `/tf`, collision shapes on `/scene`.
    pub robot: &'a Robot,
    /// Camera frames (may be empty).
    pub images: &'a [CameraImage],
    /// The camera's frame id in `/camera/image`.
    pub camera_frame: &'a str,
}

/// What one message of a recording is, by index into the [`Recording`]'s slices: the
/// messages are built one at a time as they are written, so an image's base64 copy never
/// outlives its own message.
#[derive(Clone, Copy)]
enum Message {
    Scene,
    Transforms(usize),
    Joints(usize),
    Gripper(usize),
    CameraPose(usize),
    Image(usize),
    Step(usize),
}

/// Encode a recording as MCAP bytes.
pub fn encode(recording: &Recording<'_>, compression: Compression) -> Result<Vec<u8>, RecordError> {
    Ok(encode_to(Cursor::new(Vec::new()), recording, compression)?.into_inner())
}

/// Encode a recording into `out` and hand it back.
pub fn encode_to<W: Write + Seek>(
    out: W,
    recording: &Recording<'_>,
    compression: Compression,
) -> Result<W, RecordError> {
    let Recording {
        samples,
        steps,
        scene,
        robot,
        images,
        camera_frame,
    } = *recording;
    let mut writer = ::mcap::WriteOptions::new()
        .compression(match compression {
            Compression::None => None,
            Compression::Zstd => Some(::mcap::Compression::Zstd),
        })
        .create(out)?;
    let none = BTreeMap::new();
    let tf_schema = writer.add_schema(
        "foxglove.FrameTransforms",
        "jsonschema",
        FRAME_TRANSFORMS_SCHEMA.as_bytes(),
    )?;
    let scene_schema = writer.add_schema(
        "foxglove.SceneUpdate",
        "jsonschema",
        scene_update_schema().as_bytes(),
    )?;
    let js_schema = writer.add_schema(
        "vlamotor.JointState",
        "jsonschema",
        JOINT_STATE_SCHEMA.as_bytes(),
    )?;
    let gr_schema =
        writer.add_schema("vlamotor.Gripper", "jsonschema", GRIPPER_SCHEMA.as_bytes())?;
    let st_schema = writer.add_schema("vlamotor.Step", "jsonschema", STEP_SCHEMA.as_bytes())?;
    let tf = writer.add_channel(tf_schema, "/tf", "json", &none)?;
    let sc = writer.add_channel(scene_schema, "/scene", "json", &none)?;
    let js = writer.add_channel(js_schema, "/joint_states", "json", &none)?;
    let gr = writer.add_channel(gr_schema, "/gripper", "json", &none)?;
    let st = writer.add_channel(st_schema, "/steps", "json", &none)?;
    let camera = if images.is_empty() {
        None
    } else {
        let schema = writer.add_schema(
            "foxglove.CompressedImage",
            "jsonschema",
            COMPRESSED_IMAGE_SCHEMA.as_bytes(),
        )?;
        Some(writer.add_channel(schema, "/camera/image", "json", &none)?)
    };
    let joint_names = robot.joint_names();
    let base = scene.robot.base;
    // Written in time order (a stable sort keeps each instant's messages in the order
    // listed here), so readers that stream without the index see the run as it happened.
    // The scene comes first, at the first sample's time.
    let start = samples.first().map_or(0.0, |s| s.time);
    let mut order: Vec<(f64, Message)> = vec![(start, Message::Scene)];
    for (i, s) in samples.iter().enumerate() {
        order.push((s.time, Message::Transforms(i)));
        order.push((s.time, Message::Joints(i)));
        order.push((s.time, Message::Gripper(i)));
    }
    if camera.is_some() {
        for (i, image) in images.iter().enumerate() {
            order.push((image.time, Message::CameraPose(i)));
            order.push((image.time, Message::Image(i)));
        }
    }
    for (i, step) in steps.iter().enumerate() {
        order.push((step.end_time_s, Message::Step(i)));
    }
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (sequence, (t, message)) in (1u32..).zip(order) {
        let (channel, value) = match message {
            Message::Scene => (sc, scene_update(scene, robot, t)),
            Message::Transforms(i) => {
                let s = &samples[i];
                let mut transforms = link_transforms(robot, base, s);
                transforms.push(transform(
                    s.time,
                    "world",
                    "end_effector",
                    s.ee_position,
                    s.ee_quaternion,
                ));
                transforms.extend(
                    s.objects
                        .iter()
                        .map(|(id, p, q)| transform(s.time, "world", id, *p, *q)),
                );
                (tf, json!({"transforms": transforms}))
            }
            Message::Joints(i) => {
                let s = &samples[i];
                (
                    js,
                    json!({"timestamp": stamp(s.time), "name": joint_names, "position": s.joints}),
                )
            }
            Message::Gripper(i) => {
                let s = &samples[i];
                (gr, json!({"timestamp": stamp(s.time), "width": s.gripper}))
            }
            Message::CameraPose(i) => {
                let (p, q) = images[i].camera_pose;
                (
                    tf,
                    json!({"transforms": [transform(t, "world", camera_frame, p, q)]}),
                )
            }
            Message::Image(i) => {
                let Some(channel) = camera else { continue };
                let data = base64::engine::general_purpose::STANDARD.encode(&images[i].png);
                (
                    channel,
                    json!({"timestamp": stamp(t), "frame_id": camera_frame, "data": data, "format": "png"}),
                )
            }
            Message::Step(i) => {
                let step = &steps[i];
                let status = serde_json::to_value(step.status).unwrap_or_default();
                (
                    st,
                    json!({"timestamp": stamp(t), "step": step.step, "skill": step.skill, "status": status}),
                )
            }
        };
        let header = ::mcap::records::MessageHeader {
            channel_id: channel,
            sequence,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        writer.write_to_known_channel(&header, value.to_string().as_bytes())?;
    }
    writer.finish()?;
    Ok(writer.into_inner())
}

/// Encode straight into a temporary file beside `path`, then rename it over `path`: a
/// recording is never held in memory whole, and readers never see half of one.
pub fn write(
    path: &Path,
    recording: &Recording<'_>,
    compression: Compression,
) -> Result<(), RecordError> {
    write_atomic_with(path, |file| {
        encode_to(file, recording, compression).map(|_| ())
    })
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;
    use crate::scene::{ObjectPose, SceneObject, Shape};

    fn sample(joints: &[f64], gripper: f64) -> Sample {
        Sample {
            time: 1.25,
            joints: joints.to_vec(),
            gripper,
            gripper_command: gripper,
            ee_position: [0.0; 3],
            ee_quaternion: [0.0, 0.0, 0.0, 1.0],
            objects: Vec::new(),
        }
    }

    fn pose_of(t: &Value) -> Pose {
        let p = |k: &str| t["translation"][k].as_f64().unwrap();
        let q = |k: &str| t["rotation"][k].as_f64().unwrap();
        crate::robot::pose_from_parts([p("x"), p("y"), p("z")], [q("x"), q("y"), q("z"), q("w")])
            .unwrap()
    }

    /// Each frame's pose in `world`, composed down the tree.
    fn in_world(transforms: &[Value]) -> HashMap<String, Pose> {
        let by_child: HashMap<&str, &Value> = transforms
            .iter()
            .map(|t| (t["child_frame_id"].as_str().unwrap(), t))
            .collect();
        let mut out = HashMap::new();
        for &child in by_child.keys() {
            let (mut pose, mut at) = (Pose::identity(), child);
            while at != "world" {
                let t = by_child[at];
                pose = pose_of(t) * pose;
                at = t["parent_frame_id"].as_str().unwrap();
            }
            out.insert(child.to_string(), pose);
        }
        out
    }

    #[test]
    fn link_frames_form_the_urdf_tree_and_compose_to_forward_kinematics() {
        let robot = Robot::panda();
        let q = [0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.9];
        let base = [0.1, -0.2, 0.05];
        let transforms = link_transforms(&robot, base, &sample(&q, 0.06));
        assert_eq!(transforms.len(), robot.chain().links.len());
        let parent = |child: &str| {
            transforms
                .iter()
                .find(|t| t["child_frame_id"] == child)
                .map(|t| t["parent_frame_id"].as_str().unwrap().to_string())
        };
        assert_eq!(parent("panda_link0").as_deref(), Some("world"));
        assert_eq!(parent("panda_link4").as_deref(), Some("panda_link3"));
        assert_eq!(parent("panda_rightfinger").as_deref(), Some("panda_hand"));
        assert!(
            transforms
                .iter()
                .all(|t| t["timestamp"]["nsec"] == 250_000_000)
        );
        // Composed from `world`, each link lands where the robot's own kinematics puts it.
        let world = in_world(&transforms);
        let stand = Pose::translation(base[0], base[1], base[2]);
        for (name, pose) in robot.link_poses(&JointConfig::from_row_slice(&q), 0.06) {
            let composed = world[&name];
            let expected = stand * pose;
            let d = (composed.translation.vector - expected.translation.vector).norm();
            assert!(d < 1e-9, "{name}: {d}");
            assert!(
                composed.rotation.angle_to(&expected.rotation) < 1e-9,
                "{name}"
            );
        }
        let tcp = world["panda_hand_tcp"].translation.vector;
        let fk = (stand * robot.fk_slice(&q)).translation.vector;
        assert!((tcp - fk).norm() < 1e-9);
        // The fingers stand the opening apart.
        let gap = world["panda_leftfinger"].translation.vector
            - world["panda_rightfinger"].translation.vector;
        assert!((gap.norm() - 0.06).abs() < 1e-9, "{}", gap.norm());
    }

    fn object(id: &str, shape: Shape) -> SceneObject {
        SceneObject {
            id: id.into(),
            kind: String::new(),
            shape,
            pose: ObjectPose {
                position: [0.5, 0.0, 0.05],
                yaw: 0.0,
            },
            color: [1.0, 0.0, 0.0],
            mass: 0.1,
            friction: 0.5,
            fixed: false,
        }
    }

    fn entity<'v>(update: &'v Value, id: &str) -> &'v Value {
        update["entities"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["id"] == id)
            .unwrap_or_else(|| panic!("no entity {id}"))
    }

    fn size(primitive: &Value) -> [f64; 3] {
        ["x", "y", "z"].map(|k| primitive["size"][k].as_f64().unwrap())
    }

    #[test]
    fn the_scene_update_has_the_table_every_object_and_the_arm() {
        let scene = Scene::with_objects(vec![
            object(
                "can",
                Shape::Cylinder {
                    radius: 0.03,
                    height: 0.12,
                },
            ),
            object("ball", Shape::Sphere { radius: 0.04 }),
            object(
                "bin",
                Shape::Container {
                    size: [0.2, 0.1, 0.08],
                    wall: 0.01,
                },
            ),
        ]);
        let robot = Robot::panda();
        let update = scene_update(&scene, &robot, 0.5);
        let table = entity(&update, "table");
        assert_eq!(
            (table["frame_id"].as_str(), table["frame_locked"].as_bool()),
            (Some("world"), Some(false))
        );
        let top = &table["cubes"][0];
        let t = &scene.table;
        assert_eq!(size(top), [t.size[0], t.size[1], t.thickness]);
        let z = top["pose"]["position"]["z"].as_f64().unwrap();
        assert!((z - (t.top_z - t.thickness / 2.0)).abs() < 1e-12);
        // Objects in their own frames, which `/tf` moves.
        let can = entity(&update, "object/can");
        assert_eq!(
            (can["frame_id"].as_str(), can["frame_locked"].as_bool()),
            (Some("can"), Some(true))
        );
        assert_eq!(size(&can["cylinders"][0]), [0.06, 0.06, 0.12]);
        assert_eq!(can["cylinders"][0]["top_scale"], 1.0);
        assert_eq!(
            size(&entity(&update, "object/ball")["spheres"][0]),
            [0.08; 3]
        );
        assert_eq!(
            entity(&update, "object/bin")["cubes"]
                .as_array()
                .unwrap()
                .len(),
            5
        );
        // sRGB of linear red is still pure red.
        assert_eq!(
            can["cylinders"][0]["color"],
            json!({"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0})
        );
        // A capsule: a cylinder along its core segment, a sphere on each end.
        let link1 = entity(&update, "robot/panda_link1");
        assert_eq!(link1["frame_id"], "panda_link1");
        let (a, b, radius) = robot
            .geometry()
            .iter()
            .find_map(|g| match g.shape {
                LinkShape::Capsule { a, b, radius }
                    if robot.chain().links[g.link].name == "panda_link1" =>
                {
                    Some((a, b, radius))
                }
                _ => None,
            })
            .unwrap();
        let cylinder = &link1["cylinders"][0];
        assert_eq!(size(cylinder)[..2], [2.0 * radius; 2]);
        assert!((size(cylinder)[2] - (b - a).norm()).abs() < 1e-12);
        let o = &cylinder["pose"]["orientation"];
        let rotation =
            crate::robot::unit_quaternion(["x", "y", "z", "w"].map(|k| o[k].as_f64().unwrap()))
                .unwrap();
        let axis = rotation * Vector3::z();
        assert!((axis - (b - a).normalize()).norm() < 1e-9, "{axis:?}");
        let ends: Vec<f64> = link1["spheres"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["pose"]["position"]["z"].as_f64().unwrap())
            .collect();
        assert!(ends.contains(&a.z) && ends.contains(&b.z), "{ends:?}");
        // Every link with shapes, the finger pads as boxes.
        let shaped = robot
            .geometry()
            .iter()
            .map(|g| g.link)
            .collect::<std::collections::BTreeSet<_>>();
        assert_eq!(
            update["entities"].as_array().unwrap().len(),
            1 + 3 + shaped.len()
        );
        assert_eq!(
            entity(&update, "robot/panda_leftfinger")["cubes"]
                .as_array()
                .unwrap()
                .len(),
            2
        );
    }

    #[test]
    fn a_reversed_capsule_still_points_its_cylinder_along_the_core() {
        let mut p = Primitives::default();
        let grey = color([0.5; 3], 1.0);
        p.capsule(
            Point3::new(0.0, 0.0, 0.1),
            Point3::new(0.0, 0.0, -0.1),
            0.02,
            &grey,
        );
        let o = &p.cylinders[0]["pose"]["orientation"];
        let q = crate::robot::unit_quaternion(["x", "y", "z", "w"].map(|k| o[k].as_f64().unwrap()))
            .unwrap();
        assert!(((q * Vector3::z()) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        // A capsule of no length is one sphere.
        let mut ball = Primitives::default();
        ball.capsule(Point3::origin(), Point3::origin(), 0.02, &grey);
        assert_eq!((ball.cylinders.len(), ball.spheres.len()), (0, 1));
    }

    #[test]
    fn colours_are_srgb_and_never_out_of_range() {
        let c = color([0.0, 0.214, 2.0], 0.5);
        assert_eq!(c["r"], 0.0);
        assert!((c["g"].as_f64().unwrap() - 0.5).abs() < 1e-3, "{c}");
        assert_eq!((c["b"].as_f64(), c["a"].as_f64()), (Some(1.0), Some(0.5)));
        assert_eq!(color([f64::NAN; 3], 1.0)["r"], color([0.5; 3], 1.0)["r"]);
    }

    #[test]
    fn the_scene_update_schema_names_foxglove_fields() {
        let schema: Value = serde_json::from_str(&scene_update_schema()).unwrap();
        assert_eq!(schema["title"], "foxglove.SceneUpdate");
        let entity = &schema["properties"]["entities"]["items"]["properties"];
        for field in [
            "timestamp",
            "frame_id",
            "id",
            "lifetime",
            "frame_locked",
            "cubes",
            "spheres",
            "cylinders",
            "arrows",
        ] {
            assert!(entity.get(field).is_some(), "{field}");
        }
        let cylinder = &entity["cylinders"]["items"]["properties"];
        for field in ["pose", "size", "color", "bottom_scale", "top_scale"] {
            assert!(cylinder.get(field).is_some(), "{field}");
        }
    }
}
