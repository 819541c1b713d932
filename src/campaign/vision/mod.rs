//! The image-conditioned built-in policy (`--policy learned-vision`): a small convolutional
//! network that looks at the scene camera, trained by behaviour cloning on the scripted
//! expert's demonstrations, whose fused hidden vector is the latent test selection
//! measures distances in.
//!
//! **What it sees.** The scene camera's RGB frame at [`VisionConfig::image_side`] pixels
//! (the case's own camera, so its lighting factor and camera jitter are in the image), the
//! proprioception, the task (one-hot), and the words that name the task's objects A and B
//! (the instruction names each by its catalog kind) looked up in a small embedding table
//! over the catalog's kinds. Unlike [`super::learned`], it is told nothing of where the
//! objects are: it has to find "the can" among the distractors in the pixels, so lighting,
//! camera and clutter can make it fail.
//!
//! **Network** ([`VisionModel`]). Image and two coordinate planes → conv 5×5 stride 2 →
//! ReLU → conv 3×3 →
//! FiLM (a per-channel scale and shift from the word embeddings and the task, so the
//! features attend to the named objects) → ReLU → conv 3×3 → spatial softmax: each of the
//! last layer's channels becomes one keypoint, the expected image position under its
//! softmax (the usual encoder for sample-efficient behaviour cloning), on a map of half the
//! image's side: a coarser one could not place a can three pixels wide to better than
//! several centimetres. Keypoints,
//! normalised proprioception, embeddings and task → dense + ReLU → dense + tanh = the
//! latent → 7 outputs: six motions encoded as [`super::learned::target`] encodes them,
//! and the gripper as the logit of opening (a classifier: trained by cross-entropy, it
//! commits to open or closed instead of hovering at the threshold, where a regression
//! output flips with the slightest change of input). An auxiliary head on the latent
//! predicts where the task's objects are on the table ([`AUX`]); it is trained
//! beside the actions, from the simulator's poses, and makes the encoder find the named
//! objects. The network is written out by hand, its gradient checked against finite
//! differences, so it costs no machine-learning framework.
//!
//! **Files.** The weights are a safetensors file (`NAME.safetensors`, f32, the
//! proprioception's normalisation included) and the architecture a small JSON beside it
//! (`NAME.json`, [`VisionConfig`]); both load back bit for bit. Everything runs on the
//! CPU; initialisation, shuffling and augmentation draw from the project's seeded
//! generator, and batches add their chunks' gradients in a fixed order, so one seed gives
//! the same weights on any number of threads.

mod net;
pub mod train;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::camera::CameraRequest;
use super::episode::{Observation, Policy, PolicyOutput};
use super::learned::{OUTPUTS, action_from_output};
use crate::scene::{Scene, TaskSpec};
use crate::task::TaskKind;

pub use net::{AUX, Augmentation, BatchResult, Distortion, Input, Targets, Trace, VisionModel};

/// Version of the [`VisionConfig`] format.
pub const CONFIG_FORMAT: u32 = 1;

/// The policy's name in records and on the command line.
pub const POLICY_NAME: &str = "learned-vision";

/// Proprioception entries the network takes ([`super::episode::Observation::state`]).
pub const PROPRIO: usize = 8;

/// Tasks, one-hot.
pub const TASKS: usize = 4;

/// Largest weights file read.
pub const MAX_WEIGHTS_BYTES: u64 = 64 << 20;

/// Largest side of the network's input image.
pub const MAX_IMAGE_SIDE: u32 = 256;

/// The architecture: what `NAME.json` beside the weights holds. A field a file leaves out
/// is the standard architecture's, so `{"crop": 0.5}` is a whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// Must be [`CONFIG_FORMAT`].
    pub format: u32,
    /// Side of the square scene-camera image the network takes, pixels (even).
    pub image_side: u32,
    /// Output channels of the three convolutions; the last is the number of keypoints.
    pub channels: [usize; 3],
    /// Width of a word embedding.
    pub embedding: usize,
    /// Width of the dense layer before the latent.
    pub fuse: usize,
    /// Width of the latent.
    pub latent: usize,
    /// Factor on the last convolution's outputs before the spatial softmax: a larger one
    /// lets a small object's response outweigh the rest of the map from the start (1 when
    /// absent).
    #[serde(default = "unit_gain", skip_serializing_if = "is_unit_gain")]
    pub keypoint_gain: f32,
    /// The central part of the scene camera's frame the network sees, as a fraction of its
    /// sides (1, the whole frame, when absent): at 64 pixels across the whole frame a can
    /// is 3 pixels wide, too few to tell it from an apple of the same red.
    #[serde(default = "unit_gain", skip_serializing_if = "is_unit_gain")]
    pub crop: f32,
    /// Weight of the keypoint loss: the first keypoint is pulled onto where the camera
    /// sees the task's object A, the second onto target B, the third onto the hand (0, no
    /// such loss, when absent). The camera is known, so the targets are exact, and they
    /// teach the encoder to find the named object rather than infer it from where the hand
    /// goes.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub keypoint_weight: f32,
    /// The words of the embedding table, in row order; row 0 stands for no word (a task
    /// without a target) and for a word not in the table.
    pub vocabulary: Vec<String>,
}

