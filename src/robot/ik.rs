//! Inverse kinematics to a full 6-D tip pose.
//!
//! [`Ik::solve`] returns the solution nearest to the seed (the current configuration), found
//! by, in order:
//! 1. damped least squares (Levenberg–Marquardt with error-dependent damping, joint limits by
//!    clamping) from the seed itself, when the seed is already near the target — the case of
//!    a small corrective motion, where continuity with the current configuration matters;
//! 2. for the Panda, the closed-form solver of [`super::analytic`], sweeping the free joint 7
//!    outwards from the seed's value on a grid, keeping the in-limit solution nearest the seed;
//! 3. damped least squares from deterministic pseudo-random restarts (seeded by
//!    [`IkOptions::seed`]), for other robots or when the sweep found nothing.
//!
//! Every candidate is verified with forward kinematics against the tolerances. When nothing
//! qualifies, [`IkError::Unreachable`] carries the smallest residual seen, so callers can
//! tell "just out of reach" from "nowhere near".

use nalgebra::{Matrix6, Matrix6xX, Vector6};

use super::{JointConfig, Pose, Robot, RobotError};
use crate::rng::SplitMix64 as Rng;

/// Tolerances and effort limits of an IK query.
#[derive(Debug, Clone)]
pub struct IkOptions {
    /// Largest accepted position error of the tip, metres (default 1e-4).
    pub position_tolerance: f64,
    /// Largest accepted orientation error of the tip, radians (default 1e-3).
    pub orientation_tolerance: f64,
    /// Iterations of damped least squares per seed (default 100).
    pub max_iterations: usize,
    /// Random restarts of damped least squares after the seed and the analytic sweep.
    pub restarts: usize,
    /// Seed of the restart generator: the same query and seed give the same answer.
    pub seed: u64,
    /// Use the closed-form Panda solver when the robot has one (default true).
    pub use_analytic: bool,
    /// Grid step of the joint-7 sweep, radians.
    pub q7_step: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            max_iterations: 100,
            restarts: 48,
            seed: 0x5eed,
            use_analytic: true,
            q7_step: 0.1,
        }
    }
}

/// How a solution was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IkMethod {
    /// Damped least squares from the given seed.
    Seed,
    /// The closed-form Panda solver.
    Analytic,
    /// Damped least squares from a random restart.
    Restart,
}

/// A joint configuration reaching the target, with its residual.
#[derive(Debug, Clone)]
pub struct IkSolution {
    /// The joint positions, within limits.
    pub joints: JointConfig,
    /// Distance between the reached and the target tip position, metres.
    pub position_error: f64,
    /// Rotation angle between the reached and the target tip orientation, radians.
    pub orientation_error: f64,
    /// Which stage found it.
    pub method: IkMethod,
    /// Joint-space distance to the seed (Euclidean).
    pub distance_to_seed: f64,
}

/// The smallest error reached by a failed query.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Residual {
    /// Position error, metres.
    pub position: f64,
    /// Orientation error, radians.
    pub orientation: f64,
}

/// Why IK gave no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// No configuration within limits reaches the pose within tolerance.
    #[error(
        "no joint configuration reaches the pose (best residual {:.4} m, {:.4} rad)",
        residual.position, residual.orientation
    )]
    Unreachable {
        /// The best attempt's error.
        residual: Residual,
    },
    /// The target pose contains NaN or infinity.
    #[error("the target pose is not finite")]
    BadTarget,
    /// The seed configuration is malformed.
    #[error("bad seed configuration: {0}")]
    BadSeed(RobotError),
}

impl IkError {
    /// Stable error code for feedback and JSON output.
    pub fn code(&self) -> &'static str {
        match self {
            IkError::Unreachable { .. } => "ik-unreachable",
            IkError::BadTarget | IkError::BadSeed(_) => "bad-input",
        }
    }
}

