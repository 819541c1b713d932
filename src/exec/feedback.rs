//! Runtime feedback for a VLM: the error signal of the first failure.

use serde::Serialize;

/// What went wrong at run time; spelled and explained with the diagnostic codes.
pub use crate::diag::ErrorKind;

/// The error signal: kind, 1-based step, a sentence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorSignal {
    /// What went wrong.
    pub kind: ErrorKind,
    /// The 1-based step.
    pub step: usize,
    /// One sentence for the model.
    pub message: String,
}
