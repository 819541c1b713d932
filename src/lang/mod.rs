//! The Repair language: syntax tree, DSL parser, declarations, JSON form, printer, and
//! the lenient extraction of programs from raw VLM text.
//!
//! `lang` knows nothing of robots or skills' meaning: it turns text into trees (with
//! spans or JSON Pointers) and trees back into text.

pub mod ast;
pub mod decl;
pub mod json;
pub mod lenient;
pub mod parser;
pub mod printer;
pub mod units;

pub use ast::{Form, Program};
pub use parser::{Parsed, parse_program, parse_program_at};
