//! The built-in learned policy: a small MLP trained by behaviour cloning on the scripted
//! expert's demonstrations, whose last hidden layer is the latent that test selection
//! measures distances in.
//!
//! **What it sees.** The instruction's task (one-hot), its proprioception, and the poses
//! and sizes of the task's objects A and B *as perceived* — read from the simulator, i.e.
//! perfect perception instead of a vision encoder. That keeps the policy small enough to
//! train here in seconds, and still makes it fail the way learned policies do: well on
//! scenes like its training data, worse the further a scene's layout, yaw and objects are
//! from them. Distractors, lighting and camera are invisible to it. (A VLA's latent
//! reflects those too; this one does not, and that is the deviation.)
//!
//! **Network.** Inputs normalised by the training set's mean and standard deviation →
//! tanh(64) → tanh(64) = the latent → 7 outputs: translation / 5 cm, rotation / 0.25 rad,
//! gripper (≥ 0.5 opens). Trained with Adam on the mean squared error, deterministically
//! (seeded initialisation and shuffling, one thread).

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::episode::{
    Action, MAX_STEP_ROTATION, MAX_STEP_TRANSLATION, Observation, Policy, PolicyOutput,
};
use crate::rng::SplitMix64;
use crate::scene::{Scene, TaskSpec};
use crate::task::TaskKind;

/// Inputs of the network.
pub const FEATURES: usize = 24;
/// Width of both hidden layers (and of the latent).
pub const HIDDEN: usize = 64;
/// Outputs: 6 deltas and the gripper.
pub const OUTPUTS: usize = 7;
/// Indices of the task one-hot among the features.
const TASK_FEATURES: std::ops::Range<usize> = 20..24;
/// Version of the weights file format.
pub const WEIGHTS_FORMAT: u32 = 1;

/// The features of an observation for the task `task` (see the module docs).
pub fn features(observation: &Observation<'_>, task: &TaskSpec) -> [f32; FEATURES] {
    let mut f = [0.0f32; FEATURES];
    let tcp = observation.world.ee_pose();
    let tcp_p = tcp.translation.vector;
    let (_, _, tcp_yaw) = tcp.rotation.euler_angles();
    let table = observation.scene.table.top_z;
    let mut put = |i: usize, v: f64| f[i] = v as f32;
    let object = |id: &str| {
        let state = observation.world.object(id)?;
        let half = observation.scene.object(id)?.shape.half_extents();
        Some((Vector3::from(state.position), state.yaw, half))
    };
    if let Some((p, yaw, half)) = object(&task.object) {
        let d = p - tcp_p;
        put(0, d.x);
        put(1, d.y);
        put(2, d.z);
        // The gripper is symmetric: a half turn of the object is the same grasp.
        put(3, (2.0 * (yaw - tcp_yaw)).sin());
        put(4, (2.0 * (yaw - tcp_yaw)).cos());
        put(5, half[0]);
        put(6, half[1]);
        put(7, half[2]);
        put(8, p.z - half[2] - table);
    }
    if let Some((p, _, half)) = task.target.as_deref().and_then(object) {
        let d = p - tcp_p;
        put(9, d.x);
        put(10, d.y);
        put(11, d.z);
        put(12, half[0]);
        put(13, half[1]);
        put(14, half[2]);
    }
    let state = observation.state;
    put(15, state[2] - table);
    put(16, state[3]);
    put(17, state[4]);
    put(18, state[5]);
    put(19, state[7]);
    let k = match task.kind {
        TaskKind::PickUp => 20,
        TaskKind::MoveTo => 21,
        TaskKind::PutOn => 22,
        TaskKind::PutInto => 23,
    };
    f[k] = 1.0;
    f
}

/// One training pair: the features of an observation and the scaled action taken there.
pub type Sample = ([f32; FEATURES], [f32; OUTPUTS]);

/// The network's target for an executed action: each part scaled to about ±1.
pub fn target(action: &Action) -> [f32; OUTPUTS] {
    let d = action.delta;
    [
        (d[0] / MAX_STEP_TRANSLATION) as f32,
        (d[1] / MAX_STEP_TRANSLATION) as f32,
        (d[2] / MAX_STEP_TRANSLATION) as f32,
        (d[3] / MAX_STEP_ROTATION) as f32,
        (d[4] / MAX_STEP_ROTATION) as f32,
        (d[5] / MAX_STEP_ROTATION) as f32,
        action.gripper as f32,
    ]
}

