//! Closed-form inverse kinematics of the Franka Panda with q7 as the free parameter
//! (the approach of He & Liu 2021, derived here from the joint origins).
//!
//! Derivation, in the frames of the URDF:
//! 1. With q7 fixed, the target fixes frame 6 entirely: `F6 = F7 · (O7 · Rz(q7))⁻¹`, where
//!    `F7 = target · tip_offset⁻¹`. Frame 6's origin coincides with frame 5's (`O5 = O6`).
//! 2. Joints 1–3 intersect at the shoulder point `S` (frame 2's origin), so `|S − O6|` depends
//!    on q4 alone: `|w(q4) − t5|² = K + A·cos q4 + B·sin q4`, where `w(q4)` is `S` in frame 4
//!    and `t5` is joint 5's origin in frame 4. Two solutions for q4.
//! 3. `S` seen from frame 6 (`p6`) obeys `R5o⁻¹ (w − t5) = Rz(q5) R6o Rz(q6) p6`. Rotation
//!    about z keeps the z component, which gives `a·cos q6 + b·sin q6 = c` (two solutions),
//!    then q5 from the angle between the xy components.
//! 4. The rotation of frame 3 follows; for the Panda it is `Rz(q1) Ry(q2) Rz(q3)`, a ZYZ
//!    Euler decomposition with two solutions (q2 and −q2).
//!
//! So each q7 gives up to 8 solutions (16 counting q6 ± 2π, since q6's range exceeds 2π−π).
//! [`PandaAnalytic::detect`] accepts a chain only if its joint origins are the Panda's; the
//! tip offset is free, so any tool on the flange works. Callers verify every solution with FK.

use nalgebra::{Point3, Rotation3, UnitQuaternion, Vector3};

use super::chain::{JointKind, JointLimits};
use super::{Pose, Robot};

use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Joint origins of the Panda (xyz, rpy), from franka_description.
const PANDA_ORIGINS: [([f64; 3], [f64; 3]); 7] = [
    ([0.0, 0.0, 0.333], [0.0, 0.0, 0.0]),
    ([0.0, 0.0, 0.0], [-FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.316, 0.0], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0825, 0.0, 0.0], [FRAC_PI_2, 0.0, 0.0]),
    ([-0.0825, 0.384, 0.0], [-FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.0, 0.0], [FRAC_PI_2, 0.0, 0.0]),
    ([0.088, 0.0, 0.0], [FRAC_PI_2, 0.0, 0.0]),
];

/// The closed-form solver for a chain with the Panda's kinematics.
#[derive(Debug, Clone)]
pub struct PandaAnalytic {
    origins: [Pose; 7],
    tip_inverse: Pose,
    shoulder: Point3<f64>,
    /// Shoulder point in frame 3 (independent of q3: it lies on joint 3's axis).
    shoulder_in_3: Point3<f64>,
    t5: Vector3<f64>,
    /// `|w(q4) − t5|² = k + a cos q4 + b sin q4`.
    k: f64,
    a: f64,
    b: f64,
    limits: [JointLimits; 7],
}

/// Angles θ with `a cos θ + b sin θ = c`, at most two.
fn solve_trig(a: f64, b: f64, c: f64) -> ([f64; 2], usize) {
    let r = a.hypot(b);
    if r < 1e-12 {
        return ([0.0; 2], 0);
    }
    let ratio = c / r;
    if ratio.abs() > 1.0 + 1e-10 {
        return ([0.0; 2], 0);
    }
    let phi = b.atan2(a);
    let d = ratio.clamp(-1.0, 1.0).acos();
    if d < 1e-12 {
        ([phi, 0.0], 1)
    } else {
        ([phi + d, phi - d], 2)
    }
}

/// Call `f` with every representative of `angle` (mod 2π) inside `limits`.
fn in_limits(angle: f64, limits: &JointLimits, mut f: impl FnMut(f64)) {
    let base = angle.rem_euclid(TAU); // [0, 2π)
    for k in -2..=1 {
        let v = base + k as f64 * TAU;
        if limits.contains(v, 0.0) {
            f(v);
        }
    }
}

fn rz(angle: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), angle)
}

