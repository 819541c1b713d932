//! Clients of policy servers: a real VLA behind a network service, tested like the built-in
//! policies.
//!
//! - [`openpi`]: openpi's websocket protocol (π0, π0.5 and the other models openpi serves).
//! - [`openvla`]: OpenVLA's REST server (`POST /act`).
//!
//! Both see what a camera sees ([`crate::campaign::camera`]), send it with the proprioception
//! and the instruction, and turn the answer into this robot's action through one
//! [`ActionConvention`]. What goes wrong on the way — a refused connection, a timeout, a
//! server error, a malformed reply — is a [`ClientError`], which the campaign records as an
//! *errored* case, never as a failure of the policy. Requests that may succeed when tried
//! again (refused connections, timeouts, dropped connections, HTTP 429/5xx) are retried
//! [`ClientOptions::retries`] times with capped exponential backoff.

pub mod numpy;
pub mod openpi;
pub mod openvla;

use std::path::Path;
use std::time::Duration;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::camera::CameraRequest;
use super::episode::{Action, OPEN_WIDTH, Observation};
use crate::fsio;
use crate::robot::Pose;

/// Largest reply read from a policy server.
pub const MAX_REPLY_BYTES: usize = 64 << 20;

/// Largest observation-key file read.
const MAX_KEYS_BYTES: u64 = 1 << 16;

/// First wait between retries; it doubles up to [`MAX_BACKOFF`].
const BACKOFF: Duration = Duration::from_millis(200);

/// Longest wait between retries.
const MAX_BACKOFF: Duration = Duration::from_secs(5);

/// Why a policy server could not serve a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClientError {
    /// Nothing answered at the address, or the connection dropped.
    #[error("{server}: {message}")]
    Unreachable {
        /// The server.
        server: String,
        /// What the system said.
        message: String,
    },
    /// The server did not answer within the timeout.
    #[error("{server}: no answer within {after:?}")]
    Timeout {
        /// The server.
        server: String,
        /// The limit.
        after: Duration,
    },
    /// The server reported an error (an openpi text frame, OpenVLA's `"error"` body, an
    /// HTTP error status).
    #[error("{server}: the server reported an error: {message}")]
    Server {
        /// The server.
        server: String,
        /// What it said (a traceback, cut).
        message: String,
        /// Whether trying again may help (HTTP 429 and 5xx).
        retryable: bool,
    },
    /// The reply is not what the protocol says.
    #[error("{server}: malformed reply: {message}")]
    Malformed {
        /// The server.
        server: String,
        /// What is wrong.
        message: String,
    },
    /// The client is configured in a way no request can succeed with.
    #[error("{0}")]
    Config(String),
}

impl ClientError {
    /// Whether another attempt may succeed.
    pub fn is_retryable(&self) -> bool {
        match self {
            ClientError::Unreachable { .. } | ClientError::Timeout { .. } => true,
            ClientError::Server { retryable, .. } => *retryable,
            ClientError::Malformed { .. } | ClientError::Config(_) => false,
        }
    }
}

/// Call `attempt` until it succeeds, fails for good, or `retries` retries are spent, waiting
/// with capped exponential backoff between tries.
pub fn with_retries<T>(
    retries: u32,
    mut attempt: impl FnMut() -> Result<T, ClientError>,
) -> Result<T, ClientError> {
    let mut tries = 0;
    loop {
        match attempt() {
            Ok(value) => return Ok(value),
            Err(e) if e.is_retryable() && tries < retries => {
                std::thread::sleep(crate::net::backoff(BACKOFF, tries, MAX_BACKOFF, None));
                tries += 1;
            }
            Err(e) => return Err(e),
        }
    }
}

/// What the robot's proprioception looks like on the wire.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum StateLayout {
    /// vlamotor's 8 values: TCP position, TCP rotation vector from the top-down grasp,
    /// gripper opening (m) and its fraction of fully open.
    #[default]
    Vlamotor,
    /// LIBERO's 8 values: end-effector position, its orientation as an axis-angle vector,
    /// and the two finger joint positions (half the opening each, the second negative).
    Libero,
}

