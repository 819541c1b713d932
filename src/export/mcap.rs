//! MCAP recordings of runs, with JSON-encoded messages in Foxglove's schemas so they open in
//! Foxglove: `/tf` (`foxglove.FrameTransforms`: the end effector and every object in the
//! `world` frame), `/joint_states` (names and positions), `/gripper` (opening), and
//! `/steps` (one annotation per step: skill and status).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use serde_json::json;

use crate::exec::StepTrace;
use crate::exec::physics::Sample;
use crate::fsio::{FileError, write_atomic};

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
const STEP_SCHEMA: &str = r#"{"title":"vlamotor.Step","type":"object","properties":{"timestamp":{"type":"object"},"step":{"type":"integer"},"skill":{"type":"string"},"status":{"type":"string"}}}"#;

fn stamp(t: f64) -> serde_json::Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Encode a recording of `samples` (and the steps' outcomes, stamped at the end of the run)
/// as MCAP bytes.
pub fn encode(
    samples: &[Sample],
    steps: &[StepTrace],
    joint_names: &[String],
) -> Result<Vec<u8>, RecordError> {
    let mut writer = ::mcap::Writer::new(Cursor::new(Vec::new()))?;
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
    let mut sequence = 0u32;
    let mut write = |writer: &mut ::mcap::Writer<Cursor<Vec<u8>>>,
                     channel: u16,
                     t: f64,
                     value: serde_json::Value|
     -> Result<(), RecordError> {
        sequence += 1;
        let header = ::mcap::records::MessageHeader {
            channel_id: channel,
            sequence,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        writer.write_to_known_channel(&header, value.to_string().as_bytes())?;
        Ok(())
    };
    for s in samples {
        let frame = |child: &str, p: [f64; 3], q: [f64; 4]| {
            json!({"timestamp": stamp(s.time), "parent_frame_id": "world", "child_frame_id": child,
                   "translation": {"x": p[0], "y": p[1], "z": p[2]},
                   "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}})
        };
        let mut transforms = vec![frame("end_effector", s.ee_position, s.ee_quaternion)];
        transforms.extend(s.objects.iter().map(|(id, p, q)| frame(id, *p, *q)));
        write(&mut writer, tf, s.time, json!({"transforms": transforms}))?;
        write(
            &mut writer,
            js,
            s.time,
            json!({"timestamp": stamp(s.time), "name": joint_names, "position": s.joints}),
        )?;
        write(
            &mut writer,
            gr,
            s.time,
            json!({"timestamp": stamp(s.time), "width": s.gripper}),
        )?;
    }
    let end = samples.last().map_or(0.0, |s| s.time);
    for step in steps {
        let status = serde_json::to_value(step.status).unwrap_or_default();
        write(
            &mut writer,
            st,
            end,
            json!({"timestamp": stamp(end), "step": step.step, "skill": step.skill, "status": status}),
        )?;
    }
    writer.finish()?;
    Ok(writer.into_inner().into_inner())
}

/// Encode and write atomically.
pub fn write(
    path: &Path,
    samples: &[Sample],
    steps: &[StepTrace],
    joint_names: &[String],
) -> Result<(), RecordError> {
    let bytes = encode(samples, steps, joint_names)?;
    write_atomic(path, &bytes)?;
    Ok(())
}