impl PandaAnalytic {
    /// The solver, if `robot` has the Panda's joint origins and seven revolute z joints.
    pub fn detect(robot: &Robot) -> Option<PandaAnalytic> {
        let chain = robot.chain();
        if chain.dof() != 7 {
            return None;
        }
        let mut origins = [Pose::identity(); 7];
        for (i, (xyz, rpy)) in PANDA_ORIGINS.iter().enumerate() {
            let joint = &chain.joints[i];
            if joint.kind != JointKind::Revolute
                || (joint.axis.into_inner() - Vector3::z()).norm() > 1e-9
            {
                return None;
            }
            let expected = Pose::from_parts(
                Vector3::new(xyz[0], xyz[1], xyz[2]).into(),
                UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
            );
            let d = joint.origin.inverse() * expected;
            if d.translation.vector.norm() > 1e-6 || d.rotation.angle() > 1e-6 {
                return None;
            }
            origins[i] = joint.origin;
        }
        let shoulder = Point3::from((origins[0] * origins[1]).translation.vector);
        let shoulder_in_3 = origins[2].inverse() * Point3::origin();
        let t5 = origins[4].translation.vector;
        let mut limits = [chain.joints[0].limits; 7];
        for (i, l) in limits.iter_mut().enumerate() {
            *l = chain.joints[i].limits;
        }
        let mut solver = PandaAnalytic {
            origins,
            tip_inverse: chain.tip_offset.inverse(),
            shoulder,
            shoulder_in_3,
            t5,
            k: 0.0,
            a: 0.0,
            b: 0.0,
            limits,
        };
        let f = |q4: f64| (solver.w(q4) - solver.t5).norm_squared();
        let (f0, f90, f180) = (f(0.0), f(FRAC_PI_2), f(PI));
        solver.k = (f0 + f180) / 2.0;
        solver.a = (f0 - f180) / 2.0;
        solver.b = f90 - solver.k;
        Some(solver)
    }

    /// The shoulder point in frame 4 for joint 4 at `q4`.
    fn w(&self, q4: f64) -> Vector3<f64> {
        let f34 = self.origins[3].rotation.to_rotation_matrix() * rz(q4);
        let t34 = self.origins[3].translation.vector;
        f34.inverse() * (self.shoulder_in_3.coords - t34)
    }

    /// Every in-limit solution for the tip pose `target` with joint 7 at `q7`, appended to
    /// `out`. `q1_hint` picks q1 at the shoulder singularity (q2 = 0), where only q1 + q3 is
    /// determined.
    pub fn solve(&self, target: &Pose, q7: f64, q1_hint: f64, out: &mut Vec<[f64; 7]>) {
        if !self.limits[6].contains(q7, 0.0) {
            return;
        }
        let f7 = target * self.tip_inverse;
        let f6 = f7 * (self.origins[6] * Pose::rotation(Vector3::z() * q7)).inverse();
        let p6 = (f6.inverse() * self.shoulder).coords;
        let dist2 = p6.norm_squared();
        let r6 = f6.rotation.to_rotation_matrix();
        let r5o = self.origins[4].rotation.to_rotation_matrix();
        let r6o = self.origins[5].rotation.to_rotation_matrix();
        let r4o = self.origins[3].rotation.to_rotation_matrix();
        let row = r6o.matrix().row(2).transpose();

        let (q4s, n4) = solve_trig(self.a, self.b, dist2 - self.k);
        for &q4_raw in &q4s[..n4] {
            in_limits(q4_raw, &self.limits[3], |q4| {
                let m = r5o.inverse() * (self.w(q4) - self.t5);
                let alpha = row.x * p6.x + row.y * p6.y;
                let beta = row.y * p6.x - row.x * p6.y;
                let gamma = m.z - row.z * p6.z;
                let (q6s, n6) = solve_trig(alpha, beta, gamma);
                for &q6_raw in &q6s[..n6] {
                    in_limits(q6_raw, &self.limits[5], |q6| {
                        let u = r6o * rz(q6) * p6;
                        let q5_raw = m.y.atan2(m.x) - u.y.atan2(u.x);
                        in_limits(q5_raw, &self.limits[4], |q5| {
                            let r46 = r5o * rz(q5) * r6o * rz(q6);
                            let r3 = r6 * r46.inverse() * (r4o * rz(q4)).inverse();
                            let r = r3.matrix();
                            self.shoulder_solutions(r, q1_hint, |q1, q2, q3| {
                                out.push([q1, q2, q3, q4, q5, q6, q7]);
                            });
                        });
                    });
                }
            });
        }
    }

    /// ZYZ decomposition `R = Rz(q1) Ry(q2) Rz(q3)` into in-limit triples.
    fn shoulder_solutions(
        &self,
        r: &nalgebra::Matrix3<f64>,
        q1_hint: f64,
        mut f: impl FnMut(f64, f64, f64),
    ) {
        let c2 = r[(2, 2)].clamp(-1.0, 1.0);
        let s2 = (1.0 - c2 * c2).max(0.0).sqrt();
        let mut emit = |q1: f64, q2: f64, q3: f64| {
            in_limits(q1, &self.limits[0], |q1| {
                if self.limits[1].contains(q2, 0.0) {
                    in_limits(q3, &self.limits[2], |q3| f(q1, q2, q3));
                }
            });
        };
        if s2 < 1e-9 {
            // Shoulder singularity: joints 1 and 3 are aligned, only their sum is fixed.
            let sum = r[(1, 0)].atan2(r[(0, 0)]);
            let q2 = if c2 > 0.0 { 0.0 } else { PI };
            emit(q1_hint, q2, sum - q1_hint);
            return;
        }
        let q2 = s2.atan2(c2);
        emit(r[(1, 2)].atan2(r[(0, 2)]), q2, r[(2, 1)].atan2(-r[(2, 0)]));
        emit(
            (-r[(1, 2)]).atan2(-r[(0, 2)]),
            -q2,
            (-r[(2, 1)]).atan2(r[(2, 0)]),
        );
    }
}
