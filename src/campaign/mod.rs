//! The test campaign: the stages of the pipeline that produce and run test cases.
//!
//! `generate` is the first stage (`generate ──► test ──► select …`): it samples
//! candidate test scenes VLATest-style for the four tasks. `episode` runs a [`episode::Policy`]
//! in closed loop on a scene (7-D delta actions at 10 Hz, judged by the task checker), and
//! `expert` is a scripted, privileged policy that solves the tasks (an oracle and a source of
//! demonstrations). Test runs and coverage join them here.
//!
//! `campaign` sits above `sim` and `exec` in the layering: it may use every layer below,
//! and nothing below imports it.

pub mod camera;
pub mod client;
pub mod episode;
pub mod expert;
pub mod generate;
pub mod learned;
pub mod policies;
pub mod pool;
pub mod record;
pub mod selection;
pub mod trace;
pub mod vision;

pub use generate::{
    GENERATOR_VERSION, GenerateError, GenerateRequest, GeneratedScene, IndexEntry, IndexParams,
    MAX_COUNT, PoolIndex, Profile, ProfileRanges, check_request, generate, generate_case,
};
