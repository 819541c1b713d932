//! Argument definitions shared by all subcommands, and one module per command group.

pub mod bench;
pub mod bench_select;
pub mod output;
pub mod robot;
pub mod select;

use clap::{Parser, Subcommand, ValueEnum};

/// Test, select, repair and export for Vision-Language-Action robot policies.
#[derive(Debug, Parser)]
#[command(name = "vlamotor", version, about, long_about = None)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Every subcommand of `vlamotor`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Forward and inverse kinematics of the robot, for debugging a scene.
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// Choose the test budget from a candidate pool by distance-aware uncertainty.
    Select(select::SelectArgs),
    /// Time the hot paths on seeded synthetic data.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// How a command that prints data renders it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum Format {
    /// For people: aligned text, colours when the terminal allows.
    #[default]
    Human,
    /// For tools: one JSON document on stdout.
    Json,
}