/// The trained network, as saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Must be [`WEIGHTS_FORMAT`].
    pub format: u32,
    /// Input means.
    pub mean: Vec<f32>,
    /// Input standard deviations (at least 1e-3).
    pub std: Vec<f32>,
    /// First layer, `[HIDDEN][FEATURES]` row-major.
    pub w1: Vec<f32>,
    /// Bias of the first layer.
    pub b1: Vec<f32>,
    /// Second layer, `[HIDDEN][HIDDEN]`.
    pub w2: Vec<f32>,
    /// Bias of the second layer.
    pub b2: Vec<f32>,
    /// Output layer, `[OUTPUTS][HIDDEN]`.
    pub w3: Vec<f32>,
    /// Bias of the output layer.
    pub b3: Vec<f32>,
}

/// Activations of one forward pass.
struct Pass {
    x: [f32; FEATURES],
    h1: [f32; HIDDEN],
    h2: [f32; HIDDEN],
    y: [f32; OUTPUTS],
}

fn dense<const I: usize, const O: usize>(w: &[f32], b: &[f32], x: &[f32; I], out: &mut [f32; O]) {
    for (o, value) in out.iter_mut().enumerate() {
        let row = &w[o * I..(o + 1) * I];
        *value = b[o] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f32>();
    }
}

impl Weights {
    /// Check the shapes and that every number is finite.
    pub fn validate(&self) -> Result<(), String> {
        let shapes = [
            ("mean", self.mean.len(), FEATURES),
            ("std", self.std.len(), FEATURES),
            ("w1", self.w1.len(), HIDDEN * FEATURES),
            ("b1", self.b1.len(), HIDDEN),
            ("w2", self.w2.len(), HIDDEN * HIDDEN),
            ("b2", self.b2.len(), HIDDEN),
            ("w3", self.w3.len(), OUTPUTS * HIDDEN),
            ("b3", self.b3.len(), OUTPUTS),
        ];
        if self.format != WEIGHTS_FORMAT {
            return Err(format!(
                "weights format {} is not {WEIGHTS_FORMAT}",
                self.format
            ));
        }
        for (name, len, want) in shapes {
            if len != want {
                return Err(format!("`{name}` has {len} numbers, not {want}"));
            }
        }
        let all = [
            &self.mean, &self.std, &self.w1, &self.b1, &self.w2, &self.b2, &self.w3, &self.b3,
        ];
        if all.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err("a weight is not finite".into());
        }
        if self.std.iter().any(|s| *s <= 0.0) {
            return Err("a standard deviation is not positive".into());
        }
        Ok(())
    }

    fn forward(&self, raw: &[f32; FEATURES]) -> Pass {
        let mut x = [0.0f32; FEATURES];
        for i in 0..FEATURES {
            x[i] = (raw[i] - self.mean[i]) / self.std[i];
        }
        let mut h1 = [0.0f32; HIDDEN];
        dense(&self.w1, &self.b1, &x, &mut h1);
        h1.iter_mut().for_each(|v| *v = v.tanh());
        let mut h2 = [0.0f32; HIDDEN];
        dense(&self.w2, &self.b2, &h1, &mut h2);
        h2.iter_mut().for_each(|v| *v = v.tanh());
        let mut y = [0.0f32; OUTPUTS];
        dense(&self.w3, &self.b3, &h2, &mut y);
        Pass { x, h1, h2, y }
    }

    /// The latent and the scaled outputs for raw features.
    pub fn predict(&self, raw: &[f32; FEATURES]) -> ([f32; HIDDEN], [f32; OUTPUTS]) {
        let pass = self.forward(raw);
        (pass.h2, pass.y)
    }

    /// A stable fingerprint of the weights (their JSON), the policy's version.
    pub fn fingerprint(&self) -> String {
        super::record::scene_digest(&serde_json::to_string(self).unwrap_or_default())
    }
}

/// Options of [`train`].
#[derive(Debug, Clone, Copy)]
pub struct TrainOptions {
    /// Passes over the data.
    pub epochs: usize,
    /// Samples per Adam step.
    pub batch: usize,
    /// Adam's step size.
    pub learning_rate: f32,
    /// Seed of the initialisation and the shuffling.
    pub seed: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            epochs: 40,
            batch: 64,
            learning_rate: 2e-3,
            seed: 0,
        }
    }
}

