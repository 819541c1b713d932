//! Exact ray intersections with the analytic solids the renderer draws.
//!
//! Every solid is convex, so a ray meets its surface at most twice; only the *entering*
//! hit counts (the camera sees outer faces). A ray that starts inside a solid therefore
//! sees nothing of it, which is what the "camera inside an object" warning is about.
//!
//! Ray directions need not be unit length: the tracer uses directions whose component
//! along the optical axis is 1, so the ray parameter `t` of a hit *is* its z-depth.

use nalgebra::{Matrix3, Vector3};

/// A ray `origin + t · dir`, `t > 0`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ray {
    /// Start point, world frame.
    pub origin: Vector3<f64>,
    /// Direction, any non-zero length.
    pub dir: Vector3<f64>,
}

/// Where a ray enters a solid.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Outward unit normal at the hit, world frame.
    pub normal: Vector3<f64>,
}

/// Hits closer than this ray parameter are ignored, so a shadow ray leaving a surface does
/// not hit that surface again through rounding.
pub(crate) const T_MIN: f64 = 1e-7;

/// A solid in world coordinates.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Solid {
    /// An oriented box: `world_to_local` rows are the box's axes in the world frame.
    Box {
        /// Centre.
        center: Vector3<f64>,
        /// Rotation taking world offsets into the box frame.
        world_to_local: Matrix3<f64>,
        /// Half extents along the box's own axes.
        half: Vector3<f64>,
    },
    /// A cylinder along its own z axis, with flat caps (scene cylinders stand upright:
    /// `world_to_local` is the identity).
    Cylinder {
        /// Centre of the bounding box.
        center: Vector3<f64>,
        /// Rotation taking world offsets into the cylinder frame.
        world_to_local: Matrix3<f64>,
        /// Radius.
        radius: f64,
        /// Half of the height.
        half_height: f64,
    },
    /// A sphere.
    Sphere {
        /// Centre.
        center: Vector3<f64>,
        /// Radius.
        radius: f64,
    },
    /// Points within `radius` of the segment `a`–`b`.
    Capsule {
        /// First end of the core segment.
        a: Vector3<f64>,
        /// Second end of the core segment.
        b: Vector3<f64>,
        /// Radius.
        radius: f64,
    },
}

impl Solid {
    /// A box rotated by `yaw` about world z.
    pub fn yawed_box(center: Vector3<f64>, yaw: f64, half: Vector3<f64>) -> Solid {
        let (s, c) = yaw.sin_cos();
        // Rows are the box's x and y axes in the world: (c, s, 0) and (−s, c, 0).
        let world_to_local = Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
        Solid::Box {
            center,
            world_to_local,
            half,
        }
    }

