//! Time parameterisation: a joint path timed within velocity and acceleration limits.
//!
//! Each segment between two waypoints is a straight line in joint space, travelled with a
//! trapezoidal (or triangular) speed profile of the path parameter s ∈ [0, 1], at rest at
//! both ends. Scaling s rather than each joint keeps every joint synchronised, so the arm
//! stays exactly on the checked straight segment — the collision check of the path holds
//! for the timed motion too. The segment's speed and acceleration on s are the largest that
//! keep every joint within its limits: `ṡ ≤ min vᵢ/|Δqᵢ|`, `s̈ ≤ min aᵢ/|Δqᵢ|`, so the
//! profile is time-optimal for a rest-to-rest straight segment.

use crate::robot::{JointConfig, JointLimits};

/// Position and velocity at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryPoint {
    /// Joint positions.
    pub q: JointConfig,
    /// Joint velocities, per second.
    pub qd: JointConfig,
    /// Joint accelerations, per second squared.
    pub qdd: JointConfig,
}

#[derive(Debug, Clone)]
struct Segment {
    start: f64,
    /// Acceleration phase duration.
    ta: f64,
    /// Constant-speed phase duration.
    tc: f64,
    /// Peak ṡ.
    v: f64,
    /// s̈ during acceleration.
    a: f64,
}

impl Segment {
    fn duration(&self) -> f64 {
        2.0 * self.ta + self.tc
    }

    /// (s, ṡ, s̈) at local time `t`.
    fn eval(&self, t: f64) -> (f64, f64, f64) {
        let total = self.duration();
        if total <= 0.0 {
            return (1.0, 0.0, 0.0);
        }
        let t = t.clamp(0.0, total);
        if t < self.ta {
            (0.5 * self.a * t * t, self.a * t, self.a)
        } else if t < self.ta + self.tc {
            (
                0.5 * self.a * self.ta * self.ta + self.v * (t - self.ta),
                self.v,
                0.0,
            )
        } else {
            let r = total - t;
            (1.0 - 0.5 * self.a * r * r, self.a * r, -self.a)
        }
    }
}

/// A timed joint trajectory through waypoints, at rest at each waypoint.
#[derive(Debug, Clone)]
pub struct Trajectory {
    waypoints: Vec<JointConfig>,
    segments: Vec<Segment>,
    duration: f64,
}

impl Trajectory {
    /// Time `path` within `limits`, using at most `speed` (0, 1] of each limit.
    pub fn from_path(path: &[JointConfig], limits: &[JointLimits], speed: f64) -> Trajectory {
        let speed = if speed.is_finite() && speed > 0.0 {
            speed.min(1.0)
        } else {
            1.0
        };
        let mut segments = Vec::with_capacity(path.len().saturating_sub(1));
        let mut t = 0.0;
        for w in path.windows(2) {
            let mut vmax = f64::INFINITY;
            let mut amax = f64::INFINITY;
            for (i, l) in limits.iter().enumerate().take(w[0].len()) {
                let d = (w[1][i] - w[0][i]).abs();
                if d > 1e-12 {
                    vmax = vmax.min(l.velocity * speed / d);
                    amax = amax.min(l.acceleration * speed / d);
                }
            }
            let segment = if !vmax.is_finite() || !amax.is_finite() {
                Segment {
                    start: t,
                    ta: 0.0,
                    tc: 0.0,
                    v: 0.0,
                    a: 0.0,
                }
            } else if vmax * vmax / amax <= 1.0 {
                // Trapezoid: reach vmax, cruise, brake.
                let ta = vmax / amax;
                let tc = (1.0 - vmax * vmax / amax) / vmax;
                Segment {
                    start: t,
                    ta,
                    tc,
                    v: vmax,
                    a: amax,
                }
            } else {
                // Triangle: the segment is too short to reach vmax.
                let ta = (1.0 / amax).sqrt();
                Segment {
                    start: t,
                    ta,
                    tc: 0.0,
                    v: amax * ta,
                    a: amax,
                }
            };
            t += segment.duration();
            segments.push(segment);
        }
        Trajectory {
            waypoints: path.to_vec(),
            segments,
            duration: t,
        }
    }

    /// Total duration, seconds.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The waypoints the trajectory stops at.
    pub fn waypoints(&self) -> &[JointConfig] {
        &self.waypoints
    }

    /// Arrival time at each waypoint (the first is 0).
    pub fn waypoint_times(&self) -> Vec<f64> {
        let mut times = vec![0.0];
        times.extend(self.segments.iter().map(|s| s.start + s.duration()));
        times.truncate(self.waypoints.len());
        times
    }

    /// Position, velocity and acceleration at time `t` (clamped to `[0, duration]`).
    pub fn sample(&self, t: f64) -> TrajectoryPoint {
        let dof = self.waypoints.first().map_or(0, |w| w.len());
        let zero = JointConfig::zeros(dof);
        if self.segments.is_empty() {
            return TrajectoryPoint {
                q: self
                    .waypoints
                    .first()
                    .cloned()
                    .unwrap_or_else(|| zero.clone()),
                qd: zero.clone(),
                qdd: zero,
            };
        }
        let t = if t.is_finite() {
            t.clamp(0.0, self.duration)
        } else {
            0.0
        };
        // Segments are few (a smoothed path has a handful): a linear scan is fine.
        let k = self
            .segments
            .iter()
            .rposition(|s| s.start <= t)
            .unwrap_or(0);
        let seg = &self.segments[k];
        let (s, sd, sdd) = seg.eval(t - seg.start);
        let delta = &self.waypoints[k + 1] - &self.waypoints[k];
        TrajectoryPoint {
            q: &self.waypoints[k] + &delta * s,
            qd: &delta * sd,
            qdd: &delta * sdd,
        }
    }
}
