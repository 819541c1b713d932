//! Checking programs: the checker, the typestate it tracks, the JSON Schemas of the
//! program form, and the `vlm-check` pipeline from raw model text to a verdict.

pub mod checker;
pub mod input;
pub mod schema;
pub mod typestate;
pub mod vlm;

pub use checker::{
    CheckOptions, CheckReport, CheckedProgram, CheckedStep, ResolvedTask, check_program, check_text,
};