/// Adam state of one parameter vector.
struct Adam {
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    fn new(n: usize) -> Adam {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    fn step(&mut self, p: &mut [f32], g: &[f32], lr: f32, t: i32) {
        let (b1, b2) = (0.9f32, 0.999f32);
        let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        for i in 0..p.len() {
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g[i];
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g[i] * g[i];
            p[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + 1e-8);
        }
    }
}

/// Train the network on (features, target) pairs; returns the weights and the final
/// training loss (mean squared error over the last epoch). `None` when there is no data.
pub fn train(data: &[Sample], options: &TrainOptions) -> Option<(Weights, f32)> {
    if data.is_empty() {
        return None;
    }
    let n = data.len() as f32;
    let mut mean = vec![0.0f32; FEATURES];
    let mut std = vec![0.0f32; FEATURES];
    for (x, _) in data {
        for i in 0..FEATURES {
            mean[i] += x[i] / n;
        }
    }
    for (x, _) in data {
        for i in 0..FEATURES {
            std[i] += (x[i] - mean[i]).powi(2) / n;
        }
    }
    std.iter_mut().for_each(|s| *s = s.sqrt().max(1e-3));
    // A task one-hot column that does not vary (a task missing from the training set, or
    // the only one) stays as it is: scaled by 1/1e-3 it would saturate every unit on the
    // task the policy never saw.
    for i in TASK_FEATURES {
        if std[i] <= 1e-3 {
            mean[i] = 0.0;
            std[i] = 1.0;
        }
    }
    let mut rng = SplitMix64::new(options.seed);
    let mut init = |fan_in: usize, len: usize| -> Vec<f32> {
        let scale = (1.0 / fan_in as f32).sqrt();
        (0..len)
            .map(|_| (rng.next_f32() * 2.0 - 1.0) * scale * 1.7)
            .collect()
    };
    let mut w = Weights {
        format: WEIGHTS_FORMAT,
        mean,
        std,
        w1: init(FEATURES, HIDDEN * FEATURES),
        b1: vec![0.0; HIDDEN],
        w2: init(HIDDEN, HIDDEN * HIDDEN),
        b2: vec![0.0; HIDDEN],
        w3: init(HIDDEN, OUTPUTS * HIDDEN),
        b3: vec![0.0; OUTPUTS],
    };
    let mut adam = [
        Adam::new(w.w1.len()),
        Adam::new(w.b1.len()),
        Adam::new(w.w2.len()),
        Adam::new(w.b2.len()),
        Adam::new(w.w3.len()),
        Adam::new(w.b3.len()),
    ];
    let mut order: Vec<usize> = (0..data.len()).collect();
    let batch = options.batch.max(1);
    let mut t = 0;
    let mut last_loss = f32::NAN;
    for _ in 0..options.epochs.max(1) {
        // Fisher–Yates with the one generator: the same seed, the same order.
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let mut epoch_loss = 0.0f32;
        for chunk in order.chunks(batch) {
            let mut g = [
                vec![0.0f32; w.w1.len()],
                vec![0.0f32; w.b1.len()],
                vec![0.0f32; w.w2.len()],
                vec![0.0f32; w.b2.len()],
                vec![0.0f32; w.w3.len()],
                vec![0.0f32; w.b3.len()],
            ];
            let scale = 1.0 / chunk.len() as f32;
            for &k in chunk {
                let (raw, want) = &data[k];
                let pass = w.forward(raw);
                let mut dy = [0.0f32; OUTPUTS];
                for o in 0..OUTPUTS {
                    let e = pass.y[o] - want[o];
                    epoch_loss += e * e / (n * OUTPUTS as f32);
                    dy[o] = 2.0 * e * scale / OUTPUTS as f32;
                }
                let mut dh2 = [0.0f32; HIDDEN];
                for o in 0..OUTPUTS {
                    g[5][o] += dy[o];
                    for h in 0..HIDDEN {
                        g[4][o * HIDDEN + h] += dy[o] * pass.h2[h];
                        dh2[h] += dy[o] * w.w3[o * HIDDEN + h];
                    }
                }
                let mut dh1 = [0.0f32; HIDDEN];
                for j in 0..HIDDEN {
                    let dz = dh2[j] * (1.0 - pass.h2[j] * pass.h2[j]);
                    g[3][j] += dz;
                    for h in 0..HIDDEN {
                        g[2][j * HIDDEN + h] += dz * pass.h1[h];
                        dh1[h] += dz * w.w2[j * HIDDEN + h];
                    }
                }
                for j in 0..HIDDEN {
                    let dz = dh1[j] * (1.0 - pass.h1[j] * pass.h1[j]);
                    g[1][j] += dz;
                    for i in 0..FEATURES {
                        g[0][j * FEATURES + i] += dz * pass.x[i];
                    }
                }
            }
            t += 1;
            let lr = options.learning_rate;
            let [a1, ab1, a2, ab2, a3, ab3] = &mut adam;
            a1.step(&mut w.w1, &g[0], lr, t);
            ab1.step(&mut w.b1, &g[1], lr, t);
            a2.step(&mut w.w2, &g[2], lr, t);
            ab2.step(&mut w.b2, &g[3], lr, t);
            a3.step(&mut w.w3, &g[4], lr, t);
            ab3.step(&mut w.b3, &g[5], lr, t);
        }
        last_loss = epoch_loss;
    }
    Some((w, last_loss))
}

/// The embedded default weights, trained by
/// `vlamotor generate --task all --count 150 --seed 100 --profile narrow -o train-pool` then
/// `vlamotor train-policy train-pool -o assets/learned_policy.json --epochs 60`.
const BUILTIN_WEIGHTS: &str = include_str!("../../assets/learned_policy.json");

/// The embedded default weights.
pub fn builtin_weights() -> Result<Weights, String> {
    serde_json::from_str(BUILTIN_WEIGHTS).map_err(|e| e.to_string())
}

/// The learned policy.
#[derive(Debug, Clone)]
pub struct LearnedPolicy {
    weights: Weights,
    version: String,
    task: Option<TaskSpec>,
}

impl LearnedPolicy {
    /// A policy acting with `weights` (validated).
    pub fn new(weights: Weights) -> Result<LearnedPolicy, String> {
        weights.validate()?;
        let version = weights.fingerprint();
        Ok(LearnedPolicy {
            weights,
            version,
            task: None,
        })
    }
}

impl Policy for LearnedPolicy {
    fn name(&self) -> &str {
        "learned"
    }

