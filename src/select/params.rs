//! Hyper-parameters of the selection, the budget, and their validation.
//!
//! Every number the algorithm depends on is explicit here, with a default and a
//! check, so a selection can be reproduced from its `params` block alone (DATIS
//! matches its budgets by float equality; we never do).

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use super::error::SelectError;

/// Hyper-parameters of Algorithm 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Params {
    /// Temperature τ of the neighbour weights `w = exp(−d/τ)`; must be > 0.
    pub tau: f64,
    /// K_T: nearest training samples per candidate; 1 ≤ K_T ≤ N_train.
    pub k_train: usize,
    /// K_R: nearest neighbours inside D'_s summed into the redundancy R; ≥ 1.
    /// Clamped to |D'_s| − 1 when the budget is smaller (reported as used).
    pub k_redundancy: usize,
    /// Bandwidth γ of the action kernel `exp(−‖â − a‖²/γ)` (continuous actions); > 0.
    pub gamma: f64,
    /// ε in `U = −log(S + ε)` (continuous) and the floor of p_ĉ (discrete); > 0.
    pub epsilon: f64,
    /// How much of D'_s the refinement may remove.
    pub refine: RefineStrength,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            tau: 0.1,
            k_train: 100,
            k_redundancy: 10,
            gamma: 1.0,
            epsilon: 1e-6,
            refine: RefineStrength::Auto,
        }
    }
}

impl Params {
    /// Check every parameter on its own (limits that depend on the data are
    /// checked by [`super::select`]).
    pub fn validate(&self) -> Result<(), SelectError> {
        positive("tau", self.tau)?;
        positive("gamma", self.gamma)?;
        positive("epsilon", self.epsilon)?;
        if self.k_train == 0 {
            return Err(param("k-train", "0", "needs at least one neighbour"));
        }
        if self.k_redundancy == 0 {
            return Err(param("k-redundancy", "0", "needs at least one neighbour"));
        }
        if u32::try_from(self.k_train).is_err() {
            return Err(param(
                "k-train",
                self.k_train,
                "is larger than any training set",
            ));
        }
        if let RefineStrength::Fixed(rho) = self.refine
            && !(0.0..=1.0).contains(&rho)
        {
            return Err(param("refine-strength", rho, "must lie in 0..=1"));
        }
        Ok(())
    }
}

fn positive(name: &'static str, value: f64) -> Result<(), SelectError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(param(name, value, "must be a finite number greater than 0"))
    }
}

fn param(name: &'static str, value: impl fmt::Display, reason: &str) -> SelectError {
    SelectError::Param {
        name,
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

/// How strongly the refinement thins out D'_s: the largest fraction ρ of its
/// members that may be replaced by fill candidates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum RefineStrength {
    /// ρ from the budget fraction (see [`RefineStrength::resolve`]).
    #[default]
    Auto,
    /// A fixed ρ in `0..=1` (for ablations; 0 turns the refinement off).
    Fixed(f64),
}

/// ρ at budgets of at most 1 % of the pool.
const RHO_SMALL_BUDGET: f64 = 0.3;
/// ρ at budgets of at least 10 % of the pool.
const RHO_LARGE_BUDGET: f64 = 0.1;

impl RefineStrength {
    /// ρ for a budget of `budget` out of `pool` candidates.
    ///
    /// `Auto` is 0.3 up to 1 % of the pool, 0.1 from 10 %, and log-linear in
    /// between: at small budgets the fill candidates (ranks β..1.3β) are still
    /// among the most uncertain of the pool, so trading a little uncertainty for
    /// coverage is cheap and every wasted near-duplicate is a large share of the
    /// budget; at large budgets the fill comes from deep in the ranking and the
    /// top set is already spread out by its size.
    pub fn resolve(self, budget: usize, pool: usize) -> f64 {
        match self {
            RefineStrength::Fixed(rho) => rho,
            RefineStrength::Auto => {
                if pool == 0 {
                    return RHO_SMALL_BUDGET;
                }
                let fraction = budget as f64 / pool as f64;
                let decades = (fraction / 0.01).log10().clamp(0.0, 1.0);
                RHO_SMALL_BUDGET - (RHO_SMALL_BUDGET - RHO_LARGE_BUDGET) * decades
            }
        }
    }
}

impl FromStr for RefineStrength {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("auto") {
            return Ok(RefineStrength::Auto);
        }
        match s.parse::<f64>() {
            Ok(rho) if (0.0..=1.0).contains(&rho) => Ok(RefineStrength::Fixed(rho)),
            _ => Err(format!("`{s}` is not `auto` or a fraction in 0..=1")),
        }
    }
}

impl fmt::Display for RefineStrength {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RefineStrength::Auto => f.write_str("auto"),
            RefineStrength::Fixed(rho) => write!(f, "{rho}"),
        }
    }
}

impl Serialize for RefineStrength {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            RefineStrength::Auto => serializer.serialize_str("auto"),
            RefineStrength::Fixed(rho) => serializer.serialize_f64(*rho),
        }
    }
}