/// Which observation key carries what (`--obs-keys libero|droid|FILE.json`). A key left out
/// is not sent; the wrist camera is rendered only when `wrist_image` is named.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObsKeys {
    /// The scene camera's RGB image (uint8, height × width × 3).
    #[serde(default)]
    pub image: Option<String>,
    /// The wrist camera's RGB image.
    #[serde(default)]
    pub wrist_image: Option<String>,
    /// The proprioception vector (float32), laid out as `state_layout` says.
    #[serde(default)]
    pub state: Option<String>,
    /// Layout of `state`.
    #[serde(default)]
    pub state_layout: StateLayout,
    /// The 7 arm joint positions, radians (float32).
    #[serde(default)]
    pub joint_position: Option<String>,
    /// The gripper as one value, 0 open and 1 closed (DROID's convention; float32).
    #[serde(default)]
    pub gripper_position: Option<String>,
    /// The instruction (a string).
    #[serde(default)]
    pub prompt: Option<String>,
}

impl ObsKeys {
    /// LIBERO's keys, as openpi's π0/π0.5 LIBERO checkpoints take them.
    pub fn libero() -> ObsKeys {
        ObsKeys {
            image: Some("observation/image".into()),
            wrist_image: Some("observation/wrist_image".into()),
            state: Some("observation/state".into()),
            state_layout: StateLayout::Libero,
            joint_position: None,
            gripper_position: None,
            prompt: Some("prompt".into()),
        }
    }

    /// DROID's keys, as openpi's DROID checkpoints take them.
    pub fn droid() -> ObsKeys {
        ObsKeys {
            image: Some("observation/exterior_image_1_left".into()),
            wrist_image: Some("observation/wrist_image_left".into()),
            state: None,
            state_layout: StateLayout::Vlamotor,
            joint_position: Some("observation/joint_position".into()),
            gripper_position: Some("observation/gripper_position".into()),
            prompt: Some("prompt".into()),
        }
    }

    /// `libero`, `droid`, or a JSON file of this struct's fields.
    pub fn from_arg(text: &str) -> Result<ObsKeys, String> {
        match text {
            "libero" => Ok(ObsKeys::libero()),
            "droid" => Ok(ObsKeys::droid()),
            path => {
                let text = fsio::read_text(Path::new(path), MAX_KEYS_BYTES)
                    .map_err(|e| format!("{e} (give libero, droid or a JSON file of keys)"))?;
                let keys: ObsKeys = serde_json::from_str(&text).map_err(|e| {
                    format!(
                        "{path}: not an observation key map: {e} (fields: image, wrist_image, \
                         state, state_layout, joint_position, gripper_position, prompt)"
                    )
                })?;
                if keys.image.is_none() && keys.state.is_none() && keys.joint_position.is_none() {
                    return Err(format!(
                        "{path}: the key map sends neither an image nor a state"
                    ));
                }
                Ok(keys)
            }
        }
    }
}

/// What the numbers of a policy's action mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionSpace {
    /// 7 values: TCP translation (m), rotation deltas (roll, pitch, yaw, rad), gripper.
    #[default]
    DeltaTcp,
    /// 8 values: absolute arm joint targets (rad) and the gripper.
    JointPositions,
}

/// The frame delta actions are expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionFrame {
    /// The robot base (Bridge, OpenVLA, LIBERO).
    #[default]
    Base,
    /// The TCP's own frame.
    Tcp,
}

/// How a delta action writes its turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RotationForm {
    /// Roll, pitch and yaw deltas (Bridge, OpenVLA).
    #[default]
    Rpy,
    /// A rotation vector, axis times angle (robosuite's and LIBERO's controller).
    AxisAngle,
}

/// How a policy's raw action maps onto this robot's [`Action`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActionConvention {
    /// What the values are.
    pub space: ActionSpace,
    /// The frame of deltas.
    pub frame: ActionFrame,
    /// How deltas write the turn.
    pub rotation: RotationForm,
    /// The gripper value that means open: 1 (Bridge, OpenVLA: 0 is closed), 0 (1 is
    /// closed) or −1 (LIBERO: +1 is closed).
    pub gripper_open: i8,
    /// Factors on the translation and rotation deltas (LIBERO's controller takes actions in
    /// [−1, 1] and moves 0.05 m and 0.5 rad at 1: scale 0.05, 0.5).
    pub scale: [f64; 2],
}

