//! Episode traces: the world at every control step of an episode, compactly, so that later
//! stages (failure abstraction, repair from the final state, training data) can read what
//! happened without running it again.
//!
//! A trace is the sidecar `RUNS/<id>.episode.json` of a run record, and the form repaired
//! trajectories and expert demonstrations take too: one kind of episode for `test`, `repair`
//! and training. Numbers are rounded to 0.01 mm / 1e-5 rad so files stay small and stable.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::episode::Action;
use crate::exec::frames::{Filmer, Moment, Viewpoint};
use crate::render::{
    CameraView, ObjectPose, PinholeCamera, RenderError, RenderOptions, RgbImage, SheetOptions,
};
use crate::robot::Robot;
use crate::scene::Scene;
use crate::sim::{SimState, World};

/// Version of the [`EpisodeTrace`] format.
pub const TRACE_FORMAT: u32 = 1;

/// Largest trace file read (a 10 000-step episode of a cluttered scene, with room).
pub const MAX_TRACE_BYTES: u64 = 256 << 20;

/// The world at one control step (before the step's action, or after the last one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TraceFrame {
    /// Simulated time, seconds.
    pub time: f64,
    /// Arm joints, radians, base first.
    pub joints: Vec<f64>,
    /// Gripper opening, metres.
    pub gripper: f64,
    /// TCP position (x, y, z, metres) and orientation ([x, y, z, w]).
    pub tcp: [f64; 7],
    /// Every object's position and orientation, in the order of [`EpisodeTrace::objects`].
    pub objects: Vec<[f64; 7]>,
    /// Indices of the objects some finger pad touches.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pad_contacts: Vec<usize>,
    /// Indices of the objects both pads touch (held).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub grasped: Vec<usize>,
    /// Indices of the objects a robot link other than the pads touches.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub arm_contacts: Vec<usize>,
}

impl TraceFrame {
    /// The TCP pose.
    pub fn tcp_pose(&self) -> crate::robot::Pose {
        let [x, y, z, qx, qy, qz, qw] = self.tcp;
        crate::robot::Pose::from_parts(
            nalgebra::Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
        )
    }

    /// Position of object `i` (an index into [`EpisodeTrace::objects`]).
    pub fn object_position(&self, i: usize) -> Vector3<f64> {
        let o = self.objects[i];
        Vector3::new(o[0], o[1], o[2])
    }

    /// Orientation of object `i`.
    pub fn object_rotation(&self, i: usize) -> UnitQuaternion<f64> {
        let o = self.objects[i];
        UnitQuaternion::from_quaternion(Quaternion::new(o[6], o[3], o[4], o[5]))
    }

    /// Heading of object `i`: the angle of its x axis projected on the table, about z (as
    /// the simulator reports it).
    pub fn object_yaw(&self, i: usize) -> f64 {
        let x = self.object_rotation(i) * Vector3::x();
        x.y.atan2(x.x)
    }
}

/// An episode at the control rate: `frames[k]` is the world before action `k`, and the last
/// frame the world after the last action (`frames.len() == actions.len() + 1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EpisodeTrace {
    /// Must be [`TRACE_FORMAT`].
    pub format: u32,
    /// Control steps per second.
    pub rate_hz: f64,
    /// The scene the episode ran in (so a trace is read, repaired and rendered on its own).
    pub scene: Scene,
    /// Object ids, scene order.
    pub objects: Vec<String>,
    /// One frame per control step, and one after the last.
    pub frames: Vec<TraceFrame>,
    /// The actions as executed (after clipping).
    pub actions: Vec<Action>,
    /// The world at the start, to replay the episode from.
    pub start_state: SimState,
    /// The world at the end, to continue from (a repair starts here).
    pub final_state: SimState,
}

fn round5(v: f64) -> f64 {
    let r = (v * 1e5).round() / 1e5;
    if r == 0.0 { 0.0 } else { r }
}

/// The frame of `world` now.
pub fn frame(world: &World) -> TraceFrame {
    let tcp = world.ee_pose();
    let t = tcp.translation.vector;
    let q = tcp.rotation.into_inner().coords;
    let ids: Vec<&str> = world.object_ids().collect();
    let mut pad_contacts = Vec::new();
    let mut grasped = Vec::new();
    for (i, id) in ids.iter().enumerate() {
        match world.fingers_touching(id) {
            (true, true) => {
                pad_contacts.push(i);
                grasped.push(i);
            }
            (false, false) => {}
            _ => pad_contacts.push(i),
        }
    }
    let mut arm_contacts: Vec<usize> = world
        .arm_contacts()
        .iter()
        .filter(|c| !c.finger)
        .filter_map(|c| ids.iter().position(|id| *id == c.other))
        .collect();
    arm_contacts.sort_unstable();
    arm_contacts.dedup();
    TraceFrame {
        time: round5(world.time()),
        joints: world.arm_joints().iter().map(|v| round5(*v)).collect(),
        gripper: round5(world.gripper_width()),
        tcp: [t.x, t.y, t.z, q.x, q.y, q.z, q.w].map(round5),
        objects: world
            .objects()
            .iter()
            .map(|o| {
                let [x, y, z] = o.position;
                let [qx, qy, qz, qw] = o.rotation;
                [x, y, z, qx, qy, qz, qw].map(round5)
            })
            .collect(),
        pad_contacts,
        grasped,
        arm_contacts,
    }
}

