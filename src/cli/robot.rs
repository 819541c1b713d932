//! `vlamotor robot ...`: kinematics for people debugging a scene.

use clap::Subcommand;
use miette::Result;

use super::output::Outcome;

/// Subcommands of `vlamotor robot`.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {}

/// Run one `robot` subcommand.
pub fn run(command: RobotCommand) -> Result<Outcome> {
    match command {}
}