fn unit_gain() -> f32 {
    1.0
}

/// A gain or a crop of 1 is left out of the file, so weights written before they existed
/// keep their fingerprint.
fn is_unit_gain(gain: &f32) -> bool {
    *gain == 1.0
}

/// See [`is_unit_gain`].
fn is_zero(weight: &f32) -> bool {
    *weight == 0.0
}

impl Default for VisionConfig {
    fn default() -> VisionConfig {
        VisionConfig::standard()
    }
}

impl VisionConfig {
    /// The default architecture: 64 × 64 images, 16 channels in each convolution (so 16
    /// keypoints), a 64-d latent (as wide as the state-based policy's), the embedded
    /// catalog's kinds as words.
    pub fn standard() -> VisionConfig {
        VisionConfig {
            format: CONFIG_FORMAT,
            image_side: 64,
            channels: [16, 16, 16],
            embedding: 16,
            fuse: 128,
            latent: 64,
            keypoint_gain: 1.0,
            crop: 1.0,
            keypoint_weight: 0.0,
            vocabulary: catalog_vocabulary(),
        }
    }

    /// A network small enough to train in a test within seconds.
    pub fn tiny() -> VisionConfig {
        VisionConfig {
            image_side: 32,
            channels: [8, 16, 16],
            embedding: 8,
            fuse: 64,
            latent: 32,
            ..VisionConfig::standard()
        }
    }

    /// Check the numbers make a network.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != CONFIG_FORMAT {
            return Err(format!(
                "config format {} is not {CONFIG_FORMAT}",
                self.format
            ));
        }
        if self.image_side < 8
            || self.image_side > MAX_IMAGE_SIDE
            || !self.image_side.is_multiple_of(2)
        {
            return Err(format!(
                "image side {} is not an even number from 8 to {MAX_IMAGE_SIDE}",
                self.image_side
            ));
        }
        let widths = [
            ("channels[0]", self.channels[0]),
            ("channels[1]", self.channels[1]),
            ("channels[2]", self.channels[2]),
            ("embedding", self.embedding),
            ("fuse", self.fuse),
            ("latent", self.latent),
        ];
        for (name, w) in widths {
            if !(1..=1024).contains(&w) {
                return Err(format!("`{name}` is {w}, not from 1 to 1024"));
            }
        }
        if !(self.keypoint_gain.is_finite() && (0.01..=1000.0).contains(&self.keypoint_gain)) {
            return Err(format!(
                "`keypoint_gain` is {}, not from 0.01 to 1000",
                self.keypoint_gain
            ));
        }
        if !(self.crop.is_finite() && (0.05..=1.0).contains(&self.crop)) {
            return Err(format!("`crop` is {}, not from 0.05 to 1", self.crop));
        }
        if !(self.keypoint_weight.is_finite() && (0.0..=1000.0).contains(&self.keypoint_weight)) {
            return Err(format!(
                "`keypoint_weight` is {}, not from 0 to 1000",
                self.keypoint_weight
            ));
        }
        if self.vocabulary.is_empty() || self.vocabulary.len() > 4096 {
            return Err("the vocabulary needs 1 to 4096 words".into());
        }
        Ok(())
    }

    /// What the network sees: the scene camera at its image size, cropped.
    pub fn camera(&self) -> CameraRequest {
        CameraRequest {
            width: self.image_side,
            height: self.image_side,
            crop: f64::from(self.crop),
            wrist: false,
        }
    }

    /// The embedding row of `word` (0 when the table does not hold it).
    pub fn word_index(&self, word: &str) -> u32 {
        self.vocabulary
            .iter()
            .position(|w| w == word)
            .map_or(0, |i| i as u32)
    }

    /// The words (embedding rows) naming `task`'s objects A and B in `scene`: their kinds.
    pub fn task_words(&self, scene: &Scene, task: &TaskSpec) -> [u32; 2] {
        let kind_of = |id: Option<&str>| {
            id.and_then(|id| scene.object(id))
                .map_or(0, |o| self.word_index(&o.kind))
        };
        [
            kind_of(Some(task.object.as_str())),
            kind_of(task.target.as_deref()),
        ]
    }
}