/// Written as `"auto"` or as the number ρ, as `--refine-strength` takes it.
impl schemars::JsonSchema for RefineStrength {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "RefineStrength".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": "ρ: `auto` (from the budget fraction) or a fixed fraction in 0..=1.",
            "oneOf": [
                { "const": "auto" },
                { "type": "number", "minimum": 0.0, "maximum": 1.0 }
            ]
        })
    }
}

/// The test budget β: a count, or a percentage of the candidate pool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// Exactly this many tests.
    Count(usize),
    /// This percentage of the pool, rounded to the nearest count.
    Percent(f64),
}

impl Budget {
    /// β for a pool of `pool` candidates; an error if it is 0 or larger than the pool.
    pub fn resolve(self, pool: usize) -> Result<usize, SelectError> {
        let beta = match self {
            Budget::Count(n) => n,
            Budget::Percent(p) => {
                // Percent × pool / 100 in f64 is exact for every realistic pool;
                // rounding (not ceil) keeps 5 % of 2000 at 100, not 101.
                let exact = p * pool as f64 / 100.0;
                exact.round() as usize
            }
        };
        if beta == 0 {
            return Err(SelectError::Budget {
                budget: self.to_string(),
                pool,
                reason: "selects no test".to_string(),
            });
        }
        if beta > pool {
            return Err(SelectError::Budget {
                budget: self.to_string(),
                pool,
                reason: format!("asks for {beta} tests from a pool of {pool}"),
            });
        }
        Ok(beta)
    }
}

impl FromStr for Budget {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        if let Some(number) = s.strip_suffix('%') {
            return match number.trim().parse::<f64>() {
                Ok(p) if p.is_finite() && p > 0.0 && p <= 100.0 => Ok(Budget::Percent(p)),
                _ => Err(format!("`{s}` is not a percentage in (0, 100]")),
            };
        }
        match s.parse::<usize>() {
            Ok(n) => Ok(Budget::Count(n)),
            Err(_) => Err(format!(
                "`{s}` is not a budget: write a count (100) or a percentage of the pool (5%)"
            )),
        }
    }
}

impl fmt::Display for Budget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Budget::Count(n) => write!(f, "{n}"),
            Budget::Percent(p) => write!(f, "{p}%"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_parses_counts_and_percentages() {
        assert_eq!("100".parse::<Budget>(), Ok(Budget::Count(100)));
        assert_eq!("5%".parse::<Budget>(), Ok(Budget::Percent(5.0)));
        assert_eq!(" 2.5 %".parse::<Budget>(), Ok(Budget::Percent(2.5)));
        assert!("0.05".parse::<Budget>().is_err());
        assert!("0%".parse::<Budget>().is_err());
        assert!("101%".parse::<Budget>().is_err());
        assert!("-3".parse::<Budget>().is_err());
    }

    #[test]
    fn budget_resolves_without_float_surprises() {
        assert_eq!(Budget::Percent(5.0).resolve(2000).ok(), Some(100));
        assert_eq!(Budget::Percent(1.0).resolve(1200).ok(), Some(12));
        assert_eq!(Budget::Percent(0.7).resolve(1000).ok(), Some(7));
        assert_eq!(Budget::Count(3).resolve(3).ok(), Some(3));
        assert!(Budget::Count(4).resolve(3).is_err());
        assert!(Budget::Count(0).resolve(3).is_err());
        assert!(Budget::Percent(0.01).resolve(10).is_err());
    }

    #[test]
    fn auto_strength_is_log_linear_between_one_and_ten_percent() {
        let rho = |b, n| RefineStrength::Auto.resolve(b, n);
        assert!((rho(1, 1000) - 0.3).abs() < 1e-12);
        assert!((rho(10, 1000) - 0.3).abs() < 1e-12);
        assert!((rho(100, 1000) - 0.1).abs() < 1e-12);
        assert!((rho(500, 1000) - 0.1).abs() < 1e-12);
        // √10 % is half a decade: halfway between 0.3 and 0.1.
        let half = RefineStrength::Auto.resolve(316_228, 10_000_000);
        assert!((half - 0.2).abs() < 1e-4, "{half}");
        assert_eq!(RefineStrength::Fixed(0.0).resolve(1, 10), 0.0);
    }

    #[test]
    fn params_validation_names_the_parameter() {
        assert!(Params::default().validate().is_ok());
        let bad = Params {
            tau: 0.0,
            ..Params::default()
        };
        let message = bad.validate().map(|_| ()).unwrap_err().to_string();
        assert!(message.contains("--tau"), "{message}");
        let bad = Params {
            gamma: f64::NAN,
            ..Params::default()
        };
        assert!(bad.validate().is_err());
        let bad = Params {
            k_train: 0,
            ..Params::default()
        };
        assert!(bad.validate().is_err());
        let bad = Params {
            refine: RefineStrength::Fixed(1.5),
            ..Params::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn refine_strength_parses() {
        assert_eq!("auto".parse(), Ok(RefineStrength::Auto));
        assert_eq!("0.25".parse(), Ok(RefineStrength::Fixed(0.25)));
        assert!("2".parse::<RefineStrength>().is_err());
    }
}
