//! Snapshot tests of grounding for people who write skills, not Rust (`vlamotor snapshot`).
//!
//! Every program under a folder is checked and grounded in its scene, and its plan, as the
//! stable text of [`plan::plan_text`], is compared with `snapshots/NAME.snap` beside it
//! (insta's file format, [`mod@file`]); with physics, the run's outcome
//! ([`plan::physics_text`]) is compared with `snapshots/NAME.physics.snap` too. A new or
//! changed body is written as `NAME.snap.new` for review, or accepted as the snapshot.
//!
//! *Why two files rather than one with an optional physics part:* a snapshot then means
//! one thing whatever the flags of the run that reads it; a plan check without `--physics`
//! neither drops nor keeps a physics part it did not look at.

pub mod diff;
pub mod file;
pub mod plan;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::check::input::{MAX_PROGRAM_BYTES, detect_form, read_program};
use crate::check::{CheckOptions, check_text};
use crate::diag::Diagnostic;
use crate::exec::belief::Belief;
use crate::exec::run::{RunOptions, run_program};
use crate::exec::{Interpreter, KinematicBackend};
use crate::fsio::{FileError, read_text};
use crate::robot::Robot;
use crate::scene::{Scene, SceneError};
use crate::sim::SimError;
use crate::skills::Registry;

use file::{Header, Stored};

/// The folder, beside a program, that holds its snapshots.
pub const SNAPSHOT_DIR: &str = "snapshots";

/// Deepest folder nesting searched for programs (symbolic links to folders are not followed).
const MAX_DEPTH: usize = 32;

/// What `vlamotor snapshot` does besides comparing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SnapshotOptions {
    /// Also run the program in physics and snapshot its outcome.
    pub physics: bool,
    /// Make a new or changed body the snapshot instead of writing `.snap.new`.
    pub accept: bool,
}

/// Where a program stands against its snapshots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Matches its snapshot within the tolerance.
    Ok,
    /// Has no snapshot yet.
    New,
    /// Differs from its snapshot.
    Changed,
    /// Could not be snapshotted: it does not check, has no scene, …
    Error,
}

impl Status {
    /// The stable spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::New => "new",
            Status::Changed => "changed",
            Status::Error => "error",
        }
    }
}

/// Which snapshot of a program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// The grounded plan (`NAME.snap`).
    Plan,
    /// The physics run's outcome (`NAME.physics.snap`).
    Physics,
}

impl Kind {
    fn file_name(self, name: &str) -> String {
        match self {
            Kind::Plan => format!("{name}.snap"),
            Kind::Physics => format!("{name}.physics.snap"),
        }
    }

    fn expression(self) -> &'static str {
        match self {
            Kind::Plan => "grounded plan",
            Kind::Physics => "physics outcome",
        }
    }
}

/// One snapshot file of a program, compared.
#[derive(Debug, Clone, PartialEq)]
pub struct FileReport {
    /// Plan or physics.
    pub kind: Kind,
    /// The snapshot (`snapshots/NAME.snap`).
    pub snapshot: PathBuf,
    /// Ok, new or changed.
    pub status: Status,
    /// The file written: the `.snap.new`, or the snapshot itself when accepted.
    pub written: Option<PathBuf>,
    /// Whether the new body became the snapshot.
    pub accepted: bool,
    /// The unified diff from the snapshot (from nothing, when new) to the new body.
    pub diff: Option<String>,
}

/// Why a program could not be snapshotted.
#[derive(Debug)]
pub enum Problem {
    /// The program does not check: its diagnostics, and the text their spans point into.
    Check {
        /// The program's text.
        text: String,
        /// Every diagnostic of checking it.
        diagnostics: Vec<Diagnostic>,
    },
    /// Anything else: no scene, an unreadable file, a failed simulation.
    Error(SnapshotError),
}