/// Row 0 (no word), then the embedded catalog's kinds in file order.
fn catalog_vocabulary() -> Vec<String> {
    std::iter::once("<none>".to_string())
        .chain(
            crate::sim::catalog::Catalog::shared()
                .kinds()
                .map(str::to_string),
        )
        .collect()
}

/// The task's position in the one-hot.
pub fn task_index(kind: TaskKind) -> usize {
    match kind {
        TaskKind::PickUp => 0,
        TaskKind::MoveTo => 1,
        TaskKind::PutOn => 2,
        TaskKind::PutInto => 3,
    }
}

/// The configuration file beside weights (`W.safetensors` → `W.json`).
pub fn config_file(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// Why a vision model could not be read, written or run.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum VisionError {
    /// The configuration is not usable.
    #[error("bad vision policy configuration: {0}")]
    #[diagnostic(
        code(policy::vision_config),
        help(
            "give the `NAME.json` that `vlamotor train-policy --model vision` wrote beside NAME.safetensors"
        )
    )]
    Config(String),
    /// The weights do not fit the configuration or are not finite.
    #[error("bad vision policy weights: {0}")]
    #[diagnostic(
        code(policy::vision_weights),
        help("give a file written by `vlamotor train-policy --model vision`")
    )]
    Weights(String),
    /// An observation does not fit the network.
    #[error("bad input to the vision policy: {0}")]
    #[diagnostic(
        code(policy::vision_input),
        help("the policy takes the scene camera at the size of its configuration")
    )]
    Input(String),
    /// A file could not be read or written.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] crate::fsio::FileError),
}

/// Read a model saved by [`write_model`]: `path` is the safetensors file, its
/// configuration is [`config_file`] beside it.
pub fn read_model(path: &Path) -> Result<VisionModel, VisionError> {
    let config_path = config_file(path);
    let text = crate::fsio::read_text(&config_path, 1 << 20)?;
    let config: VisionConfig = serde_json::from_str(&text)
        .map_err(|e| VisionError::Config(format!("{}: {e}", config_path.display())))?;
    let bytes = crate::fsio::read_bytes(path, MAX_WEIGHTS_BYTES)?;
    VisionModel::from_safetensors(config, &bytes)
}

/// Write `model` to `path` (safetensors) and its configuration beside it, each atomically.
pub fn write_model(path: &Path, model: &VisionModel) -> Result<(), VisionError> {
    let bytes = model.to_safetensors()?;
    crate::fsio::write_atomic(path, &bytes)?;
    let config = serde_json::to_string_pretty(model.config())
        .map_err(|e| VisionError::Config(e.to_string()))?;
    crate::fsio::write_atomic(&config_file(path), format!("{config}\n").as_bytes())?;
    Ok(())
}

/// The embedded weights (`assets/vision_policy.safetensors`, the command that made them
/// in README) and their configuration.
const BUILTIN_WEIGHTS: &[u8] = include_bytes!("../../../assets/vision_policy.safetensors");
/// See [`BUILTIN_WEIGHTS`].
const BUILTIN_CONFIG: &str = include_str!("../../../assets/vision_policy.json");
/// The embedded policy's training set, for selection (`--train builtin`): every sixth frame
/// of the training episodes (`train-policy --dataset-stride 6`).
const BUILTIN_LATENTS: &[u8] = include_bytes!("../../../assets/vision_policy_train/latents.npy");
/// See [`BUILTIN_LATENTS`].
const BUILTIN_ACTIONS: &[u8] = include_bytes!("../../../assets/vision_policy_train/actions.npy");
/// See [`BUILTIN_LATENTS`].
const BUILTIN_META: &str = include_str!("../../../assets/vision_policy_train/meta.json");

/// The embedded weights.
pub fn builtin_model() -> Result<VisionModel, VisionError> {
    let config: VisionConfig = serde_json::from_str(BUILTIN_CONFIG)
        .map_err(|e| VisionError::Config(format!("the embedded configuration: {e}")))?;
    VisionModel::from_safetensors(config, BUILTIN_WEIGHTS)
}

/// The embedded policy's training set, as `train-policy --dataset` writes one: its
/// description and the bytes of its two `.npy` arrays.
#[derive(Debug, Clone)]
pub struct BuiltinTrainingSet {
    /// Which weights the latents are of, and how many rows.
    pub meta: crate::campaign::learned::DatasetMeta,
    /// `latents.npy`.
    pub latents: &'static [u8],
    /// `actions.npy`.
    pub actions: &'static [u8],
}

