//! From a repair to training data: the interpreter's 240 Hz run becomes the policy's 10 Hz
//! 7-D delta actions, and a replay through the closed-loop episode proves the conversion.
//!
//! The interpreter moves the arm as fast as the joints allow; the policy acts at
//! [`CONTROL_RATE`] with at most [`MAX_STEP_TRANSLATION`] and [`MAX_STEP_ROTATION`] a step.
//! So the recorded run is cut into control steps of 0.1 s of simulated time, and a step that
//! would move the TCP further than the limits allow (at 90 % of them, for headroom) ends
//! earlier: the repaired motion is re-timed to the policy's speed, never clipped. A step
//! also ends where the gripper command changes, so each action's gripper command (1 open,
//! 0 closed: closed while the interpreter closes the fingers or holds, open otherwise) is the
//! one in force for its whole step. An "open" command opens the hand fully
//! ([`OPEN_WIDTH`]), wider than the pre-grasp opening the interpreter used, so the fingers
//! need longer to close: each close command is held still for the extra closing time
//! before the motion goes on. Each action is the TCP delta between two samples in the
//! convention of [`target_pose`](crate::campaign::episode::target_pose): the translation in
//! the base frame and the roll/pitch/yaw of `R_next · R_nowᵀ`.
//!
//! The replay ([`replay`]) feeds the actions to [`run_episode`] from the same start state:
//! when it succeeds, its trace is a demonstration in exactly the form `vlamotor test`
//! records, and that trace (not the interpreter's) is the training data.

use nalgebra::{UnitQuaternion, Vector3};

use crate::campaign::episode::{
    Action, CONTROL_RATE, Episode, EpisodeError, EpisodeOptions, MAX_STEP_ROTATION,
    MAX_STEP_TRANSLATION, OPEN_WIDTH, Observation, Policy, PolicyOutput, run_episode,
};
use crate::exec::physics::Sample;
use crate::robot::{PoseError, unit_quaternion};
use crate::scene::{Scene, TaskSpec};
use crate::sim::SimState;
use crate::sim::gripper::DEFAULT_SPEED;

/// Share of the per-step limits a converted action may use.
const HEADROOM: f64 = 0.9;

/// A commanded opening below this is a close command, metres.
const CLOSED_BELOW: f64 = 0.005;

/// A sample's TCP pose with its orientation normalised: every quaternion that enters goes
/// through [`unit_quaternion`], so one written unnormalised (or as huge as `1e200`) turns
/// as its direction says, and a zero or non-finite one refuses the run instead of becoming
/// NaN actions.
#[derive(Debug, Clone, Copy)]
struct Tcp {
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
}

fn tcp_of(sample: &Sample) -> Result<Tcp, ConvertError> {
    let bad = |error| ConvertError::BadPose {
        time: sample.time,
        error,
    };
    if sample.ee_position.iter().any(|v| !v.is_finite()) {
        return Err(bad(PoseError::NotFinite));
    }
    Ok(Tcp {
        position: Vector3::from(sample.ee_position),
        rotation: unit_quaternion(sample.ee_quaternion).map_err(bad)?,
    })
}

fn open(sample: &Sample) -> bool {
    sample.gripper_command >= CLOSED_BELOW
}

/// The action that takes the TCP from sample `a` to sample `b`, with `gripper`.
fn delta(a: &Tcp, b: &Tcp, gripper: f64) -> Action {
    let dp = b.position - a.position;
    let turn = b.rotation * a.rotation.inverse();
    let (r, p, y) = turn.euler_angles();
    Action {
        delta: [dp.x, dp.y, dp.z, r, p, y],
        gripper,
    }
}

fn within_limits(action: &Action) -> bool {
    let d = action.delta;
    Vector3::new(d[0], d[1], d[2]).norm() <= HEADROOM * MAX_STEP_TRANSLATION
        && d[3..]
            .iter()
            .all(|v| v.abs() <= HEADROOM * MAX_STEP_ROTATION)
}

/// Why a run could not be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum ConvertError {
    /// Too few samples to make a step.
    #[error("the run has {0} samples; at least two are needed to make an action")]
    #[diagnostic(code(agent::too_short))]
    TooShort(usize),
    /// Two consecutive samples already move further than a control step may.
    #[error(
        "the TCP moves {0:.3} m or turns more than {MAX_STEP_ROTATION} rad between two samples at t = {1:.3} s"
    )]
    #[diagnostic(
        code(agent::too_fast),
        help("record the run at every physics step (a record period of 0)")
    )]
    TooFast(f64, f64),
    /// A sample's TCP pose is not a pose: a non-finite number or a zero quaternion.
    #[error("the TCP pose recorded at t = {time:.3} s is not a pose: {error}")]
    #[diagnostic(code(agent::bad_pose))]
    BadPose {
        /// Simulated time of the sample, seconds.
        time: f64,
        /// What is wrong with it.
        error: PoseError,
    },
}