    /// The entering hit with `T_MIN < t < t_max`, if any.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        match *self {
            Solid::Box {
                center,
                world_to_local,
                half,
            } => intersect_box(ray, center, &world_to_local, half, t_max),
            Solid::Cylinder {
                center,
                world_to_local,
                radius,
                half_height,
            } => {
                let local = Ray {
                    origin: world_to_local * (ray.origin - center),
                    dir: world_to_local * ray.dir,
                };
                let mut hit = intersect_cylinder(&local, radius, half_height, t_max)?;
                hit.normal = world_to_local.transpose() * hit.normal;
                Some(hit)
            }
            Solid::Sphere { center, radius } => {
                intersect_sphere(ray.origin - center, ray.dir, radius, t_max)
            }
            Solid::Capsule { a, b, radius } => intersect_capsule(ray, a, b, radius, t_max),
        }
    }

    /// Whether the point lies strictly inside the solid.
    pub fn contains(&self, p: Vector3<f64>) -> bool {
        match *self {
            Solid::Box {
                center,
                world_to_local,
                half,
            } => {
                let q = world_to_local * (p - center);
                (0..3).all(|k| q[k].abs() < half[k])
            }
            Solid::Cylinder {
                center,
                world_to_local,
                radius,
                half_height,
            } => {
                let q = world_to_local * (p - center);
                q.x * q.x + q.y * q.y < radius * radius && q.z.abs() < half_height
            }
            Solid::Sphere { center, radius } => (p - center).norm_squared() < radius * radius,
            Solid::Capsule { a, b, radius } => segment_distance_squared(p, a, b) < radius * radius,
        }
    }

    /// The largest `n · x` over the solid's points `x` (its support function), for a unit
    /// `n`: the solid lies wholly on the negative side of the plane `n · x = d` when this
    /// is below `d`. Exact for every solid here (they are convex).
    pub fn support(&self, n: Vector3<f64>) -> f64 {
        match *self {
            Solid::Box {
                center,
                world_to_local,
                half,
            } => {
                let local = world_to_local * n;
                n.dot(&center) + local.abs().dot(&half)
            }
            Solid::Cylinder {
                center,
                world_to_local,
                radius,
                half_height,
            } => {
                let local = world_to_local * n;
                n.dot(&center) + local.z.abs() * half_height + radius * local.xy().norm()
            }
            Solid::Sphere { center, radius } => n.dot(&center) + radius,
            Solid::Capsule { a, b, radius } => n.dot(&a).max(n.dot(&b)) + radius,
        }
    }

    /// Eight corners of a box that encloses the solid, for screen-space and light-space
    /// culling (the projection of a convex set lies in the hull of its box's projection).
    pub fn bound_corners(&self) -> [Vector3<f64>; 8] {
        match *self {
            Solid::Box {
                center,
                world_to_local,
                half,
            } => {
                let axes = world_to_local.transpose();
                let (ex, ey, ez) = (
                    axes.column(0) * half.x,
                    axes.column(1) * half.y,
                    axes.column(2) * half.z,
                );
                corners(center, ex, ey, ez)
            }
            Solid::Cylinder {
                center,
                world_to_local,
                radius,
                half_height,
            } => {
                let axes = world_to_local.transpose();
                corners(
                    center,
                    axes.column(0) * radius,
                    axes.column(1) * radius,
                    axes.column(2) * half_height,
                )
            }
            Solid::Sphere { center, radius } => corners(
                center,
                Vector3::x() * radius,
                Vector3::y() * radius,
                Vector3::z() * radius,
            ),
            Solid::Capsule { a, b, radius } => {
                // A box aligned with the segment: tighter than the world box for slanted links.
                let axis = b - a;
                let len = axis.norm();
                let w = if len > 1e-12 {
                    axis / len
                } else {
                    Vector3::z()
                };
                let helper = if w.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let u = w.cross(&helper).normalize();
                let v = w.cross(&u);
                corners(
                    (a + b) * 0.5,
                    w * (len * 0.5 + radius),
                    u * radius,
                    v * radius,
                )
            }
        }
    }
}

fn corners(
    c: Vector3<f64>,
    ex: Vector3<f64>,
    ey: Vector3<f64>,
    ez: Vector3<f64>,
) -> [Vector3<f64>; 8] {
    let mut out = [c; 8];
    for (i, p) in out.iter_mut().enumerate() {
        let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
        let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
        let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
        *p = c + ex * sx + ey * sy + ez * sz;
    }
    out
}

/// Squared distance from `p` to the segment `a`–`b`.
fn segment_distance_squared(p: Vector3<f64>, a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let s = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * s)).norm_squared()
}

