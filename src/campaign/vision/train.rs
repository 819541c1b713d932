//! Behaviour cloning of the vision policy: the scripted expert's demonstrations filmed by
//! the scene camera at the network's size, a validation split by episode, Adam on the
//! actions' error (the gripper's cross-entropy) plus the auxiliary head's, with the step
//! size decayed along a cosine, and optional image augmentation.

use serde::{Deserialize, Serialize};

use super::net::{AUX, Augmentation, Distortion, Input, KeypointTargets, Targets};
use super::{PROPRIO, VisionConfig, VisionError, VisionModel, task_index};
use crate::campaign::camera::CameraRequest;
use crate::campaign::episode::{
    Action, EpisodeError, EpisodeOptions, MAX_STEP_ROTATION, MAX_STEP_TRANSLATION, Observation,
    Policy, PolicyOutput, run_episode, sanitize,
};
use crate::campaign::expert::ScriptedExpert;
use crate::campaign::learned::{
    Adam, EpochLoss, OUTPUTS, TrainOptions, TrainReport, features_from, mean_action_error,
    perceive, split_episodes, target,
};
use crate::render::PinholeCamera;
use crate::rng::SplitMix64;
use crate::scene::{Scene, TaskSpec};

/// One demonstration step: what the camera showed, the state, the words, the action.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// RGB bytes of the scene camera, `image_side²·3`.
    pub image: Vec<u8>,
    /// Proprioception.
    pub state: [f32; PROPRIO],
    /// Embedding rows of the object's and the target's words.
    pub words: [u32; 2],
    /// Task index ([`super::task_index`]).
    pub task: usize,
    /// The executed action, scaled ([`target`]).
    pub action: [f32; OUTPUTS],
    /// Where the task's objects were ([`AUX`]).
    pub aux: [f32; AUX],
    /// Where the camera saw them ([`keypoint_targets`]).
    pub keypoints: KeypointTargets,
}

impl Frame {
    fn input(&self) -> Input<'_> {
        Input {
            image: &self.image,
            state: self.state,
            words: self.words,
            task: self.task,
        }
    }

    fn targets(&self) -> Targets {
        Targets {
            action: self.action,
            aux: self.aux,
            keypoints: self.keypoints,
        }
    }
}

/// The auxiliary head's target for an observation of `task` ([`AUX`]), from the
/// state-based policy's perception of the task's objects: where A and B are on the table
/// (not relative to the hand: an offset from the hand is nearly constant once the hand is
/// over the object, so most frames would not need the image to predict it).
pub fn aux_target(observation: &Observation<'_>, task: &TaskSpec) -> [f32; AUX] {
    let e = perceive(observation.scene, task, |id| {
        observation.world.object(id).map(|s| (s.position, s.yaw))
    });
    let f = features_from(&observation.state, &e);
    let at = |v: f64, centre: f64| ((v - centre) / AUX_SCALE) as f32;
    let table = e[13];
    [
        at(e[0], AUX_CENTRE_X),
        at(e[1], 0.0),
        at(e[2], table),
        f[3],
        f[4],
        at(e[7], AUX_CENTRE_X),
        at(e[8], 0.0),
        at(e[9], table),
    ]
}

/// Where `camera` sees the centres of `task`'s objects A and B and the hand's tool point,
/// in keypoint coordinates (`[-1, 1]` across the image, x to the right, y down); `None`
/// for an object the task does not name or for what the camera does not see.
pub fn keypoint_targets(
    observation: &Observation<'_>,
    task: &TaskSpec,
    camera: &PinholeCamera,
) -> KeypointTargets {
    let seen = |position: [f64; 3]| -> Option<[f32; 2]> {
        let (u, v, _) = camera.project(&position.into())?;
        let x = 2.0 * u / f64::from(camera.width) - 1.0;
        let y = 2.0 * v / f64::from(camera.height) - 1.0;
        (x.abs() < 1.0 && y.abs() < 1.0).then_some([x as f32, y as f32])
    };
    let object = |id: Option<&str>| seen(observation.world.object(id?)?.position);
    let s = &observation.state;
    [
        object(Some(task.object.as_str())),
        object(task.target.as_deref()),
        seen([s[0], s[1], s[2]]),
    ]
}