impl Default for ActionConvention {
    fn default() -> Self {
        ActionConvention {
            space: ActionSpace::DeltaTcp,
            frame: ActionFrame::Base,
            rotation: RotationForm::Rpy,
            gripper_open: 1,
            scale: [1.0, 1.0],
        }
    }
}

impl ActionConvention {
    /// Refuse conventions no action can be read with.
    pub fn validate(&self) -> Result<(), String> {
        if ![1, 0, -1].contains(&self.gripper_open) {
            return Err(format!(
                "the gripper's open value {} is not 1, 0 or -1",
                self.gripper_open
            ));
        }
        if !self.scale.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(format!(
                "action scales {:?} must be finite and positive",
                self.scale
            ));
        }
        Ok(())
    }

    /// Values an action of this convention has.
    pub fn dimension(&self) -> usize {
        match self.space {
            ActionSpace::DeltaTcp => 7,
            ActionSpace::JointPositions => 8,
        }
    }

    /// The gripper command (1 open, 0 closed) of a raw gripper value.
    fn gripper(&self, raw: f64) -> f64 {
        let open = f64::from(self.gripper_open);
        let closed = if self.gripper_open == 1 { 0.0 } else { 1.0 };
        ((raw - closed) / (open - closed)).clamp(0.0, 1.0)
    }

    /// This robot's action for the raw action `raw` at `observation` (extra values past
    /// [`ActionConvention::dimension`] are ignored).
    pub fn to_action(&self, raw: &[f64], observation: &Observation<'_>) -> Result<Action, String> {
        let n = self.dimension();
        if raw.len() < n {
            return Err(format!(
                "an action has {} values; this convention needs {n}",
                raw.len()
            ));
        }
        if let Some(i) = raw[..n].iter().position(|v| !v.is_finite()) {
            return Err(format!("value {i} of the action is not finite"));
        }
        let tcp = observation.world.ee_pose();
        let (translation, turn) = match self.space {
            ActionSpace::DeltaTcp => {
                let t = Vector3::new(raw[0], raw[1], raw[2]) * self.scale[0];
                let (a, b, c) = (
                    raw[3] * self.scale[1],
                    raw[4] * self.scale[1],
                    raw[5] * self.scale[1],
                );
                let r = match self.rotation {
                    RotationForm::Rpy => UnitQuaternion::from_euler_angles(a, b, c),
                    RotationForm::AxisAngle => {
                        UnitQuaternion::from_scaled_axis(Vector3::new(a, b, c))
                    }
                };
                match self.frame {
                    ActionFrame::Base => (t, r),
                    // A turn about the TCP's axes is, in the base frame, the same turn
                    // conjugated by the TCP's orientation.
                    ActionFrame::Tcp => {
                        (tcp.rotation * t, tcp.rotation * r * tcp.rotation.inverse())
                    }
                }
            }
            ActionSpace::JointPositions => {
                let robot = observation.world.robot();
                robot
                    .check_joints(&raw[..7])
                    .map_err(|e| format!("the joint target is refused: {e}"))?;
                let base = tcp * robot.fk_slice(observation.world.arm_joints()).inverse();
                let target: Pose = base * robot.fk_slice(&raw[..7]);
                (
                    target.translation.vector - tcp.translation.vector,
                    target.rotation * tcp.rotation.inverse(),
                )
            }
        };
        let (roll, pitch, yaw) = turn.euler_angles();
        Ok(Action {
            delta: [
                translation.x,
                translation.y,
                translation.z,
                roll,
                pitch,
                yaw,
            ],
            gripper: self.gripper(raw[n - 1]),
        })
    }
}