/// Slab test in the box frame; the entering slab gives the normal.
#[inline]
fn intersect_box(
    ray: &Ray,
    center: Vector3<f64>,
    world_to_local: &Matrix3<f64>,
    half: Vector3<f64>,
    t_max: f64,
) -> Option<Hit> {
    let o = world_to_local * (ray.origin - center);
    let d = world_to_local * ray.dir;
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = f64::INFINITY;
    let mut axis = 0;
    let mut sign = 0.0;
    for k in 0..3 {
        if d[k] == 0.0 {
            if o[k].abs() > half[k] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[k];
        let t1 = (-half[k] - o[k]) * inv;
        let t2 = (half[k] - o[k]) * inv;
        // Entering through the −half face when t1 is the nearer plane.
        let (tn, tf, s) = if t1 < t2 {
            (t1, t2, -1.0)
        } else {
            (t2, t1, 1.0)
        };
        if tn > t_near {
            t_near = tn;
            axis = k;
            sign = s;
        }
        t_far = t_far.min(tf);
        if t_near > t_far {
            return None;
        }
    }
    if t_near <= T_MIN || t_near >= t_max {
        return None;
    }
    // The normal is row `axis` of world_to_local, i.e. the box axis in world coordinates.
    let normal = world_to_local.row(axis).transpose() * sign;
    Some(Hit { t: t_near, normal })
}

/// Cylinder about the z axis through the origin of the ray's frame: the side from a 2-D
/// quadratic, the caps from plane hits.
#[inline]
fn intersect_cylinder(ray: &Ray, radius: f64, half_height: f64, t_max: f64) -> Option<Hit> {
    let o = ray.origin;
    let d = ray.dir;
    let r2 = radius * radius;
    let mut best: Option<Hit> = None;
    let mut limit = t_max;
    let a = d.x * d.x + d.y * d.y;
    if a > 0.0 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r2;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            if t > T_MIN && t < limit {
                let z = o.z + t * d.z;
                if z.abs() <= half_height {
                    let px = o.x + t * d.x;
                    let py = o.y + t * d.y;
                    best = Some(Hit {
                        t,
                        normal: Vector3::new(px, py, 0.0) / radius,
                    });
                    limit = t;
                }
            }
        }
    }
    // Only the cap facing the ray origin can be an entering face.
    let cap = if o.z > half_height && d.z < 0.0 {
        Some((half_height, 1.0))
    } else if o.z < -half_height && d.z > 0.0 {
        Some((-half_height, -1.0))
    } else {
        None
    };
    if let Some((zc, nz)) = cap {
        let t = (zc - o.z) / d.z;
        if t > T_MIN && t < limit {
            let px = o.x + t * d.x;
            let py = o.y + t * d.y;
            if px * px + py * py <= r2 {
                best = Some(Hit {
                    t,
                    normal: Vector3::new(0.0, 0.0, nz),
                });
            }
        }
    }
    best
}

/// Sphere centred at the origin of `o`'s frame.
#[inline]
fn intersect_sphere(o: Vector3<f64>, d: Vector3<f64>, radius: f64, t_max: f64) -> Option<Hit> {
    let a = d.norm_squared();
    let b = o.dot(&d);
    let c = o.norm_squared() - radius * radius;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / a;
    if t <= T_MIN || t >= t_max {
        return None;
    }
    Some(Hit {
        t,
        normal: (o + d * t) / radius,
    })
}