/// The auxiliary head's positions are metres from (this x, 0, the table top), over
/// [`AUX_SCALE`].
const AUX_CENTRE_X: f64 = 0.5;
/// See [`AUX_CENTRE_X`], metres.
const AUX_SCALE: f64 = 0.1;

/// One filmed control step: the image, the proprioception, the auxiliary and keypoint
/// targets and the label.
type Seen = (Vec<u8>, [f64; PROPRIO], [f32; AUX], KeypointTargets, Action);

/// A policy that films what another sees: the scene camera at a given size, and the
/// proprioception, at every control step.
///
/// With `noise`, the action executed is the inner policy's plus a random push (the
/// recorded label stays the inner policy's own action), so the demonstrations show how
/// the expert recovers from the small errors a learned policy makes: behaviour cloning on
/// clean demonstrations alone never sees a state off the expert's path, and its errors
/// compound (DART, Laskey et al. 2017).
struct Filming<P> {
    inner: P,
    camera: CameraRequest,
    /// The scene camera as `camera` sees it, to project the objects with.
    projection: PinholeCamera,
    task: Option<TaskSpec>,
    seen: Vec<Seen>,
    noise: Option<(f64, SplitMix64)>,
    last_gripper: f64,
}

impl<P: Policy> Policy for Filming<P> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn version(&self) -> &str {
        self.inner.version()
    }

    fn cameras(&self) -> Option<CameraRequest> {
        Some(self.camera)
    }

    fn reset(&mut self, scene: &Scene, task: &TaskSpec) {
        self.seen.clear();
        self.task = Some(task.clone());
        self.inner.reset(scene, task);
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let image = observation
            .images
            .map(|i| i.scene.data.clone())
            .ok_or("no scene camera image")?;
        let task = self.task.as_ref().ok_or("not reset")?;
        let aux = aux_target(observation, task);
        let keypoints = keypoint_targets(observation, task, &self.projection);
        let mut output = self.inner.act(observation)?;
        let label = sanitize(&output.action, self.last_gripper);
        self.last_gripper = label.gripper;
        self.seen
            .push((image, observation.state, aux, keypoints, label));
        if let Some((scale, rng)) = &mut self.noise {
            // A push of up to `scale` of a full step per axis, rotation too.
            for (i, d) in output.action.delta.iter_mut().enumerate() {
                let full = if i < 3 {
                    MAX_STEP_TRANSLATION
                } else {
                    MAX_STEP_ROTATION
                };
                *d += *scale * full * (2.0 * rng.next_f64() - 1.0) * if i < 3 { 1.0 } else { 0.2 };
            }
        }
        Ok(output)
    }
}

/// The scripted expert's episode on `scene`, filmed for `config`: one frame per control
/// step with the expert's action (clipped to a step's limits) as the label. With
/// `noise = Some((scale, seed))` the executed actions are pushed off the expert's path by
/// up to `scale` of a full step, the label staying the expert's action. `None` when the
/// expert fails (a failed demonstration would teach the failure).
pub fn expert_frames(
    scene: &Scene,
    config: &VisionConfig,
    noise: Option<(f64, u64)>,
) -> Result<Option<Vec<Frame>>, EpisodeError> {
    let task = scene.task.clone().ok_or(EpisodeError::NoTask)?;
    let camera = config.camera();
    let projection = camera.scene_camera(scene).map_err(EpisodeError::Camera)?;
    let mut filming = Filming {
        inner: ScriptedExpert::default(),
        camera,
        projection,
        task: None,
        seen: Vec::new(),
        noise: noise.map(|(scale, seed)| (scale, SplitMix64::new(seed))),
        last_gripper: 1.0,
    };
    let episode = run_episode(scene, &mut filming, &EpisodeOptions::default())?;
    if !episode.report.success_final {
        return Ok(None);
    }
    let words = config.task_words(scene, &task);
    let task = task_index(task.kind);
    Ok(Some(
        filming
            .seen
            .into_iter()
            .map(|(image, state, aux, keypoints, label)| Frame {
                image,
                state: state.map(|v| v as f32),
                words,
                task,
                action: target(&label),
                aux,
                keypoints,
            })
            .collect(),
    ))
}

