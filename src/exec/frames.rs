//! Pictures of a run: camera frames of recorded moments and the contact sheet a person reads
//! a failure from.
//!
//! Frames are rendered *after* the run from the recorded [`Sample`]s (arm joints, gripper
//! opening, every object's full pose), not inside the physics loop: the simulation's timing
//! and results do not depend on whether anyone is filming, and the frame rate, camera and
//! image size can be chosen freely without touching the run.

use nalgebra::Isometry3;

use super::physics::Sample;
use super::run::RunReport;
use crate::render::{
    self, Frame, ObjectPose, PinholeCamera, RenderError, RenderOptions, RgbImage, RobotGeometry,
    SheetOptions, WristMount,
};
use crate::robot::Robot;
use crate::scene::Scene;
use crate::sim::SimState;

/// Half the rounding step of [`super::StepTrace::end_time_s`], seconds.
const END_TIME_TOLERANCE: f64 = 5e-5;

/// The link a wrist camera is mounted on.
const WRIST_LINK: &str = "panda_hand";

/// What the world looks like at one instant: enough to draw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Moment {
    /// Simulated time, seconds.
    pub time: f64,
    /// Arm joints, radians.
    pub joints: Vec<f64>,
    /// Gripper opening, metres.
    pub gripper: f64,
    /// Every object's pose.
    pub objects: Vec<ObjectPose>,
}

impl Moment {
    /// The moment a recorded sample holds.
    pub fn from_sample(sample: &Sample) -> Moment {
        Moment {
            time: sample.time,
            joints: sample.joints.clone(),
            gripper: sample.gripper,
            objects: sample
                .objects
                .iter()
                .map(|(id, position, rotation)| ObjectPose {
                    id: id.clone(),
                    position: *position,
                    rotation: *rotation,
                })
                .collect(),
        }
    }

    /// The moment a saved simulator state holds.
    pub fn from_state(state: &SimState) -> Moment {
        Moment {
            time: state.time,
            joints: state.arm_joints.clone(),
            gripper: state.gripper.width,
            objects: state
                .objects
                .iter()
                .map(|o| ObjectPose {
                    id: o.id.clone(),
                    position: o.position,
                    rotation: o.rotation,
                })
                .collect(),
        }
    }
}

/// Where the camera is.
#[derive(Debug, Clone, PartialEq)]
pub enum Viewpoint {
    /// A camera fixed in the scene.
    Fixed(PinholeCamera),
    /// A camera on the hand, moving with it.
    Wrist(WristMount),
}

/// Renders moments of one scene from one viewpoint.
#[derive(Debug, Clone)]
pub struct Filmer<'a> {
    scene: &'a Scene,
    robot: Option<Robot>,
    viewpoint: Viewpoint,
    options: RenderOptions,
}

impl<'a> Filmer<'a> {
    /// A filmer of `scene` with its robot `robot` (none: the robot is left out, and a wrist
    /// camera is an error), seen from `viewpoint`.
    pub fn new(
        scene: &'a Scene,
        robot: Option<Robot>,
        viewpoint: Viewpoint,
        options: RenderOptions,
    ) -> Filmer<'a> {
        Filmer {
            scene,
            robot,
            viewpoint,
            options,
        }
    }

    /// The camera at `moment` (a wrist camera follows the hand).
    pub fn camera(&self, moment: &Moment) -> Result<PinholeCamera, RenderError> {
        match &self.viewpoint {
            Viewpoint::Fixed(camera) => Ok(camera.clone()),
            Viewpoint::Wrist(mount) => {
                let no_hand = |problem: String| RenderError::BadGeometry {
                    what: "the wrist camera".into(),
                    problem,
                };
                let robot = self
                    .robot
                    .as_ref()
                    .ok_or_else(|| no_hand("rides on the robot, which is left out".into()))?;
                let hand: Isometry3<f64> = render::link_pose(
                    robot,
                    &moment.joints,
                    moment.gripper,
                    self.scene.robot.base,
                    WRIST_LINK,
                )?
                .ok_or_else(|| no_hand(format!("the robot has no link `{WRIST_LINK}`")))?;
                PinholeCamera::wrist(&hand, mount)
            }
        }
    }

    /// The scene as it is at `moment`, ready to render from any camera.
    pub fn world(&self, moment: &Moment) -> Result<render::World, RenderError> {
        let arm = match &self.robot {
            Some(robot) => Some(RobotGeometry::posed(
                robot,
                &moment.joints,
                moment.gripper,
                self.scene.robot.base,
            )?),
            None => None,
        };
        render::World::with_poses(self.scene, arm.as_ref(), &moment.objects)
    }

    /// Width and height of the frames, pixels.
    pub fn image_size(&self) -> (u32, u32) {
        match &self.viewpoint {
            Viewpoint::Fixed(camera) => (camera.width, camera.height),
            Viewpoint::Wrist(mount) => (mount.width, mount.height),
        }
    }

    /// The render options in use.
    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// RGB, depth and segmentation of `moment`.
    pub fn frame(&self, moment: &Moment) -> Result<Frame, RenderError> {
        self.shot(moment).map(|(frame, _)| frame)
    }

    /// [`Filmer::frame`], with the camera it was taken from (a wrist camera moves).
    pub fn shot(&self, moment: &Moment) -> Result<(Frame, PinholeCamera), RenderError> {
        let camera = self.camera(moment)?;
        let frame = self.world(moment)?.render(&camera, &self.options)?;
        Ok((frame, camera))
    }
}

