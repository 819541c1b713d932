//! vlamotor: test, select, repair and export for Vision-Language-Action robot policies.
//!
//! Layers, bottom first (a module imports only from layers below it):
//! [`task`] and [`scene`] (vocabulary and data), then the language ([`lang`], [`skills`],
//! [`check`]), the robot substrate ([`robot`], [`motion`]), and what stands on them.
//! See ARCHITECTURE.md for the map.

// `diag::Diagnostic` is the error of cold checking paths (a few hundred bytes); boxing it
// in every `Result` would only add noise.
#![allow(clippy::result_large_err)]

pub mod agent;
pub mod build_info;
pub mod campaign;
pub mod check;
pub mod diag;
pub mod exec;
pub mod export;
pub mod formats;
pub mod fsio;
pub mod lang;
pub mod motion;
pub mod net;
pub mod pipeline;
pub mod render;
pub mod report;
pub mod rng;
pub mod robot;
pub mod scene;
pub mod select;
pub mod sim;
pub mod skills;
pub mod snapshot;
pub mod task;