    fn version(&self) -> &str {
        &self.version
    }

    fn reset(&mut self, _scene: &Scene, task: &TaskSpec) {
        self.task = Some(task.clone());
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let task = self.task.as_ref().ok_or("the policy was not reset")?;
        let (latent, y) = self.weights.predict(&features(observation, task));
        let t = |i: usize| f64::from(y[i]) * MAX_STEP_TRANSLATION;
        let r = |i: usize| f64::from(y[i]) * MAX_STEP_ROTATION;
        // Keep the rotation a small, well-formed turn even if the net extrapolates.
        let turn = UnitQuaternion::from_euler_angles(r(3), r(4), r(5));
        let (roll, pitch, yaw) = turn.euler_angles();
        Ok(PolicyOutput {
            action: Action {
                delta: [t(0), t(1), t(2), roll, pitch, yaw],
                gripper: if y[6] >= 0.5 { 1.0 } else { 0.0 },
            },
            latent: Some(latent.to_vec()),
        })
    }
}

/// File names of a training dataset written by [`write_dataset`]: the latents of every
/// training sample under the trained network, and the (scaled) actions taken there.
pub const DATASET_LATENTS: &str = "latents.npy";
/// See [`DATASET_LATENTS`].
pub const DATASET_ACTIONS: &str = "actions.npy";
/// Written last: which weights made the latents, and how many samples there are.
pub const DATASET_META: &str = "meta.json";

/// `meta.json` of a training dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetMeta {
    /// [`Weights::fingerprint`] of the network whose latents these are.
    pub policy_version: String,
    /// Rows of both arrays.
    pub samples: usize,
}