impl EpisodeTrace {
    /// An empty trace of `world`, a simulation of `scene`, as it is now (its first frame
    /// and start state).
    pub fn start(scene: &Scene, world: &World, rate_hz: f64) -> EpisodeTrace {
        let state = world.snapshot();
        EpisodeTrace {
            format: TRACE_FORMAT,
            rate_hz,
            scene: scene.clone(),
            objects: world.object_ids().map(str::to_string).collect(),
            frames: vec![frame(world)],
            actions: Vec::new(),
            start_state: state.clone(),
            final_state: state,
        }
    }

    /// Record that `action` ran and left `world` as it is now.
    pub fn push(&mut self, action: Action, world: &World) {
        self.actions.push(action);
        self.frames.push(frame(world));
    }

    /// Record the world at the end (once, after the last [`EpisodeTrace::push`]).
    pub fn finish(&mut self, world: &World) {
        self.final_state = world.snapshot();
    }

    /// What the world looks like at `frame` (one of this trace's frames), for rendering.
    pub fn moment_at(&self, frame: &TraceFrame) -> Moment {
        Moment {
            time: frame.time,
            joints: frame.joints.clone(),
            gripper: frame.gripper,
            objects: self
                .objects
                .iter()
                .zip(&frame.objects)
                .map(|(id, o)| ObjectPose {
                    id: id.clone(),
                    position: [o[0], o[1], o[2]],
                    rotation: [o[3], o[4], o[5], o[6]],
                })
                .collect(),
        }
    }

    /// A contact sheet of `cells` frames spread evenly over the episode (the first and the
    /// last included), each `width` × `height` from the scene's camera, captioned with its
    /// time: what a person looks at to see what happened.
    pub fn contact_sheet(
        &self,
        cells: usize,
        width: u32,
        height: u32,
    ) -> Result<RgbImage, RenderError> {
        let n = self.frames.len();
        if n == 0 || cells == 0 {
            return Err(RenderError::EmptySheet);
        }
        let cells = cells.min(n);
        let camera = PinholeCamera::view(CameraView::Scene, &self.scene, width, height)?;
        let filmer = Filmer::new(
            &self.scene,
            Some(Robot::panda()),
            Viewpoint::Fixed(camera),
            RenderOptions::default(),
        );
        let mut frames = Vec::with_capacity(cells);
        for k in 0..cells {
            let i = if cells == 1 {
                n - 1
            } else {
                k * (n - 1) / (cells - 1)
            };
            let frame = &self.frames[i];
            let image = filmer.frame(&self.moment_at(frame))?.rgb;
            frames.push((image, format!("t = {:.1} s", frame.time)));
        }
        let refs: Vec<(&RgbImage, &str)> = frames.iter().map(|(f, c)| (f, c.as_str())).collect();
        // A near-square grid: two sheets fit side by side on a page.
        crate::render::contact_sheet(&refs, &SheetOptions::default())
    }

    /// The index of object `id`.
    pub fn object_index(&self, id: &str) -> Option<usize> {
        self.objects.iter().position(|o| o == id)
    }

