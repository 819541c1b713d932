//! `vlamotor bench ...`: timings of the hot paths on seeded synthetic data.

use clap::Subcommand;
use miette::Result;

use super::bench_select;
use super::output::Outcome;

/// Subcommands of `vlamotor bench`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Exact nearest-neighbour search and test selection on random latents.
    Select(bench_select::BenchSelectArgs),
}

/// Run one `bench` subcommand.
pub fn run(command: BenchCommand) -> Result<Outcome> {
    match command {
        BenchCommand::Select(args) => bench_select::run(args),
    }
}