/// The embedded policy's training set: every sixth frame of its training episodes.
pub fn builtin_training_set() -> Result<BuiltinTrainingSet, String> {
    let meta = serde_json::from_str(BUILTIN_META)
        .map_err(|e| format!("the embedded training set's description: {e}"))?;
    Ok(BuiltinTrainingSet {
        meta,
        latents: BUILTIN_LATENTS,
        actions: BUILTIN_ACTIONS,
    })
}

/// The image-conditioned policy.
#[derive(Debug)]
pub struct VisionPolicy {
    model: VisionModel,
    version: String,
    words: [u32; 2],
    task: Option<usize>,
    trace: Trace,
}

impl VisionPolicy {
    /// A policy acting with `model`.
    pub fn new(model: VisionModel) -> Result<VisionPolicy, VisionError> {
        let version = model.fingerprint()?;
        Ok(VisionPolicy {
            model,
            version,
            words: [0, 0],
            task: None,
            trace: Trace::default(),
        })
    }

    /// The model it acts with.
    pub fn model(&self) -> &VisionModel {
        &self.model
    }
}

impl Policy for VisionPolicy {
    fn name(&self) -> &str {
        POLICY_NAME
    }

    fn version(&self) -> &str {
        &self.version
    }

    fn cameras(&self) -> Option<CameraRequest> {
        Some(self.model.config().camera())
    }

