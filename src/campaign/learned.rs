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

/// Components of the environment state: what the policy perceives of the scene — the
/// task's objects A and B (position and size; A's heading too), the table's height, the
/// task (one-hot), and whether A and B were seen at all. It is the policy's whole input
/// besides proprioception, so a dataset that records it (`observation.environment_state`)
/// trains the policy exactly as a live episode does.
pub const ENVIRONMENT_NAMES: [&str; ENVIRONMENT_DIM] = [
    "object_x",
    "object_y",
    "object_z",
    "object_yaw",
    "object_half_x",
    "object_half_y",
    "object_half_z",
    "target_x",
    "target_y",
    "target_z",
    "target_half_x",
    "target_half_y",
    "target_half_z",
    "table_z",
    "task_pick_up",
    "task_move_to",
    "task_put_on",
    "task_put_into",
    "object_seen",
    "target_seen",
];
/// Length of the environment state.
pub const ENVIRONMENT_DIM: usize = 20;

/// The environment state of `scene` for `task`, with `pose_of(id)` giving an object's
/// position and heading now (`None`: not seen).
pub fn perceive(
    scene: &Scene,
    task: &TaskSpec,
    pose_of: impl Fn(&str) -> Option<([f64; 3], f64)>,
) -> [f64; ENVIRONMENT_DIM] {
    let mut e = [0.0; ENVIRONMENT_DIM];
    let seen = |id: &str| Some((pose_of(id)?, scene.object(id)?.shape.half_extents()));
    if let Some(((p, yaw), half)) = seen(&task.object) {
        e[0..3].copy_from_slice(&p);
        e[3] = yaw;
        e[4..7].copy_from_slice(&half);
        e[18] = 1.0;
    }
    if let Some(((p, _), half)) = task.target.as_deref().and_then(seen) {
        e[7..10].copy_from_slice(&p);
        e[10..13].copy_from_slice(&half);
        e[19] = 1.0;
    }
    e[13] = scene.table.top_z;
    let k = match task.kind {
        TaskKind::PickUp => 14,
        TaskKind::MoveTo => 15,
        TaskKind::PutOn => 16,
        TaskKind::PutInto => 17,
    };
    e[k] = 1.0;
    e
}

/// The network's features from proprioception ([`super::episode::proprio`]) and the
/// environment state ([`perceive`]).
pub fn features_from(state: &[f64; 8], environment: &[f64; ENVIRONMENT_DIM]) -> [f32; FEATURES] {
    let mut f = [0.0f32; FEATURES];
    let e = environment;
    let tcp_p = Vector3::new(state[0], state[1], state[2]);
    let top_down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let tcp_rotation =
        UnitQuaternion::from_scaled_axis(Vector3::new(state[3], state[4], state[5])) * top_down;
    let (_, _, tcp_yaw) = tcp_rotation.euler_angles();
    let table = e[13];
    let mut put = |i: usize, v: f64| f[i] = v as f32;
    if e[18] > 0.5 {
        let d = Vector3::new(e[0], e[1], e[2]) - tcp_p;
        put(0, d.x);
        put(1, d.y);
        put(2, d.z);
        // The gripper is symmetric: a half turn of the object is the same grasp.
        put(3, (2.0 * (e[3] - tcp_yaw)).sin());
        put(4, (2.0 * (e[3] - tcp_yaw)).cos());
        put(5, e[4]);
        put(6, e[5]);
        put(7, e[6]);
        put(8, e[2] - e[6] - table);
    }
    if e[19] > 0.5 {
        let d = Vector3::new(e[7], e[8], e[9]) - tcp_p;
        put(9, d.x);
        put(10, d.y);
        put(11, d.z);
        put(12, e[10]);
        put(13, e[11]);
        put(14, e[12]);
    }
    put(15, state[2] - table);
    put(16, state[3]);
    put(17, state[4]);
    put(18, state[5]);
    put(19, state[7]);
    for (i, k) in TASK_FEATURES.enumerate() {
        put(k, e[14 + i]);
    }
    f
}

