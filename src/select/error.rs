//! Everything that can go wrong in a selection, each naming the file or data at fault.
//!
//! Detection lives here and in the loaders; rendering is the caller's (the CLI
//! goes through miette). Every variant carries what a user needs to fix the
//! input: the path, the row, the shape found and the shape expected.

use std::path::PathBuf;

use miette::Diagnostic;
use thiserror::Error;

/// A selection that could not be made, and why.
#[derive(Debug, Error, Diagnostic)]
pub enum SelectError {
    /// The file could not be opened, mapped or read.
    #[error("cannot read {}", path.display())]
    #[diagnostic(code(select::io))]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },

    /// The file is neither `.npy` nor safetensors, or its header is malformed.
    #[error("{} is not a valid {format} file: {reason}", path.display())]
    #[diagnostic(
        code(select::format),
        help("features are read from .npy (numpy.save) or .safetensors files")
    )]
    Format {
        /// The file.
        path: PathBuf,
        /// `npy`, `safetensors`, or `.npy or safetensors` when neither magic matched.
        format: &'static str,
        /// What is wrong with it.
        reason: String,
    },

    /// The header promises more data than the file holds.
    #[error(
        "{} is truncated: its header declares shape {shape:?} ({expected} bytes of data) but only {found} bytes follow",
        path.display()
    )]
    #[diagnostic(
        code(select::truncated),
        help("the file was probably cut short while being written or copied; write it again")
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// The declared shape.
        shape: Vec<usize>,
        /// Bytes the shape needs.
        expected: u64,
        /// Bytes present after the header.
        found: u64,
    },

    /// The file holds a tensor, but not the kind this input needs.
    #[error("{}: {problem}", path.display())]
    #[diagnostic(code(select::array))]
    Array {
        /// The file.
        path: PathBuf,
        /// What is wrong: dtype, dimensions, byte order, layout.
        problem: String,
        /// What to do about it.
        #[help]
        help: Option<String>,
    },

    /// A safetensors file holds several tensors and none was chosen, or the chosen one is missing.
    #[error("{}: {problem}; it holds {available}", path.display())]
    #[diagnostic(
        code(select::tensor),
        help("choose one with --tensor NAME (or --tensor ROLE=NAME for one input only)")
    )]
    Tensor {
        /// The file.
        path: PathBuf,
        /// "no tensor named `x`" or "several tensors and no --tensor".
        problem: String,
        /// The tensor names in the file, comma separated.
        available: String,
    },

    /// Two inputs that must have one row per sample do not.
    #[error("{first} has {first_rows} rows but {second} has {second_rows}")]
    #[diagnostic(
        code(select::rows),
        help("features and actions (or predictions) must describe the same samples, row for row")
    )]
    RowMismatch {
        /// The first input.
        first: String,
        /// Its row count.
        first_rows: usize,
        /// The second input.
        second: String,
        /// Its row count.
        second_rows: usize,
    },

    /// Two inputs that must share a width (feature or action dimension) do not.
    #[error("{first} has {what} {first_dim} but {second} has {second_dim}")]
    #[diagnostic(
        code(select::dims),
        help("training and candidate data must come from the same policy layer and action space")
    )]
    DimMismatch {
        /// `feature dimension` or `action dimension`.
        what: &'static str,
        /// The first input.
        first: String,
        /// Its width.
        first_dim: usize,
        /// The second input.
        second: String,
        /// Its width.
        second_dim: usize,
    },

    /// A row holds NaN or ±infinity.
    #[error("{name}, row {row}: value {value} at column {column} is not a finite number")]
    #[diagnostic(
        code(select::non_finite),
        help("remove or recompute that sample; distances to it are undefined")
    )]
    NonFinite {
        /// The input (a path when loaded from a file).
        name: String,
        /// Row, counted from 0.
        row: usize,
        /// Column, counted from 0.
        column: usize,
        /// The offending value.
        value: f64,
    },

    /// A feature row is all zeros, so its cosine distance is undefined.
    #[error(
        "{name}, row {row}: every feature is 0, so its cosine distance to anything is undefined"
    )]
    #[diagnostic(
        code(select::zero_row),
        help(
            "a zero latent usually means the policy did not run for that sample; drop or recompute it"
        )
    )]
    ZeroRow {
        /// The input.
        name: String,
        /// Row, counted from 0.
        row: usize,
    },

    /// A feature row is so large that f32 dot products could overflow.
    #[error("{name}, row {row}: its norm {norm:e} is too large for f32 arithmetic")]
    #[diagnostic(
        code(select::huge_row),
        help("rescale the features (cosine distance does not depend on the scale)")
    )]
    HugeRow {
        /// The input.
        name: String,
        /// Row, counted from 0.
        row: usize,
        /// Its Euclidean norm.
        norm: f64,
    },

    /// The budget cannot be met by the pool.
    #[error("budget {budget} {reason}")]
    #[diagnostic(
        code(select::budget),
        help(
            "give --budget as a count from 1 to the pool size ({pool}), or as a percentage such as 5%"
        )
    )]
    Budget {
        /// The budget as given.
        budget: String,
        /// The pool size.
        pool: usize,
        /// Why it does not fit.
        reason: String,
    },

    /// A hyper-parameter is out of its domain.
    #[error("invalid --{name} {value}: {reason}")]
    #[diagnostic(code(select::param))]
    Param {
        /// The parameter's command-line name.
        name: &'static str,
        /// The value given.
        value: String,
        /// Why it is invalid.
        reason: String,
    },
}