/// The policy's actions that reproduce `samples` (a run recorded at every physics step),
/// re-timed to the per-step limits. Every sample's orientation is normalised; a sample
/// whose pose is not finite or whose quaternion is zero refuses the run
/// ([`ConvertError::BadPose`]).
pub fn to_policy_actions(samples: &[Sample]) -> Result<Vec<Action>, ConvertError> {
    if samples.len() < 2 {
        return Err(ConvertError::TooShort(samples.len()));
    }
    let tcp = samples.iter().map(tcp_of).collect::<Result<Vec<_>, _>>()?;
    let period = 1.0 / CONTROL_RATE;
    let mut actions = Vec::new();
    let mut i = 0;
    let last = samples.len() - 1;
    while i < last {
        let start = &samples[i];
        let command = open(&samples[i + 1]);
        // The end of the step: 0.1 s on, sooner where the gripper command changes.
        let mut j = i + 1;
        while j < last
            && samples[j + 1].time <= start.time + period + 1e-9
            && open(&samples[j + 1]) == command
        {
            j += 1;
        }
        let gripper = if command { 1.0 } else { 0.0 };
        let was_open = actions.last().is_none_or(|a: &Action| a.gripper >= 0.5);
        if was_open && !command {
            // The policy's hand is open wider than the interpreter's was: close in place
            // for the difference first, plus a step of margin.
            let extra = (OPEN_WIDTH - start.gripper).max(0.0) / DEFAULT_SPEED;
            for _ in 0..(extra * CONTROL_RATE).ceil() as usize + 1 {
                actions.push(Action::hold(0.0));
            }
        }
        // Sooner still where the TCP would move further than a step may.
        if !within_limits(&delta(&tcp[i], &tcp[j], gripper)) {
            let (mut lo, mut hi) = (i + 1, j);
            if !within_limits(&delta(&tcp[i], &tcp[lo], gripper)) {
                let d = tcp[lo].position - tcp[i].position;
                return Err(ConvertError::TooFast(d.norm(), start.time));
            }
            while lo < hi {
                let mid = (lo + hi).div_ceil(2);
                if within_limits(&delta(&tcp[i], &tcp[mid], gripper)) {
                    lo = mid;
                } else {
                    hi = mid - 1;
                }
            }
            j = lo;
        }
        actions.push(delta(&tcp[i], &tcp[j], gripper));
        i = j;
    }
    Ok(actions)
}

/// A policy that plays back recorded actions, then holds with the last gripper command.
#[derive(Debug, Clone)]
pub struct Playback {
    actions: Vec<Action>,
    next: usize,
}

impl Playback {
    /// Play `actions`.
    pub fn new(actions: Vec<Action>) -> Playback {
        Playback { actions, next: 0 }
    }
}

impl Policy for Playback {
    fn name(&self) -> &str {
        "playback"
    }

    fn version(&self) -> &str {
        "1"
    }

    fn reset(&mut self, _scene: &Scene, _task: &TaskSpec) {
        self.next = 0;
    }

    fn act(&mut self, _observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let action = match self.actions.get(self.next) {
            Some(a) => *a,
            None => Action::hold(self.actions.last().map_or(1.0, |a| a.gripper)),
        };
        self.next += 1;
        Ok(PolicyOutput {
            action,
            latent: None,
        })
    }
}

