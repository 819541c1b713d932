//! The bodies of vlamotor's fuzz targets, one function per loader.
//!
//! Each takes the fuzzer's bytes and feeds them to one reader of untrusted input the way the
//! tool does. A target fails only by panicking: a reader that panics, loops, or allocates
//! without bound is a bug, and so is a program whose DSL and JSON forms do not round-trip.
//! The same functions replay the committed seeds in the crate's ordinary tests, so a
//! crash found once stays fixed.

use std::path::Path;
use std::sync::OnceLock;

use vlamotor::check::checker::{CheckOptions, check_program};
use vlamotor::check::input::{detect_form, read_program};
use vlamotor::check::vlm::{VlmOptions, vlm_check as check_answer};
use vlamotor::diag::Diagnostic;
use vlamotor::lang::json::read_json_program;
use vlamotor::lang::printer::{to_dsl, to_json};
use vlamotor::lang::{Form, Program};
use vlamotor::skills::Registry;
use vlamotor::skills::load::SkillSource;

/// The built-in registry, loaded once: every target checks against it.
fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(Registry::builtin)
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// A scene file: parsed and validated, then the sanity checks every command runs on it.
pub fn scene(data: &[u8]) {
    let Some(text) = text(data) else { return };
    if let Ok(scene) = vlamotor::scene::Scene::from_json_str(text, "fuzz.scene.json") {
        let _ = vlamotor::sim::checks::scene_warnings(&scene);
    }
}

/// A `.skill` declaration file, parsed alone and, when it parses, loaded beside the
/// built-ins (where it may override one). Loading re-reads every built-in declaration, so
/// it is kept for the inputs that get that far.
pub fn skill_file(data: &[u8]) {
    let Some(text) = text(data) else { return };
    if vlamotor::lang::decl::parse_skill_file(text).is_err() {
        return;
    }
    let (registry, _reports) = Registry::from_sources(vec![SkillSource {
        origin: "fuzz.skill".to_string(),
        text: text.to_string(),
    }]);
    let _ = registry.len();
}

/// A robot description: parsed, and when it loads, its kinematics evaluated at the ready
/// pose.
pub fn urdf(data: &[u8]) {
    let Some(text) = text(data) else { return };
    if let Ok(robot) = vlamotor::robot::Robot::from_urdf_str(text, None) {
        let _ = robot.fk(&robot.ready_pose());
    }
}

/// A feature or action file (`.npy` or safetensors), read in every way selection reads it.
pub fn arrays(data: &[u8]) {
    let origin = Path::new("fuzz.npy");
    let _ = vlamotor::select::npy::parse_header(data);
    if let Ok(array) = vlamotor::select::ArrayFile::from_bytes(origin, data, None) {
        if let Ok(matrix) = array.features() {
            let _ = matrix.check(std::num::NonZeroUsize::MIN);
        }
        let _ = array.classes();
        let _ = array.vectors();
    }
}

/// The JSON records the tool writes and reads back: run and error records, episode traces,
/// simulator states, repair records, pool indexes, and the ids files `repair --ids` reads.
pub fn records(data: &[u8]) {
    let Some(text) = text(data) else { return };
    let _ = vlamotor::campaign::record::RunRecord::from_json_str(text);
    let _ = vlamotor::campaign::record::ErrorRecord::from_json_str(text);
    let _ = vlamotor::campaign::trace::EpisodeTrace::from_json_str(text);
    let _ = vlamotor::sim::state::SimState::from_json_str(text);
    let _ = vlamotor::agent::repair::RepairRecord::from_json_str(text);
    let _ = serde_json::from_str::<vlamotor::campaign::generate::PoolIndex>(text);
    let _ = vlamotor::agent::folder::IdsFile::from_json_str(text);
}

/// The checker's errors, as sorted codes, and `missing-unit` whatever its severity: what a
/// program means, whatever its form.
fn verdict(program: &Program) -> Vec<&'static str> {
    let report = check_program(program, registry(), &CheckOptions::default(), Vec::new());
    let mut codes: Vec<&'static str> = report
        .diagnostics
        .iter()
        .filter(|d| d.is_error() || d.code.as_str() == "missing-unit")
        .map(|d| d.code.as_str())
        .collect();
    codes.sort_unstable();
    codes
}

/// Two verdicts agree: the same errors within one form; across forms, whether the program
/// checks. A verdict with `missing-unit` says nothing across forms: a bare JSON number is
/// ambiguous where DSL has a unit, so `"clearance": 10` is flagged in JSON as "centimetres
/// meant?" instead of range-checked, while its faithful print, `clearance: 10 m`, is out of
/// range.
fn same_meaning(a: &[&str], a_form: Form, b: &[&str], b_form: Form) -> bool {
    if a_form == b_form {
        return a == b;
    }
    let ambiguous = |v: &[&str]| v.contains(&"missing-unit");
    ambiguous(a) || ambiguous(b) || a.is_empty() == b.is_empty()
}

fn read_errors(diagnostics: &[Diagnostic]) -> Vec<&Diagnostic> {
    diagnostics.iter().filter(|d| d.is_error()).collect()
}

/// A repair program, DSL or JSON. Whatever reads without errors prints to a canonical DSL
/// that reads back without errors, prints the same, and means the same to the checker; and
/// its JSON form reads back without errors, means the same, and writes the same JSON again.
pub fn program_roundtrip(data: &[u8]) {
    let Some(text) = text(data) else { return };
    let registry = registry();
    let read = read_program(text, detect_form("fuzz", text));
    let Some(program) = read.program else { return };
    if !read_errors(&read.diagnostics).is_empty() {
        return;
    }
    let dsl = to_dsl(&program, registry);
    let again = read_program(&dsl, Form::Dsl);
    let errors = read_errors(&again.diagnostics);
    assert!(
        errors.is_empty(),
        "the printed program does not read back:\n{dsl}\n{errors:#?}"
    );
    let Some(again) = again.program else {
        panic!("the printed program does not read back:\n{dsl}")
    };
    assert_eq!(to_dsl(&again, registry), dsl, "printing is not idempotent");
    let (before, meaning) = (verdict(&program), verdict(&again));
    assert!(
        same_meaning(&before, program.form, &meaning, Form::Dsl),
        "printing changed what the program means ({before:?} → {meaning:?}):\n{dsl}"
    );
    // Some programs have no JSON form (a positional argument of an unknown skill, a
    // parameter given twice); `to_json` says so instead of writing something else.
    let Ok(json) = to_json(&again, registry) else {
        return;
    };
    let (back, diagnostics) = read_json_program(&json);
    let errors = read_errors(&diagnostics);
    assert!(
        errors.is_empty(),
        "the JSON form does not read back:\n{json:#}\n{errors:#?}"
    );
    let after = verdict(&back);
    assert!(
        same_meaning(&meaning, Form::Dsl, &after, Form::Json),
        "the JSON form means something else ({meaning:?} → {after:?}):\n{dsl}\n{json:#}"
    );
    assert_eq!(
        to_json(&back, registry).ok(),
        Some(json),
        "the JSON form does not write back the same"
    );
}

/// A model's answer, through `vlm-check` and every rendering of its diagnostics.
pub fn vlm_check(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let checked = check_answer(&text, registry(), &VlmOptions::default());
    let source = vlamotor::diag::render::Source {
        name: "answer",
        text: &checked.source_text,
    };
    let _ = vlamotor::diag::render::render_human(
        &checked.report.diagnostics,
        Some(source),
        Default::default(),
    );
    let _ = vlamotor::diag::render::render_prompt(&checked.report.diagnostics, Some(source));
    let _ = checked.report.to_json(Some(source));
}