/// One program's result.
#[derive(Debug)]
pub struct ProgramReport {
    /// The program.
    pub program: PathBuf,
    /// Its scene, when one was found.
    pub scene: Option<PathBuf>,
    /// The worst of its files, or `error`.
    pub status: Status,
    /// The plan's snapshot, then the physics one.
    pub files: Vec<FileReport>,
    /// Set when `status` is `error`.
    pub problem: Option<Problem>,
}

impl ProgramReport {
    /// The diffs of every file, one after the other.
    pub fn diff(&self) -> Option<String> {
        let diffs: Vec<&str> = self
            .files
            .iter()
            .filter_map(|f| f.diff.as_deref())
            .collect();
        (!diffs.is_empty()).then(|| diffs.concat())
    }
}

/// Why snapshotting failed, for one program or for the whole run.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum SnapshotError {
    /// A folder given on the command line is not there.
    #[error("`{path}` is neither a folder nor a program")]
    #[diagnostic(
        code(snapshot::not_found),
        help("give folders that hold `.repair` or `.json` programs")
    )]
    NotFound {
        /// The path as given.
        path: PathBuf,
    },
    /// A folder could not be listed.
    #[error("cannot list `{path}`: {source}")]
    #[diagnostic(code(snapshot::io), help("check the folder's permissions"))]
    ListDir {
        /// The folder.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// No program was found.
    #[error("no `.repair` or `.json` program under {}", roots.join(", "))]
    #[diagnostic(
        code(snapshot::no_programs),
        help("`*.scene.json` files are scenes, and `snapshots/` folders are skipped")
    )]
    NoPrograms {
        /// The folders searched.
        roots: Vec<String>,
    },
    /// Reading or writing a file failed.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
    /// The program names no scene and none lies beside it.
    #[error("`{program}` has no scene")]
    #[diagnostic(
        code(snapshot::no_scene),
        help(
            "add a line `# scene: PATH` (relative to the program's folder) at the top of the program, or put `{name}.scene.json` beside it"
        )
    )]
    NoScene {
        /// The program.
        program: PathBuf,
        /// Its name, for the help.
        name: String,
    },
    /// The scene could not be loaded.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Scene(#[from] SceneError),
    /// The physics run could not start.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Sim(#[from] SimError),
    /// A file where a snapshot should be is not one.
    #[error(
        "`{path}` is not a snapshot in insta's format (a YAML header between `---` lines, then the body)"
    )]
    #[diagnostic(
        code(snapshot::malformed),
        help("delete it, or rerun with --accept to replace it")
    )]
    Malformed {
        /// The file.
        path: PathBuf,
    },
    /// Two programs would write the same snapshot.
    #[error("`{program}` and `{other}` would share the snapshot `{snapshot}`")]
    #[diagnostic(
        code(snapshot::clash),
        help("rename one of them: a snapshot is named after its program without the extension")
    )]
    Clash {
        /// The program skipped.
        program: PathBuf,
        /// The program that keeps the snapshot.
        other: PathBuf,
        /// The snapshot.
        snapshot: PathBuf,
    },
}

/// A program found under the folders, and whether an earlier one already owns its snapshot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProgramFile {
    /// The program.
    pub path: PathBuf,
    /// The earlier program with the same snapshot, if any.
    pub clashes_with: Option<PathBuf>,
}

fn is_program(name: &str) -> bool {
    name.ends_with(".repair") || (name.ends_with(".json") && !name.ends_with(".scene.json"))
}

fn walk(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) -> Result<(), SnapshotError> {
    let list = |source| SnapshotError::ListDir {
        path: dir.to_path_buf(),
        source,
    };
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(list)? {
        let entry = entry.map_err(list)?;
        let kind = entry.file_type().map_err(list)?;
        entries.push((entry.file_name(), entry.path(), kind));
    }
    // Sorted, so the order of the report (and which of two clashing programs wins) does
    // not depend on the file system.
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, path, kind) in entries {
        let name = name.to_string_lossy();
        if name.starts_with('.') {
            continue;
        }
        if kind.is_dir() {
            if name != SNAPSHOT_DIR && depth < MAX_DEPTH {
                walk(&path, depth + 1, out)?;
            }
        } else if is_program(&name) && path.is_file() {
            out.push(path);
        }
    }
    Ok(())
}

