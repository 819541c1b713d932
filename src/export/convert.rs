//! From the episode form (an [`EpisodeTrace`]) to a dataset episode, and from a dataset
//! episode to the built-in policy's training samples.
//!
//! A step of a dataset is a recorded frame and the action taken there: proprioception as
//! the policy observes it, the environment state as it perceives it (object poses and
//! sizes, the task), the 7-D action, and the camera frames, rendered now from the recorded
//! poses at the size the dataset asks for. Training samples are computed from those
//! stored numbers only, so an episode read back from any format trains the policy exactly
//! as the episode it was exported from.

use nalgebra::UnitQuaternion;

use super::dataset::{CameraSpec, DatasetEpisode, DatasetSpec, DatasetStep, ExportError, KeyMap};
use super::source::SourceEpisode;
use crate::campaign::episode::{ACTION_NAMES, Action, STATE_NAMES, proprio_of};
use crate::campaign::learned::{
    ENVIRONMENT_DIM, ENVIRONMENT_NAMES, Sample, features_from, perceive, target,
};
use crate::campaign::trace::{EpisodeTrace, TraceFrame};
use crate::exec::frames::{Filmer, Viewpoint};
use crate::render::{CameraView, PinholeCamera, RenderOptions, WristMount};
use crate::robot::Robot;

/// The camera names a dataset may ask for.
pub const CAMERA_NAMES: [&str; 2] = ["front", "wrist"];

/// The spec of a dataset of the built-in robot's episodes.
pub fn builtin_spec(name: &str, fps: f64, cameras: Vec<CameraSpec>, keys: KeyMap) -> DatasetSpec {
    let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect();
    DatasetSpec {
        name: name.to_string(),
        fps,
        robot_type: "panda".into(),
        state_names: names(&STATE_NAMES),
        environment_names: names(&ENVIRONMENT_NAMES),
        action_names: names(&ACTION_NAMES),
        cameras,
        keys,
    }
}

/// One step to export: a frame and the action taken from it.
struct Step<'a> {
    trace: &'a EpisodeTrace,
    frame: &'a TraceFrame,
    action: Action,
}

/// The steps of `trace` at `stride` frames per step: each step's action is the
/// composition of the actions it spans (translations add; rotations compose as the
/// episode applies them, in the base frame), with the last gripper command in force.
fn steps_of(trace: &EpisodeTrace, stride: usize) -> Vec<Step<'_>> {
    trace
        .actions
        .chunks(stride)
        .enumerate()
        .map(|(j, chunk)| {
            let mut t = [0.0; 3];
            let mut r = UnitQuaternion::identity();
            for a in chunk {
                for (acc, d) in t.iter_mut().zip(&a.delta[..3]) {
                    *acc += d;
                }
                r = UnitQuaternion::from_euler_angles(a.delta[3], a.delta[4], a.delta[5]) * r;
            }
            let (roll, pitch, yaw) = r.euler_angles();
            let gripper = chunk.last().map_or(1.0, |a| a.gripper);
            Step {
                trace,
                frame: &trace.frames[j * stride],
                action: Action {
                    delta: [t[0], t[1], t[2], roll, pitch, yaw],
                    gripper,
                },
            }
        })
        .collect()
}

/// Frames per step for a dataset at `fps` from episodes recorded at `rate_hz`.
fn stride(rate_hz: f64, fps: f64) -> Result<usize, String> {
    let ratio = rate_hz / fps;
    let stride = ratio.round();
    if !(fps.is_finite() && fps > 0.0) || stride < 1.0 || (ratio - stride).abs() > 1e-6 {
        return Err(format!(
            "the episodes are recorded at {rate_hz} Hz, so a dataset can have {rate_hz} fps or \
             an integer fraction of it, not {fps}"
        ));
    }
    Ok(stride as usize)
}

