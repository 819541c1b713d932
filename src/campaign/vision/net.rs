//! The network, written out by hand: every parameter in one flat vector, the forward pass,
//! its gradient (checked against finite differences in the tests), and the safetensors
//! form.
//!
//! Convolutions are im2col products through faer's matrix product (the crate test
//! selection already uses), one sample at a time and on one thread, so a pass is
//! deterministic; training splits a batch into fixed chunks and adds the chunks' gradients
//! in order, so the weights do not depend on how many threads ran them either.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::{PROPRIO, TASKS, VisionConfig, VisionError};
use crate::campaign::learned::OUTPUTS;
use crate::rng::SplitMix64;

/// Outputs of the auxiliary head: where the task's objects are (A's position, the sine
/// and cosine of twice its heading relative to the hand's, B's position; positions in
/// 10 cm from a point on the table). Trained beside the actions, it teaches the encoder to
/// find the named objects in the image; the policy never uses it to act.
pub const AUX: usize = 8;

/// Names of the trained tensors, in the order of the flat parameter vector.
const PARAMETERS: [&str; 16] = [
    "conv1.weight",
    "conv1.bias",
    "conv2.weight",
    "conv2.bias",
    "film.weight",
    "film.bias",
    "conv3.weight",
    "embedding.weight",
    "fuse.weight",
    "fuse.bias",
    "latent.weight",
    "latent.bias",
    "head.weight",
    "head.bias",
    "aux.weight",
    "aux.bias",
];

/// Indices into [`PARAMETERS`].
mod p {
    pub const CONV1_W: usize = 0;
    pub const CONV1_B: usize = 1;
    pub const CONV2_W: usize = 2;
    pub const CONV2_B: usize = 3;
    pub const FILM_W: usize = 4;
    pub const FILM_B: usize = 5;
    pub const CONV3_W: usize = 6;
    pub const EMBED: usize = 7;
    pub const FUSE_W: usize = 8;
    pub const FUSE_B: usize = 9;
    pub const LATENT_W: usize = 10;
    pub const LATENT_B: usize = 11;
    pub const HEAD_W: usize = 12;
    pub const HEAD_B: usize = 13;
    pub const AUX_W: usize = 14;
    pub const AUX_B: usize = 15;
}

/// The proprioception's normalisation, saved with the weights but never trained.
const PROPRIO_MEAN: &str = "proprio.mean";
/// See [`PROPRIO_MEAN`].
const PROPRIO_STD: &str = "proprio.std";

/// Weight of the gripper's cross-entropy in the training loss, against the mean squared
/// error of the six motion outputs.
const GRIPPER_WEIGHT: f32 = 0.5;
/// Weight of the auxiliary head's mean squared error in the training loss.
const AUX_WEIGHT: f32 = 2.0;

/// Channels of the first layer's input: red, green, blue, and the pixel's column and row
/// (`[-0.5, 0.5]` across): with them a convolution knows where in the image it looks,
/// which finding an object's position needs (CoordConv, Liu et al. 2018).
const IMAGE_CHANNELS: usize = 5;

/// One observation as the network takes it.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// RGB bytes, `image_side²·3`, row-major.
    pub image: &'a [u8],
    /// Proprioception.
    pub state: [f32; PROPRIO],
    /// Embedding rows of the object's and the target's words.
    pub words: [u32; 2],
    /// Index of the task ([`super::task_index`]).
    pub task: usize,
}

/// Where the first three keypoints should be, in keypoint coordinates (`[-1, 1]` across
/// the image): on the task's object A, on its target B and on the hand's tool point,
/// `None` where there is nothing to pull towards. With the hand and the object found in
/// the same image, where to go is their difference, whatever the camera's pose.
pub type KeypointTargets = [Option<[f32; 2]>; 3];

/// What the network should output for one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Targets {
    /// The scaled action ([`crate::campaign::learned::target`]); the gripper 0 (close) or
    /// 1 (open).
    pub action: [f32; OUTPUTS],
    /// The auxiliary head's target ([`AUX`]).
    pub aux: [f32; AUX],
    /// Where the first keypoints should be, weighed by the configuration's
    /// `keypoint_weight`.
    pub keypoints: KeypointTargets,
}

/// Image augmentation of a training batch: each image shifted and colour-jittered on its
/// own, from the training seed's stream.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Augmentation {
    /// Largest shift, pixels, along each axis (edge pixels repeat into the gap).
    pub max_shift: u32,
    /// Largest relative change of brightness; each channel's gain varies by half of it.
    pub jitter: f32,
}

/// One draw of [`Augmentation`] for one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distortion {
    shift: [i32; 2],
    gain: [f32; 3],
}

impl Distortion {
    /// No change.
    pub const NONE: Distortion = Distortion {
        shift: [0, 0],
        gain: [1.0; 3],
    };

    /// A shift of the image's content by `shift` pixels (right, down), colours unchanged.
    pub fn shift(shift: [i32; 2]) -> Distortion {
        Distortion {
            shift,
            ..Distortion::NONE
        }
    }

    /// A draw of `augmentation` from `rng`.
    pub fn draw(augmentation: &Augmentation, rng: &mut SplitMix64) -> Distortion {
        let m = augmentation.max_shift.min(16) as i32;
        let mut shift = || rng.below((2 * m + 1) as usize) as i32 - m;
        let shift = [shift(), shift()];
        let j = augmentation.jitter.clamp(0.0, 0.9);
        let brightness = 1.0 + j * (2.0 * rng.next_f32() - 1.0);
        let mut gain = [0.0; 3];
        for g in &mut gain {
            *g = brightness * (1.0 + 0.5 * j * (2.0 * rng.next_f32() - 1.0));
        }
        Distortion { shift, gain }
    }
}