/// The features of an observation for the task `task` (see the module docs).
pub fn features(observation: &Observation<'_>, task: &TaskSpec) -> [f32; FEATURES] {
    let environment = perceive(observation.scene, task, |id| {
        observation.world.object(id).map(|s| (s.position, s.yaw))
    });
    features_from(&observation.state, &environment)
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

/// The action a network's scaled outputs stand for: the inverse of [`target`], with the
/// gripper opening at 0.5 and above.
pub fn action_from_output(y: &[f32; OUTPUTS]) -> Action {
    let t = |i: usize| f64::from(y[i]) * MAX_STEP_TRANSLATION;
    let r = |i: usize| f64::from(y[i]) * MAX_STEP_ROTATION;
    // Keep the rotation a small, well-formed turn even if the net extrapolates.
    let turn = UnitQuaternion::from_euler_angles(r(3), r(4), r(5));
    let (roll, pitch, yaw) = turn.euler_angles();
    Action {
        delta: [t(0), t(1), t(2), roll, pitch, yaw],
        gripper: if y[6] >= 0.5 { 1.0 } else { 0.0 },
    }
}

/// The trained network, as saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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

/// Options of [`train`] and [`train_episodes`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct TrainOptions {
    /// Passes over the data.
    pub epochs: usize,
    /// Samples per Adam step.
    pub batch: usize,
    /// Adam's step size.
    pub learning_rate: f32,
    /// Seed of the initialisation, the validation split and the shuffling.
    pub seed: u64,
    /// Share of the episodes held out for validation (0 for none).
    pub validation: f32,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            epochs: 40,
            batch: 64,
            learning_rate: 2e-3,
            seed: 0,
            validation: 0.1,
        }
    }
}

/// The losses after one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EpochLoss {
    /// From 1.
    pub epoch: usize,
    /// Mean squared error over the training samples during the epoch.
    pub train: f32,
    /// Mean squared error over the validation samples after it.
    pub validation: Option<f32>,
}

/// What [`train_episodes`] produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TrainReport {
    /// The weights.
    #[serde(skip)]
    pub weights: Option<Weights>,
    /// Episodes and samples trained on.
    pub train_episodes: usize,
    /// Samples trained on.
    pub train_samples: usize,
    /// Episodes held out.
    pub validation_episodes: usize,
    /// Samples held out.
    pub validation_samples: usize,
    /// Continued from earlier weights (fine-tuning).
    pub fine_tuned: bool,
    /// Per epoch.
    pub epochs: Vec<EpochLoss>,
    /// Validation error of the trivial policy that always predicts the training set's
    /// mean action: a trained policy should end well below it.
    pub baseline_validation: Option<f32>,
}

impl TrainReport {
    /// The last epoch's validation loss.
    pub fn final_validation(&self) -> Option<f32> {
        self.epochs.last().and_then(|e| e.validation)
    }

    /// The policy ended no better than predicting the mean action.
    pub fn worse_than_baseline(&self) -> bool {
        matches!(
            (self.final_validation(), self.baseline_validation),
            (Some(v), Some(b)) if v >= b
        )
    }
}

/// Mean squared error of `weights` on `data`.
pub fn mean_squared_error(weights: &Weights, data: &[Sample]) -> Option<f32> {
    if data.is_empty() {
        return None;
    }
    let mut sum = 0.0f64;
    for (x, want) in data {
        let (_, y) = weights.predict(x);
        for o in 0..OUTPUTS {
            sum += f64::from(y[o] - want[o]).powi(2);
        }
    }
    Some((sum / (data.len() * OUTPUTS) as f64) as f32)
}

/// Which episodes (of `count`) are held out for validation and which are trained on, each
/// list in the seeded shuffled order: whole episodes, so a frame is never validated against
/// its neighbours. Every policy trained here splits the same way for the same seed.
pub fn split_episodes(count: usize, options: &TrainOptions) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..count).collect();
    let mut rng = SplitMix64::new(options.seed ^ 0x005e_ed0f_5b1e);
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let held = if count >= 2 {
        ((count as f32 * options.validation.clamp(0.0, 0.9)).round() as usize).min(count - 1)
    } else {
        0
    };
    let train = order.split_off(held);
    (order, train)
}

/// Mean squared error on `validation` of the trivial policy that always predicts the mean
/// of the `train` targets (`None` without validation targets).
pub fn mean_action_error(train: &[[f32; OUTPUTS]], validation: &[[f32; OUTPUTS]]) -> Option<f32> {
    if validation.is_empty() || train.is_empty() {
        return None;
    }
    let mut mean_action = [0.0f32; OUTPUTS];
    for y in train {
        for o in 0..OUTPUTS {
            mean_action[o] += y[o] / train.len() as f32;
        }
    }
    let sum: f64 = validation
        .iter()
        .map(|y| {
            (0..OUTPUTS)
                .map(|o| f64::from(y[o] - mean_action[o]).powi(2))
                .sum::<f64>()
        })
        .sum();
    Some((sum / (validation.len() * OUTPUTS) as f64) as f32)
}