/// The expert's filmed episodes on every scene of `scenes` ([`expert_frames`]), on
/// `threads` threads, in scene order (`None` where the expert failed); demonstration `i`
/// is pushed with the seed `noise_seed + i`. `on_case(i)` is called, on the calling
/// thread, as scene `i` finishes. An error names the scene's index.
pub fn demonstrations(
    scenes: &[Scene],
    config: &VisionConfig,
    noise: Option<f64>,
    noise_seed: u64,
    threads: usize,
    on_case: &mut dyn FnMut(usize),
) -> Result<Vec<Option<Vec<Frame>>>, (usize, EpisodeError)> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (send, receive) = std::sync::mpsc::channel();
    let mut out: Vec<Option<Vec<Frame>>> = vec![None; scenes.len()];
    let mut first_error = None;
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, scenes.len().max(1)) {
            let send = send.clone();
            let next = &next;
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(scene) = scenes.get(i) else { break };
                    let noise = noise.map(|scale| (scale, noise_seed.wrapping_add(i as u64)));
                    let result = expert_frames(scene, config, noise);
                    let failed = result.is_err();
                    if send.send((i, result)).is_err() || failed {
                        break;
                    }
                }
            });
        }
        drop(send);
        for (i, result) in receive {
            match result {
                Ok(frames) => out[i] = frames,
                Err(e) => {
                    // Stop handing out scenes: the first error is reported.
                    next.store(usize::MAX / 2, std::sync::atomic::Ordering::Relaxed);
                    first_error.get_or_insert((i, e));
                }
            }
            on_case(i);
        }
    });
    match first_error {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// Options of [`train`] beyond [`TrainOptions`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisionOptions {
    /// The architecture.
    pub config: VisionConfig,
    /// Image augmentation of training batches (`None`: none).
    pub augmentation: Option<Augmentation>,
}

/// What [`train`] measured besides the losses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Throughput {
    /// Training frames processed (forward and backward), all epochs.
    pub frames: usize,
    /// Seconds spent in the optimisation, validation excluded.
    pub seconds: f64,
}

