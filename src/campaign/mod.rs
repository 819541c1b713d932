//! The test campaign: the stages of the pipeline that produce and run test cases.
//!
//! `generate` is the first stage (`generate ──► test ──► select …`, DESIGN.md): it samples
//! candidate test scenes VLATest-style for the four tasks. Policies, test runs and coverage
//! join it here. `campaign` sits above `sim` and `exec` in the layering: it may use every
//! layer below, and nothing below imports it.

pub mod generate;

pub use generate::{
    GENERATOR_VERSION, GenerateError, GenerateRequest, GeneratedScene, IndexEntry, IndexParams,
    MAX_COUNT, PoolIndex, Profile, ProfileRanges, check_request, generate, generate_case,
};