/// Replay `actions` through the closed-loop episode on `scene`, from `start` (a saved
/// state) or from the scene's settled start.
pub fn replay(
    scene: &Scene,
    actions: &[Action],
    start: Option<&SimState>,
) -> Result<Episode, EpisodeError> {
    let mut policy = Playback::new(actions.to_vec());
    run_episode(
        scene,
        &mut policy,
        &EpisodeOptions {
            horizon: Some(actions.len().max(1)),
            from_state: start.cloned(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(time: f64, x: f64, yaw: f64, command: f64) -> Sample {
        let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, yaw)
            .into_inner()
            .coords;
        Sample {
            time,
            joints: vec![0.0; 7],
            gripper: command,
            gripper_command: command,
            ee_position: [x, 0.0, 0.3],
            ee_quaternion: [q.x, q.y, q.z, q.w],
            objects: Vec::new(),
        }
    }

    #[test]
    fn slow_motion_is_cut_every_tenth_of_a_second() {
        // 1 s at 240 Hz, moving 1 cm/s: ten steps of 1 mm.
        let samples: Vec<Sample> = (0..=240)
            .map(|k| {
                let t = k as f64 / 240.0;
                sample(t, 0.4 + 0.01 * t, 0.0, 0.08)
            })
            .collect();
        let actions = to_policy_actions(&samples).unwrap();
        assert_eq!(actions.len(), 10);
        for a in &actions {
            assert!((a.delta[0] - 0.001).abs() < 1e-9, "{a:?}");
            assert_eq!(a.gripper, 1.0);
        }
    }

    #[test]
    fn fast_motion_is_retimed_within_the_limits_and_ends_where_it_ended() {
        // 0.5 s moving 1 m/s and turning 2 rad/s: more than the policy may do per 0.1 s.
        let samples: Vec<Sample> = (0..=120)
            .map(|k| {
                let t = k as f64 / 240.0;
                sample(t, 0.3 + t, 2.0 * t, 0.08)
            })
            .collect();
        let actions = to_policy_actions(&samples).unwrap();
        assert!(
            actions.len() > 10,
            "re-timed into more steps: {}",
            actions.len()
        );
        for a in &actions {
            assert!(within_limits(a), "{a:?}");
        }
        let x: f64 = actions.iter().map(|a| a.delta[0]).sum();
        let yaw: f64 = actions.iter().map(|a| a.delta[5]).sum();
        assert!(
            (x - 0.5).abs() < 1e-9 && (yaw - 1.0).abs() < 1e-6,
            "{x} {yaw}"
        );
    }

    #[test]
    fn a_gripper_change_starts_a_new_step() {
        let samples: Vec<Sample> = (0..=48)
            .map(|k| sample(k as f64 / 240.0, 0.4, 0.0, if k < 30 { 0.08 } else { 0.0 }))
            .collect();
        let actions = to_policy_actions(&samples).unwrap();
        let grippers: Vec<f64> = actions.iter().map(|a| a.gripper).collect();
        // Open, open up to the change, one held close (the hand was fully open), closed.
        assert_eq!(grippers, vec![1.0, 1.0, 0.0, 0.0], "{actions:?}");
        // From a 5 cm pre-grasp opening the policy's fully open hand needs 0.3 s more.
        let narrow: Vec<Sample> = samples
            .iter()
            .map(|s| Sample {
                gripper: s.gripper.min(0.05),
                ..s.clone()
            })
            .collect();
        let holds = to_policy_actions(&narrow).unwrap().len() - 3;
        assert_eq!(holds, 4);
        assert!(matches!(
            to_policy_actions(&samples[..1]),
            Err(ConvertError::TooShort(1))
        ));
    }

    #[test]
    fn unnormalised_quaternions_turn_as_their_direction_says() {
        let samples: Vec<Sample> = (0..=24)
            .map(|k| sample(k as f64 / 240.0, 0.4, 0.5 * k as f64 / 240.0, 0.08))
            .collect();
        let expected = to_policy_actions(&samples).unwrap();
        for scale in [1e-6, 3.0, 1e200] {
            let scaled: Vec<Sample> = samples
                .iter()
                .map(|s| Sample {
                    ee_quaternion: s.ee_quaternion.map(|v| v * scale),
                    ..s.clone()
                })
                .collect();
            let actions = to_policy_actions(&scaled).unwrap();
            assert_eq!(actions.len(), expected.len(), "{scale}");
            for (a, e) in actions.iter().zip(&expected) {
                for (x, y) in a.delta.iter().zip(&e.delta) {
                    assert!((x - y).abs() < 1e-12, "{scale}: {a:?} vs {e:?}");
                }
            }
        }
    }

    #[test]
    fn zero_or_non_finite_quaternions_and_positions_are_refused() {
        let good: Vec<Sample> = (0..=24)
            .map(|k| sample(k as f64 / 240.0, 0.4, 0.0, 0.08))
            .collect();
        type Spoil = fn(&mut Sample);
        let cases: [(Spoil, PoseError); 4] = [
            (|s| s.ee_quaternion = [0.0; 4], PoseError::ZeroQuaternion),
            (|s| s.ee_quaternion[3] = f64::NAN, PoseError::NotFinite),
            (|s| s.ee_quaternion[0] = f64::INFINITY, PoseError::NotFinite),
            (|s| s.ee_position[2] = f64::NAN, PoseError::NotFinite),
        ];
        for (spoil, expected) in cases {
            let mut samples = good.clone();
            spoil(&mut samples[12]);
            match to_policy_actions(&samples) {
                Err(ConvertError::BadPose { time, error }) => {
                    assert_eq!(error, expected);
                    assert!((time - 0.05).abs() < 1e-12, "{time}");
                }
                other => panic!("{expected:?}: {other:?}"),
            }
        }
    }
}
