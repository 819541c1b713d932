//! The repair agent: failure abstraction, planners (the built-in one and a VLM client), and
//! the repair loop that checks, grounds and simulates their programs until one succeeds.
//!
//! `agent` sits on top of `exec` and `campaign`: it reads run records and traces, runs
//! programs with `exec::run`, and replays repaired trajectories through
//! `campaign::episode`. Nothing below imports it, and it knows nothing of the terminal.

pub mod abstraction;
pub mod builtin;
pub mod folder;
pub mod openai;
pub mod planner;
pub mod prompts;
pub mod repair;
pub mod summary;
pub mod trajectory;
pub mod vlm;
