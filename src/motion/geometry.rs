//! Primitive shapes and closed-form distances between them.
//!
//! The collision checker's hot loop is capsule-versus-box (arm links against tables, boxes,
//! walls and shelves), so that pair, capsule–capsule (self-collision, spheres) and
//! capsule–cylinder have their own exact solutions here. Box–box uses the fact that the
//! closest points of two disjoint boxes always include a point on an edge of one of them.
//! Pairs without a closed form (box–cylinder, cylinder–cylinder: a held can against a can)
//! go to parry through [`super::convert`].
//!
//! Distances are between the solid shapes: 0 when they touch or overlap (no penetration
//! depth, except for capsules, whose distance goes negative down to minus their radius).

use nalgebra::{Point3, Vector3};

use crate::robot::Pose;

/// A solid primitive placed in the world (or in a link frame before placement).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prim {
    /// Points within `radius` of the segment `a`–`b` (a sphere when `a == b`).
    Capsule {
        /// First end of the core segment.
        a: Point3<f64>,
        /// Second end of the core segment.
        b: Point3<f64>,
        /// Radius.
        radius: f64,
    },
    /// A box with centre and axes `pose` and half sizes `half`.
    Box {
        /// Centre and orientation.
        pose: Pose,
        /// Half sizes along the box axes.
        half: Vector3<f64>,
    },
    /// A cylinder along the z axis of `pose`.
    Cylinder {
        /// Centre and orientation.
        pose: Pose,
        /// Radius.
        radius: f64,
        /// Half the height.
        half_height: f64,
    },
}

impl Prim {
    /// This primitive moved by `by` (applied on the left).
    #[inline]
    pub fn transformed(&self, by: &Pose) -> Prim {
        match *self {
            Prim::Capsule { a, b, radius } => Prim::Capsule {
                a: by * a,
                b: by * b,
                radius,
            },
            Prim::Box { pose, half } => Prim::Box {
                pose: by * pose,
                half,
            },
            Prim::Cylinder {
                pose,
                radius,
                half_height,
            } => Prim::Cylinder {
                pose: by * pose,
                radius,
                half_height,
            },
        }
    }

    /// A sphere (centre, radius) containing the primitive, for cheap rejection.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        match *self {
            Prim::Capsule { a, b, radius } => {
                (nalgebra::center(&a, &b), (b - a).norm() / 2.0 + radius)
            }
            Prim::Box { pose, half } => (Point3::from(pose.translation.vector), half.norm()),
            Prim::Cylinder {
                pose,
                radius,
                half_height,
            } => (
                Point3::from(pose.translation.vector),
                radius.hypot(half_height),
            ),
        }
    }
}

/// Squared distance between segments `p1`–`q1` and `p2`–`q2`.
pub fn segment_segment_sq(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> f64 {
    const EPS: f64 = 1e-18;
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t);
    if a <= EPS && e <= EPS {
        return r.norm_squared();
    }
    if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            // Minimise |r + s d1 − t d2|² over the unit square: unconstrained s for the
            // infinite lines, then clamp and re-solve the other parameter.
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 1e-14 * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0 // parallel: any s works, take an end
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    (c1 - c2).norm_squared()
}

/// Squared distance from the segment `a`–`b` to the box `[-h, h]` (box frame coordinates).
///
/// The squared distance to a box is, along a segment, a convex piecewise quadratic whose
/// pieces change where the segment crosses a face plane; each piece is minimised exactly.
pub fn segment_aabb_sq(a: &Vector3<f64>, b: &Vector3<f64>, h: &Vector3<f64>) -> f64 {
    let d = b - a;
    let mut cuts = [0.0f64; 8];
    let mut n = 0;
    cuts[n] = 0.0;
    n += 1;
    for i in 0..3 {
        if d[i].abs() > 1e-15 {
            for plane in [-h[i], h[i]] {
                let t = (plane - a[i]) / d[i];
                if t > 0.0 && t < 1.0 {
                    cuts[n] = t;
                    n += 1;
                }
            }
        }
    }
    cuts[n] = 1.0;
    n += 1;
    // Insertion sort: at most 8 values.
    for i in 1..n {
        let mut j = i;
        while j > 0 && cuts[j - 1] > cuts[j] {
            cuts.swap(j - 1, j);
            j -= 1;
        }
    }
    let mut best = f64::INFINITY;
    for w in 0..n - 1 {
        let (t0, t1) = (cuts[w], cuts[w + 1]);
        if t1 - t0 <= 0.0 && n > 2 {
            continue;
        }
        let tm = 0.5 * (t0 + t1);
        // Quadratic A t² + B t + C of the axes outside the slab on this piece.
        let (mut qa, mut qb, mut qc) = (0.0, 0.0, 0.0);
        for i in 0..3 {
            let x = a[i] + tm * d[i];
            let off = if x > h[i] {
                a[i] - h[i]
            } else if x < -h[i] {
                a[i] + h[i]
            } else {
                continue;
            };
            qa += d[i] * d[i];
            qb += 2.0 * d[i] * off;
            qc += off * off;
        }
        let t = if qa > 0.0 {
            (-qb / (2.0 * qa)).clamp(t0, t1)
        } else {
            t0
        };
        let v = (qa * t + qb) * t + qc;
        if v < best {
            best = v;
            if best <= 0.0 {
                return 0.0;
            }
        }
    }
    best.max(0.0)
}