/// The samples to turn into frames at `rate` frames per second: the first sample, then the
/// first one at or after every further `1 / rate` seconds.
pub fn frame_samples(samples: &[Sample], rate: f64) -> Vec<&Sample> {
    let period = if rate.is_finite() && rate > 0.0 {
        1.0 / rate
    } else {
        f64::INFINITY
    };
    let mut next = f64::NEG_INFINITY;
    let mut out = Vec::new();
    for s in samples {
        if s.time + 1e-9 >= next {
            out.push(s);
            // Frames stay on the grid of the rate, but a long gap between samples (or the
            // start) must not leave a backlog of frame times behind.
            next = if next + period < s.time {
                s.time + period
            } else {
                next + period
            };
        }
    }
    out
}

/// The key moments of a run with their captions: the start, the end of every step that ran
/// (its number, skill and status), and the final state.
pub fn key_moments(report: &RunReport) -> Vec<(Moment, String)> {
    let mut out = Vec::new();
    if let Some(first) = report.samples.first() {
        out.push((Moment::from_sample(first), "start".to_string()));
    }
    for step in &report.steps {
        if step.status == super::StepStatus::Skipped {
            continue;
        }
        // The last sample taken before the step ended (samples come at a fixed period);
        // the end time is rounded to 0.1 ms, hence the tolerance.
        let Some(sample) = report
            .samples
            .iter()
            .rev()
            .find(|s| s.time <= step.end_time_s + END_TIME_TOLERANCE)
        else {
            continue;
        };
        let status = match step.status {
            super::StepStatus::Ok => "ok",
            super::StepStatus::Failed => "FAILED",
            super::StepStatus::Skipped => "skipped",
        };
        out.push((
            Moment::from_sample(sample),
            format!("{}. {} {status}", step.step, step.skill),
        ));
    }
    let verdict = match &report.feedback {
        None => "final: success".to_string(),
        Some(f) => format!("final: {}", f.error_signal.kind.as_str()),
    };
    out.push((Moment::from_state(&report.final_state), verdict));
    out
}

/// Most frames per row of a run's contact sheet.
const SHEET_COLUMNS: u32 = 4;

fn sheet_options(cells: usize) -> SheetOptions {
    SheetOptions {
        columns: Some(SHEET_COLUMNS.min(cells.max(1) as u32)),
        ..SheetOptions::default()
    }
}

/// Check, before running, that the contact sheet of a program of `steps` steps can be made
/// at this filmer's image size (the sheet has at most `steps + 2` cells).
pub fn check_run_sheet(filmer: &Filmer<'_>, steps: usize) -> Result<(), RenderError> {
    let (w, h) = filmer.image_size();
    let cells = steps + 2;
    render::sheet_size(cells, w, h, &sheet_options(cells)).map(|_| ())
}