/// Where each tensor lies in the flat parameter vector, and its shape.
#[derive(Debug, Clone, PartialEq)]
struct Layout {
    ranges: Vec<std::ops::Range<usize>>,
    shapes: Vec<Vec<usize>>,
    total: usize,
}

impl Layout {
    fn of(c: &VisionConfig) -> Layout {
        let [c1, c2, c3] = c.channels;
        let cond = cond_width(c);
        let fused = 2 * c3 + PROPRIO + cond;
        let shapes = vec![
            vec![c1, IMAGE_CHANNELS, 5, 5],
            vec![c1],
            vec![c2, c1, 3, 3],
            vec![c2],
            vec![2 * c2, cond],
            vec![2 * c2],
            // Without a bias: the spatial softmax ignores a shift of a whole channel.
            vec![c3, c2, 3, 3],
            vec![c.vocabulary.len(), c.embedding],
            vec![c.fuse, fused],
            vec![c.fuse],
            vec![c.latent, c.fuse],
            vec![c.latent],
            vec![OUTPUTS, c.latent],
            vec![OUTPUTS],
            vec![AUX, 2 * c3 + cond],
            vec![AUX],
        ];
        let mut ranges = Vec::with_capacity(shapes.len());
        let mut at = 0;
        for s in &shapes {
            let n: usize = s.iter().product();
            ranges.push(at..at + n);
            at += n;
        }
        Layout {
            ranges,
            shapes,
            total: at,
        }
    }
}

/// Width of the conditioning vector: both words' embeddings and the task one-hot.
fn cond_width(c: &VisionConfig) -> usize {
    2 * c.embedding + TASKS
}

/// The image-conditioned network with its input normalisation.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionModel {
    config: VisionConfig,
    layout: Layout,
    params: Vec<f32>,
    mean: [f32; PROPRIO],
    std: [f32; PROPRIO],
}

/// Sizes of one pass's feature maps.
#[derive(Debug, Clone, Copy)]
struct Dims {
    side: usize,
    side1: usize,
    side2: usize,
    c: [usize; 3],
    cond: usize,
    fused: usize,
    fuse: usize,
    latent: usize,
    embedding: usize,
}

impl Dims {
    /// 5×5 / 2 over the image planes.
    fn conv1(&self) -> Conv {
        Conv {
            channels: IMAGE_CHANNELS,
            side: self.side,
            kernel: 5,
            stride: 2,
            pad: 2,
            out: self.side1,
        }
    }

    /// 3×3 over the first layer's maps.
    fn conv2(&self) -> Conv {
        Conv {
            channels: self.c[0],
            side: self.side1,
            kernel: 3,
            stride: 1,
            pad: 1,
            out: self.side2,
        }
    }

    /// 3×3 over the second layer's maps.
    fn conv3(&self) -> Conv {
        Conv {
            channels: self.c[1],
            side: self.side2,
            kernel: 3,
            stride: 1,
            pad: 1,
            out: self.side2,
        }
    }

    fn of(c: &VisionConfig) -> Dims {
        let side = c.image_side as usize;
        Dims {
            side,
            side1: side / 2,
            side2: side / 2,
            c: c.channels,
            cond: cond_width(c),
            fused: 2 * c.channels[2] + PROPRIO + cond_width(c),
            fuse: c.fuse,
            latent: c.latent,
            embedding: c.embedding,
        }
    }
}

/// The activations of one forward pass, kept for the backward pass; reused between
/// passes so a control step allocates nothing once warm.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Keypoints of the last pass (the last convolution's channels).
    keypoint_count: usize,
    /// How far the augmentation moved the image's content, in keypoint coordinates: the
    /// keypoint targets move with it.
    shift: [f32; 2],
    words: [usize; 2],
    image: Vec<f32>,
    cols1: Vec<f32>,
    a1: Vec<f32>,
    cols2: Vec<f32>,
    z2: Vec<f32>,
    cond: Vec<f32>,
    gamma: Vec<f32>,
    a2: Vec<f32>,
    cols3: Vec<f32>,
    soft: Vec<f32>,
    fused: Vec<f32>,
    hidden: Vec<f32>,
    latent: Vec<f32>,
    visual: Vec<f32>,
    y: [f32; OUTPUTS],
    aux: [f32; AUX],
}

impl Trace {
    /// The auxiliary head's output of the last pass ([`AUX`]).
    pub fn aux(&self) -> &[f32; AUX] {
        &self.aux
    }

    /// The keypoints of the last pass, `x, y` in turn, in keypoint coordinates (`[-1, 1]`
    /// across the image, x to the right, y down): where the network looks.
    pub fn keypoints(&self) -> &[f32] {
        &self.fused[..2 * self.keypoint_count]
    }
}

/// Scratch space of one backward pass.
#[derive(Debug, Clone, Default)]
struct Scratch {
    d_latent: Vec<f32>,
    d_visual: Vec<f32>,
    d_hidden: Vec<f32>,
    d_fused: Vec<f32>,
    d_z3: Vec<f32>,
    d_cols3: Vec<f32>,
    d_a2: Vec<f32>,
    d_z2: Vec<f32>,
    d_cols2: Vec<f32>,
    d_a1: Vec<f32>,
    d_cond: Vec<f32>,
}

