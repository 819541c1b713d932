//! `vlamotor bench ...`: timings of the library's hot paths on this machine.

use clap::Subcommand;
use miette::Result;

use super::output::Outcome;
use super::render;

/// Subcommands of `vlamotor bench`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Frame time of the renderer (RGB + depth + segmentation).
    Render(render::BenchRenderArgs),
}

/// Run one `bench` subcommand.
pub fn run(command: BenchCommand) -> Result<Outcome> {
    match command {
        BenchCommand::Render(args) => render::bench(args),
    }
}
