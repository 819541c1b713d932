//! MCAP recordings of runs, with JSON-encoded messages in Foxglove's schemas so they open in
//! Foxglove: `/tf` (`foxglove.FrameTransforms`: the end effector and every object in the
//! `world` frame), `/joint_states` (names and positions), `/gripper` (opening), `/steps` (one
//! annotation per step: skill and status, stamped when the step ended) and, when frames were
//! rendered, `/camera/image` (`foxglove.CompressedImage`, PNG, base64 as JSON requires) with
//! the camera's pose on `/tf` at each image's time.

use std::collections::BTreeMap;
use std::io::{Cursor, Seek, Write};
use std::path::Path;

use base64::Engine as _;
use serde_json::json;

use crate::exec::StepTrace;
use crate::exec::physics::Sample;
use crate::fsio::{FileError, write_atomic_with};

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

fn stamp(t: f64) -> serde_json::Value {
    let ns = nanos(t);
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A `foxglove.FrameTransform` of `child` in the `world` frame.
fn transform(t: f64, child: &str, p: [f64; 3], q: [f64; 4]) -> serde_json::Value {
    json!({"timestamp": stamp(t), "parent_frame_id": "world", "child_frame_id": child,
           "translation": {"x": p[0], "y": p[1], "z": p[2]},
           "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}})
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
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
    /// Names of the arm joints, in the samples' order.
    pub joint_names: &'a [String],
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
    Transforms(usize),
    Joints(usize),
    Gripper(usize),
    CameraPose(usize),
    Image(usize),
    Step(usize),
}

/// Encode a recording as MCAP bytes.
pub fn encode(recording: &Recording<'_>) -> Result<Vec<u8>, RecordError> {
    Ok(encode_to(Cursor::new(Vec::new()), recording)?.into_inner())
}

/// Encode a recording into `out` and hand it back.
pub fn encode_to<W: Write + Seek>(out: W, recording: &Recording<'_>) -> Result<W, RecordError> {
    let Recording {
        samples,
        steps,
        joint_names,
        images,
        camera_frame,
    } = *recording;
    let mut writer = ::mcap::Writer::new(out)?;
    let none = BTreeMap::new();
    let tf_schema = writer.add_schema(
        "foxglove.FrameTransforms",
        "jsonschema",
        FRAME_TRANSFORMS_SCHEMA.as_bytes(),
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
    // Written in time order (a stable sort keeps each instant's messages in the order
    // listed here), so readers that stream without the index see the run as it happened.
    let mut order: Vec<(f64, Message)> = Vec::new();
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
            Message::Transforms(i) => {
                let s = &samples[i];
                let mut transforms = vec![transform(
                    s.time,
                    "end_effector",
                    s.ee_position,
                    s.ee_quaternion,
                )];
                transforms.extend(
                    s.objects
                        .iter()
                        .map(|(id, p, q)| transform(s.time, id, *p, *q)),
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
                    json!({"transforms": [transform(t, camera_frame, p, q)]}),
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
pub fn write(path: &Path, recording: &Recording<'_>) -> Result<(), RecordError> {
    write_atomic_with(path, |file| encode_to(file, recording).map(|_| ()))
}
