//! Actions of the training samples and the policy's predictions for candidates.
//!
//! Discrete policies (RT-1-style action tokens) give one class per sample;
//! continuous ones (OpenVLA, π0) give a vector (or a flattened chunk). The two
//! are separate variants so that a class id is never mistaken for a coordinate.

use std::path::PathBuf;

use super::error::SelectError;

/// The values of an action set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActionValues<'a> {
    /// One class id per sample.
    Classes(&'a [i64]),
    /// One vector of `dim` values per sample, row-major.
    Vectors {
        /// Row-major values.
        values: &'a [f32],
        /// Values per sample.
        dim: usize,
    },
}

/// One action per sample, borrowed, with the name errors use for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actions<'a> {
    name: &'a str,
    values: ActionValues<'a>,
}

impl<'a> Actions<'a> {
    /// Discrete actions: one class id per sample.
    pub fn classes(name: &'a str, classes: &'a [i64]) -> Self {
        Actions {
            name,
            values: ActionValues::Classes(classes),
        }
    }

    /// Continuous actions: rows of `dim` finite values.
    pub fn vectors(name: &'a str, values: &'a [f32], dim: usize) -> Result<Self, SelectError> {
        if dim == 0 || !values.len().is_multiple_of(dim) {
            return Err(SelectError::Array {
                path: PathBuf::from(name),
                problem: format!("{} action values do not form rows of {dim}", values.len()),
                help: None,
            });
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(SelectError::NonFinite {
                name: name.to_string(),
                row: i / dim,
                column: i % dim,
                value: f64::from(values[i]),
            });
        }
        Ok(Actions {
            name,
            values: ActionValues::Vectors { values, dim },
        })
    }

    /// How errors name this action set.
    pub fn name(&self) -> &'a str {
        self.name
    }

    /// The values.
    pub fn values(&self) -> ActionValues<'a> {
        self.values
    }

    /// Number of samples.
    pub fn rows(&self) -> usize {
        match self.values {
            ActionValues::Classes(c) => c.len(),
            ActionValues::Vectors { values, dim } => values.len() / dim,
        }
    }

    /// Whether these are discrete classes.
    pub fn is_discrete(&self) -> bool {
        matches!(self.values, ActionValues::Classes(_))
    }

    /// Action vector `row` (continuous only).
    pub(crate) fn vector(&self, row: usize) -> Option<&'a [f32]> {
        match self.values {
            ActionValues::Vectors { values, dim } => values.get(row * dim..(row + 1) * dim),
            ActionValues::Classes(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vectors_are_validated() {
        let a = Actions::vectors("a.npy", &[0.0, 1.0, 2.0, 3.0], 2).unwrap();
        assert_eq!(a.rows(), 2);
        assert_eq!(a.vector(1), Some(&[2.0, 3.0][..]));
        assert!(Actions::vectors("a.npy", &[0.0; 3], 2).is_err());
        let err = Actions::vectors("a.npy", &[0.0, 1.0, f32::NAN, 3.0], 2).unwrap_err();
        assert!(
            matches!(
                err,
                SelectError::NonFinite {
                    row: 1,
                    column: 0,
                    ..
                }
            ),
            "{err}"
        );
        let c = Actions::classes("c.npy", &[4, 5]);
        assert!(c.is_discrete());
        assert_eq!(c.values(), ActionValues::Classes(&[4, 5]));
    }
}