fn resize(v: &mut Vec<f32>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

/// `out (m × n) = a · b` or `+=`, with `a` (m × k) and `b` (k × n) row-major, either
/// taken transposed from its storage.
#[allow(clippy::too_many_arguments)]
fn product(
    out: &mut [f32],
    accumulate: bool,
    a: &[f32],
    a_transposed: bool,
    b: &[f32],
    b_transposed: bool,
    m: usize,
    k: usize,
    n: usize,
) {
    let a = if a_transposed {
        MatRef::from_row_major_slice(a, k, m).transpose()
    } else {
        MatRef::from_row_major_slice(a, m, k)
    };
    let b = if b_transposed {
        MatRef::from_row_major_slice(b, n, k).transpose()
    } else {
        MatRef::from_row_major_slice(b, k, n)
    };
    let out = MatMut::from_row_major_slice_mut(out, m, n);
    let accum = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(out, accum, a, b, 1.0f32, Par::Seq);
}

/// The geometry of one convolution: input channels and side, a square kernel, stride and
/// padding, and the output's side.
#[derive(Debug, Clone, Copy)]
struct Conv {
    channels: usize,
    side: usize,
    kernel: usize,
    stride: usize,
    pad: usize,
    out: usize,
}

impl Conv {
    /// The input position a kernel tap reads for output position `o`, when inside.
    fn source(&self, o: usize, tap: usize) -> Option<usize> {
        let i = (o * self.stride + tap) as isize - self.pad as isize;
        (i >= 0 && i < self.side as isize).then_some(i as usize)
    }
}

/// The column matrix of convolution `g` over `input` (`channels × side × side`): row
/// `(c·k + dy)·k + dx`, column `y·out + x`.
fn im2col(input: &[f32], g: Conv, cols: &mut Vec<f32>) {
    let (k, n) = (g.kernel, g.out * g.out);
    resize(cols, g.channels * k * k * n);
    for c in 0..g.channels {
        let plane = &input[c * g.side * g.side..(c + 1) * g.side * g.side];
        for dy in 0..k {
            for dx in 0..k {
                let row = &mut cols[((c * k + dy) * k + dx) * n..][..n];
                for y in 0..g.out {
                    let Some(iy) = g.source(y, dy) else { continue };
                    let line = &plane[iy * g.side..][..g.side];
                    for x in 0..g.out {
                        if let Some(ix) = g.source(x, dx) {
                            row[y * g.out + x] = line[ix];
                        }
                    }
                }
            }
        }
    }
}

/// The adjoint of [`im2col`]: adds column gradients back onto the input's gradient.
fn col2im(cols: &[f32], g: Conv, input: &mut [f32]) {
    let (k, n) = (g.kernel, g.out * g.out);
    for c in 0..g.channels {
        let plane = &mut input[c * g.side * g.side..(c + 1) * g.side * g.side];
        for dy in 0..k {
            for dx in 0..k {
                let row = &cols[((c * k + dy) * k + dx) * n..][..n];
                for y in 0..g.out {
                    let Some(iy) = g.source(y, dy) else { continue };
                    let line = &mut plane[iy * g.side..][..g.side];
                    for x in 0..g.out {
                        if let Some(ix) = g.source(x, dx) {
                            line[ix] += row[y * g.out + x];
                        }
                    }
                }
            }
        }
    }
}

/// `out = w · x + b` for a row-major `w` (`out.len() × x.len()`).
fn dense(w: &[f32], b: &[f32], x: &[f32], out: &mut Vec<f32>) {
    resize(out, b.len());
    for (o, value) in out.iter_mut().enumerate() {
        let row = &w[o * x.len()..(o + 1) * x.len()];
        *value = b[o] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f32>();
    }
}

/// The backward pass of [`dense`]: `dw += dy xᵀ`, `db += dy`, and `dx (+)= wᵀ dy`.
fn dense_backward(
    w: &[f32],
    x: &[f32],
    dy: &[f32],
    dw: &mut [f32],
    db: &mut [f32],
    dx: Option<&mut [f32]>,
) {
    let n = x.len();
    for (o, &g) in dy.iter().enumerate() {
        db[o] += g;
        if g != 0.0 {
            for (d, &xi) in dw[o * n..(o + 1) * n].iter_mut().zip(x) {
                *d += g * xi;
            }
        }
    }
    if let Some(dx) = dx {
        for (o, &g) in dy.iter().enumerate() {
            if g != 0.0 {
                for (d, &wi) in dx.iter_mut().zip(&w[o * n..(o + 1) * n]) {
                    *d += g * wi;
                }
            }
        }
    }
}

/// The gradients of two tensors at once: `a` lies before `b` in the flat vector.
fn two<'a>(
    grad: &'a mut [f32],
    a: &std::ops::Range<usize>,
    b: &std::ops::Range<usize>,
) -> (&'a mut [f32], &'a mut [f32]) {
    let (low, high) = grad.split_at_mut(b.start);
    (&mut low[a.clone()], &mut high[..b.len()])
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The keypoint coordinate of cell `i` of `side` cells, `[-1, 1]` across.
fn grid(i: usize, side: usize) -> f32 {
    2.0 * (i as f32 + 0.5) / side as f32 - 1.0
}

impl VisionModel {
    /// A freshly initialised network (uniform, scaled by each layer's fan-in; biases zero;
    /// the embedding ±0.5) for proprioception of mean `mean` and spread `std`.
    pub fn init(
        config: VisionConfig,
        seed: u64,
        mean: [f32; PROPRIO],
        std: [f32; PROPRIO],
    ) -> Result<VisionModel, VisionError> {
        config.validate().map_err(VisionError::Config)?;
        let layout = Layout::of(&config);
        let mut rng = SplitMix64::new(seed);
        let mut params = vec![0.0f32; layout.total];
        for (i, range) in layout.ranges.iter().enumerate() {
            let shape = &layout.shapes[i];
            let is_bias = shape.len() == 1;
            if is_bias {
                continue;
            }
            let scale = if i == p::EMBED {
                0.5
            } else {
                // Uniform of the variance that keeps a ReLU layer's activations in scale.
                let fan_in: usize = shape[1..].iter().product();
                (6.0 / fan_in as f32).sqrt()
            };
            for v in &mut params[range.clone()] {
                *v = (2.0 * rng.next_f32() - 1.0) * scale;
            }
        }
        // FiLM starts as the identity (scale 1 + 0, shift 0) plus a little of the words,
        // and the heads small, so the first steps do not saturate the tanh latent.
        for i in [p::FILM_W, p::HEAD_W, p::AUX_W] {
            params[layout.ranges[i].clone()]
                .iter_mut()
                .for_each(|v| *v *= 0.1);
        }
        Self::assemble(config, params, mean, std)
    }

    fn assemble(
        config: VisionConfig,
        params: Vec<f32>,
        mean: [f32; PROPRIO],
        std: [f32; PROPRIO],
    ) -> Result<VisionModel, VisionError> {
        let layout = Layout::of(&config);
        if params.len() != layout.total {
            return Err(VisionError::Weights(format!(
                "{} parameters, the configuration needs {}",
                params.len(),
                layout.total
            )));
        }
        if std.iter().any(|s| !(*s > 0.0 && s.is_finite())) || mean.iter().any(|m| !m.is_finite()) {
            return Err(VisionError::Weights(
                "the proprioception's normalisation is not finite and positive".into(),
            ));
        }
        Ok(VisionModel {
            config,
            layout,
            params,
            mean,
            std,
        })
    }

    /// The architecture.
    pub fn config(&self) -> &VisionConfig {
        &self.config
    }

    /// Number of trained parameters.
    pub fn parameter_count(&self) -> usize {
        self.params.len()
    }

    fn w(&self, i: usize) -> &[f32] {
        &self.params[self.layout.ranges[i].clone()]
    }

    /// The image as the network's input planes: `[IMAGE_CHANNELS][side][side]`, colours as
    /// `byte / 255 − 0.5` distorted by `distortion`, then the coordinate planes.
    fn image_plane(&self, bytes: &[u8], distortion: &Distortion, out: &mut Vec<f32>) {
        let side = self.config.image_side as usize;
        resize(out, IMAGE_CHANNELS * side * side);
        for y in 0..side {
            for x in 0..side {
                out[3 * side * side + y * side + x] = (x as f32 + 0.5) / side as f32 - 0.5;
                out[4 * side * side + y * side + x] = (y as f32 + 0.5) / side as f32 - 0.5;
            }
        }
        let clamp = |v: isize| v.clamp(0, side as isize - 1) as usize;
        for y in 0..side {
            let sy = clamp(y as isize - distortion.shift[1] as isize);
            for x in 0..side {
                let sx = clamp(x as isize - distortion.shift[0] as isize);
                let px = &bytes[(sy * side + sx) * 3..][..3];
                for c in 0..3 {
                    let v = (f32::from(px[c]) * distortion.gain[c]).min(255.0);
                    out[c * side * side + y * side + x] = v / 255.0 - 0.5;
                }
            }
        }
    }

    /// Check that an input fits the network.
    fn check(&self, input: &Input<'_>) -> Result<(), VisionError> {
        let side = self.config.image_side as usize;
        if input.image.len() != side * side * 3 {
            return Err(VisionError::Input(format!(
                "the image has {} bytes, a {side} × {side} RGB image has {}",
                input.image.len(),
                side * side * 3
            )));
        }
        if input.task >= TASKS {
            return Err(VisionError::Input(format!(
                "task {} of {TASKS}",
                input.task
            )));
        }
        if input.state.iter().any(|v| !v.is_finite()) {
            return Err(VisionError::Input(
                "the proprioception is not finite".into(),
            ));
        }
        Ok(())
    }

    /// The forward pass, keeping what the backward pass needs in `t`.
    fn forward(&self, input: &Input<'_>, distortion: &Distortion, t: &mut Trace) {
        let d = Dims::of(&self.config);
        let [c1, c2, c3] = d.c;
        let (n1, n2) = (d.side1 * d.side1, d.side2 * d.side2);
        self.image_plane(input.image, distortion, &mut t.image);
        t.shift = distortion.shift.map(|s| 2.0 * s as f32 / d.side as f32);
        // conv1 5×5 / 2 → ReLU.
        im2col(&t.image, d.conv1(), &mut t.cols1);
        resize(&mut t.a1, c1 * n1);
        product(
            &mut t.a1,
            false,
            self.w(p::CONV1_W),
            false,
            &t.cols1,
            false,
            c1,
            IMAGE_CHANNELS * 25,
            n1,
        );
        let b1 = self.w(p::CONV1_B);
        for (c, plane) in t.a1.chunks_mut(n1).enumerate() {
            plane.iter_mut().for_each(|v| *v = (*v + b1[c]).max(0.0));
        }
        // conv2 3×3 → FiLM → ReLU.
        im2col(&t.a1, d.conv2(), &mut t.cols2);
        resize(&mut t.z2, c2 * n2);
        product(
            &mut t.z2,
            false,
            self.w(p::CONV2_W),
            false,
            &t.cols2,
            false,
            c2,
            c1 * 9,
            n2,
        );
        let b2 = self.w(p::CONV2_B);
        for (c, plane) in t.z2.chunks_mut(n2).enumerate() {
            plane.iter_mut().for_each(|v| *v += b2[c]);
        }
        resize(&mut t.cond, d.cond);
        let embed = self.w(p::EMBED);
        let vocabulary = self.config.vocabulary.len();
        for (k, &word) in input.words.iter().enumerate() {
            let row = (word as usize).min(vocabulary - 1);
            t.words[k] = row;
            t.cond[k * d.embedding..(k + 1) * d.embedding]
                .copy_from_slice(&embed[row * d.embedding..(row + 1) * d.embedding]);
        }
        t.cond[2 * d.embedding + input.task] = 1.0;
        let mut film = Vec::new();
        dense(self.w(p::FILM_W), self.w(p::FILM_B), &t.cond, &mut film);
        resize(&mut t.gamma, c2);
        resize(&mut t.a2, c2 * n2);
        for c in 0..c2 {
            let (gamma, beta) = (1.0 + film[c], film[c2 + c]);
            t.gamma[c] = gamma;
            for (a, z) in t.a2[c * n2..(c + 1) * n2]
                .iter_mut()
                .zip(&t.z2[c * n2..(c + 1) * n2])
            {
                *a = (gamma * z + beta).max(0.0);
            }
        }
        // conv3 3×3 → spatial softmax → keypoints.
        im2col(&t.a2, d.conv3(), &mut t.cols3);
        resize(&mut t.soft, c3 * n2);
        product(
            &mut t.soft,
            false,
            self.w(p::CONV3_W),
            false,
            &t.cols3,
            false,
            c3,
            c2 * 9,
            n2,
        );
        resize(&mut t.fused, d.fused);
        t.keypoint_count = c3;
        let gain = self.config.keypoint_gain;
        for (c, plane) in t.soft.chunks_mut(n2).enumerate() {
            plane.iter_mut().for_each(|v| *v *= gain);
            let top = plane.iter().fold(f32::NEG_INFINITY, |m, v| m.max(*v));
            let mut sum = 0.0;
            for v in plane.iter_mut() {
                *v = (*v - top).exp();
                sum += *v;
            }
            let (mut kx, mut ky) = (0.0, 0.0);
            for (i, v) in plane.iter_mut().enumerate() {
                *v /= sum;
                kx += *v * grid(i % d.side2, d.side2);
                ky += *v * grid(i / d.side2, d.side2);
            }
            t.fused[2 * c] = kx;
            t.fused[2 * c + 1] = ky;
        }
        // Fuse with the proprioception and the words → latent → heads.
        for i in 0..PROPRIO {
            t.fused[2 * c3 + i] = (input.state[i] - self.mean[i]) / self.std[i];
        }
        t.fused[2 * c3 + PROPRIO..].copy_from_slice(&t.cond);
        dense(
            self.w(p::FUSE_W),
            self.w(p::FUSE_B),
            &t.fused,
            &mut t.hidden,
        );
        t.hidden.iter_mut().for_each(|v| *v = v.max(0.0));
        dense(
            self.w(p::LATENT_W),
            self.w(p::LATENT_B),
            &t.hidden,
            &mut t.latent,
        );
        t.latent.iter_mut().for_each(|v| *v = v.tanh());
        let mut y = Vec::new();
        dense(self.w(p::HEAD_W), self.w(p::HEAD_B), &t.latent, &mut y);
        t.y.copy_from_slice(&y);
        // The auxiliary head sees what the image gives (keypoints and words), not the
        // proprioception: else it learns where the object is from where the expert's hand
        // went, which tells nothing at the first step.
        t.visual.clear();
        t.visual.extend_from_slice(&t.fused[..2 * c3]);
        t.visual.extend_from_slice(&t.cond);
        dense(self.w(p::AUX_W), self.w(p::AUX_B), &t.visual, &mut y);
        t.aux.copy_from_slice(&y);
    }

    /// The latent and the outputs for one observation, the gripper output as the
    /// probability of opening; `trace` is reused between calls.
    pub fn predict_with(
        &self,
        input: &Input<'_>,
        trace: &mut Trace,
    ) -> Result<(Vec<f32>, [f32; OUTPUTS]), VisionError> {
        self.check(input)?;
        self.forward(input, &Distortion::NONE, trace);
        let mut y = trace.y;
        y[OUTPUTS - 1] = sigmoid(y[OUTPUTS - 1]);
        Ok((trace.latent.clone(), y))
    }

    /// [`Self::predict_with`] with a trace of its own.
    pub fn predict(&self, input: &Input<'_>) -> Result<(Vec<f32>, [f32; OUTPUTS]), VisionError> {
        self.predict_with(input, &mut Trace::default())
    }

    /// The training loss of one sample and the squared error of its action (the gripper
    /// as a probability, as [`Self::predict`] gives it), from a forward pass in `t`.
    fn loss(&self, t: &Trace, want: &Targets) -> (f64, f64) {
        let mut motion = 0.0f64;
        for o in 0..OUTPUTS - 1 {
            motion += f64::from(t.y[o] - want.action[o]).powi(2);
        }
        let logit = f64::from(t.y[OUTPUTS - 1]);
        let label = f64::from(want.action[OUTPUTS - 1]);
        // Cross-entropy, written so a large logit does not overflow.
        let entropy = logit.max(0.0) - logit * label + (-logit.abs()).exp().ln_1p();
        let aux: f64 = (0..AUX)
            .map(|i| f64::from(t.aux[i] - want.aux[i]).powi(2))
            .sum();
        let keypoints: f64 = self
            .keypoint_errors(t, want)
            .map(|(_, e)| f64::from(e[0]).powi(2) + f64::from(e[1]).powi(2))
            .sum();
        let loss = motion / (OUTPUTS - 1) as f64
            + f64::from(GRIPPER_WEIGHT) * entropy
            + f64::from(AUX_WEIGHT) * aux / AUX as f64
            + f64::from(self.config.keypoint_weight) * keypoints;
        let probability = 1.0 / (1.0 + (-logit).exp());
        let squared = motion + (probability - label).powi(2);
        (loss, squared)
    }

    /// The supervised keypoints' indices and their offsets from the targets, from the
    /// forward pass in `t` (none when the keypoint loss is off).
    fn keypoint_errors<'a>(
        &self,
        t: &'a Trace,
        want: &'a Targets,
    ) -> impl Iterator<Item = (usize, [f32; 2])> + 'a {
        let on = self.config.keypoint_weight > 0.0;
        let keypoints = self.config.channels[2];
        want.keypoints
            .iter()
            .enumerate()
            .filter(move |(k, _)| on && *k < keypoints)
            .filter_map(|(k, target)| {
                let [x, y] = (*target)?;
                let (x, y) = (x + t.shift[0], y + t.shift[1]);
                Some((k, [t.fused[2 * k] - x, t.fused[2 * k + 1] - y]))
            })
    }

    /// Add the gradient of one sample's loss (times `scale`) to `grad`, from the forward
    /// pass in `t`.
    fn backward(&self, t: &Trace, want: &Targets, scale: f32, grad: &mut [f32], s: &mut Scratch) {
        let d = Dims::of(&self.config);
        let [c1, c2, c3] = d.c;
        let (n1, n2) = (d.side1 * d.side1, d.side2 * d.side2);
        let ranges = &self.layout.ranges;
        macro_rules! g {
            ($i:expr) => {
                &mut grad[ranges[$i].clone()]
            };
        }
        // Heads.
        let mut dy = [0.0f32; OUTPUTS];
        for ((g, y), w) in dy.iter_mut().zip(&t.y).zip(&want.action).take(OUTPUTS - 1) {
            *g = scale * 2.0 * (y - w) / (OUTPUTS - 1) as f32;
        }
        dy[OUTPUTS - 1] =
            scale * GRIPPER_WEIGHT * (sigmoid(t.y[OUTPUTS - 1]) - want.action[OUTPUTS - 1]);
        let mut da = [0.0f32; AUX];
        for ((g, a), w) in da.iter_mut().zip(&t.aux).zip(&want.aux) {
            *g = scale * AUX_WEIGHT * 2.0 * (a - w) / AUX as f32;
        }
        resize(&mut s.d_latent, d.latent);
        {
            let (head_w, head_b) = two(grad, &ranges[p::HEAD_W], &ranges[p::HEAD_B]);
            dense_backward(
                self.w(p::HEAD_W),
                &t.latent,
                &dy,
                head_w,
                head_b,
                Some(&mut s.d_latent),
            );
        }
        resize(&mut s.d_visual, t.visual.len());
        {
            let (aux_w, aux_b) = two(grad, &ranges[p::AUX_W], &ranges[p::AUX_B]);
            dense_backward(
                self.w(p::AUX_W),
                &t.visual,
                &da,
                aux_w,
                aux_b,
                Some(&mut s.d_visual),
            );
        }
        // tanh latent ← ReLU hidden ← fused.
        for (g, z) in s.d_latent.iter_mut().zip(&t.latent) {
            *g *= 1.0 - z * z;
        }
        resize(&mut s.d_hidden, d.fuse);
        {
            let (lw, lb) = two(grad, &ranges[p::LATENT_W], &ranges[p::LATENT_B]);
            dense_backward(
                self.w(p::LATENT_W),
                &t.hidden,
                &s.d_latent,
                lw,
                lb,
                Some(&mut s.d_hidden),
            );
        }
        for (g, h) in s.d_hidden.iter_mut().zip(&t.hidden) {
            if *h <= 0.0 {
                *g = 0.0;
            }
        }
        resize(&mut s.d_fused, d.fused);
        {
            let (fw, fb) = two(grad, &ranges[p::FUSE_W], &ranges[p::FUSE_B]);
            dense_backward(
                self.w(p::FUSE_W),
                &t.fused,
                &s.d_hidden,
                fw,
                fb,
                Some(&mut s.d_fused),
            );
        }
        for (g, v) in s.d_fused[..2 * c3].iter_mut().zip(&s.d_visual) {
            *g += v;
        }
        let pull = scale * self.config.keypoint_weight * 2.0;
        for (k, e) in self.keypoint_errors(t, want) {
            s.d_fused[2 * k] += pull * e[0];
            s.d_fused[2 * k + 1] += pull * e[1];
        }
        resize(&mut s.d_cond, d.cond);
        s.d_cond
            .copy_from_slice(&s.d_fused[2 * c3 + PROPRIO..2 * c3 + PROPRIO + d.cond]);
        for (g, v) in s.d_cond.iter_mut().zip(&s.d_visual[2 * c3..]) {
            *g += v;
        }
        // Keypoints ← spatial softmax logits (times the gain).
        let gain = self.config.keypoint_gain;
        resize(&mut s.d_z3, c3 * n2);
        for c in 0..c3 {
            let (gx, gy) = (s.d_fused[2 * c], s.d_fused[2 * c + 1]);
            let (kx, ky) = (t.fused[2 * c], t.fused[2 * c + 1]);
            let soft = &t.soft[c * n2..(c + 1) * n2];
            for (i, (dz, &sp)) in s.d_z3[c * n2..(c + 1) * n2]
                .iter_mut()
                .zip(soft)
                .enumerate()
            {
                let x = grid(i % d.side2, d.side2);
                let y = grid(i / d.side2, d.side2);
                *dz = gain * sp * ((x - kx) * gx + (y - ky) * gy);
            }
        }
        // conv3: dW += dZ colsᵀ; dcols = Wᵀ dZ.
        product(
            g!(p::CONV3_W),
            true,
            &s.d_z3,
            false,
            &t.cols3,
            true,
            c3,
            n2,
            c2 * 9,
        );
        resize(&mut s.d_cols3, c2 * 9 * n2);
        product(
            &mut s.d_cols3,
            false,
            self.w(p::CONV3_W),
            true,
            &s.d_z3,
            false,
            c2 * 9,
            c3,
            n2,
        );
        resize(&mut s.d_a2, c2 * n2);
        col2im(&s.d_cols3, d.conv3(), &mut s.d_a2);
        // FiLM and its ReLU.
        let mut d_film = vec![0.0f32; 2 * c2];
        resize(&mut s.d_z2, c2 * n2);
        for c in 0..c2 {
            let range = c * n2..(c + 1) * n2;
            let (mut d_gamma, mut d_beta) = (0.0f32, 0.0f32);
            for ((dz, &da), (&a, &z)) in s.d_z2[range.clone()]
                .iter_mut()
                .zip(&s.d_a2[range.clone()])
                .zip(t.a2[range.clone()].iter().zip(&t.z2[range.clone()]))
            {
                let g = if a > 0.0 { da } else { 0.0 };
                d_gamma += g * z;
                d_beta += g;
                *dz = g * t.gamma[c];
            }
            d_film[c] = d_gamma;
            d_film[c2 + c] = d_beta;
        }
        {
            let (fw, fb) = two(grad, &ranges[p::FILM_W], &ranges[p::FILM_B]);
            dense_backward(
                self.w(p::FILM_W),
                &t.cond,
                &d_film,
                fw,
                fb,
                Some(&mut s.d_cond),
            );
        }
        // The words' embedding rows.
        let embed = g!(p::EMBED);
        for (k, &row) in t.words.iter().enumerate() {
            for (g, &dc) in embed[row * d.embedding..(row + 1) * d.embedding]
                .iter_mut()
                .zip(&s.d_cond[k * d.embedding..(k + 1) * d.embedding])
            {
                *g += dc;
            }
        }
        // conv2.
        {
            let bias = g!(p::CONV2_B);
            for (c, plane) in s.d_z2.chunks(n2).enumerate() {
                bias[c] += plane.iter().sum::<f32>();
            }
        }
        product(
            g!(p::CONV2_W),
            true,
            &s.d_z2,
            false,
            &t.cols2,
            true,
            c2,
            n2,
            c1 * 9,
        );
        resize(&mut s.d_cols2, c1 * 9 * n2);
        product(
            &mut s.d_cols2,
            false,
            self.w(p::CONV2_W),
            true,
            &s.d_z2,
            false,
            c1 * 9,
            c2,
            n2,
        );
        resize(&mut s.d_a1, c1 * n1);
        col2im(&s.d_cols2, d.conv2(), &mut s.d_a1);
        for (g, a) in s.d_a1.iter_mut().zip(&t.a1) {
            if *a <= 0.0 {
                *g = 0.0;
            }
        }
        // conv1.
        {
            let bias = g!(p::CONV1_B);
            for (c, plane) in s.d_a1.chunks(n1).enumerate() {
                bias[c] += plane.iter().sum::<f32>();
            }
        }
        product(
            g!(p::CONV1_W),
            true,
            &s.d_a1,
            false,
            &t.cols1,
            true,
            c1,
            n1,
            IMAGE_CHANNELS * 25,
        );
    }
}