/// A contact sheet of a run's key moments ([`key_moments`]), each captioned.
pub fn run_sheet(filmer: &Filmer<'_>, report: &RunReport) -> Result<RgbImage, RenderError> {
    let moments = key_moments(report);
    let frames = moments
        .iter()
        .map(|(m, caption)| Ok((filmer.frame(m)?.rgb, caption.as_str())))
        .collect::<Result<Vec<_>, RenderError>>()?;
    let refs: Vec<(&RgbImage, &str)> = frames.iter().map(|(f, c)| (f, *c)).collect();
    render::contact_sheet(&refs, &sheet_options(refs.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(time: f64) -> Sample {
        Sample {
            time,
            joints: crate::scene::READY_JOINTS.to_vec(),
            gripper: 0.08,
            gripper_command: 0.08,
            ee_position: [0.0; 3],
            ee_quaternion: [0.0, 0.0, 0.0, 1.0],
            objects: Vec::new(),
        }
    }

    #[test]
    fn frames_are_taken_at_the_rate() {
        let samples: Vec<Sample> = (0..31).map(|i| sample(f64::from(i) / 30.0)).collect();
        let picked: Vec<f64> = frame_samples(&samples, 10.0)
            .iter()
            .map(|s| s.time)
            .collect();
        assert_eq!(picked.len(), 11, "{picked:?}");
        for (k, t) in picked.iter().enumerate() {
            assert!((t - k as f64 * 0.1).abs() < 1e-9, "{picked:?}");
        }
        // At a rate above the sampling rate every sample is a frame; zero gives the first.
        assert_eq!(frame_samples(&samples, 100.0).len(), 31);
        assert_eq!(frame_samples(&samples, 0.0).len(), 1);
        assert!(frame_samples(&[], 10.0).is_empty());
    }

    fn step(n: usize, status: super::super::StepStatus, end: f64) -> super::super::StepTrace {
        super::super::StepTrace {
            step: n,
            skill: format!("skill_{n}"),
            status,
            end_time_s: end,
            ops: Vec::new(),
        }
    }

    #[test]
    fn key_moments_are_the_start_each_step_end_and_the_final_state() {
        use super::super::StepStatus::{Failed, Ok, Skipped};
        use crate::exec::feedback::{ErrorKind, ErrorSignal};
        use crate::exec::run::{Feedback, StateDeviation};
        // Samples every 1/30 s; step 1 ends on the sample at 7/30 s, which its end time,
        // rounded to 0.1 ms, reads as 0.2333: that sample, not the one before, shows it.
        let samples: Vec<Sample> = (0..31).map(|i| sample(f64::from(i) / 30.0)).collect();
        let mut final_state = crate::sim::SimState {
            format: crate::sim::state::STATE_FORMAT,
            time: 1.5,
            steps: 360,
            arm_joints: crate::scene::READY_JOINTS.to_vec(),
            gripper: crate::sim::gripper::Gripper::at(0.02),
            objects: Vec::new(),
        };
        final_state.gripper.width = 0.02;
        let report = RunReport {
            success: false,
            steps: vec![
                step(1, Ok, 0.2333),
                step(2, Failed, 0.5667),
                step(3, Skipped, 0.5667),
            ],
            checker: None,
            feedback: Some(Feedback {
                error_signal: ErrorSignal {
                    kind: ErrorKind::GraspMissed,
                    step: 2,
                    message: String::new(),
                },
                state_deviation: StateDeviation {
                    object_position: None,
                    target_offset: None,
                    ee_to_object: None,
                    gripper_width: 0.02,
                    grasped: false,
                },
            }),
            duration_s: 1.5,
            final_state,
            samples,
        };
        let moments = key_moments(&report);
        let summary: Vec<(f64, &str)> = moments
            .iter()
            .map(|(m, caption)| ((m.time * 1e4).round() / 1e4, caption.as_str()))
            .collect();
        assert_eq!(
            summary,
            vec![
                (0.0, "start"),
                (0.2333, "1. skill_1 ok"),
                (0.5667, "2. skill_2 FAILED"),
                (1.5, "final: grasp-missed"),
            ]
        );
        assert_eq!(
            moments[3].0.gripper, 0.02,
            "the final moment is the saved state"
        );
    }

    #[test]
    fn a_gap_in_the_samples_does_not_burst_frames() {
        let samples = [sample(0.0), sample(5.0), sample(5.01), sample(5.1)];
        let picked: Vec<f64> = frame_samples(&samples, 10.0)
            .iter()
            .map(|s| s.time)
            .collect();
        assert_eq!(picked, vec![0.0, 5.0, 5.1]);
    }
}