/// Write the training set as test selection reads it (`vlamotor select RUNS --train DS`):
/// `latents.npy` [N, HIDDEN] and `actions.npy` [N, OUTPUTS], f32, each atomically, then
/// `meta.json` ([`DatasetMeta`]) last, so a folder whose meta agrees with its arrays is whole.
pub fn write_dataset(
    dir: &std::path::Path,
    weights: &Weights,
    data: &[Sample],
) -> Result<(), crate::fsio::FileError> {
    let mut latents = Vec::with_capacity(data.len() * HIDDEN);
    let mut actions = Vec::with_capacity(data.len() * OUTPUTS);
    for (x, y) in data {
        latents.extend_from_slice(&weights.predict(x).0);
        actions.extend_from_slice(y);
    }
    std::fs::create_dir_all(dir).map_err(|source| crate::fsio::FileError::Io {
        action: "create the folder",
        path: dir.to_path_buf(),
        source,
    })?;
    for (name, shape, values) in [
        (DATASET_LATENTS, [data.len(), HIDDEN], &latents),
        (DATASET_ACTIONS, [data.len(), OUTPUTS], &actions),
    ] {
        let path = dir.join(name);
        crate::fsio::write_atomic_with(&path, |out| {
            crate::select::npy::write(out, &shape, values).map_err(|source| {
                crate::fsio::FileError::Io {
                    action: "write",
                    path: path.clone(),
                    source,
                }
            })
        })?;
    }
    let meta = DatasetMeta {
        policy_version: weights.fingerprint(),
        samples: data.len(),
    };
    let text = serde_json::to_string_pretty(&meta).unwrap_or_default();
    crate::fsio::write_atomic(&dir.join(DATASET_META), format!("{text}\n").as_bytes())
}

/// The expert, watched: the features of every observation it acted on.
struct Watched {
    expert: super::expert::ScriptedExpert,
    task: Option<TaskSpec>,
    seen: Vec<[f32; FEATURES]>,
}

impl Policy for Watched {
    fn name(&self) -> &str {
        self.expert.name()
    }

    fn version(&self) -> &str {
        self.expert.version()
    }

    fn reset(&mut self, scene: &Scene, task: &TaskSpec) {
        self.expert.reset(scene, task);
        self.task = Some(task.clone());
        self.seen.clear();
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let task = self.task.as_ref().ok_or("the expert was not reset")?;
        self.seen.push(features(observation, task));
        self.expert.act(observation)
    }
}

/// Demonstrations from one scene: the (features, target) pairs of the expert's episode,
/// the actions as executed (clipped), or `None` when the expert did not succeed (a failed
/// demonstration would teach the failure).
pub fn demonstrate(
    scene: &Scene,
    options: &super::episode::EpisodeOptions,
) -> Result<Option<Vec<Sample>>, super::episode::EpisodeError> {
    let mut watched = Watched {
        expert: super::expert::ScriptedExpert::default(),
        task: None,
        seen: Vec::new(),
    };
    let episode = super::episode::run_episode(scene, &mut watched, options)?;
    if !episode.report.success_final {
        return Ok(None);
    }
    Ok(Some(
        watched
            .seen
            .into_iter()
            .zip(episode.trace.actions.iter().map(target))
            .collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_fits_a_simple_map_deterministically() {
        // y = a squashed linear map of x: the network must get close.
        let mut rng = SplitMix64::new(9);
        let data: Vec<([f32; FEATURES], [f32; OUTPUTS])> = (0..400)
            .map(|_| {
                let mut x = [0.0f32; FEATURES];
                x.iter_mut().for_each(|v| *v = rng.next_f32() * 2.0 - 1.0);
                let mut y = [0.0f32; OUTPUTS];
                for (o, v) in y.iter_mut().enumerate() {
                    *v = (0.5 * x[o] - 0.3 * x[o + 7]).tanh();
                }
                (x, y)
            })
            .collect();
        let options = TrainOptions {
            epochs: 60,
            ..TrainOptions::default()
        };
        let (w, loss) = train(&data, &options).unwrap();
        assert!(loss < 0.01, "loss {loss}");
        w.validate().unwrap();
        let (w2, loss2) = train(&data, &options).unwrap();
        assert_eq!(w, w2, "same data and seed, same weights");
        assert_eq!(loss, loss2);
        assert!(train(&[], &options).is_none());
    }

    #[test]
    fn the_builtin_weights_load() {
        let w = builtin_weights().unwrap();
        w.validate().unwrap();
        assert!(LearnedPolicy::new(w).is_ok());
    }

    #[test]
    fn bad_weights_are_refused() {
        let data = vec![([0.0f32; FEATURES], [0.0f32; OUTPUTS]); 4];
        let (mut w, _) = train(&data, &TrainOptions::default()).unwrap();
        w.w2.pop();
        assert!(w.validate().unwrap_err().contains("w2"));
        let (mut w, _) = train(&data, &TrainOptions::default()).unwrap();
        w.b3[0] = f32::NAN;
        assert!(LearnedPolicy::new(w).is_err());
    }
}
