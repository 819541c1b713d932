//! Argument definitions shared by all subcommands, and one module per command group.

pub mod bench;
pub mod bench_policy;
pub mod bench_run;
pub mod bench_select;
pub mod check;
pub mod common;
pub mod export;
pub mod fmt;
pub mod generate;
pub mod ground;
pub mod output;
pub mod paths;
pub mod pipeline;
pub mod plan;
pub mod progress;
pub mod render;
pub mod repair;
pub mod robot;
pub mod run;
pub mod scene_checks;
pub mod select;
pub mod skills;
pub mod snapshot;
pub mod test;
pub mod train;
pub mod train_vision;
pub mod vlm;

use clap::{Parser, Subcommand, ValueEnum};

/// Test, select, repair and export for Vision-Language-Action robot policies.
#[derive(Debug, Parser)]
#[command(
    name = "vlamotor",
    version = concat!(env!("CARGO_PKG_VERSION"), " (build ", env!("VLAMOTOR_BUILD_ID"), ")"),
    about,
    long_about = None
)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Every subcommand of `vlamotor`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Sample candidate test scenes (VLATest-style) for the four tasks into a directory.
    Generate(generate::GenerateArgs),
    /// Run a policy on every case of a generated pool; one run record per case.
    Test(test::TestArgs),
    /// Train or fine-tune the built-in learned policy: on the expert's episodes on a pool,
    /// or on recorded episodes and exported datasets (`--data`).
    TrainPolicy(train::TrainArgs),
    /// Record the original data: a policy's (the expert's) episodes on a pool, in the
    /// episode form repairs use.
    Demos(export::DemosArgs),
    /// Export repaired and original episodes, merged with datasets, as one training
    /// dataset: LeRobot v3.0, RLDS or JSONL.
    Export(export::ExportArgs),
    /// Check Repair programs (`.repair` or `.json`) against the skills and a scene.
    Check(check::CheckArgs),
    /// Validate a model's raw answer: find the program, repair lenient JSON, check it.
    VlmCheck(vlm::VlmCheckArgs),
    /// Format programs canonically, or convert between the DSL and JSON.
    Fmt(fmt::FmtArgs),
    /// Run a program in the physics simulator: per-step outcome, task verdict, feedback.
    Run(run::RunArgs),
    /// Ground a program in a scene: core operations, target poses, IK solutions, waypoints (JSON).
    Ground(ground::GroundArgs),
    /// Snapshot tests of grounding: compare every program's plan under DIR with
    /// `snapshots/NAME.snap` beside it; print a diff, write `NAME.snap.new`, or `--accept`.
    Snapshot(snapshot::SnapshotArgs),
    /// List the skill registry.
    Skills(skills::SkillsListArgs),
    /// Print the JSON Schema of the program form or of any file format (`--of list`).
    Schema(skills::SchemaArgs),
    /// Explain a diagnostic code.
    Explain(skills::ExplainArgs),
    /// Forward and inverse kinematics of the robot, for debugging a scene.
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// Plan a collision-free motion in a scene and print it as JSON.
    Plan(plan::PlanArgs),
    /// Render RGB, depth and segmentation images of a scene.
    Render(render::RenderArgs),
    /// The whole loop into one work folder: demos, test, select, repair, export,
    /// fine-tune, test again on unseen cases; then `WORK/report.html`.
    Pipeline(Box<pipeline::PipelineArgs>),
    /// Repair the failures of a campaign: abstract, plan, check, simulate, retry; keep the
    /// repaired trajectories in the policy's action space.
    Repair(repair::RepairArgs),
    /// The failure abstraction of one run record: causes, state changes, subgoals, state.
    Abstract(repair::AbstractArgs),
    /// Summarise a runs folder or a repairs folder.
    Report(repair::ReportArgs),
    /// Choose the test budget from a candidate pool by distance-aware uncertainty.
    Select(select::SelectArgs),
    /// Compare selection strategies on a pool where every candidate has been run.
    SelectEval(select::SelectEvalArgs),
    /// Benchmarks: IK, motion planning, rendering, test selection, whole runs.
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
