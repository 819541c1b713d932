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
    /// Lighting factor range, sampled uniformly (VLATest: [1/20, 20]).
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
}

impl Perturbation {
    /// Draw a perturbation: each value independently uniform in its range.
    pub fn sample(seed: u64, ranges: &PerturbationRanges) -> Perturbation {
        let mut rng = SplitMix64::new(seed);
        let (lo, hi) = ranges.lighting_scale;
        let lighting_scale = rng.uniform(lo, hi);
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
    }

    #[test]
    fn splitmix_reference_values() {
        // First outputs for seed 0 (published with the algorithm).
        let mut g = SplitMix64::new(0);
        assert_eq!(g.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(g.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }
}
