//! Arguments and helpers shared by the language commands.

use std::path::PathBuf;

use clap::Args;
use miette::Result;

use vlamotor::check::CheckOptions;
use vlamotor::diag::render::{HumanOptions, Source, render_human};
use vlamotor::scene::Scene;
use vlamotor::skills::Registry;
use vlamotor::task::TaskKind;

use super::output::{color_enabled, err};

/// `--skills DIR`: extra skill declarations.
#[derive(Debug, Args, Default)]
pub struct SkillsArgs {
    /// A directory of `*.skill` declarations that add to or override the built-in skills (repeatable).
    #[arg(long = "skills", value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
}

impl SkillsArgs {
    /// Load the registry; declaration problems are printed to stderr.
    /// Returns whether any declaration had an error.
    pub fn load(&self) -> Result<(Registry, bool)> {
        let (registry, reports) = Registry::with_dirs(&self.dirs)?;
        let mut errors = false;
        for report in &reports {
            errors |= vlamotor::diag::has_errors(&report.diagnostics);
            err!(
                "{}",
                render_human(
                    &report.diagnostics,
                    Some(Source {
                        name: &report.origin,
                        text: &report.text,
                    }),
                    human_options(),
                )
            );
        }
        Ok((registry, errors))
    }
}

/// What a program is checked against: `--scene`, `--task`, `--holding`.
#[derive(Debug, Args)]
pub struct ContextArgs {
    /// Check object ids and the task against this scene.
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// The task when neither the program nor the scene names one.
    #[arg(long, value_name = "KIND")]
    pub task: Option<TaskKind>,
    /// The object the hand already holds at the start (a repair that resumes mid-task).
    #[arg(long, value_name = "OBJECT")]
    pub holding: Option<String>,
}

impl ContextArgs {
    /// Load the scene, if one was given.
    pub fn load_scene(&self) -> Result<Option<Scene>> {
        load_scene(self.scene.as_ref())
    }

    /// The checker options over a loaded scene.
    pub fn options<'a>(&'a self, scene: Option<&'a Scene>) -> CheckOptions<'a> {
        CheckOptions {
            scene,
            task: self.task,
            holding: self.holding.as_deref(),
        }
    }
}

/// Load a scene given by `--scene`.
pub fn load_scene(path: Option<&PathBuf>) -> Result<Option<Scene>> {
    Ok(match path {
        Some(p) => Some(Scene::from_path(p)?),
        None => None,
    })
}

/// Rendering options for the terminal.
pub fn human_options() -> HumanOptions {
    HumanOptions {
        color: color_enabled() && std::io::IsTerminal::is_terminal(&std::io::stderr()),
        width: 100,
    }
}

/// Read and check a program that is about to be grounded or run; a program that does not
/// check is refused, with its diagnostics on stderr.
pub fn load_checked_program(
    path: &std::path::Path,
    registry: &vlamotor::skills::Registry,
    options: &CheckOptions<'_>,
) -> Result<vlamotor::check::CheckedProgram> {
    use vlamotor::check::input::{MAX_PROGRAM_BYTES, detect_form};
    let text = vlamotor::fsio::read_text(path, MAX_PROGRAM_BYTES)?;
    let name = path.display().to_string();
    let report = vlamotor::check::check_text(&text, detect_form(&name, &text), registry, options);
    match report.program {
        Some(program) => Ok(program),
        None => {
            err!(
                "{}",
                render_human(
                    &report.diagnostics,
                    Some(Source {
                        name: &name,
                        text: &text
                    }),
                    human_options()
                )
            );
            Err(miette::miette!(
                "{name} does not check, so it cannot be grounded or run; `vlamotor check` shows why"
            ))
        }
    }
}