/// Distance from point `p` (cylinder frame) to a z-aligned solid cylinder.
#[inline]
fn point_cylinder(p: &Vector3<f64>, radius: f64, half_height: f64) -> f64 {
    let dr = (p.x.hypot(p.y) - radius).max(0.0);
    let dz = (p.z.abs() - half_height).max(0.0);
    dr.hypot(dz)
}

/// Distance from the segment `a`–`b` (cylinder frame) to a z-aligned solid cylinder.
///
/// The distance to a convex set is convex along a segment, so golden-section search finds
/// the minimum; 48 steps shrink the bracket below 1e-9 of the segment.
pub fn segment_cylinder(a: &Vector3<f64>, b: &Vector3<f64>, radius: f64, half_height: f64) -> f64 {
    let d = b - a;
    let f = |t: f64| point_cylinder(&(a + d * t), radius, half_height);
    let ends = f(0.0).min(f(1.0));
    if ends <= 0.0 || d.norm_squared() < 1e-24 {
        return ends;
    }
    const INV_PHI: f64 = 0.618_033_988_749_894_8;
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..48 {
        if f1 <= 0.0 || f2 <= 0.0 {
            return 0.0;
        }
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = f(x2);
        }
    }
    ends.min(f1).min(f2)
}

/// The 12 edges of a box, as index pairs into [`box_corners`].
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// Corners of box `pose`/`half` expressed in the frame `into` (inverse applied).
fn box_corners(pose: &Pose, half: &Vector3<f64>, into: &Pose) -> [Vector3<f64>; 8] {
    let rel = into.inv_mul(pose);
    let mut out = [Vector3::zeros(); 8];
    for (k, c) in out.iter_mut().enumerate() {
        let local = Point3::new(
            if k & 1 == 0 { -half.x } else { half.x },
            if k & 2 == 0 { -half.y } else { half.y },
            if k & 4 == 0 { -half.z } else { half.z },
        );
        *c = (rel * local).coords;
    }
    out
}

/// Distance between two solid boxes (0 when they overlap).
pub fn box_box(pa: &Pose, ha: &Vector3<f64>, pb: &Pose, hb: &Vector3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    for (pose, half, other, other_half) in [(pa, ha, pb, hb), (pb, hb, pa, ha)] {
        let c = box_corners(pose, half, other);
        for &(i, j) in &EDGES {
            let d = segment_aabb_sq(&c[i], &c[j], other_half);
            if d < best {
                best = d;
                if best <= 0.0 {
                    return 0.0;
                }
            }
        }
    }
    best.sqrt()
}

/// Distance between two solid primitives, closed form where one exists (see module docs).
pub fn distance(x: &Prim, y: &Prim) -> f64 {
    match (x, y) {
        (
            Prim::Capsule {
                a: a1,
                b: b1,
                radius: r1,
            },
            Prim::Capsule {
                a: a2,
                b: b2,
                radius: r2,
            },
        ) => segment_segment_sq(a1, b1, a2, b2).sqrt() - r1 - r2,
        (Prim::Capsule { a, b, radius }, Prim::Box { pose, half })
        | (Prim::Box { pose, half }, Prim::Capsule { a, b, radius }) => {
            let la = pose.inverse_transform_point(a).coords;
            let lb = pose.inverse_transform_point(b).coords;
            segment_aabb_sq(&la, &lb, half).sqrt() - radius
        }
        (
            Prim::Capsule { a, b, radius },
            Prim::Cylinder {
                pose,
                radius: rc,
                half_height,
            },
        )
        | (
            Prim::Cylinder {
                pose,
                radius: rc,
                half_height,
            },
            Prim::Capsule { a, b, radius },
        ) => {
            let la = pose.inverse_transform_point(a).coords;
            let lb = pose.inverse_transform_point(b).coords;
            segment_cylinder(&la, &lb, *rc, *half_height) - radius
        }
        (Prim::Box { pose: pa, half: ha }, Prim::Box { pose: pb, half: hb }) => {
            box_box(pa, ha, pb, hb)
        }
        _ => super::convert::parry_distance(x, y),
    }
}

/// Squared distance from `p` to the segment `a`–`b`.
#[inline]
pub fn point_segment_sq(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let d = b - a;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).norm_squared()
}