/// Position and orientation error of `pose` w.r.t. `target`, as the 6-vector the solver
/// drives to zero (base frame): `[target.p − p; log(target.R · Rᵀ)]`.
fn pose_error(target: &Pose, pose: &Pose) -> Vector6<f64> {
    let dp = target.translation.vector - pose.translation.vector;
    let dr = (target.rotation * pose.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn split(e: &Vector6<f64>) -> (f64, f64) {
    (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
}

/// Whether a pose has only finite numbers.
pub fn pose_is_finite(p: &Pose) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

/// The IK solver for one robot.
#[derive(Debug, Clone, Copy)]
pub struct Ik<'a> {
    robot: &'a Robot,
}

impl<'a> Ik<'a> {
    /// A solver for `robot`.
    pub fn new(robot: &'a Robot) -> Self {
        Self { robot }
    }

    /// The solution nearest to `seed` that reaches `target` within the tolerances.
    pub fn solve(
        &self,
        target: &Pose,
        seed: &JointConfig,
        options: &IkOptions,
    ) -> Result<IkSolution, IkError> {
        let mut all = self.search(target, seed, options, 1)?;
        Ok(all.swap_remove(0))
    }

    /// Up to `max` distinct solutions, nearest to `seed` first (the planner picks the first
    /// collision-free one). Never empty on `Ok`.
    pub fn solutions(
        &self,
        target: &Pose,
        seed: &JointConfig,
        options: &IkOptions,
        max: usize,
    ) -> Result<Vec<IkSolution>, IkError> {
        self.search(target, seed, options, max.max(1))
    }

    fn search(
        &self,
        target: &Pose,
        seed: &JointConfig,
        options: &IkOptions,
        want: usize,
    ) -> Result<Vec<IkSolution>, IkError> {
        let robot = self.robot;
        if !pose_is_finite(target) {
            return Err(IkError::BadTarget);
        }
        if seed.len() != robot.dof() {
            return Err(IkError::BadSeed(RobotError::WrongDof {
                expected: robot.dof(),
                found: seed.len(),
            }));
        }
        if let Some((i, v)) = seed.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(IkError::BadSeed(RobotError::NotFinite {
                joint: robot.chain().joints[i].name.clone(),
                value: *v,
            }));
        }
        let seed_q: Vec<f64> = seed
            .iter()
            .zip(robot.limits())
            .map(|(v, l)| l.clamp(*v))
            .collect();
        let mut best_residual = Residual {
            position: f64::INFINITY,
            orientation: f64::INFINITY,
        };
        let mut found: Vec<IkSolution> = Vec::new();
        let mut numeric = Numeric::new(robot, options);

        // 1. Local solve from the seed when the seed is already close.
        let (sp, so) = split(&pose_error(target, &robot.fk_slice(&seed_q)));
        if sp < 0.15 && so < 0.6 {
            let mut q = seed_q.clone();
            let (ok, p, o) = numeric.run(target, &mut q, 40);
            note(&mut best_residual, p, o);
            if ok {
                push(&mut found, q, p, o, IkMethod::Seed, &seed_q);
            }
        }

        // 2. Closed-form sweep over q7 for the Panda; when the grid misses a narrow window of
        //    feasible q7 (joint limits close in), sweep again ten times finer.
        if options.use_analytic
            && let Some(analytic) = robot.analytic()
        {
            for step in [options.q7_step, options.q7_step / 10.0] {
                let sweep = Sweep {
                    analytic,
                    target,
                    seed: &seed_q,
                    step,
                    options,
                    want,
                };
                self.sweep(&sweep, &mut found, &mut best_residual);
                if !found.is_empty() {
                    break;
                }
            }
        }

        // 3. Random restarts.
        if found.is_empty() {
            let mut rng = Rng::new(options.seed);
            let mut q = vec![0.0; robot.dof()];
            for _ in 0..options.restarts {
                for (v, l) in q.iter_mut().zip(robot.limits()) {
                    *v = rng.uniform(l.lower, l.upper);
                }
                let (ok, p, o) = numeric.run(target, &mut q, options.max_iterations);
                note(&mut best_residual, p, o);
                if ok {
                    push(&mut found, q.clone(), p, o, IkMethod::Restart, &seed_q);
                    if found.len() >= want {
                        break;
                    }
                }
            }
        }

        if found.is_empty() {
            return Err(IkError::Unreachable {
                residual: best_residual,
            });
        }
        found.sort_by(|a, b| a.distance_to_seed.total_cmp(&b.distance_to_seed));
        // Drop near-duplicates (the seed solve and the sweep often find the same branch).
        let mut unique: Vec<IkSolution> = Vec::with_capacity(want);
        for s in found {
            if unique.iter().all(|u| (&u.joints - &s.joints).amax() > 1e-3) {
                unique.push(s);
                if unique.len() >= want {
                    break;
                }
            }
        }
        Ok(unique)
    }

    fn sweep(&self, sweep: &Sweep<'_>, found: &mut Vec<IkSolution>, best_residual: &mut Residual) {
        let Sweep {
            analytic,
            target,
            seed,
            step,
            options,
            want,
        } = *sweep;
        let robot = self.robot;
        let l7 = robot.limits()[6];
        let step = step.max(1e-4);
        let steps = ((l7.upper - l7.lower) / step).ceil() as i64 + 1;
        let mut raw: Vec<[f64; 7]> = Vec::with_capacity(16);
        let mut hits_since_first: Option<usize> = None;
        // Grid values nearest the seed's q7 first: 0, +1, −1, +2, −2, ...
        for k in 0..(2 * steps + 1) {
            let offset = if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) } as f64 * step;
            let q7 = seed[6] + offset;
            // Once one value has hits, a few more neighbours cover the nearby branch choices
            // (the distance to the seed varies smoothly with q7); further out cannot win often
            // enough to pay for the time.
            if let Some(n) = hits_since_first {
                let best = found
                    .iter()
                    .map(|s| s.distance_to_seed)
                    .fold(f64::INFINITY, f64::min);
                if n >= 8 && found.len() >= want || offset.abs() > best {
                    break;
                }
            }
            if !l7.contains(q7, 0.0) {
                continue;
            }
            raw.clear();
            analytic.solve(target, q7, seed[0], &mut raw);
            let before = found.len();
            for q in &raw {
                let (p, o) = split(&pose_error(target, &robot.fk_slice(q)));
                note(best_residual, p, o);
                if p <= options.position_tolerance && o <= options.orientation_tolerance {
                    push(found, q.to_vec(), p, o, IkMethod::Analytic, seed);
                }
            }
            if let Some(n) = hits_since_first.as_mut() {
                *n += 1;
            } else if found.len() > before {
                hits_since_first = Some(0);
            }
        }
    }
}

