//! The `vlamotor` command line: parse arguments, call the library, render.
//!
//! Each subcommand lives in its own module under `src/cli/`; this file only
//! dispatches. Exit codes: 0 ok, 1 findings (diagnostics with errors, failed
//! runs), 2 usage or I/O errors.

mod cli;

use std::process::ExitCode;

use clap::Parser;

use cli::output::errln;
use cli::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    cli::output::init_color();
    let result = match cli.command {
        Command::Generate(args) => cli::generate::run(args),
        Command::Test(args) => cli::test::run(args),
        Command::SelectEval(args) => cli::select::eval(args),
        Command::TrainPolicy(args) => cli::train::run(args),
        Command::Demos(args) => cli::export::run_demos(args),
        Command::Export(args) => cli::export::run_export(args),
        Command::Check(args) => cli::check::run(args),
        Command::VlmCheck(args) => cli::vlm::run(args),
        Command::Fmt(args) => cli::fmt::run(args),
        Command::Ground(args) => cli::ground::run(args),
        Command::Run(args) => cli::run::run(args),
        Command::Snapshot(args) => cli::snapshot::run(args),
        Command::Skills(args) => cli::skills::list(args),
        Command::Schema(args) => cli::skills::schema(args),
        Command::Explain(args) => cli::skills::explain(args),
        Command::Robot(args) => cli::robot::run(args),
        Command::Render(args) => cli::render::run(args),
        Command::Plan(args) => cli::plan::run(args),
        Command::Select(args) => cli::select::run(args),
        Command::Pipeline(args) => cli::pipeline::run(*args),
        Command::Repair(args) => cli::repair::run(args),
        Command::Abstract(args) => cli::repair::run_abstract(args),
        Command::Report(args) => cli::repair::run_report(args),
        Command::Bench(command) => cli::bench::run(command),
    };
    match result {
        Ok(outcome) => outcome.exit_code(),
        Err(report) => {
            errln!("{report:?}");
            ExitCode::from(2)
        }
    }
}