/// Distance from the sphere (`center`, `radius`) to `part`: a lower bound on the distance of
/// anything inside the sphere, for rejecting a pair before the exact test.
#[inline]
pub fn sphere_distance(center: &Point3<f64>, radius: f64, part: &Prim) -> f64 {
    match part {
        Prim::Capsule { a, b, radius: r } => point_segment_sq(center, a, b).sqrt() - r - radius,
        Prim::Box { pose, half } => {
            let l = pose.inverse_transform_point(center).coords;
            let e = Vector3::new(
                (l.x.abs() - half.x).max(0.0),
                (l.y.abs() - half.y).max(0.0),
                (l.z.abs() - half.z).max(0.0),
            );
            e.norm() - radius
        }
        Prim::Cylinder {
            pose,
            radius: rc,
            half_height,
        } => {
            point_cylinder(
                &pose.inverse_transform_point(center).coords,
                *rc,
                *half_height,
            ) - radius
        }
    }
}

/// Largest gap between two boxes along their six face normals: a lower bound on their
/// distance (0 or less when the face axes do not separate them).
fn box_face_gap(pa: &Pose, ha: &Vector3<f64>, pb: &Pose, hb: &Vector3<f64>) -> f64 {
    let ra = pa.rotation.to_rotation_matrix();
    let rb = pb.rotation.to_rotation_matrix();
    let (ma, mb) = (ra.matrix(), rb.matrix());
    let t = pb.translation.vector - pa.translation.vector;
    let mut gap = f64::NEG_INFINITY;
    for k in 0..3 {
        // Axis k of A.
        let n = ma.column(k);
        let rb_proj = (0..3)
            .map(|j| hb[j] * n.dot(&mb.column(j)).abs())
            .sum::<f64>();
        gap = gap.max(t.dot(&n).abs() - ha[k] - rb_proj);
        // Axis k of B.
        let n = mb.column(k);
        let ra_proj = (0..3)
            .map(|j| ha[j] * n.dot(&ma.column(j)).abs())
            .sum::<f64>();
        gap = gap.max(t.dot(&n).abs() - hb[k] - ra_proj);
    }
    gap
}

/// `Some(distance)` when `x` and `y` are closer than `margin`, `None` otherwise; cheaper
/// than [`distance`] because far pairs are rejected by bounds first.
#[inline]
pub fn closer_than(x: &Prim, y: &Prim, margin: f64) -> Option<f64> {
    if let (Prim::Box { pose: pa, half: ha }, Prim::Box { pose: pb, half: hb }) = (x, y)
        && box_face_gap(pa, ha, pb, hb) >= margin
    {
        return None;
    }
    let d = distance(x, y);
    (d < margin).then_some(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64 as Rng;

    fn brute(a: &Vector3<f64>, b: &Vector3<f64>, f: impl Fn(&Vector3<f64>) -> f64) -> f64 {
        (0..=4_000)
            .map(|i| f(&(a + (b - a) * (i as f64 / 4_000.0))))
            .fold(f64::INFINITY, f64::min)
    }

    fn v(rng: &mut Rng, s: f64) -> Vector3<f64> {
        Vector3::new(rng.uniform(-s, s), rng.uniform(-s, s), rng.uniform(-s, s))
    }

    #[test]
    fn segment_box_matches_brute_force() {
        let mut rng = Rng::new(2);
        for _ in 0..150 {
            let (a, b) = (v(&mut rng, 0.5), v(&mut rng, 0.5));
            let h = v(&mut rng, 0.2).abs() + Vector3::repeat(0.01);
            let exact = segment_aabb_sq(&a, &b, &h).sqrt();
            let reference = brute(&a, &b, |p| {
                Vector3::new(
                    (p.x.abs() - h.x).max(0.0),
                    (p.y.abs() - h.y).max(0.0),
                    (p.z.abs() - h.z).max(0.0),
                )
                .norm()
            });
            assert!(
                exact <= reference + 1e-12 && reference - exact < 5e-4,
                "{exact} {reference}"
            );
        }
    }

    #[test]
    fn segment_cylinder_matches_brute_force() {
        let mut rng = Rng::new(3);
        for _ in 0..150 {
            let (a, b) = (v(&mut rng, 0.5), v(&mut rng, 0.5));
            let (r, hh) = (rng.uniform(0.01, 0.2), rng.uniform(0.01, 0.2));
            let exact = segment_cylinder(&a, &b, r, hh);
            let reference = brute(&a, &b, |p| point_cylinder(p, r, hh));
            assert!((exact - reference).abs() < 5e-4, "{exact} {reference}");
        }
    }

    #[test]
    fn segment_segment_matches_brute_force() {
        let mut rng = Rng::new(4);
        for _ in 0..150 {
            let (a, b, c, d) = (
                v(&mut rng, 0.5),
                v(&mut rng, 0.5),
                v(&mut rng, 0.5),
                v(&mut rng, 0.5),
            );
            let exact = segment_segment_sq(&a.into(), &b.into(), &c.into(), &d.into()).sqrt();
            let reference = brute(&a, &b, |p| {
                point_segment_sq(&(*p).into(), &c.into(), &d.into()).sqrt()
            });
            assert!(
                exact <= reference + 1e-12 && reference - exact < 5e-4,
                "{exact} {reference}"
            );
        }
    }
}