/// One pass of the q7 sweep: what to solve and on which grid.
#[derive(Clone, Copy)]
struct Sweep<'a> {
    analytic: &'a super::analytic::PandaAnalytic,
    target: &'a Pose,
    seed: &'a [f64],
    step: f64,
    options: &'a IkOptions,
    want: usize,
}

fn note(best: &mut Residual, p: f64, o: f64) {
    if p + o < best.position + best.orientation {
        *best = Residual {
            position: p,
            orientation: o,
        };
    }
}

fn push(found: &mut Vec<IkSolution>, q: Vec<f64>, p: f64, o: f64, method: IkMethod, seed: &[f64]) {
    let distance_to_seed = q
        .iter()
        .zip(seed)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    found.push(IkSolution {
        joints: JointConfig::from_vec(q),
        position_error: p,
        orientation_error: o,
        method,
        distance_to_seed,
    });
}

/// Damped least squares with a reusable Jacobian buffer.
struct Numeric<'a> {
    robot: &'a Robot,
    options: &'a IkOptions,
    jac: Matrix6xX<f64>,
    trial: Vec<f64>,
}

impl<'a> Numeric<'a> {
    fn new(robot: &'a Robot, options: &'a IkOptions) -> Self {
        Self {
            robot,
            options,
            jac: Matrix6xX::zeros(robot.dof()),
            trial: vec![0.0; robot.dof()],
        }
    }

    /// Iterate from `q` (updated in place); returns (converged, position error, orientation
    /// error) of the final `q`.
    fn run(&mut self, target: &Pose, q: &mut [f64], iterations: usize) -> (bool, f64, f64) {
        let robot = self.robot;
        let n = robot.dof();
        let limits = robot.limits();
        let pose = robot.fk_jacobian_into(q, &mut self.jac);
        let mut e = pose_error(target, &pose);
        let mut cost = e.norm_squared();
        // Levenberg–Marquardt multiplier on the error-dependent damping (Sugihara 2011):
        // large errors damp strongly, so far-away steps stay short; near the solution the
        // damping vanishes and convergence is quadratic.
        let mut mu = 1.0;
        for _ in 0..iterations {
            let (p, o) = split(&e);
            if p <= self.options.position_tolerance && o <= self.options.orientation_tolerance {
                return (true, p, o);
            }
            let jjt: Matrix6<f64> = &self.jac * self.jac.transpose();
            let lambda = mu * 0.5 * cost + 1e-9;
            let Some(chol) = (jjt + Matrix6::identity() * lambda).cholesky() else {
                mu *= 10.0;
                continue;
            };
            let y = chol.solve(&e);
            let dq = self.jac.transpose() * y;
            let biggest = dq.amax();
            let scale = if biggest > 0.4 { 0.4 / biggest } else { 1.0 };
            for i in 0..n {
                self.trial[i] = limits[i].clamp(q[i] + dq[i] * scale);
            }
            let trial_pose = robot.fk_slice(&self.trial);
            let te = pose_error(target, &trial_pose);
            let tcost = te.norm_squared();
            if tcost < cost {
                q.copy_from_slice(&self.trial);
                let pose = robot.fk_jacobian_into(q, &mut self.jac);
                e = pose_error(target, &pose);
                cost = e.norm_squared();
                mu = (mu * 0.3).max(1e-3);
            } else {
                mu *= 8.0;
                if mu > 1e8 {
                    break; // stuck (usually against a joint limit)
                }
            }
        }
        let (p, o) = split(&e);
        (
            p <= self.options.position_tolerance && o <= self.options.orientation_tolerance,
            p,
            o,
        )
    }
}