impl Throughput {
    /// Frames per second.
    pub fn frames_per_second(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

/// Smallest spread the proprioception is normalised by: 5 cm for the TCP position, 0.1 rad
/// for its rotation vector, 1 cm for the opening and 0.1 for the opening's fraction.
const PROPRIO_STD_FLOOR: [f32; PROPRIO] = [0.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.01, 0.1];

/// Frames per evaluation batch.
const EVAL_BATCH: usize = 256;

fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Mean squared error of `model`'s actions on `frames` (the gripper as a probability),
/// over every output (`None` without frames).
pub fn mean_squared_error(
    model: &VisionModel,
    frames: &[&Frame],
) -> Result<Option<f32>, VisionError> {
    if frames.is_empty() {
        return Ok(None);
    }
    let mut sum = 0.0f64;
    for chunk in frames.chunks(EVAL_BATCH) {
        let samples: Vec<_> = chunk
            .iter()
            .map(|f| (f.input(), f.targets(), Distortion::NONE))
            .collect();
        sum += model.run_batch(&samples, false, threads())?.squared;
    }
    Ok(Some((sum / (frames.len() * OUTPUTS) as f64) as f32))
}

/// How well a model finds things in the image, on some episodes: the auxiliary head's
/// placement of A and, when the keypoints are supervised, the keypoints' distances from
/// their targets. The first frame of an episode is measured apart: the arm is then at its
/// ready pose, so only the image can say where the object is, and a network that learned
/// the object's place from the hand's path shows it there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Localisation {
    /// Mean distance between where the auxiliary head puts A and where it was, metres.
    pub object_m: f32,
    /// The same on each episode's first frame.
    pub object_first_frame_m: f32,
    /// Mean distance between the first keypoint and A's pixel, pixels of the network's
    /// image (`None` when the keypoints are not supervised).
    pub keypoint_object_px: Option<f32>,
    /// The same on each episode's first frame.
    pub keypoint_object_first_frame_px: Option<f32>,
    /// Mean distance between the third keypoint and the hand's pixel.
    pub keypoint_hand_px: Option<f32>,
}

/// [`Localisation`] of `model` on `episodes` (`None` without frames).
pub fn localisation(
    model: &VisionModel,
    episodes: &[&[Frame]],
) -> Result<Option<Localisation>, VisionError> {
    #[derive(Default)]
    struct Mean(f64, usize);
    impl Mean {
        fn add(&mut self, v: f32) {
            self.0 += f64::from(v);
            self.1 += 1;
        }
        fn get(&self) -> Option<f32> {
            (self.1 > 0).then(|| (self.0 / self.1 as f64) as f32)
        }
    }
    let supervised = model.config().keypoint_weight > 0.0;
    let half_side = model.config().image_side as f32 / 2.0;
    let mut trace = super::Trace::default();
    let [
        mut object,
        mut object_first,
        mut key,
        mut key_first,
        mut hand,
    ] = std::array::from_fn(|_| Mean::default());
    for episode in episodes {
        for (step, f) in episode.iter().enumerate() {
            model.predict_with(&f.input(), &mut trace)?;
            let a = trace.aux();
            let e: f32 = (0..3)
                .map(|i| ((a[i] - f.aux[i]) * AUX_SCALE as f32).powi(2))
                .sum::<f32>()
                .sqrt();
            object.add(e);
            if step == 0 {
                object_first.add(e);
            }
            if !supervised {
                continue;
            }
            let k = trace.keypoints();
            let off = |i: usize| {
                let [x, y] = f.keypoints[i]?;
                let (kx, ky) = (*k.get(2 * i)?, *k.get(2 * i + 1)?);
                Some(((kx - x).powi(2) + (ky - y).powi(2)).sqrt() * half_side)
            };
            if let Some(e) = off(0) {
                key.add(e);
                if step == 0 {
                    key_first.add(e);
                }
            }
            if let Some(e) = off(2) {
                hand.add(e);
            }
        }
    }
    Ok(object.get().map(|object_m| Localisation {
        object_m,
        object_first_frame_m: object_first.get().unwrap_or(object_m),
        keypoint_object_px: key.get(),
        keypoint_object_first_frame_px: key_first.get(),
        keypoint_hand_px: hand.get(),
    }))
}

/// The latents of `frames` under `model`, row after row.
pub fn latents(model: &VisionModel, frames: &[&Frame]) -> Result<Vec<f32>, VisionError> {
    let mut out = Vec::with_capacity(frames.len() * model.config().latent);
    let mut trace = super::Trace::default();
    for f in frames {
        out.extend(model.predict_with(&f.input(), &mut trace)?.0);
    }
    Ok(out)
}

/// Train on episodes of frames, holding out whole episodes for validation
/// ([`split_episodes`], the same split as the state-based policy's for the same seed),
/// calling `on_epoch` after each epoch. `Ok(None)` when there is nothing to train on.
pub fn train(
    episodes: &[Vec<Frame>],
    options: &TrainOptions,
    vision: &VisionOptions,
    on_epoch: &mut dyn FnMut(&EpochLoss),
) -> Result<Option<(VisionModel, TrainReport, Throughput)>, VisionError> {
    let (val_eps, train_eps) = split_episodes(episodes.len(), options);
    let collect = |ids: &[usize]| -> Vec<&Frame> {
        let mut ids = ids.to_vec();
        ids.sort_unstable();
        ids.iter().flat_map(|&i| episodes[i].iter()).collect()
    };
    let train_data = collect(&train_eps);
    let val_data = collect(&val_eps);
    if train_data.is_empty() {
        return Ok(None);
    }
    let n = train_data.len() as f32;
    let mut mean = [0.0f32; PROPRIO];
    let mut std = [0.0f32; PROPRIO];
    for f in &train_data {
        for (m, v) in mean.iter_mut().zip(&f.state) {
            *m += v / n;
        }
    }
    for f in &train_data {
        for ((s, v), m) in std.iter_mut().zip(&f.state).zip(&mean) {
            *s += (v - m).powi(2) / n;
        }
    }
    // A floor per unit, not a tiny epsilon: a component the demonstrations hardly vary
    // (the hand's tilt, which the expert keeps level) would otherwise be scaled by a
    // thousand, and the few milliradians a learned policy drifts would read as hundreds
    // of standard deviations and throw every output.
    for (s, floor) in std.iter_mut().zip(PROPRIO_STD_FLOOR) {
        *s = s.sqrt().max(floor);
    }
    let mut model = VisionModel::init(vision.config.clone(), options.seed, mean, std)?;
    let mut adam = Adam::new(model.parameter_count());
    let baseline = mean_action_error(
        &train_data.iter().map(|f| f.action).collect::<Vec<_>>(),
        &val_data.iter().map(|f| f.action).collect::<Vec<_>>(),
    );
    // A stream of its own for shuffling and augmentation, so turning augmentation on never
    // changes the initialisation.
    let mut rng = SplitMix64::new(options.seed ^ 0x0005_4a7f_f1e5);
    let mut order: Vec<usize> = (0..train_data.len()).collect();
    let batch = options.batch.max(1);
    let epochs_total = options.epochs.max(1);
    let steps_total = epochs_total * train_data.len().div_ceil(batch);
    let mut epochs = Vec::new();
    let mut throughput = Throughput {
        frames: 0,
        seconds: 0.0,
    };
    let mut step = 0;
    for epoch in 1..=epochs_total {
        let started = std::time::Instant::now();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let mut epoch_squared = 0.0f64;
        for chunk in order.chunks(batch) {
            let samples: Vec<_> = chunk
                .iter()
                .map(|&k| {
                    let distortion = match &vision.augmentation {
                        Some(a) => Distortion::draw(a, &mut rng),
                        None => Distortion::NONE,
                    };
                    (train_data[k].input(), train_data[k].targets(), distortion)
                })
                .collect();
            let result = model.run_batch(&samples, true, threads())?;
            step += 1;
            // Cosine decay from the given step size to a tenth of it.
            let progress = step as f32 / steps_total as f32;
            let rate = options.learning_rate
                * (0.1 + 0.9 * 0.5 * (1.0 + (std::f32::consts::PI * progress).cos()));
            adam.step(
                model.parameters_mut(),
                &result.gradient,
                rate,
                step.min(i32::MAX as usize) as i32,
            );
            epoch_squared += result.squared;
        }
        if model.parameters().iter().any(|v| !v.is_finite()) {
            return Err(VisionError::Weights(format!(
                "training diverged in epoch {epoch}: lower the learning rate"
            )));
        }
        throughput.frames += train_data.len();
        throughput.seconds += started.elapsed().as_secs_f64();
        let e = EpochLoss {
            epoch,
            train: (epoch_squared / f64::from(n) / OUTPUTS as f64) as f32,
            validation: mean_squared_error(&model, &val_data)?,
        };
        on_epoch(&e);
        epochs.push(e);
    }
    let report = TrainReport {
        weights: None,
        train_episodes: train_eps.len(),
        train_samples: train_data.len(),
        validation_episodes: val_eps.len(),
        validation_samples: val_data.len(),
        fine_tuned: false,
        epochs,
        baseline_validation: baseline,
    };
    Ok(Some((model, report, throughput)))
}