    fn reset(&mut self, scene: &Scene, task: &TaskSpec) {
        self.words = self.model.config().task_words(scene, task);
        self.task = Some(task_index(task.kind));
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let task = self.task.ok_or("the policy was not reset")?;
        let image = observation
            .images
            .map(|i| &i.scene)
            .ok_or("no scene camera image")?;
        let side = self.model.config().image_side;
        if image.width != side || image.height != side {
            return Err(format!(
                "the camera image is {} × {}, the network takes {side} × {side}",
                image.width, image.height
            ));
        }
        let input = Input {
            image: &image.data,
            state: observation.state.map(|v| v as f32),
            words: self.words,
            task,
        };
        let (latent, y) = self
            .model
            .predict_with(&input, &mut self.trace)
            .map_err(|e| format!("the network failed: {e}"))?;
        let y: [f32; OUTPUTS] = y;
        Ok(PolicyOutput {
            action: action_from_output(&y),
            latent: Some(latent),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::train::{Frame, VisionOptions, expert_frames, mean_squared_error, train};
    use super::*;
    use crate::campaign::episode::{EpisodeOptions, run_episode};
    use crate::campaign::generate::{Profile, generate_case};
    use crate::campaign::learned::TrainOptions;
    use crate::rng::SplitMix64;

    /// Frames with random images and actions, for tests that need no simulator.
    fn synthetic(config: &VisionConfig, episodes: usize, steps: usize) -> Vec<Vec<Frame>> {
        let side = config.image_side as usize;
        let mut rng = SplitMix64::new(5);
        (0..episodes)
            .map(|e| {
                (0..steps)
                    .map(|_| {
                        let image: Vec<u8> = (0..side * side * 3)
                            .map(|_| rng.next_below(256) as u8)
                            .collect();
                        let mut state = [0.0f32; PROPRIO];
                        state.iter_mut().for_each(|v| *v = rng.next_f32());
                        // The action depends on the image, so there is something to learn.
                        let mean = image.iter().map(|&b| f32::from(b)).sum::<f32>()
                            / image.len() as f32
                            / 255.0;
                        let mut action = [0.0f32; OUTPUTS];
                        action[0] = (mean - 0.5) * 10.0;
                        action[1] = state[0] - 0.5;
                        action[6] = (e % 2) as f32;
                        let mut aux = [0.0f32; AUX];
                        aux[0] = state[1];
                        aux[7] = mean;
                        let b = (e % 2 == 1).then_some([mean - 0.5, state[3] - 0.5]);
                        Frame {
                            image,
                            state,
                            words: [1, (e % 3) as u32],
                            task: e % TASKS,
                            action,
                            aux,
                            keypoints: [Some([state[2] - 0.5, 0.3]), b, Some([0.1, -0.2])],
                        }
                    })
                    .collect()
            })
            .collect()
    }

    fn options(epochs: usize) -> TrainOptions {
        TrainOptions {
            epochs,
            batch: 16,
            learning_rate: 3e-3,
            seed: 11,
            validation: 0.25,
        }
    }

    fn samples(frames: &[Frame]) -> Vec<(Input<'_>, Targets, Distortion)> {
        frames
            .iter()
            .map(|f| {
                (
                    Input {
                        image: &f.image,
                        state: f.state,
                        words: f.words,
                        task: f.task,
                    },
                    Targets {
                        action: f.action,
                        aux: f.aux,
                        keypoints: f.keypoints,
                    },
                    Distortion::NONE,
                )
            })
            .collect()
    }

    #[test]
    fn configs_validate_and_words_map_to_rows() {
        let c = VisionConfig::standard();
        c.validate().unwrap();
        VisionConfig::tiny().validate().unwrap();
        assert_eq!(c.word_index("<none>"), 0);
        assert_eq!(c.word_index("no such kind"), 0);
        let can = c.word_index("can");
        assert!(can > 0, "{:?}", c.vocabulary);
        for bad in [
            VisionConfig {
                image_side: 31,
                ..c.clone()
            },
            VisionConfig {
                channels: [0, 1, 1],
                ..c.clone()
            },
            VisionConfig {
                format: 9,
                ..c.clone()
            },
            VisionConfig {
                crop: 0.0,
                ..c.clone()
            },
            VisionConfig {
                crop: f32::NAN,
                ..c.clone()
            },
            VisionConfig {
                keypoint_weight: -1.0,
                ..c.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
            assert!(VisionModel::init(bad, 0, [0.0; PROPRIO], [1.0; PROPRIO]).is_err());
        }
    }

    #[test]
    fn a_configuration_file_needs_only_what_differs_from_the_standard() {
        let c: VisionConfig = serde_json::from_str(r#"{"crop": 0.5}"#).unwrap();
        assert_eq!(
            c,
            VisionConfig {
                crop: 0.5,
                ..VisionConfig::standard()
            }
        );
        assert!(serde_json::from_str::<VisionConfig>(r#"{"zoom": 2}"#).is_err());
        // What is written holds every field but those at their old defaults.
        let written = serde_json::to_value(&c).unwrap();
        assert!(written.get("vocabulary").is_some() && written.get("keypoint_weight").is_none());
    }

    #[test]
    fn the_embedded_model_loads_with_its_own_training_set() {
        let model = builtin_model().unwrap();
        assert_eq!(model.config(), &VisionConfig::standard());
        let set = builtin_training_set().unwrap();
        assert_eq!(set.meta.policy_version, model.fingerprint().unwrap());
        let origin = Path::new("builtin");
        let latents = crate::select::ArrayFile::from_bytes(origin, set.latents, None).unwrap();
        assert_eq!(latents.shape(), [set.meta.samples, model.config().latent]);
        let actions = crate::select::ArrayFile::from_bytes(origin, set.actions, None).unwrap();
        assert_eq!(actions.shape(), [set.meta.samples, OUTPUTS]);
    }

    #[test]
    fn save_and_load_round_trip_bit_for_bit() {
        let model =
            VisionModel::init(VisionConfig::tiny(), 3, [0.1; PROPRIO], [2.0; PROPRIO]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.safetensors");
        write_model(&path, &model).unwrap();
        assert!(config_file(&path).exists());
        let back = read_model(&path).unwrap();
        let bits = |m: &VisionModel| -> Vec<u32> {
            m.flat_weights().iter().map(|v| v.to_bits()).collect()
        };
        assert_eq!(bits(&model), bits(&back));
        assert_eq!(back, model);
        assert_eq!(model.fingerprint().unwrap(), back.fingerprint().unwrap());
        assert_eq!(
            model.to_safetensors().unwrap(),
            back.to_safetensors().unwrap()
        );
        // A config that does not fit the weights, and damaged bytes, are refused.
        let wider = VisionConfig {
            fuse: 65,
            ..VisionConfig::tiny()
        };
        let bytes = model.to_safetensors().unwrap();
        let err = VisionModel::from_safetensors(wider, &bytes).unwrap_err();
        assert!(err.to_string().contains("fuse.weight"), "{err}");
        assert!(VisionModel::from_safetensors(VisionConfig::tiny(), &bytes[..40]).is_err());
        // A weight that is not finite is refused.
        let mut broken = model.clone();
        broken.parameters_mut()[5] = f32::NAN;
        let err =
            VisionModel::from_safetensors(VisionConfig::tiny(), &broken.to_safetensors().unwrap())
                .unwrap_err();
        assert!(err.to_string().contains("not finite"), "{err}");
    }

    #[test]
    fn inputs_that_do_not_fit_are_refused() {
        let model =
            VisionModel::init(VisionConfig::tiny(), 3, [0.0; PROPRIO], [1.0; PROPRIO]).unwrap();
        let image = vec![0u8; 32 * 32 * 3];
        let good = Input {
            image: &image,
            state: [0.0; PROPRIO],
            words: [1, 2],
            task: 1,
        };
        model.predict(&good).unwrap();
        let short = Input {
            image: &image[..10],
            ..good
        };
        assert!(
            model
                .predict(&short)
                .unwrap_err()
                .to_string()
                .contains("bytes")
        );
        let nan = Input {
            state: [f32::NAN; PROPRIO],
            ..good
        };
        assert!(model.predict(&nan).is_err());
        // A word beyond the table reads as the last row rather than out of bounds.
        let far = Input {
            words: [9999, 0],
            ..good
        };
        model.predict(&far).unwrap();
    }

    #[test]
    fn gradients_agree_with_finite_differences() {
        let config = VisionConfig {
            image_side: 16,
            channels: [3, 4, 3],
            embedding: 3,
            fuse: 6,
            latent: 5,
            keypoint_gain: 3.0,
            keypoint_weight: 0.5,
            ..VisionConfig::tiny()
        };
        let mut model =
            VisionModel::init(config.clone(), 7, [0.5; PROPRIO], [0.3; PROPRIO]).unwrap();
        let frames: Vec<Frame> = synthetic(&config, 4, 2).into_iter().flatten().collect();
        let batch = samples(&frames);
        let analytic = model.run_batch(&batch, true, 1).unwrap().gradient;
        let n = batch.len() as f64;
        let loss = |m: &VisionModel| m.run_batch(&batch, false, 1).unwrap().loss / n;
        let mut checked = 0;
        let mut significant = 0;
        let mut worst = 0.0f64;
        for (k, &gradient) in analytic.iter().enumerate() {
            let a = f64::from(gradient);
            let mut central = |h: f32| {
                let original = model.parameters()[k];
                model.parameters_mut()[k] = original + h;
                let up = loss(&model);
                model.parameters_mut()[k] = original - h;
                let down = loss(&model);
                model.parameters_mut()[k] = original;
                let numeric = (up - down) / (2.0 * f64::from(h));
                // The loss is computed in f32: differences of about 1e-4 are its rounding.
                let error =
                    ((numeric - a).abs() - 1e-4).max(0.0) / a.abs().max(numeric.abs()).max(1e-12);
                (numeric, error)
            };
            let (mut numeric, mut error) = central(1e-3);
            if error >= 0.05 {
                // A ReLU's input within the step of zero puts a kink between the two
                // points, and their difference means nothing there; a wrong gradient
                // stays wrong at a shorter step.
                (numeric, error) = central(2.5e-4);
            }
            worst = worst.max(error);
            if a.abs() > 1e-4 {
                significant += 1;
            }
            assert!(
                error < 0.05,
                "parameter {k}: numeric {numeric}, analytic {a}"
            );
            checked += 1;
        }
        assert_eq!(checked, model.parameter_count());
        // Most gradients are large enough for the comparison to mean something.
        assert!(significant * 2 > checked, "{significant} of {checked}");
        assert!(worst < 0.05, "{worst}");
    }

    /// Images of one bright square on grey, at a random place; the targets are where it is.
    fn dots(config: &VisionConfig, count: usize, seed: u64) -> Vec<Frame> {
        let side = config.image_side as usize;
        let mut rng = SplitMix64::new(seed);
        (0..count)
            .map(|_| {
                let (x, y) = (2 + rng.below(side - 5), 2 + rng.below(side - 5));
                let mut image = vec![90u8; side * side * 3];
                for dy in 0..3 {
                    for dx in 0..3 {
                        let p = ((y + dy) * side + x + dx) * 3;
                        image[p..p + 3].copy_from_slice(&[230, 40, 40]);
                    }
                }
                let u = (x as f32 + 1.5) / side as f32 - 0.5;
                let v = (y as f32 + 1.5) / side as f32 - 0.5;
                let mut aux = [0.0f32; AUX];
                aux[0] = 4.0 * u;
                aux[1] = 4.0 * v;
                let mut action = [0.0f32; OUTPUTS];
                action[0] = 2.0 * u;
                action[6] = 1.0;
                Frame {
                    image,
                    state: [0.0; PROPRIO],
                    words: [1, 0],
                    task: 0,
                    action,
                    aux,
                    keypoints: [None; 3],
                }
            })
            .collect()
    }

    #[test]
    fn the_encoder_learns_where_things_are_in_the_image() {
        let config = VisionConfig::tiny();
        let episodes: Vec<Vec<Frame>> = (0..8).map(|e| dots(&config, 40, e)).collect();
        let vision = VisionOptions {
            config: config.clone(),
            augmentation: None,
        };
        let (model, _, _) = train(
            &episodes,
            &TrainOptions {
                epochs: 30,
                batch: 16,
                learning_rate: 3e-3,
                seed: 4,
                validation: 0.25,
            },
            &vision,
            &mut |_| {},
        )
        .unwrap()
        .unwrap();
        // On unseen images the square is placed to within a few pixels.
        let unseen = dots(&config, 50, 99);
        let mut trace = Trace::default();
        let mut error = 0.0f32;
        for f in &unseen {
            let input = Input {
                image: &f.image,
                state: f.state,
                words: f.words,
                task: f.task,
            };
            model.predict_with(&input, &mut trace).unwrap();
            let a = trace.aux();
            error += ((a[0] - f.aux[0]).powi(2) + (a[1] - f.aux[1]).powi(2)).sqrt() / 4.0;
        }
        let pixels = error / unseen.len() as f32 * config.image_side as f32;
        assert!(pixels < 3.0, "the square is placed {pixels} pixels off");
    }

    #[test]
    fn batches_give_the_same_gradient_on_any_number_of_threads() {
        let config = VisionConfig::tiny();
        let model = VisionModel::init(config.clone(), 2, [0.5; PROPRIO], [0.3; PROPRIO]).unwrap();
        let frames: Vec<Frame> = synthetic(&config, 3, 9).into_iter().flatten().collect();
        let batch = samples(&frames);
        let one = model.run_batch(&batch, true, 1).unwrap();
        let three = model.run_batch(&batch, true, 3).unwrap();
        assert_eq!(one, three);
    }

    #[test]
    fn training_lowers_the_loss_deterministically_and_splits_by_episode() {
        let config = VisionConfig::tiny();
        let episodes = synthetic(&config, 8, 12);
        let vision = VisionOptions {
            config: config.clone(),
            augmentation: Some(Augmentation {
                max_shift: 2,
                jitter: 0.1,
            }),
        };
        let run = || {
            train(&episodes, &options(15), &vision, &mut |_| {})
                .unwrap()
                .unwrap()
        };
        let (a, report, throughput) = run();
        let first = report.epochs[0].train;
        let last = report.epochs.last().unwrap().train;
        assert!(last < 0.5 * first, "loss {first} → {last}");
        assert_eq!(report.validation_episodes, 2);
        assert_eq!(report.train_samples, 6 * 12);
        assert_eq!(report.validation_samples, 2 * 12);
        assert!(throughput.frames_per_second() > 0.0);
        // Validation frames belong to the held-out episodes only.
        let (held, trained) = crate::campaign::learned::split_episodes(8, &options(15));
        assert!(held.iter().all(|e| !trained.contains(e)));
        let (b, report_b, _) = run();
        assert_eq!(a.flat_weights(), b.flat_weights());
        assert_eq!(report.epochs, report_b.epochs);
        let other = train(
            &episodes,
            &TrainOptions {
                seed: 12,
                ..options(1)
            },
            &vision,
            &mut |_| {},
        )
        .unwrap()
        .unwrap();
        assert_ne!(a.flat_weights(), other.0.flat_weights());
        assert!(
            train(&[], &options(1), &vision, &mut |_| {})
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn keypoint_targets_move_with_a_shifted_image() {
        let config = VisionConfig {
            keypoint_weight: 1.0,
            ..VisionConfig::tiny()
        };
        let model = VisionModel::init(config.clone(), 3, [0.0; PROPRIO], [1.0; PROPRIO]).unwrap();
        let without = VisionModel::from_safetensors(
            VisionConfig {
                keypoint_weight: 0.0,
                ..config
            },
            &model.to_safetensors().unwrap(),
        )
        .unwrap();
        let side = 32;
        let mut rng = SplitMix64::new(8);
        let image: Vec<u8> = (0..side * side * 3).map(|_| rng.below(256) as u8).collect();
        // The image shifted by (3, -2) with its edges repeated, as the augmentation does.
        let (dx, dy) = (3i64, -2i64);
        let mut moved = vec![0u8; image.len()];
        for y in 0..side as i64 {
            for x in 0..side as i64 {
                let (sx, sy) = ((x - dx).clamp(0, 31), (y - dy).clamp(0, 31));
                let (to, from) = (((y * 32 + x) * 3) as usize, ((sy * 32 + sx) * 3) as usize);
                moved[to..to + 3].copy_from_slice(&image[from..from + 3]);
            }
        }
        let input = |image| Input {
            image,
            state: [0.0; PROPRIO],
            words: [1, 2],
            task: 0,
        };
        let mut trace = Trace::default();
        model.predict_with(&input(&moved), &mut trace).unwrap();
        let k = trace.keypoints()[..2].to_vec();
        let keypoint_loss = |target: [f32; 2]| {
            let want = Targets {
                action: [0.0; OUTPUTS],
                aux: [0.0; AUX],
                keypoints: [Some(target), None, None],
            };
            let sample = [(input(&image), want, Distortion::shift([3, -2]))];
            model.run_batch(&sample, false, 1).unwrap().loss
                - without.run_batch(&sample, false, 1).unwrap().loss
        };
        // A target given for the unshifted image is where the shifted one shows it.
        let (ox, oy) = (2.0 * 3.0 / 32.0, 2.0 * -2.0 / 32.0);
        assert!(keypoint_loss([k[0] - ox, k[1] - oy]).abs() < 1e-6);
        let unmoved = keypoint_loss([k[0], k[1]]);
        assert!(
            (unmoved - f64::from(ox * ox + oy * oy)).abs() < 1e-5,
            "{unmoved}"
        );
    }

    #[test]
    fn keypoint_targets_lie_on_the_named_objects() {
        let config = VisionConfig {
            crop: 0.5,
            ..VisionConfig::standard()
        };
        let mut checked = 0;
        for k in 0..4 {
            let case = generate_case(crate::task::TaskKind::PutOn, k, 21, Profile::Narrow).unwrap();
            let Some(frames) = expert_frames(&case.scene, &config, None).unwrap() else {
                continue;
            };
            // At the start the objects stand where the scene puts them: render its
            // segmentation through the same camera and look around each target (the
            // centre itself may be hidden behind another object).
            let camera = config.camera().scene_camera(&case.scene).unwrap();
            let world = crate::render::World::new(&case.scene, None).unwrap();
            let seg = world
                .render(&camera, &crate::render::RenderOptions::default())
                .unwrap()
                .seg;
            let task = case.scene.task.as_ref().unwrap();
            let named = [Some(task.object.as_str()), task.target.as_deref()];
            for (target, id) in frames[0].keypoints[..2].iter().zip(named) {
                let [x, y] = target.expect("both objects are in view");
                let pixel = |c: f32| ((c + 1.0) / 2.0 * 64.0) as i64;
                let instance = world.instances().id_of(id.unwrap()).unwrap();
                let around = (-2..=2).flat_map(|dy| (-2..=2).map(move |dx| (dx, dy)));
                let found = around
                    .map(|(dx, dy)| ((pixel(x) + dx).clamp(0, 63), (pixel(y) + dy).clamp(0, 63)))
                    .any(|(u, v)| seg.at(u as u32, v as u32) == instance);
                assert!(found, "{id:?} is not seen at {x}, {y}");
            }
            checked += 1;
        }
        assert!(checked >= 2, "the expert solves narrow put-ons");
    }

    #[test]
    fn overfits_a_demonstration_and_replays_it_in_the_simulator() {
        let config = VisionConfig::tiny();
        let mut episodes = Vec::new();
        let mut scenes = Vec::new();
        for k in 0..6 {
            let case =
                generate_case(crate::task::TaskKind::PickUp, k, 21, Profile::Narrow).unwrap();
            if let Some(frames) = expert_frames(&case.scene, &config, None).unwrap() {
                assert_eq!(frames[0].image.len(), 32 * 32 * 3);
                episodes.push(frames);
                scenes.push(case.scene);
            }
            if !episodes.is_empty() {
                break;
            }
        }
        assert_eq!(episodes.len(), 1, "the expert solves narrow pick-ups");
        let vision = VisionOptions {
            config,
            augmentation: None,
        };
        let (model, report, _) = train(
            &episodes,
            &TrainOptions {
                epochs: 300,
                batch: 16,
                learning_rate: 3e-3,
                seed: 1,
                validation: 0.0,
            },
            &vision,
            &mut |_| {},
        )
        .unwrap()
        .unwrap();
        let frames: Vec<&Frame> = episodes.iter().flatten().collect();
        let fitted = mean_squared_error(&model, &frames).unwrap().unwrap();
        assert!(
            fitted < 0.005,
            "training loss {fitted}: {:?}",
            report.epochs.last()
        );
        let mut policy = VisionPolicy::new(model).unwrap();
        let successes = scenes
            .iter()
            .filter(|scene| {
                let episode = run_episode(scene, &mut policy, &EpisodeOptions::default()).unwrap();
                assert_eq!(episode.policy, POLICY_NAME);
                assert!(episode.first_latent.as_ref().is_some_and(|l| l.len() == 32));
                episode.report.success_final
            })
            .count();
        assert!(successes >= 1, "no demonstration replayed successfully");
    }
}