/// Every program under `roots` (folders searched recursively, or program files), sorted
/// within each folder: `*.repair` and `*.json` except `*.scene.json`, outside `snapshots/`
/// and hidden folders.
pub fn find_programs(roots: &[PathBuf]) -> Result<Vec<ProgramFile>, SnapshotError> {
    let mut paths = Vec::new();
    for root in roots {
        if root.is_dir() {
            walk(root, 0, &mut paths)?;
        } else if root.is_file() {
            paths.push(root.clone());
        } else {
            return Err(SnapshotError::NotFound { path: root.clone() });
        }
    }
    let mut owners: BTreeMap<PathBuf, PathBuf> = BTreeMap::new();
    let mut seen = BTreeSet::new();
    let mut found: Vec<ProgramFile> = Vec::new();
    for path in paths {
        // A program under two of the folders given is snapshotted once.
        if !seen.insert(path.clone()) {
            continue;
        }
        let snapshot = snapshot_path(&path, Kind::Plan);
        let clashes_with = owners.get(&snapshot).cloned();
        owners.entry(snapshot).or_insert_with(|| path.clone());
        found.push(ProgramFile { path, clashes_with });
    }
    if found.is_empty() {
        return Err(SnapshotError::NoPrograms {
            roots: roots.iter().map(|r| r.display().to_string()).collect(),
        });
    }
    Ok(found)
}