/// Capsule = the open cylinder around the segment, plus a sphere at each end.
#[inline]
fn intersect_capsule(
    ray: &Ray,
    a: Vector3<f64>,
    b: Vector3<f64>,
    radius: f64,
    t_max: f64,
) -> Option<Hit> {
    let axis = b - a;
    let len = axis.norm();
    let oa = ray.origin - a;
    let d = ray.dir;
    let mut best: Option<Hit> = None;
    let mut limit = t_max;
    if len > 1e-12 {
        let w = axis / len;
        let d_perp = d - w * d.dot(&w);
        let o_perp = oa - w * oa.dot(&w);
        let qa = d_perp.norm_squared();
        if qa > 0.0 {
            let qb = o_perp.dot(&d_perp);
            let qc = o_perp.norm_squared() - radius * radius;
            let disc = qb * qb - qa * qc;
            if disc >= 0.0 {
                let t = (-qb - disc.sqrt()) / qa;
                if t > T_MIN && t < limit {
                    let s = (oa + d * t).dot(&w);
                    if (0.0..=len).contains(&s) {
                        best = Some(Hit {
                            t,
                            normal: (o_perp + d_perp * t) / radius,
                        });
                        limit = t;
                    }
                }
            }
        }
    }
    for end in [a, b] {
        if let Some(hit) = intersect_sphere(ray.origin - end, d, radius, limit) {
            limit = hit.t;
            best = Some(hit);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_support_function_bounds_every_solid_tightly() {
        let solids = [
            Solid::yawed_box(
                Vector3::new(0.1, 0.2, 0.3),
                0.7,
                Vector3::new(0.05, 0.02, 0.1),
            ),
            Solid::Cylinder {
                center: Vector3::new(-0.2, 0.0, 0.1),
                world_to_local: Matrix3::identity(),
                radius: 0.03,
                half_height: 0.06,
            },
            Solid::Sphere {
                center: Vector3::new(0.0, 0.4, 0.0),
                radius: 0.04,
            },
            Solid::Capsule {
                a: Vector3::new(0.0, 0.0, 0.0),
                b: Vector3::new(0.1, -0.1, 0.2),
                radius: 0.02,
            },
        ];
        for (k, solid) in solids.iter().enumerate() {
            for d in [
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.3, -0.8, 0.5),
                Vector3::new(-0.2, 0.1, -1.0),
            ] {
                let n = d.normalize();
                let h = solid.support(n);
                let origin = n * 10.0;
                let (u, v) = {
                    let helper = if n.x.abs() < 0.9 {
                        Vector3::x()
                    } else {
                        Vector3::y()
                    };
                    let u = n.cross(&helper).normalize();
                    (u, n.cross(&u))
                };
                // Rays parallel to −n over a grid: the highest hit along n approaches the
                // support. A coarse pass finds where, a fine one around it measures it.
                let scan = |centre: (f64, f64), half: i32, step: f64| {
                    let mut best = (f64::NEG_INFINITY, centre);
                    for i in -half..=half {
                        for j in -half..=half {
                            let a = centre.0 + f64::from(i) * step;
                            let b = centre.1 + f64::from(j) * step;
                            let o = origin + u * a + v * b;
                            let ray = Ray { origin: o, dir: -n };
                            if let Some(hit) = solid.intersect(&ray, f64::INFINITY) {
                                let height = (o - n * hit.t).dot(&n);
                                if height > best.0 {
                                    best = (height, (a, b));
                                }
                            }
                        }
                    }
                    best
                };
                let (_, at) = scan((0.0, 0.0), 60, 0.01);
                let (best, _) = scan(at, 40, 0.0005);
                assert!(
                    h >= best - 1e-9,
                    "solid {k}: support {h} below a hit {best}"
                );
                assert!(h - best < 1e-3, "solid {k}: support {h} far above {best}");
            }
        }
    }

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray {
            origin: Vector3::from(o),
            dir: Vector3::from(d),
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn box_front_face_and_normal() {
        let s = Solid::yawed_box(Vector3::zeros(), 0.0, Vector3::new(0.5, 0.5, 0.5));
        let h = s
            .intersect(&ray([2.0, 0.0, 0.0], [-1.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 1.5));
        assert!((h.normal - Vector3::x()).norm() < 1e-12);
        // Non-unit directions scale t.
        let h = s
            .intersect(&ray([2.0, 0.0, 0.0], [-2.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 0.75));
        assert!(
            s.intersect(&ray([2.0, 0.6, 0.0], [-1.0, 0.0, 0.0]), f64::INFINITY)
                .is_none()
        );
        // From inside: nothing (outer faces only).
        assert!(
            s.intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), f64::INFINITY)
                .is_none()
        );
        // t_max prunes.
        assert!(
            s.intersect(&ray([2.0, 0.0, 0.0], [-1.0, 0.0, 0.0]), 1.0)
                .is_none()
        );
    }

    #[test]
    fn yawed_box_rotates_its_faces() {
        // 45° yaw: the corner points along +x at distance √2·0.5.
        let s = Solid::yawed_box(
            Vector3::zeros(),
            std::f64::consts::FRAC_PI_4,
            Vector3::new(0.5, 0.5, 0.5),
        );
        let h = s
            .intersect(&ray([2.0, 0.0, 0.1], [-1.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 2.0 - 0.5 * 2f64.sqrt()));
        let h = s
            .intersect(&ray([2.0, 0.1, 0.1], [-1.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        // The face hit has normal (cos 45°, −sin 45°, 0) or (cos, sin); y > 0 hits the +y-ish face.
        assert!(h.normal.x > 0.7 && h.normal.y > 0.7, "{:?}", h.normal);
        assert!(s.contains(Vector3::new(0.6, 0.0, 0.0)));
        assert!(!s.contains(Vector3::new(0.6, 0.6, 0.0)));
    }

    #[test]
    fn cylinder_side_and_caps() {
        let s = Solid::Cylinder {
            center: Vector3::new(0.0, 0.0, 1.0),
            world_to_local: Matrix3::identity(),
            radius: 0.5,
            half_height: 1.0,
        };
        let h = s
            .intersect(&ray([3.0, 0.0, 1.0], [-1.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 2.5) && (h.normal - Vector3::x()).norm() < 1e-12);
        let h = s
            .intersect(&ray([0.2, 0.0, 5.0], [0.0, 0.0, -1.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 3.0) && (h.normal - Vector3::z()).norm() < 1e-12);
        let h = s
            .intersect(&ray([0.2, 0.0, -5.0], [0.0, 0.0, 1.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 5.0) && (h.normal + Vector3::z()).norm() < 1e-12);
        // Passing over the top.
        assert!(
            s.intersect(&ray([3.0, 0.0, 2.1], [-1.0, 0.0, 0.0]), f64::INFINITY)
                .is_none()
        );
        // Lying along world x (local z = world x): the cap faces +x.
        let lying = Solid::Cylinder {
            center: Vector3::zeros(),
            world_to_local: Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0),
            radius: 0.5,
            half_height: 1.0,
        };
        let h = lying
            .intersect(&ray([3.0, 0.1, 0.0], [-1.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        assert!(
            close(h.t, 2.0) && (h.normal - Vector3::x()).norm() < 1e-12,
            "{h:?}"
        );
        // Slanted: enters through the top cap near its rim.
        let h = s
            .intersect(&ray([1.0, 0.0, 3.0], [-1.0, 0.0, -1.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 1.0) && h.normal.z == 1.0);
    }

    #[test]
    fn sphere_and_capsule() {
        let s = Solid::Sphere {
            center: Vector3::zeros(),
            radius: 1.0,
        };
        let h = s
            .intersect(&ray([0.0, 0.0, 3.0], [0.0, 0.0, -1.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 2.0) && (h.normal - Vector3::z()).norm() < 1e-12);
        let c = Solid::Capsule {
            a: Vector3::new(0.0, 0.0, 0.0),
            b: Vector3::new(0.0, 0.0, 1.0),
            radius: 0.1,
        };
        // Body.
        let h = c
            .intersect(&ray([1.0, 0.0, 0.5], [-1.0, 0.0, 0.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 0.9) && (h.normal - Vector3::x()).norm() < 1e-12);
        // End sphere from above.
        let h = c
            .intersect(&ray([0.0, 0.0, 2.0], [0.0, 0.0, -1.0]), f64::INFINITY)
            .unwrap();
        assert!(close(h.t, 0.9) && (h.normal - Vector3::z()).norm() < 1e-12);
        // Beside the rounded end: misses at the corner region.
        assert!(
            c.intersect(&ray([1.0, 0.0, 1.09], [-1.0, 0.0, 0.0]), 10.0)
                .is_some()
        );
        assert!(
            c.intersect(&ray([1.0, 0.09, 1.09], [-1.0, 0.0, 0.0]), 10.0)
                .is_none()
        );
        assert!(c.contains(Vector3::new(0.05, 0.0, 0.5)));
        assert!(!c.contains(Vector3::new(0.0, 0.0, 1.2)));
    }

    #[test]
    fn bounds_enclose_random_surface_hits() {
        let solids = [
            Solid::yawed_box(
                Vector3::new(0.1, 0.2, 0.3),
                0.7,
                Vector3::new(0.1, 0.2, 0.05),
            ),
            Solid::Cylinder {
                center: Vector3::new(0.0, 0.1, 0.2),
                world_to_local: Matrix3::identity(),
                radius: 0.1,
                half_height: 0.2,
            },
            Solid::Cylinder {
                center: Vector3::new(0.0, 0.1, 0.2),
                world_to_local: *nalgebra::Rotation3::from_euler_angles(0.3, 1.1, -0.4).matrix(),
                radius: 0.05,
                half_height: 0.2,
            },
            Solid::Capsule {
                a: Vector3::new(0.0, 0.0, 0.0),
                b: Vector3::new(0.3, 0.2, 0.1),
                radius: 0.05,
            },
        ];
        for s in &solids {
            let cs = s.bound_corners();
            let lo = cs
                .iter()
                .fold(Vector3::repeat(f64::INFINITY), |m, c| m.inf(c));
            let hi = cs
                .iter()
                .fold(Vector3::repeat(f64::NEG_INFINITY), |m, c| m.sup(c));
            for i in 0..200 {
                let a = i as f64 * 0.37;
                let dir = Vector3::new(a.cos(), a.sin(), (a * 0.3).sin() * 0.8);
                let origin = Vector3::new(0.1, 0.1, 0.2) - dir * 3.0;
                if let Some(h) = s.intersect(&Ray { origin, dir }, f64::INFINITY) {
                    let p = origin + dir * h.t;
                    assert!((0..3).all(|k| p[k] >= lo[k] - 1e-9 && p[k] <= hi[k] + 1e-9));
                    assert!((h.normal.norm() - 1.0).abs() < 1e-9);
                }
            }
        }
    }
}
