//! RRT-Connect in joint space (Kuffner & LaValle 2000), seeded and deterministic.
//!
//! Two trees grow from the start and from the goal(s); each iteration extends one tree by
//! one step towards a uniform random sample, then greedily connects the other tree to the
//! new node, and the trees swap roles. Several goal configurations (IK solutions of a pose
//! goal) are all roots of the goal tree. Edges are checked by [`edge_free`] at a fixed joint
//! resolution. Nearest neighbours are a linear scan: tabletop trees stay at tens to hundreds
//! of nodes, where a scan beats any index.

use super::collision::{Clearance, CollisionWorld};
use crate::rng::SplitMix64 as Rng;
use crate::robot::JointConfig;

/// Parameters of one RRT-Connect run.
#[derive(Debug, Clone)]
pub struct RrtOptions {
    /// Largest extension per iteration, radians (Euclidean in joint space).
    pub step: f64,
    /// Largest joint change between two collision-checked configurations on a sampled edge
    /// (no pad), and the step from an end in contact to the first certified sample, radians.
    pub resolution: f64,
    /// Iterations before giving up.
    pub max_iterations: usize,
    /// Clearance beyond the margin, metres, that tree nodes and the samples next to an end in
    /// contact keep; positive, it also makes [`edge_free`] certify edges instead of sampling.
    pub edge_pad: f64,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for RrtOptions {
    fn default() -> Self {
        Self {
            step: 0.6,
            resolution: 0.02,
            max_iterations: 20_000,
            edge_pad: 0.002,
            seed: 1,
        }
    }
}

/// Whether the straight joint-space edge `a`–`b` is collision-free (`a` is assumed checked
/// already: it is a tree node or the previous waypoint).
///
/// With `pad` 0 (re-validation, Cartesian lines) configurations no more than `resolution`
/// apart in any joint are checked, coarse to fine.
///
/// With a positive `pad` the edge is certified, not only sampled: samples spaced by joint
/// angle alone let a finger swing 2 cm between two checks and clip a wall's edge. The edge is
/// halved, coarse to fine, until each stretch between two samples is covered by their
/// clearances: no solid moves further along it ([`CollisionWorld::sweep_bound`]; twice that
/// for two parts of the robot, which both move) than the clearances at its ends add up to.
/// So the whole motion keeps the margin and a re-check at any resolution passes; open space
/// needs few samples, its clearances being large, and a blocked edge fails at its first
/// sample inside the margin.
///
/// An end closer than `pad` (a start resting against what it leaves, a goal next to what it
/// reaches) cannot be certified from: every sample near it is as close. Its stretch to the
/// first sample `resolution` away is only checked at that sample, which must keep `pad`; the
/// rest of the edge is certified.
pub fn edge_free(world: &CollisionWorld, a: &[f64], b: &[f64], resolution: f64, pad: f64) -> bool {
    let span = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let n = (span / resolution.max(1e-6)).ceil().max(1.0) as usize;
    if pad > 0.0 {
        return certified_free(world, a, b, n, pad);
    }
    let mut q = vec![0.0; a.len()];
    let mut free_at = |k: usize| {
        let t = k as f64 / n as f64;
        for i in 0..a.len() {
            q[i] = a[i] + (b[i] - a[i]) * t;
        }
        world.is_free_slice(&q)
    };
    // The end first, then the interior coarse to fine: every k in 1..n is an odd multiple of
    // exactly one power of two, visited at that level. Collisions in the middle of an edge
    // are found after few checks.
    if !free_at(n) {
        return false;
    }
    let mut step = n.next_power_of_two();
    while step >= 1 {
        let mut k = step;
        while k < n {
            if !free_at(k) {
                return false;
            }
            k += 2 * step;
        }
        step /= 2;
    }
    true
}

/// Clearances are asked up to this distance, metres: beyond it a sample's neighbourhood is
/// wide open and a larger number would only save a few samples.
const CLEARANCE_CAP: f64 = 0.10;

/// Most samples one certified edge may take; an edge that needs more is refused.
const MAX_EDGE_SAMPLES: usize = 1 << 14;

/// The certification of [`edge_free`]; `n` is its number of `resolution` steps.
fn certified_free(world: &CollisionWorld, a: &[f64], b: &[f64], n: usize, pad: f64) -> bool {
    if !world.is_free_slice(b) {
        return false;
    }
    let sweep = world.sweep_bound(a, b);
    if !sweep.is_finite() {
        return false;
    }
    // Nothing within the whole sweep of a sample can be reached from it: no need to look
    // further.
    let cap = CLEARANCE_CAP.min(2.0 * sweep).max(pad);
    let mut q = vec![0.0; a.len()];
    let mut clearance_at = |t: f64| {
        for i in 0..a.len() {
            q[i] = a[i] + (b[i] - a[i]) * t;
        }
        world.clearance(&q, cap)
    };
    let (mut t0, mut c0) = (0.0, clearance_at(0.0));
    let (mut t1, mut c1) = (1.0, clearance_at(1.0));
    // An end in (or near) contact by design: certify from the first sample a step away,
    // which must keep the pad.
    if c0.least() < pad {
        if n == 1 {
            return true;
        }
        t0 = 1.0 / n as f64;
        c0 = clearance_at(t0);
        if c0.least() < pad {
            return false;
        }
    }
    if c1.least() < pad {
        if n == 1 {
            return true;
        }
        let t = (n - 1) as f64 / n as f64;
        if t <= t0 {
            return true;
        }
        (t1, c1) = (t, clearance_at(t));
        if c1.least() < pad {
            return false;
        }
    }
    let open = |c: Clearance| Clearance {
        obstacles: c.obstacles.max(0.0),
        robot: c.robot.max(0.0),
    };
    // A stretch is covered when no solid can move across the gaps at its ends: against the
    // obstacles a solid moves at most `sweep` over the whole edge; two moving parts close
    // their gap at most twice as fast.
    let covered = |dt: f64, c0: Clearance, c1: Clearance| {
        sweep * dt <= c0.obstacles + c1.obstacles && 2.0 * sweep * dt <= c0.robot + c1.robot
    };
    let mut budget = MAX_EDGE_SAMPLES;
    // Stretches still to cover, first in first out: the coarse samples come first, so a
    // blocked edge is found after few.
    let mut todo = std::collections::VecDeque::from([(t0, open(c0), t1, open(c1))]);
    while let Some((t0, c0, t1, c1)) = todo.pop_front() {
        if covered(t1 - t0, c0, c1) {
            continue;
        }
        if budget == 0 {
            return false;
        }
        budget -= 1;
        let tm = 0.5 * (t0 + t1);
        let cm = clearance_at(tm);
        if cm.least() <= 0.0 {
            return false;
        }
        todo.push_back((t0, c0, tm, cm));
        todo.push_back((tm, cm, t1, c1));
    }
    true
}

struct Tree {
    nodes: Vec<Vec<f64>>,
    parents: Vec<usize>,
}

const ROOT: usize = usize::MAX;

impl Tree {
    fn nearest(&self, q: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            let d: f64 = n.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    fn path_to_root(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        while i != ROOT {
            out.push(self.nodes[i].clone());
            i = self.parents[i];
        }
        out
    }
}

enum Extend {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

fn extend(world: &CollisionWorld, tree: &mut Tree, target: &[f64], o: &RrtOptions) -> Extend {
    let near = tree.nearest(target);
    let from = &tree.nodes[near];
    let dist = from
        .iter()
        .zip(target)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let (new, reached) = if dist <= o.step {
        (target.to_vec(), true)
    } else {
        let s = o.step / dist;
        (
            from.iter()
                .zip(target)
                .map(|(a, b)| a + (b - a) * s)
                .collect(),
            false,
        )
    };
    // A new node keeps the pad itself: only the roots (the query's start and goals) may be
    // closer, and [`edge_free`] certifies edges up to every other node.
    if !world.is_free_padded(&new, o.edge_pad)
        || !edge_free(world, from, &new, o.resolution, o.edge_pad)
    {
        return Extend::Trapped;
    }
    tree.nodes.push(new);
    tree.parents.push(near);
    let id = tree.nodes.len() - 1;
    if reached {
        Extend::Reached(id)
    } else {
        Extend::Advanced(id)
    }
}

/// Outcome of a search: the raw path and how much work it took.
#[derive(Debug, Clone)]
pub struct RrtResult {
    /// Waypoints from start to one of the goals.
    pub path: Vec<JointConfig>,
    /// Iterations used (0 when the direct edge was free).
    pub iterations: usize,
    /// Nodes in both trees.
    pub nodes: usize,
}

/// Search a collision-free path from `start` to any of `goals` (all assumed free).
/// `None` after `max_iterations`.
pub fn rrt_connect(
    world: &CollisionWorld,
    start: &JointConfig,
    goals: &[JointConfig],
    options: &RrtOptions,
) -> Option<RrtResult> {
    let to_cfg = |v: &[f64]| JointConfig::from_row_slice(v);
    // The direct edge first: many tabletop motions need no search at all.
    for g in goals {
        if edge_free(
            world,
            start.as_slice(),
            g.as_slice(),
            options.resolution,
            options.edge_pad,
        ) {
            return Some(RrtResult {
                path: vec![start.clone(), g.clone()],
                iterations: 0,
                nodes: 2,
            });
        }
    }
    let limits = world.robot().limits();
    let mut rng = Rng::new(options.seed);
    let mut a = Tree {
        nodes: vec![start.as_slice().to_vec()],
        parents: vec![ROOT],
    };
    let mut b = Tree {
        nodes: goals.iter().map(|g| g.as_slice().to_vec()).collect(),
        parents: vec![ROOT; goals.len()],
    };
    if goals.is_empty() {
        return None;
    }
    let mut a_is_start = true;
    let mut sample = vec![0.0; start.len()];
    for iteration in 1..=options.max_iterations {
        for (v, l) in sample.iter_mut().zip(limits) {
            *v = rng.uniform(l.lower, l.upper);
        }
        let new = match extend(world, &mut a, &sample, options) {
            Extend::Trapped => None,
            Extend::Advanced(i) | Extend::Reached(i) => Some(i),
        };
        if let Some(new) = new {
            let target = a.nodes[new].clone();
            // Connect: extend b towards the new node until it gets there or is blocked.
            loop {
                match extend(world, &mut b, &target, options) {
                    Extend::Advanced(_) => continue,
                    Extend::Trapped => break,
                    Extend::Reached(j) => {
                        let mut from_a = a.path_to_root(new);
                        from_a.reverse();
                        let from_b = b.path_to_root(j);
                        // Both halves contain the meeting configuration: drop one copy.
                        let mut path: Vec<Vec<f64>> = from_a;
                        path.extend(from_b.into_iter().skip(1));
                        if !a_is_start {
                            path.reverse();
                        }
                        return Some(RrtResult {
                            path: path.iter().map(|v| to_cfg(v)).collect(),
                            iterations: iteration,
                            nodes: a.nodes.len() + b.nodes.len(),
                        });
                    }
                }
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    None
}