/// The dataset episode of `source` for `spec`. `prefix`, when given, is the failed
/// episode a from-failure repair continues, whose steps come first: the exported episode
/// then runs from the scene's start to the repaired end.
pub fn dataset_episode(
    source: &SourceEpisode,
    prefix: Option<&EpisodeTrace>,
    spec: &DatasetSpec,
) -> Result<DatasetEpisode, ExportError> {
    let bad = |problem: String| ExportError::BadEpisode {
        episode: source.provenance.case_id.clone(),
        problem,
    };
    let trace = &source.trace;
    let task = trace
        .scene
        .task
        .as_ref()
        .ok_or_else(|| bad("its scene has no task".into()))?;
    let stride = stride(trace.rate_hz, spec.fps).map_err(bad)?;
    let mut steps = Vec::new();
    for part in prefix.into_iter().chain([trace]) {
        if (part.rate_hz - trace.rate_hz).abs() > 1e-9 || part.objects != trace.objects {
            return Err(bad(
                "the failed episode and its repair are not of one scene and rate".into(),
            ));
        }
        steps.extend(steps_of(part, stride));
    }
    if steps.is_empty() {
        return Err(bad("it has no steps".into()));
    }
    let robot = Robot::panda();
    let mut filmers = Vec::with_capacity(spec.cameras.len());
    for camera in &spec.cameras {
        let viewpoint = match camera.name.as_str() {
            "front" => Viewpoint::Fixed(
                PinholeCamera::view(CameraView::Scene, &trace.scene, camera.width, camera.height)
                    .map_err(|e| bad(format!("camera `front`: {e}")))?,
            ),
            "wrist" => Viewpoint::Wrist(WristMount::panda_default(camera.width, camera.height)),
            other => {
                return Err(bad(format!(
                    "no camera `{other}`: choose from {}",
                    CAMERA_NAMES.join(", ")
                )));
            }
        };
        filmers.push(Filmer::new(
            &trace.scene,
            Some(robot.clone()),
            viewpoint,
            RenderOptions::default(),
        ));
    }
    let mut out = Vec::with_capacity(steps.len());
    for step in &steps {
        let state = proprio_of(&step.frame.tcp_pose(), step.frame.gripper);
        let environment = perceive(&trace.scene, task, |id| {
            let i = step.trace.object_index(id)?;
            Some((
                step.frame.object_position(i).into(),
                step.frame.object_yaw(i),
            ))
        });
        let mut images = Vec::with_capacity(filmers.len());
        for (filmer, camera) in filmers.iter().zip(&spec.cameras) {
            let frame = filmer
                .frame(&step.trace.moment_at(step.frame))
                .map_err(|e| bad(format!("camera `{}`: {e}", camera.name)))?;
            images.push(
                frame
                    .rgb
                    .to_png()
                    .map_err(|e| bad(format!("camera `{}`: {e}", camera.name)))?,
            );
        }
        out.push(DatasetStep {
            state: state.iter().map(|v| *v as f32).collect(),
            environment_state: environment.iter().map(|v| *v as f32).collect(),
            action: step.action.to_vector().iter().map(|v| *v as f32).collect(),
            images,
        });
    }
    let episode = DatasetEpisode {
        task: task.instruction.clone(),
        provenance: source.provenance.clone(),
        steps: out,
    };
    episode.validate(spec)?;
    Ok(episode)
}

/// The built-in policy's training samples of a dataset episode (its stored state,
/// environment state and action; images are not used).
pub fn samples(episode: &DatasetEpisode) -> Result<Vec<Sample>, ExportError> {
    let bad = |problem: String| ExportError::BadEpisode {
        episode: episode.provenance.case_id.clone(),
        problem,
    };
    episode
        .steps
        .iter()
        .enumerate()
        .map(|(k, step)| {
            let state: [f64; 8] = widen(&step.state)
                .ok_or_else(|| bad(format!("step {k}: the state is not 8 numbers")))?;
            let environment: [f64; ENVIRONMENT_DIM] =
                widen(&step.environment_state).ok_or_else(|| {
                    bad(format!(
                        "step {k}: the environment state is not {ENVIRONMENT_DIM} numbers \
                         (the built-in policy learns from datasets vlamotor exported)"
                    ))
                })?;
            let action: [f64; 7] = widen(&step.action)
                .ok_or_else(|| bad(format!("step {k}: the action is not 7 numbers")))?;
            let all_finite = state
                .iter()
                .chain(&environment)
                .chain(&action)
                .all(|v| v.is_finite());
            if !all_finite {
                return Err(bad(format!("step {k} holds a number that is not finite")));
            }
            let action = Action {
                delta: [
                    action[0], action[1], action[2], action[3], action[4], action[5],
                ],
                gripper: action[6],
            };
            Ok((features_from(&state, &environment), target(&action)))
        })
        .collect()
}

fn widen<const N: usize>(values: &[f32]) -> Option<[f64; N]> {
    let v: Vec<f64> = values.iter().map(|v| f64::from(*v)).collect();
    v.try_into().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strides_divide_the_rate() {
        assert_eq!(stride(10.0, 10.0), Ok(1));
        assert_eq!(stride(10.0, 5.0), Ok(2));
        assert!(stride(10.0, 3.0).is_err());
        assert!(stride(10.0, 20.0).is_err());
        assert!(stride(10.0, 0.0).is_err());
        assert!(stride(10.0, f64::NAN).is_err());
    }
}