/// Samples per chunk of a training batch: chunks run on any thread, and their gradients
/// add up in chunk order, so the result does not depend on the number of threads.
const CHUNK: usize = 8;

/// What one training or evaluation pass over some samples gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BatchResult {
    /// The gradient of the mean training loss (empty when not asked for).
    pub gradient: Vec<f32>,
    /// Sum of the samples' training losses.
    pub loss: f64,
    /// Sum of the samples' squared action errors (all outputs, the gripper as a
    /// probability).
    pub squared: f64,
}

impl VisionModel {
    /// The losses of `samples` and, with `gradient`, the gradient of their mean training
    /// loss, over `threads` threads.
    pub fn run_batch(
        &self,
        samples: &[(Input<'_>, Targets, Distortion)],
        gradient: bool,
        threads: usize,
    ) -> Result<BatchResult, VisionError> {
        for (input, _, _) in samples {
            self.check(input)?;
        }
        let chunks: Vec<&[(Input<'_>, Targets, Distortion)]> = samples.chunks(CHUNK).collect();
        let scale = 1.0 / samples.len().max(1) as f32;
        let run = |chunk: &[(Input<'_>, Targets, Distortion)]| -> BatchResult {
            let mut trace = Trace::default();
            let mut scratch = Scratch::default();
            let mut out = BatchResult {
                gradient: if gradient {
                    vec![0.0; self.params.len()]
                } else {
                    Vec::new()
                },
                ..BatchResult::default()
            };
            for (input, want, distortion) in chunk {
                self.forward(input, distortion, &mut trace);
                let (loss, squared) = self.loss(&trace, want);
                out.loss += loss;
                out.squared += squared;
                if gradient {
                    self.backward(&trace, want, scale, &mut out.gradient, &mut scratch);
                }
            }
            out
        };
        let threads = threads.clamp(1, chunks.len().max(1));
        let results: Vec<BatchResult> = if threads == 1 {
            chunks.iter().map(|c| run(c)).collect()
        } else {
            let next = std::sync::atomic::AtomicUsize::new(0);
            let mut slots: Vec<Option<BatchResult>> = vec![None; chunks.len()];
            std::thread::scope(|scope| {
                let workers: Vec<_> = (0..threads)
                    .map(|_| {
                        scope.spawn(|| {
                            let mut done = Vec::new();
                            loop {
                                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                let Some(chunk) = chunks.get(i) else { break };
                                done.push((i, run(chunk)));
                            }
                            done
                        })
                    })
                    .collect();
                for worker in workers {
                    // A worker only panics on a bug; its chunks are then missing and
                    // reported below.
                    if let Ok(done) = worker.join() {
                        for (i, r) in done {
                            slots[i] = Some(r);
                        }
                    }
                }
            });
            slots
                .into_iter()
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| VisionError::Input("a training thread failed".into()))?
        };
        let mut total = BatchResult {
            gradient: if gradient {
                vec![0.0; self.params.len()]
            } else {
                Vec::new()
            },
            ..BatchResult::default()
        };
        for r in results {
            total.loss += r.loss;
            total.squared += r.squared;
            for (t, g) in total.gradient.iter_mut().zip(&r.gradient) {
                *t += g;
            }
        }
        Ok(total)
    }

    /// The trained parameters, flat (for the optimiser).
    pub fn parameters_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The trained parameters, flat.
    pub fn parameters(&self) -> &[f32] {
        &self.params
    }

    /// The safetensors bytes (tensors in name order, so the same weights give the same
    /// bytes).
    pub fn to_safetensors(&self) -> Result<Vec<u8>, VisionError> {
        use safetensors::tensor::TensorView;
        let mut named: Vec<(String, Vec<usize>, Vec<u8>)> = PARAMETERS
            .iter()
            .enumerate()
            .map(|(i, name)| {
                (
                    name.to_string(),
                    self.layout.shapes[i].clone(),
                    bytemuck::cast_slice::<f32, u8>(self.w(i)).to_vec(),
                )
            })
            .collect();
        named.push((
            PROPRIO_MEAN.into(),
            vec![PROPRIO],
            bytemuck::cast_slice::<f32, u8>(&self.mean).to_vec(),
        ));
        named.push((
            PROPRIO_STD.into(),
            vec![PROPRIO],
            bytemuck::cast_slice::<f32, u8>(&self.std).to_vec(),
        ));
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let views = named
            .iter()
            .map(|(name, shape, bytes)| {
                TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                    .map(|v| (name.as_str(), v))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| VisionError::Weights(e.to_string()))?;
        safetensors::serialize(views, None).map_err(|e| VisionError::Weights(e.to_string()))
    }

    /// A model from its configuration and safetensors bytes; every tensor must be there,
    /// f32, of the configuration's shape, and finite.
    pub fn from_safetensors(
        config: VisionConfig,
        bytes: &[u8],
    ) -> Result<VisionModel, VisionError> {
        config.validate().map_err(VisionError::Config)?;
        let file = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| VisionError::Weights(e.to_string()))?;
        let take = |name: &str, shape: &[usize]| -> Result<Vec<f32>, VisionError> {
            let t = file
                .tensor(name)
                .map_err(|_| VisionError::Weights(format!("`{name}` is missing")))?;
            if t.dtype() != safetensors::Dtype::F32 || t.shape() != shape {
                return Err(VisionError::Weights(format!(
                    "`{name}` is {:?} {:?}, not F32 {shape:?}",
                    t.dtype(),
                    t.shape()
                )));
            }
            // The bytes need not be aligned for f32: read them one by one.
            let values: Vec<f32> = t
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if values.iter().any(|v| !v.is_finite()) {
                return Err(VisionError::Weights(format!("`{name}` is not finite")));
            }
            Ok(values)
        };
        let layout = Layout::of(&config);
        let mut params = Vec::with_capacity(layout.total);
        for (name, shape) in PARAMETERS.iter().zip(&layout.shapes) {
            params.extend(take(name, shape)?);
        }
        let fixed = |name: &str| -> Result<[f32; PROPRIO], VisionError> {
            let v = take(name, &[PROPRIO])?;
            let mut out = [0.0; PROPRIO];
            out.copy_from_slice(&v);
            Ok(out)
        };
        let (mean, std) = (fixed(PROPRIO_MEAN)?, fixed(PROPRIO_STD)?);
        let known = PARAMETERS.len() + 2;
        if file.len() != known {
            let extra = file
                .names()
                .into_iter()
                .find(|n| !PARAMETERS.contains(n) && *n != PROPRIO_MEAN && *n != PROPRIO_STD)
                .map(str::to_string)
                .unwrap_or_default();
            return Err(VisionError::Weights(format!("unknown tensor `{extra}`")));
        }
        Self::assemble(config, params, mean, std)
    }

    /// A stable fingerprint of the configuration and the weights: the policy's version.
    pub fn fingerprint(&self) -> Result<String, VisionError> {
        let mut bytes =
            serde_json::to_vec(&self.config).map_err(|e| VisionError::Config(e.to_string()))?;
        bytes.extend(self.to_safetensors()?);
        Ok(crate::campaign::record::bytes_digest(&bytes))
    }

    /// Every weight, in file order then the normalisation (for comparisons).
    pub fn flat_weights(&self) -> Vec<f32> {
        let mut out = self.params.clone();
        out.extend(&self.mean);
        out.extend(&self.std);
        out
    }
}