/// Train on episodes of samples, holding out whole episodes for validation (a frame of an
/// episode is never validated against its neighbours), from `init` when given (fine-tuning
/// keeps its input normalisation), calling `on_epoch` after each epoch. `None` when there
/// is nothing to train on.
pub fn train_episodes(
    episodes: &[Vec<Sample>],
    options: &TrainOptions,
    init: Option<&Weights>,
    on_epoch: &mut dyn FnMut(&EpochLoss),
) -> Option<TrainReport> {
    let (val_eps, train_eps) = split_episodes(episodes.len(), options);
    let (val_eps, train_eps) = (val_eps.as_slice(), train_eps.as_slice());
    let collect = |ids: &[usize]| -> Vec<Sample> {
        let mut ids = ids.to_vec();
        ids.sort_unstable();
        ids.iter()
            .flat_map(|&i| episodes[i].iter().copied())
            .collect()
    };
    let train_data = collect(train_eps);
    let val_data = collect(val_eps);
    if train_data.is_empty() {
        return None;
    }
    let baseline = mean_action_error(
        &train_data.iter().map(|(_, y)| *y).collect::<Vec<_>>(),
        &val_data.iter().map(|(_, y)| *y).collect::<Vec<_>>(),
    );
    let mut epochs = Vec::new();
    let weights = fit(&train_data, options, init, &mut |w, epoch, train| {
        let e = EpochLoss {
            epoch,
            train,
            validation: mean_squared_error(w, &val_data),
        };
        on_epoch(&e);
        epochs.push(e);
    })?;
    Some(TrainReport {
        weights: Some(weights),
        train_episodes: train_eps.len(),
        train_samples: train_data.len(),
        validation_episodes: val_eps.len(),
        validation_samples: val_data.len(),
        fine_tuned: init.is_some(),
        epochs,
        baseline_validation: baseline,
    })
}