/// Options every client shares.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientOptions {
    /// Per request (connecting included).
    pub timeout: Duration,
    /// Retries of a request that may succeed when tried again.
    pub retries: u32,
    /// Image size (the wrist camera is rendered when the keys name it).
    pub image_width: u32,
    /// See `image_width`.
    pub image_height: u32,
    /// Observation keys (openpi).
    pub keys: ObsKeys,
    /// Actions of a chunk executed before asking again (openpi).
    pub replan_steps: usize,
    /// How actions map onto the robot.
    pub convention: ActionConvention,
    /// OpenVLA's `unnorm_key` (the dataset whose action statistics un-normalise actions).
    pub unnorm_key: Option<String>,
}

impl Default for ClientOptions {
    fn default() -> Self {
        ClientOptions {
            timeout: Duration::from_secs(30),
            retries: 3,
            image_width: super::camera::DEFAULT_IMAGE_SIDE,
            image_height: super::camera::DEFAULT_IMAGE_SIDE,
            keys: ObsKeys::libero(),
            replan_steps: 5,
            convention: ActionConvention::default(),
            unnorm_key: None,
        }
    }
}

impl ClientOptions {
    /// Refuse options no request can succeed with.
    pub fn validate(&self) -> Result<(), ClientError> {
        if self.timeout.is_zero() {
            return Err(ClientError::Config("the timeout must be positive".into()));
        }
        if self.replan_steps == 0 {
            return Err(ClientError::Config(
                "--replan-steps must be at least 1".into(),
            ));
        }
        self.convention.validate().map_err(ClientError::Config)?;
        self.camera(true)
            .validate()
            .map_err(|e| ClientError::Config(e.to_string()))
    }

    /// The cameras to render; `wrist` whether the protocol sends a wrist image.
    pub fn camera(&self, wrist: bool) -> CameraRequest {
        CameraRequest {
            width: self.image_width,
            height: self.image_height,
            crop: 1.0,
            wrist,
        }
    }

    /// What decides a client's behaviour besides the server, for its version string.
    fn fingerprint(&self) -> String {
        format!(
            "{}x{} keys={:?} replan={} convention={:?} unnorm={:?}",
            self.image_width,
            self.image_height,
            self.keys,
            self.replan_steps,
            self.convention,
            self.unnorm_key
        )
    }
}

/// The proprioception vector of `observation` in `layout`.
pub fn state_vector(observation: &Observation<'_>, layout: StateLayout) -> Vec<f64> {
    match layout {
        StateLayout::Vlamotor => observation.state.to_vec(),
        StateLayout::Libero => {
            let tcp = observation.world.ee_pose();
            let t = tcp.translation.vector;
            let r = tcp.rotation.scaled_axis();
            let half = observation.world.gripper_width() / 2.0;
            vec![t.x, t.y, t.z, r.x, r.y, r.z, half, -half]
        }
    }
}

/// DROID's gripper position: 0 open, 1 closed.
pub fn gripper_closed_fraction(observation: &Observation<'_>) -> f64 {
    (1.0 - observation.world.gripper_width() / OPEN_WIDTH).clamp(0.0, 1.0)
}

/// A short, stable digest of a client's behaviour and its server's identity.
fn version_of(protocol: &str, options: &ClientOptions, server_identity: &str) -> String {
    let digest = super::record::scene_digest(&format!(
        "{protocol}\n{}\n{server_identity}",
        options.fingerprint()
    ));
    format!("{protocol}-{}", &digest[..12])
}

