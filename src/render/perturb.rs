//! VLATest's image perturbations as parameters, and a seeded sampler for them.
//!
//! VLATest varies lighting intensity by a factor in [1/20, 20] and jitters the camera by up
//! to ±5 cm and ±5°. Here a [`Perturbation`] is plain data, so a test case records exactly
//! what was applied; [`Perturbation::sample`] draws one from a seed with a small PRNG of
//! our own (SplitMix64), so the same seed gives the same images on every machine.

use crate::rng::SplitMix64;
use serde::{Deserialize, Serialize};

/// A rigid jitter of the camera, in the camera's own frame (x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct CameraPerturbation {
    /// Translation of the optical centre in metres, along the camera's x, y, z.
    pub shift: [f64; 3],
    /// Rotation in degrees about the camera's x (tilt), y (pan) and z (roll) axes,
    /// applied in that order (nalgebra's roll–pitch–yaw convention on the camera frame).
    pub rotation_deg: [f64; 3],
}

/// Everything VLATest perturbs in an image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Perturbation {
    /// Factor on the scene's lighting intensity.
    pub lighting_scale: f64,
    /// Camera jitter.
    pub camera: CameraPerturbation,
}

impl Default for Perturbation {
    fn default() -> Self {
        Perturbation {
            lighting_scale: 1.0,
            camera: CameraPerturbation::default(),
        }
    }
}

/// The ranges [`Perturbation::sample`] draws from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerturbationRanges {
    /// Lighting factor range, sampled log-uniformly (VLATest: [1/20, 20]): as many cases
    /// darker than the default as brighter, where a uniform factor (median about 10)
    /// would make nearly every case a very bright one.
    pub lighting_scale: (f64, f64),
    /// Largest shift per camera axis, metres (VLATest: 0.05).
    pub max_shift: f64,
    /// Largest rotation per camera axis, degrees (VLATest: 5).
    pub max_rotation_deg: f64,
}

impl PerturbationRanges {
    /// VLATest's ranges.
    pub const VLATEST: PerturbationRanges = PerturbationRanges {
        lighting_scale: (1.0 / 20.0, 20.0),
        max_shift: 0.05,
        max_rotation_deg: 5.0,
    };

    /// No perturbation: the default lighting and camera.
    pub const NONE: PerturbationRanges = PerturbationRanges {
        lighting_scale: (1.0, 1.0),
        max_shift: 0.0,
        max_rotation_deg: 0.0,
    };
}

impl Perturbation {
    /// Draw a perturbation: the lighting factor log-uniform in its range, every other
    /// value independently uniform in its own.
    pub fn sample(seed: u64, ranges: &PerturbationRanges) -> Perturbation {
        let mut rng = SplitMix64::new(seed);
        let (lo, hi) = ranges.lighting_scale;
        // One draw either way, so the camera's draws stay where they were.
        let lighting_scale = if lo > 0.0 && hi > lo {
            rng.uniform(lo.ln(), hi.ln()).exp().clamp(lo, hi)
        } else {
            rng.uniform(lo, hi)
        };
        let mut sym = |m: f64| rng.uniform(-m, m);
        let shift = [
            sym(ranges.max_shift),
            sym(ranges.max_shift),
            sym(ranges.max_shift),
        ];
        let rotation_deg = [
            sym(ranges.max_rotation_deg),
            sym(ranges.max_rotation_deg),
            sym(ranges.max_rotation_deg),
        ];
        Perturbation {
            lighting_scale,
            camera: CameraPerturbation {
                shift,
                rotation_deg,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_perturbation_within_ranges() {
        let r = PerturbationRanges::VLATEST;
        assert_eq!(Perturbation::sample(7, &r), Perturbation::sample(7, &r));
        assert_ne!(Perturbation::sample(7, &r), Perturbation::sample(8, &r));
        for seed in 0..500 {
            let p = Perturbation::sample(seed, &r);
            assert!((0.05..=20.0).contains(&p.lighting_scale));
            assert!(p.camera.shift.iter().all(|s| s.abs() <= 0.05));
            assert!(p.camera.rotation_deg.iter().all(|s| s.abs() <= 5.0));
        }
        // Log-uniform: about half the cases darker than the default, a quarter beyond ×4.5.
        let factors: Vec<f64> = (0..2000)
            .map(|seed| Perturbation::sample(seed, &r).lighting_scale)
            .collect();
        let share = |f: &dyn Fn(f64) -> bool| {
            factors.iter().filter(|&&x| f(x)).count() as f64 / factors.len() as f64
        };
        assert!((share(&|x| x < 1.0) - 0.5).abs() < 0.04);
        assert!((share(&|x| x > 20f64.sqrt() * 1.0) - 0.25).abs() < 0.04);
        // A fixed range stays fixed.
        assert_eq!(
            Perturbation::sample(3, &PerturbationRanges::NONE),
            Perturbation::default()
        );
    }

    #[test]
    fn splitmix_reference_values() {
        // First outputs for seed 0 (published with the algorithm).
        let mut g = SplitMix64::new(0);
        assert_eq!(g.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(g.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }
}
