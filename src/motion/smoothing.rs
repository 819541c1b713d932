//! Shortcut smoothing of a joint path.
//!
//! Random shortcutting (deterministic for a seed): pick two waypoints, and when the straight
//! edge between them is collision-free replace everything in between. RRT paths are jagged;
//! a few dozen tries typically leave two to four segments. Then collinear interior waypoints
//! are dropped, since the time parameterisation stops at every waypoint.

use super::collision::CollisionWorld;
use super::rrt::edge_free;
use crate::rng::SplitMix64 as Rng;
use crate::robot::JointConfig;

/// Shorten `path` with `iterations` random shortcut attempts, edges checked as by
/// [`edge_free`] at `resolution` with `pad`.
pub fn shortcut(
    world: &CollisionWorld,
    path: &[JointConfig],
    iterations: usize,
    resolution: f64,
    pad: f64,
    seed: u64,
) -> Vec<JointConfig> {
    let mut path = path.to_vec();
    let mut rng = Rng::new(seed);
    // Greedy pass first: from each waypoint jump to the farthest directly reachable one.
    let mut greedy = vec![path[0].clone()];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1
            && !edge_free(
                world,
                path[i].as_slice(),
                path[j].as_slice(),
                resolution,
                pad,
            )
        {
            j -= 1;
        }
        greedy.push(path[j].clone());
        i = j;
    }
    path = greedy;
    for _ in 0..iterations {
        if path.len() <= 2 {
            break;
        }
        // Shortcut between points on two segments (not only waypoints), as corners cut best.
        let n = path.len();
        let s1 = rng.below(n - 1);
        let s2 = rng.below(n - 1);
        let (s1, s2) = (s1.min(s2), s1.max(s2));
        if s1 == s2 {
            continue;
        }
        let (t1, t2) = (rng.next_f64(), rng.next_f64());
        let p1 = &path[s1] + (&path[s1 + 1] - &path[s1]) * t1;
        let p2 = &path[s2] + (&path[s2 + 1] - &path[s2]) * t2;
        // The shortcut's corners are new waypoints on certified edges; they keep the pad, as
        // every waypoint but the path's ends does, so the edges from them certify from their
        // clearance instead of being taken as they are up to a joint step.
        if world.is_free_padded(p1.as_slice(), pad)
            && world.is_free_padded(p2.as_slice(), pad)
            && edge_free(world, p1.as_slice(), p2.as_slice(), resolution, pad)
        {
            let mut next = path[..=s1].to_vec();
            next.push(p1);
            next.push(p2);
            next.extend_from_slice(&path[s2 + 1..]);
            path = next;
        }
    }
    drop_collinear(path)
}

/// Remove interior waypoints that lie on the straight line between their neighbours.
fn drop_collinear(path: Vec<JointConfig>) -> Vec<JointConfig> {
    if path.len() <= 2 {
        return path;
    }
    let mut out: Vec<JointConfig> = vec![path[0].clone()];
    for k in 1..path.len() - 1 {
        let prev = &out[out.len() - 1];
        let d1 = &path[k] - prev;
        let d2 = &path[k + 1] - &path[k];
        let (n1, n2) = (d1.norm(), d2.norm());
        let collinear = n1 < 1e-9 || n2 < 1e-9 || (d1.dot(&d2) / (n1 * n2)) > 1.0 - 1e-9;
        if !collinear {
            out.push(path[k].clone());
        }
    }
    out.push(path[path.len() - 1].clone());
    out
}
