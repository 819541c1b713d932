//! The scene's plausibility findings as every command that reads a scene shows them.
//!
//! One library check ([`scene_warnings`]) decides; here they are printed for people (stderr,
//! `warning[scene-floating]: …`) and handed back for the JSON outputs' `scene_warnings`.
//! Commands whose result would mean nothing from such a scene (`run`, `ground`, `test`)
//! refuse one with an error among its findings.

use miette::{Result, miette};
use vlamotor::scene::Scene;
use vlamotor::sim::{SceneWarning, scene_warnings};

use super::Format;
use super::output::errln;

/// The findings for `scene` (read from `origin`), printed on stderr in the human format.
pub fn findings(scene: &Scene, origin: &str, format: Format) -> Vec<SceneWarning> {
    let found = scene_warnings(scene);
    if format == Format::Human {
        for w in &found {
            let severity = if w.is_error() { "error" } else { "warning" };
            errln!("{severity}[{}]: {origin}: {}", w.code, w.message);
        }
    }
    found
}

/// An error when a finding says a run from the scene cannot mean anything.
pub fn refuse_errors(found: &[SceneWarning], origin: &str) -> Result<()> {
    let errors: Vec<&SceneWarning> = found.iter().filter(|w| w.is_error()).collect();
    if errors.is_empty() {
        return Ok(());
    }
    Err(miette!(
        code = "scene::implausible",
        help = "fix the scene (`vlamotor explain CODE` says what each code means); \
                `vlamotor check --scene` lists every finding",
        "{origin}: a run from this scene cannot mean anything:\n{}",
        errors
            .iter()
            .map(|w| format!("  - [{}] {}", w.code, w.message))
            .collect::<Vec<_>>()
            .join("\n")
    ))
}

/// The findings as JSON, for the outputs' `scene_warnings` field.
pub fn to_json(found: &[SceneWarning]) -> serde_json::Value {
    serde_json::to_value(found).unwrap_or_default()
}