/// Adam state of one parameter vector.
pub(crate) struct Adam {
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    pub(crate) fn new(n: usize) -> Adam {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    pub(crate) fn step(&mut self, p: &mut [f32], g: &[f32], lr: f32, t: i32) {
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
    let mut last = f32::NAN;
    let weights = fit(data, options, None, &mut |_, _, loss| last = loss)?;
    Some((weights, last))
}

/// `weights` with every input's scale widened to at least `spread` (the new data's
/// standard deviation), the first layer rescaled so the network computes exactly the same
/// function. Fine-tuning needs it: data whose spread exceeds the original training set's (a
/// tilted hand, where the original data only held a level one) would otherwise enter as
/// hundreds of standard deviations, saturate every unit and wipe out what was learned in
/// the first few steps.
fn widened(weights: &Weights, spread: &[f32]) -> Weights {
    let mut w = weights.clone();
    for (i, &wider) in spread.iter().enumerate().take(FEATURES) {
        // The task one-hot stays as it is, like a fresh normalisation keeps it.
        if TASK_FEATURES.contains(&i) || wider <= w.std[i] {
            continue;
        }
        let factor = wider / w.std[i];
        w.std[i] = wider;
        for j in 0..HIDDEN {
            w.w1[j * FEATURES + i] *= factor;
        }
    }
    w
}

/// The optimisation itself: from `init` or a seeded initialisation, `options.epochs`
/// passes of Adam; `after_epoch(weights, epoch, training loss)` after each.
fn fit(
    data: &[Sample],
    options: &TrainOptions,
    init: Option<&Weights>,
    after_epoch: &mut dyn FnMut(&Weights, usize, f32),
) -> Option<Weights> {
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
    let mut draw = |fan_in: usize, len: usize| -> Vec<f32> {
        let scale = (1.0 / fan_in as f32).sqrt();
        (0..len)
            .map(|_| (rng.next_f32() * 2.0 - 1.0) * scale * 1.7)
            .collect()
    };
    let data_std = std.clone();
    let fresh = Weights {
        format: WEIGHTS_FORMAT,
        mean,
        std,
        w1: draw(FEATURES, HIDDEN * FEATURES),
        b1: vec![0.0; HIDDEN],
        w2: draw(HIDDEN, HIDDEN * HIDDEN),
        b2: vec![0.0; HIDDEN],
        w3: draw(HIDDEN, OUTPUTS * HIDDEN),
        b3: vec![0.0; OUTPUTS],
    };
    let mut w = match init {
        Some(init) => widened(init, &data_std),
        None => fresh,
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
    for epoch in 1..=options.epochs.max(1) {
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
        after_epoch(&w, epoch, epoch_loss);
    }
    Some(w)
}

/// The embedded default weights, trained by
/// `vlamotor generate --task all --count 150 --seed 100 --profile narrow -o train-pool` then
/// `vlamotor train-policy train-pool -o assets/learned_policy.json --epochs 60` of an
/// earlier vlamotor, which read the features live from the simulator and held no episodes
/// out. Today's command learns from the recorded episodes (numbers rounded to 0.01 mm) and
/// holds out a tenth of them (`--validation 0` does not), so it gives close, not identical,
/// weights.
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
        Ok(PolicyOutput {
            action: action_from_output(&y),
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DatasetMeta {
    /// [`Weights::fingerprint`] of the network whose latents these are.
    pub policy_version: String,
    /// Rows of both arrays.
    pub samples: usize,
}

/// The file beside trained weights that keeps how they were trained
/// (`W.json` → `W.training.json`).
pub fn training_log_file(weights: &std::path::Path) -> std::path::PathBuf {
    let stem = weights
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "weights".into());
    weights.with_file_name(format!("{stem}.training.json"))
}

/// How weights were trained: what [`write_trained`] keeps beside them.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct TrainingLog<'a> {
    /// [`Weights::fingerprint`] of the result.
    pub weights: String,
    /// The weights fine-tuned from, as named (`None`: trained from scratch).
    pub init: Option<String>,
    /// What the episodes came from (path, kind, counts).
    pub sources: &'a [serde_json::Value],
    /// The options.
    pub options: &'a TrainOptions,
    /// The losses.
    pub report: &'a TrainReport,
}

/// Write trained weights to `output` and their [`TrainingLog`] beside them
/// ([`training_log_file`]), each atomically, and with `dataset` the training set for
/// selection ([`write_dataset`]) of `episodes`.
pub fn write_trained(
    output: &std::path::Path,
    weights: &Weights,
    log: &TrainingLog<'_>,
    dataset: Option<(&std::path::Path, &[Vec<Sample>])>,
) -> Result<(), crate::fsio::FileError> {
    let json = |path: &std::path::Path, value: Result<String, serde_json::Error>| {
        value.map_err(|e| crate::fsio::FileError::Io {
            action: "serialise",
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })
    };
    let text = json(output, serde_json::to_string(weights))?;
    crate::fsio::write_atomic(output, format!("{text}\n").as_bytes())?;
    let log_path = training_log_file(output);
    let log_text = json(&log_path, serde_json::to_string_pretty(log))?;
    crate::fsio::write_atomic(&log_path, format!("{log_text}\n").as_bytes())?;
    if let Some((dir, episodes)) = dataset {
        let flat: Vec<Sample> = episodes.iter().flatten().copied().collect();
        write_dataset(dir, weights, &flat)?;
    }
    Ok(())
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
    write_latent_dataset(dir, &weights.fingerprint(), HIDDEN, &latents, &actions)
}

/// Write a training set for selection from flat arrays: `latents` [N, `width`] and
/// `actions` [N, OUTPUTS] of the policy whose version is `policy_version` (see
/// [`write_dataset`] for the files and their order).
pub fn write_latent_dataset(
    dir: &std::path::Path,
    policy_version: &str,
    width: usize,
    latents: &[f32],
    actions: &[f32],
) -> Result<(), crate::fsio::FileError> {
    let samples = actions.len() / OUTPUTS;
    std::fs::create_dir_all(dir).map_err(|source| crate::fsio::FileError::Io {
        action: "create the folder",
        path: dir.to_path_buf(),
        source,
    })?;
    for (name, shape, values) in [
        (DATASET_LATENTS, [samples, width], latents),
        (DATASET_ACTIONS, [samples, OUTPUTS], actions),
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
        policy_version: policy_version.to_string(),
        samples,
    };
    let text = serde_json::to_string_pretty(&meta).unwrap_or_default();
    crate::fsio::write_atomic(&dir.join(DATASET_META), format!("{text}\n").as_bytes())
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
    fn widening_the_input_scale_keeps_the_function() {
        let w = builtin_weights().unwrap();
        let spread: Vec<f32> = w.std.iter().map(|s| s * 50.0).collect();
        let wide = widened(&w, &spread);
        assert!(wide.std[16] > w.std[16] && wide.std[20] == w.std[20]);
        let mut rng = SplitMix64::new(3);
        for _ in 0..20 {
            let mut x = [0.0f32; FEATURES];
            for (i, v) in x.iter_mut().enumerate() {
                *v = w.mean[i] + (rng.next_f32() * 2.0 - 1.0) * w.std[i];
            }
            let (a, b) = (w.predict(&x), wide.predict(&x));
            for o in 0..OUTPUTS {
                assert!((a.1[o] - b.1[o]).abs() < 1e-4, "{:?} {:?}", a.1, b.1);
            }
        }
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
