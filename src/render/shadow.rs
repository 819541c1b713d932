//! Shadows from the one directional light, accelerated by a grid in light space.
//!
//! A shadow ray from a surface point towards the light can only be blocked by a solid whose
//! projection along the light direction covers the point's projection. The grid bins every
//! shadow caster by that projection once per world, so a shadow query tests the one to
//! three solids of its cell instead of all of them.

use nalgebra::Vector3;

use super::primitives::Ray;
use super::world::Item;

/// Unit vector towards the light: high above the table, a little towards the front camera
/// (+x) and the robot's left (+y), so shadows fall back and to the right, as in a room lit
/// from a ceiling lamp in front of the robot.
pub(crate) fn light_dir() -> Vector3<f64> {
    Vector3::new(0.35, 0.25, 1.0).normalize()
}

/// Cells per side of the grid.
const CELLS: usize = 32;

/// Shadow casters binned by their projection on the plane orthogonal to the light.
#[derive(Debug, Clone)]
pub(crate) struct ShadowGrid {
    u: Vector3<f64>,
    v: Vector3<f64>,
    origin: [f64; 2],
    cell: [f64; 2],
    /// Start of each cell's run in `items` (CSR layout), `CELLS² + 1` entries.
    starts: Vec<u32>,
    items: Vec<u16>,
}

impl ShadowGrid {
    /// Bin every item that casts shadows.
    pub fn build(items: &[Item]) -> ShadowGrid {
        let l = light_dir();
        let u = Vector3::z().cross(&l).normalize();
        let v = l.cross(&u);
        let rects: Vec<Option<[f64; 4]>> = items
            .iter()
            .map(|it| {
                it.casts_shadow.then(|| {
                    let mut r = [
                        f64::INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ];
                    for c in it.solid.bound_corners() {
                        let (a, b) = (c.dot(&u), c.dot(&v));
                        r = [r[0].min(a), r[1].min(b), r[2].max(a), r[3].max(b)];
                    }
                    r
                })
            })
            .collect();
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for r in rects.iter().flatten() {
            lo = [lo[0].min(r[0]), lo[1].min(r[1])];
            hi = [hi[0].max(r[2]), hi[1].max(r[3])];
        }
        if rects.iter().all(Option::is_none) {
            // No casters: an empty grid that every query misses.
            return ShadowGrid {
                u,
                v,
                origin: [0.0; 2],
                cell: [1.0; 2],
                starts: vec![0; CELLS * CELLS + 1],
                items: Vec::new(),
            };
        }
        let cell = [
            ((hi[0] - lo[0]) / CELLS as f64).max(1e-9),
            ((hi[1] - lo[1]) / CELLS as f64).max(1e-9),
        ];
        let index = |x: f64, axis: usize| {
            (((x - lo[axis]) / cell[axis]).floor().max(0.0) as usize).min(CELLS - 1)
        };
        let mut bins: Vec<Vec<u16>> = vec![Vec::new(); CELLS * CELLS];
        for (i, r) in rects.iter().enumerate() {
            let Some(r) = r else { continue };
            for cy in index(r[1], 1)..=index(r[3], 1) {
                for cx in index(r[0], 0)..=index(r[2], 0) {
                    bins[cy * CELLS + cx].push(i as u16);
                }
            }
        }
        let mut starts = Vec::with_capacity(CELLS * CELLS + 1);
        let mut flat = Vec::new();
        for b in &bins {
            starts.push(flat.len() as u32);
            flat.extend_from_slice(b);
        }
        starts.push(flat.len() as u32);
        ShadowGrid {
            u,
            v,
            origin: lo,
            cell,
            starts,
            items: flat,
        }
    }

    /// Whether `p` (on a surface with outward normal `n`) is hidden from the light.
    pub fn occluded(&self, items: &[Item], p: Vector3<f64>, n: Vector3<f64>) -> bool {
        let a = (p.dot(&self.u) - self.origin[0]) / self.cell[0];
        let b = (p.dot(&self.v) - self.origin[1]) / self.cell[1];
        if !(a >= 0.0 && b >= 0.0 && a < CELLS as f64 && b < CELLS as f64) {
            return false;
        }
        let c = b as usize * CELLS + a as usize;
        let run = &self.items[self.starts[c] as usize..self.starts[c + 1] as usize];
        if run.is_empty() {
            return false;
        }
        let ray = Ray {
            // Lift off the surface so rounding cannot make it shadow itself.
            origin: p + n * 1e-6,
            dir: light_dir(),
        };
        run.iter().any(|&i| {
            items[i as usize]
                .solid
                .intersect(&ray, f64::INFINITY)
                .is_some()
        })
    }
}