/// At most 2000 characters of a server's error text, trimmed.
fn excerpt(text: &str) -> String {
    let text = text.trim();
    match text.char_indices().nth(2000) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gripper_conventions_map_to_open_and_closed() {
        let mut c = ActionConvention::default();
        assert_eq!((c.gripper(1.0), c.gripper(0.0)), (1.0, 0.0));
        c.gripper_open = 0;
        assert_eq!((c.gripper(0.0), c.gripper(1.0)), (1.0, 0.0));
        c.gripper_open = -1;
        assert_eq!((c.gripper(-1.0), c.gripper(1.0)), (1.0, 0.0));
        assert_eq!(c.gripper(0.0), 0.5);
        c.gripper_open = 2;
        assert!(c.validate().is_err());
    }

    /// `f` on an observation of the Panda in its ready pose, TCP pointing down.
    fn at_ready<T>(f: impl FnOnce(&Observation<'_>) -> T) -> T {
        let scene = crate::scene::Scene::with_objects(vec![]);
        let robot = crate::robot::Robot::panda();
        let world = crate::sim::World::new(&scene, &robot, Default::default()).unwrap();
        let observation = Observation {
            step: 0,
            instruction: "",
            state: crate::campaign::episode::proprio(&world),
            scene: &scene,
            world: &world,
            images: None,
        };
        f(&observation)
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }

    #[test]
    fn delta_actions_in_the_tcp_frame_are_turned_into_the_base_frame() {
        at_ready(|obs| {
            let base = ActionConvention::default();
            let a = base
                .to_action(&[0.01, 0.0, 0.02, 0.0, 0.0, 0.1, 1.0], obs)
                .unwrap();
            assert!(close(&a.delta, &[0.01, 0.0, 0.02, 0.0, 0.0, 0.1]), "{a:?}");
            // The ready TCP points down: its z is the base's −z, so "forward" along the
            // tool is down, and a turn about the tool axis is a turn about −z.
            let tool = ActionConvention {
                frame: ActionFrame::Tcp,
                ..base
            };
            let a = tool
                .to_action(&[0.0, 0.0, 0.02, 0.0, 0.0, 0.1, 1.0], obs)
                .unwrap();
            assert!(close(&a.delta[..3], &[0.0, 0.0, -0.02]), "{a:?}");
            assert!((a.delta[5] + 0.1).abs() < 1e-6, "{a:?}");
            // LIBERO: [-1, 1] scaled to 5 cm and 0.5 rad, gripper -1 open.
            let libero = ActionConvention {
                gripper_open: -1,
                scale: [0.05, 0.5],
                ..base
            };
            let a = libero
                .to_action(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.2, -1.0], obs)
                .unwrap();
            assert!(close(&a.delta, &[0.05, 0.0, 0.0, 0.0, 0.0, 0.1]), "{a:?}");
            assert_eq!(a.gripper, 1.0);
            assert!(
                base.to_action(&[0.0; 6], obs)
                    .unwrap_err()
                    .contains("needs 7")
            );
            assert!(
                base.to_action(&[f64::NAN; 7], obs)
                    .unwrap_err()
                    .contains("finite")
            );
        });
    }

    #[test]
    fn joint_targets_become_the_tcp_motion_they_cause() {
        at_ready(|obs| {
            let joints = ActionConvention {
                space: ActionSpace::JointPositions,
                ..ActionConvention::default()
            };
            let mut q: Vec<f64> = obs.world.arm_joints().to_vec();
            q.push(0.0);
            let still = joints.to_action(&q, obs).unwrap();
            assert!(close(&still.delta, &[0.0; 6]), "{still:?}");
            assert_eq!(still.gripper, 0.0);
            // Turning the first joint swings the hand about the base's z axis.
            q[0] += 0.1;
            let swing = joints.to_action(&q, obs).unwrap();
            assert!((swing.delta[5] - 0.1).abs() < 1e-6, "{swing:?}");
            let tcp = obs.world.ee_pose().translation.vector;
            let radius = tcp.x.hypot(tcp.y);
            let moved = swing.delta[0].hypot(swing.delta[1]);
            assert!((moved - 2.0 * radius * 0.05f64.sin()).abs() < 1e-6);
            q[0] = 100.0;
            assert!(joints.to_action(&q, obs).unwrap_err().contains("refused"));
        });
    }

    #[test]
    fn retries_stop_at_errors_that_will_not_go_away() {
        let mut calls = 0;
        let r: Result<(), _> = with_retries(3, || {
            calls += 1;
            Err(ClientError::Malformed {
                server: "s".into(),
                message: "m".into(),
            })
        });
        assert!(r.is_err());
        assert_eq!(calls, 1);
        let mut calls = 0;
        let r = with_retries(2, || {
            calls += 1;
            if calls < 3 {
                Err(ClientError::Timeout {
                    server: "s".into(),
                    after: Duration::from_secs(1),
                })
            } else {
                Ok(calls)
            }
        });
        assert_eq!(r, Ok(3));
    }
}