/// The program's name: its file name without the extension.
fn program_name(program: &Path) -> String {
    program
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// `snapshots/NAME.snap` (or `NAME.physics.snap`) beside the program.
pub fn snapshot_path(program: &Path, kind: Kind) -> PathBuf {
    let dir = program.parent().unwrap_or(Path::new(""));
    dir.join(SNAPSHOT_DIR)
        .join(kind.file_name(&program_name(program)))
}

/// The review file of a snapshot: `NAME.snap.new`, as insta names it.
pub fn new_path(snapshot: &Path) -> PathBuf {
    let mut name = snapshot.as_os_str().to_owned();
    name.push(".new");
    PathBuf::from(name)
}

/// The scene of a program, as written relative to the program's folder: a `# scene: PATH`
/// line among the comments at its top (the `comments` of a JSON program), else
/// `NAME.scene.json` beside it, else the only `*.scene.json` in its folder.
pub fn scene_of(program: &Path, text: &str) -> Result<String, SnapshotError> {
    let name = program_name(program);
    let form = detect_form(&program.display().to_string(), text);
    if let Some(parsed) = read_program(text, form).program {
        let written = parsed
            .leading_comments
            .iter()
            .find_map(|c| c.trim().strip_prefix("scene:").map(str::trim));
        if let Some(path) = written.filter(|p| !p.is_empty()) {
            return Ok(path.to_string());
        }
    }
    let dir = program.parent().unwrap_or(Path::new(""));
    let sibling = format!("{name}.scene.json");
    if dir.join(&sibling).is_file() {
        return Ok(sibling);
    }
    let list = |source| SnapshotError::ListDir {
        path: dir.to_path_buf(),
        source,
    };
    let listed = if dir.as_os_str().is_empty() {
        std::fs::read_dir(".")
    } else {
        std::fs::read_dir(dir)
    };
    let mut scenes = Vec::new();
    for entry in listed.map_err(list)? {
        let entry = entry.map_err(list)?;
        let file = entry.file_name().to_string_lossy().into_owned();
        if file.ends_with(".scene.json") && entry.path().is_file() {
            scenes.push(file);
        }
    }
    match scenes.as_slice() {
        [only] => Ok(only.clone()),
        _ => Err(SnapshotError::NoScene {
            program: program.to_path_buf(),
            name,
        }),
    }
}

/// What the header says the snapshot holds.
fn description(kind: Kind, program: &str, scene: &str) -> String {
    match kind {
        Kind::Plan => format!(
            "vlamotor snapshot: the grounded plan of {program} in {scene}; positions and gripper openings in mm to 0.1 mm, joint angles in rad to 1 mrad, times in s to 1 ms, quaternions (x, y, z, w) to 1e-4 with the first non-zero of w, x, y, z positive; compared within one unit of the last digit"
        ),
        Kind::Physics => format!(
            "vlamotor snapshot --physics: the outcome of running {program} in {scene} in physics: each step's status, the task verdict and its predicates, the error signal"
        ),
    }
}

/// A path written relative to the program's folder, as seen from its `snapshots/` folder.
fn from_snapshots(relative: &str) -> String {
    if Path::new(relative).is_absolute() {
        relative.to_string()
    } else {
        format!("../{relative}")
    }
}

/// Check, ground (and with `physics`, run) one program, and compare with its snapshots.
/// Problems of the program come back in the report; only a failure to write a snapshot
/// (or remove a stale review file) is an error.
pub fn snapshot_program(
    program: &ProgramFile,
    registry: &Registry,
    options: SnapshotOptions,
) -> Result<ProgramReport, SnapshotError> {
    let mut report = ProgramReport {
        program: program.path.clone(),
        scene: None,
        status: Status::Error,
        files: Vec::new(),
        problem: None,
    };
    let path = &program.path;
    if let Some(other) = &program.clashes_with {
        report.problem = Some(Problem::Error(SnapshotError::Clash {
            program: path.clone(),
            other: other.clone(),
            snapshot: snapshot_path(path, Kind::Plan),
        }));
        return Ok(report);
    }
    let text = match read_text(path, MAX_PROGRAM_BYTES) {
        Ok(text) => text,
        Err(e) => {
            report.problem = Some(Problem::Error(e.into()));
            return Ok(report);
        }
    };
    let bodies = match bodies(path, &text, registry, options, &mut report) {
        Ok(Some(bodies)) => bodies,
        Ok(None) => return Ok(report),
        Err(e) => {
            report.problem = Some(Problem::Error(e));
            return Ok(report);
        }
    };
    let source = from_snapshots(
        &path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
    );
    for (kind, scene, body) in bodies {
        let header = Header {
            source: source.clone(),
            description: description(kind, &program_name(path), &scene),
            expression: kind.expression().to_string(),
        };
        match compare_file(path, kind, &header, &body, options.accept)? {
            Ok(file) => report.files.push(file),
            Err(e) => {
                report.problem = Some(Problem::Error(e));
                report.status = Status::Error;
                return Ok(report);
            }
        }
    }
    report.status = report
        .files
        .iter()
        .map(|f| f.status)
        .max()
        .unwrap_or(Status::Ok);
    Ok(report)
}

/// A body to compare: its kind, the scene as the header names it, and the text.
type Body = (Kind, String, String);

/// The bodies to compare. `None` when the
/// program does not check (its diagnostics are then in the report).
fn bodies(
    path: &Path,
    text: &str,
    registry: &Registry,
    options: SnapshotOptions,
    report: &mut ProgramReport,
) -> Result<Option<Vec<Body>>, SnapshotError> {
    let scene_written = scene_of(path, text)?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let scene_path = dir.join(&scene_written);
    report.scene = Some(scene_path.clone());
    let scene = Scene::from_path(&scene_path)?;
    let checked = check_text(
        text,
        detect_form(&path.display().to_string(), text),
        registry,
        &CheckOptions {
            scene: Some(&scene),
            task: None,
            holding: None,
        },
    );
    let Some(program) = checked.program else {
        report.problem = Some(Problem::Check {
            text: text.to_string(),
            diagnostics: checked.diagnostics,
        });
        return Ok(None);
    };
    let robot = Robot::panda();
    let q = nalgebra::DVector::from_row_slice(&scene.robot.start_joints());
    let objects = Belief::from_scene(&scene).objects.into_values().collect();
    let backend = KinematicBackend::new(robot.clone(), q, objects);
    let trace = Interpreter::new(registry, &scene, robot, backend).run(&program);
    let scene_label = from_snapshots(&scene_written);
    let mut out = vec![(Kind::Plan, scene_label.clone(), plan::plan_text(&trace))];
    if options.physics {
        let run = run_program(&program, &scene, registry, &RunOptions::default())?;
        out.push((Kind::Physics, scene_label, plan::physics_text(&run)));
    }
    Ok(Some(out))
}

/// Compare one body with its snapshot and write what the options ask. The outer error is
/// a failed write; the inner one a snapshot that cannot be read or is not one.
fn compare_file(
    program: &Path,
    kind: Kind,
    header: &Header,
    body: &str,
    accept: bool,
) -> Result<Result<FileReport, SnapshotError>, SnapshotError> {
    let snapshot = snapshot_path(program, kind);
    let review = new_path(&snapshot);
    let body = file::normalize(body);
    // The diff's new side is the file the new body goes to.
    let new_label = if accept { &snapshot } else { &review }
        .display()
        .to_string();
    let stored = match file::read(&snapshot) {
        Ok(stored) => stored,
        Err(e) => return Ok(Err(e.into())),
    };
    let (status, diff) = match stored {
        Stored::Body(old) if diff::bodies_match(&old, &body) => (Status::Ok, None),
        Stored::Body(old) => (
            Status::Changed,
            diff::unified_diff(&old, &body, &snapshot.display().to_string(), &new_label),
        ),
        Stored::Missing => (
            Status::New,
            diff::unified_diff("", &body, "/dev/null", &new_label),
        ),
        Stored::Malformed if accept => (
            Status::Changed,
            diff::unified_diff("", &body, "/dev/null", &new_label),
        ),
        Stored::Malformed => return Ok(Err(SnapshotError::Malformed { path: snapshot })),
    };
    let mut written = None;
    if status == Status::Ok {
        // A review file left from an earlier run no longer says anything true.
        file::remove_if_present(&review)?;
    } else if accept {
        file::write(&snapshot, header, &body)?;
        file::remove_if_present(&review)?;
        written = Some(snapshot.clone());
    } else {
        file::write(&review, header, &body)?;
        written = Some(review);
    }
    Ok(Ok(FileReport {
        kind,
        snapshot,
        status,
        written,
        accepted: accept && status != Status::Ok,
        diff,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_sit_beside_their_program() {
        let p = Path::new("progs/can_on_plate.repair");
        assert_eq!(
            snapshot_path(p, Kind::Plan),
            Path::new("progs/snapshots/can_on_plate.snap")
        );
        assert_eq!(
            snapshot_path(p, Kind::Physics),
            Path::new("progs/snapshots/can_on_plate.physics.snap")
        );
        assert_eq!(
            new_path(&snapshot_path(p, Kind::Plan)),
            Path::new("progs/snapshots/can_on_plate.snap.new")
        );
    }

    #[test]
    fn scenes_are_not_programs() {
        assert!(is_program("a.repair"));
        assert!(is_program("a.json"));
        assert!(!is_program("a.scene.json"));
        assert!(!is_program("a.snap"));
        assert!(!is_program("a.skill"));
    }

    #[test]
    fn the_scene_comment_wins() {
        let text = "# Put the can on the plate.\n# scene: ../scenes/plate.scene.json\ntask put_on(coke_can, blue_plate)\nrelocalize_object(coke_can)\n";
        assert_eq!(
            scene_of(Path::new("nowhere/p.repair"), text).unwrap(),
            "../scenes/plate.scene.json"
        );
        let json = r#"{"comments": ["scene: plate.scene.json"], "steps": []}"#;
        assert_eq!(
            scene_of(Path::new("nowhere/p.json"), json).unwrap(),
            "plate.scene.json"
        );
    }
}