    /// Parse a trace, refusing other format versions and inconsistent shapes.
    pub fn from_json_str(text: &str) -> Result<EpisodeTrace, String> {
        let trace: EpisodeTrace = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if trace.format != TRACE_FORMAT {
            return Err(format!(
                "episode format {} is not {TRACE_FORMAT}, the one this vlamotor reads",
                trace.format
            ));
        }
        if trace.frames.len() != trace.actions.len() + 1 {
            return Err(format!(
                "an episode of {} actions must have {} frames, not {}",
                trace.actions.len(),
                trace.actions.len() + 1,
                trace.frames.len()
            ));
        }
        let n = trace.objects.len();
        if let Some(k) = trace.frames.iter().position(|f| {
            f.objects.len() != n
                || f.pad_contacts
                    .iter()
                    .chain(&f.grasped)
                    .chain(&f.arm_contacts)
                    .any(|i| *i >= n)
        }) {
            return Err(format!(
                "frame {k} does not match the episode's {n} objects"
            ));
        }
        let finite = |v: &f64| v.is_finite();
        if let Some(k) = trace.frames.iter().position(|f| {
            !(f.time.is_finite()
                && f.gripper.is_finite()
                && f.joints.iter().all(finite)
                && f.tcp.iter().all(finite)
                && f.objects.iter().flatten().all(finite))
        }) {
            return Err(format!("frame {k} has a number that is not finite"));
        }
        // Orientations are written as unit quaternions rounded to 1e-5: one far from unit
        // length was not written by vlamotor, and would turn into NaN or a wrong turn.
        let unit = |q: &[f64]| (q.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs() < 1e-3;
        if let Some(k) = trace
            .frames
            .iter()
            .position(|f| !unit(&f.tcp[3..]) || f.objects.iter().any(|o| !unit(&o[3..])))
        {
            return Err(format!(
                "frame {k} has an orientation that is not a unit quaternion"
            ));
        }
        if let Some(p) = trace.scene.problems().into_iter().next() {
            return Err(format!("its scene is invalid: {p}"));
        }
        if trace
            .scene
            .object_ids()
            .ne(trace.objects.iter().map(String::as_str))
        {
            return Err("its objects are not its scene's".to_string());
        }
        for state in [&trace.start_state, &trace.final_state] {
            if let Some(p) = state.problems().into_iter().next() {
                return Err(p);
            }
        }
        Ok(trace)
    }

    /// Read and check the trace file at `path` (the message names the file).
    pub fn read(path: &std::path::Path) -> Result<EpisodeTrace, String> {
        let text = crate::fsio::read_text(path, MAX_TRACE_BYTES).map_err(|e| e.to_string())?;
        EpisodeTrace::from_json_str(&text)
            .map_err(|e| format!("{}: not an episode trace: {e}", path.display()))
    }

    /// Compact JSON (a trace is read by tools, not people).
    pub fn to_json_string(&self) -> String {
        // Plain data with finite numbers: serialising cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::episode::{
        EpisodeOptions, Observation, Policy, PolicyOutput, run_episode,
    };
    use crate::scene::TaskSpec;

    /// Holds still with the hand open.
    struct Still;

    impl Policy for Still {
        fn name(&self) -> &str {
            "still"
        }
        fn version(&self) -> &str {
            "1"
        }
        fn reset(&mut self, _: &Scene, _: &TaskSpec) {}
        fn act(&mut self, _: &Observation<'_>) -> Result<PolicyOutput, String> {
            Ok(PolicyOutput {
                action: Action::hold(1.0),
                latent: None,
            })
        }
    }

    #[test]
    fn a_trace_reads_back_and_bad_orientations_are_refused() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/pick_up/cube.scene.json");
        let scene = Scene::from_path(&path).unwrap();
        let options = EpisodeOptions {
            horizon: Some(2),
            ..EpisodeOptions::default()
        };
        let episode = run_episode(&scene, &mut Still, &options).unwrap();
        let text = episode.trace.to_json_string();
        let back = EpisodeTrace::from_json_str(&text).unwrap();
        assert_eq!(back.frames.len(), 3);
        let mut bad = back.clone();
        bad.frames[1].objects[0][3..].copy_from_slice(&[0.0; 4]);
        let err = EpisodeTrace::from_json_str(&bad.to_json_string()).unwrap_err();
        assert!(
            err.contains("frame 1") && err.contains("unit quaternion"),
            "{err}"
        );
        let mut bad = back;
        bad.frames[0].tcp[6] = 3.0;
        assert!(EpisodeTrace::from_json_str(&bad.to_json_string()).is_err());
    }

    #[test]
    fn a_contact_sheet_shows_the_first_and_last_frames_in_a_grid() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/pick_up/cube.scene.json");
        let scene = Scene::from_path(&path).unwrap();
        let options = EpisodeOptions {
            horizon: Some(4),
            ..EpisodeOptions::default()
        };
        let trace = run_episode(&scene, &mut Still, &options).unwrap().trace;
        let first = trace.moment_at(&trace.frames[0]);
        assert_eq!(first.objects.len(), trace.objects.len());
        assert_eq!(first.objects[0].id, trace.objects[0]);
        // Four cells of 40 × 30: a 2 × 2 grid, larger than the frames it holds.
        let sheet = trace.contact_sheet(4, 40, 30).unwrap();
        assert!(sheet.width >= 80 && sheet.width < 160, "{}", sheet.width);
        assert!(sheet.height >= 60, "{}", sheet.height);
        // More cells than frames: one per frame.
        let all = trace.contact_sheet(50, 40, 30).unwrap();
        assert!(all.width >= 120, "five frames: three columns");
        assert!(matches!(
            trace.contact_sheet(0, 40, 30),
            Err(RenderError::EmptySheet)
        ));
    }
}
