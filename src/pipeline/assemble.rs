//! The pipeline's folders, read back into the report: `WORK/report.json`,
//! `WORK/report.html` (self-contained) and the contact sheets in `WORK/report/`.
//!
//! Everything comes from the records on disk, never from the run in memory, so a report of
//! a resumed pipeline is the report of the folders as they are.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use super::stage::StageRecord;
use super::{
    EVALUATION_FILE, PipelineError, PipelineOptions, SELECTED_FILE, StageAction, WEIGHTS_FILE,
};
use crate::agent::folder::read_ids;
use crate::agent::repair::{DemoMode, RepairRecord, RepairStatus, read_repair_folder};
use crate::agent::summary::summarize_repairs;
use crate::campaign::record::{RunRecord, read_run_folder};
use crate::campaign::selection::{Evaluation, RunInputs};
use crate::campaign::trace::EpisodeTrace;
use crate::fsio;
use crate::report::{
    CurvePoint, Example, FineTuningSection, PipelineReport, ProjectedPoint, RepairSection,
    SelectionSection, StageInfo, Stat, StrategyFigures, TaskBeforeAfter, TaskRepair, TaskSelection,
};
use crate::select::projection::pca_2d;

/// The folder of the report's pictures, in the work folder.
pub const IMAGES_DIR: &str = "report";
/// Most training latents drawn in the projection (evenly subsampled).
const MAX_TRAINING_POINTS: usize = 1500;
/// Frames per contact sheet, and their size.
const SHEET_CELLS: usize = 6;
const SHEET_FRAME: (u32, u32) = (160, 120);

/// The report and the pictures it shows.
#[derive(Debug, Clone)]
pub struct Assembled {
    /// The report.
    pub report: PipelineReport,
    /// Contact sheets by name (PNG).
    pub images: BTreeMap<String, Vec<u8>>,
}

fn stat(s: crate::campaign::selection::Stat) -> Stat {
    Stat {
        mean: s.mean,
        std: s.std,
    }
}

fn read_json(path: &Path) -> Result<serde_json::Value, PipelineError> {
    let text = fsio::read_text(path, 64 << 20)?;
    serde_json::from_str(&text).map_err(|e| PipelineError::Stage {
        stage: "report",
        problem: format!("{}: not JSON: {e}", path.display()),
    })
}

fn bad(problem: String) -> PipelineError {
    PipelineError::Stage {
        stage: "report",
        problem,
    }
}

/// The selection section from the `selection` folder and the runs it chose from.
fn selection_section(
    work: &Path,
    train_set: &Path,
    repeats: u32,
) -> Result<SelectionSection, PipelineError> {
    let dir = work.join("selection");
    let selected = read_json(&dir.join(SELECTED_FILE))?;
    let per_task: Vec<TaskSelection> = serde_json::from_value(selected["per_task"].clone())
        .map_err(|e| bad(format!("{SELECTED_FILE}: {e}")))?;
    let evaluation = read_json(&dir.join(EVALUATION_FILE))?;
    let at_budget: Evaluation = serde_json::from_value(evaluation["at_budget"].clone())
        .map_err(|e| bad(format!("{EVALUATION_FILE}: {e}")))?;
    let curve: Vec<Evaluation> = serde_json::from_value(evaluation["curve"].clone())
        .map_err(|e| bad(format!("{EVALUATION_FILE}: {e}")))?;

    let inputs = RunInputs::load(&work.join("runs"), train_set)?;
    let chosen: HashSet<String> = read_ids(&dir.join(SELECTED_FILE))?.into_iter().collect();
    let (train, dim) = inputs.train_file.vectors()?;
    let rows = train.len() / dim.max(1);
    let stride = rows.div_ceil(MAX_TRAINING_POINTS).max(1);
    let mut values: Vec<f32> = Vec::new();
    let mut kinds: Vec<(bool, bool, bool)> = Vec::new();
    for r in (0..rows).step_by(stride) {
        values.extend_from_slice(&train[r * dim..(r + 1) * dim]);
        kinds.push((true, false, false));
    }
    values.extend_from_slice(&inputs.latents);
    for r in &inputs.records {
        kinds.push((false, !r.success_final, chosen.contains(&r.id)));
    }
    let projection = pca_2d(&values, inputs.dim).map_err(|e| bad(format!("projection: {e}")))?;
    let points = projection
        .points
        .iter()
        .zip(&kinds)
        .map(|(p, &(training, failed, selected))| ProjectedPoint {
            x: p[0],
            y: p[1],
            training,
            failed,
            selected,
        })
        .collect();
    let projection_note = format!(
        "Principal components of the policy's latents ({} training samples of {rows} drawn, \
         and the {} candidates); the axes explain {:.0} % and {:.0} % of the variance.",
        kinds.iter().filter(|k| k.0).count(),
        inputs.records.len(),
        projection.explained[0] * 100.0,
        projection.explained[1] * 100.0
    );
    let mut points_curve = Vec::new();
    for e in &curve {
        for s in &e.strategies {
            points_curve.push(CurvePoint {
                strategy: s.strategy.to_string(),
                budget: e.budget,
                failure_rate: stat(s.failure_rate),
            });
        }
    }
    Ok(SelectionSection {
        pool: at_budget.pool,
        pool_failures: inputs.records.iter().filter(|r| !r.success_final).count(),
        budget: at_budget.budget,
        repeats,
        per_task,
        strategies: at_budget
            .strategies
            .iter()
            .map(|s| StrategyFigures {
                strategy: s.strategy.to_string(),
                failure_rate: stat(s.failure_rate),
                coverage: stat(s.coverage),
            })
            .collect(),
        curve: points_curve,
        projection: points,
        projection_note,
    })
}

/// What an unrecoverable case's reason says, without the object's name.
fn reason_kind(reason: &str) -> &'static str {
    if reason.contains("fell off the table") {
        "fell off the table"
    } else if reason.contains("beyond the arm's reach") {
        "out of the arm's reach"
    } else if reason.contains("lies on its side") {
        "lies on its side"
    } else {
        "other"
    }
}

fn repair_section(records: &[RepairRecord], planner: &str) -> RepairSection {
    let s = summarize_repairs(records);
    let mut reasons: BTreeMap<&'static str, usize> = BTreeMap::new();
    for r in records
        .iter()
        .filter(|r| r.status == RepairStatus::Unrecoverable)
    {
        let reason = r.reason.as_deref().unwrap_or("");
        let mut kinds: Vec<&str> = reason.split("; ").map(reason_kind).collect();
        kinds.dedup();
        for k in kinds {
            *reasons.entry(k).or_default() += 1;
        }
    }
    RepairSection {
        planner: planner.to_string(),
        cases: s.cases,
        repaired: s.repaired,
        failed: s.failed,
        unrecoverable: s.unrecoverable,
        errored: s.errored,
        repaired_share: s.repaired_share,
        attempts: s.attempts.into_iter().collect(),
        by_error_signal: s.by_error_signal.into_iter().collect(),
        unrecoverable_reasons: reasons
            .into_iter()
            .map(|(k, n)| (k.to_string(), n))
            .collect(),
        by_task: s
            .by_task
            .into_iter()
            .map(|(task, t)| TaskRepair {
                task,
                cases: t.cases,
                repaired: t.repaired,
                unrecoverable: t.unrecoverable,
            })
            .collect(),
    }
}

fn passed_by_task(records: &[RunRecord]) -> BTreeMap<String, (usize, usize)> {
    let mut out: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for r in records {
        let e = out.entry(r.task.as_str().to_string()).or_default();
        e.0 += 1;
        e.1 += usize::from(r.success_final);
    }
    out
}

/// The policy version a runs folder's records are of.
fn version_of(records: &[RunRecord]) -> String {
    records
        .first()
        .map_or_else(String::new, |r| r.policy_version.clone())
}

/// Up to `n` repaired cases with a from-failure demonstration, one task after another.
fn pick_examples(records: &[RepairRecord], n: usize) -> Vec<&RepairRecord> {
    let mut by_task: BTreeMap<String, Vec<&RepairRecord>> = BTreeMap::new();
    for r in records.iter().filter(|r| {
        r.status == RepairStatus::Repaired
            && r.demos.iter().any(|d| d.origin == DemoMode::FromFailure)
    }) {
        by_task
            .entry(r.task.kind.as_str().to_string())
            .or_default()
            .push(r);
    }
    let mut out = Vec::new();
    let mut round = 0;
    while out.len() < n && by_task.values().any(|v| v.len() > round) {
        for list in by_task.values() {
            if let Some(r) = list.get(round)
                && out.len() < n
            {
                out.push(*r);
            }
        }
        round += 1;
    }
    out
}

fn sheet(trace_path: &Path) -> Result<Vec<u8>, PipelineError> {
    let mut trace = EpisodeTrace::read(trace_path)
        .map_err(|e| bad(format!("{}: {e}", trace_path.display())))?;
    // A person reads what happened, not what an overexposed camera saw: the sheets use the
    // default lighting (a wide pool's ×20 light washes a frame out to white).
    trace.scene.lighting = Default::default();
    let image = trace
        .contact_sheet(SHEET_CELLS, SHEET_FRAME.0, SHEET_FRAME.1)
        .map_err(|e| bad(format!("{}: {e}", trace_path.display())))?;
    image
        .to_png()
        .map_err(|e| bad(format!("{}: {e}", trace_path.display())))
}

/// Read the pipeline's folders in `work` into the report.
pub fn assemble(
    work: &Path,
    options: &PipelineOptions,
    planner: &str,
    stages: &[(StageRecord, StageAction)],
) -> Result<Assembled, PipelineError> {
    let sizes = options.sizes;
    let tasks: Vec<&str> = options.tasks.iter().map(|t| t.as_str()).collect();
    let train_set = options
        .train_set
        .clone()
        .unwrap_or_else(|| work.join("policy").join(super::DATASET_DIR));
    let params = vec![
        ("policy".to_string(), options.policy.to_string()),
        ("planner".to_string(), planner.to_string()),
        ("tasks".to_string(), tasks.join(", ")),
        ("seed".to_string(), options.seed.to_string()),
        (
            "budget".to_string(),
            format!("{} per task (paper's strategy)", options.budget),
        ),
        (
            "demonstrations pool".to_string(),
            format!(
                "{} narrow cases per task, seed {}",
                sizes.train_per_task,
                super::TRAIN_POOL_SEED
            ),
        ),
        (
            "candidate pool".to_string(),
            format!(
                "{} wide cases per task, seed {}",
                sizes.pool_per_task, options.seed
            ),
        ),
        (
            "unseen pool".to_string(),
            format!(
                "{} wide cases per task, seed {}",
                sizes.unseen_per_task,
                options.seed.wrapping_add(1)
            ),
        ),
        (
            "repeats".to_string(),
            format!("{} seeds per strategy", sizes.repeats),
        ),
        (
            "fine-tuning".to_string(),
            format!(
                "{} epochs at step size {}",
                options.finetune.epochs, options.finetune.learning_rate
            ),
        ),
    ];
    let stages_info = stages
        .iter()
        .map(|(r, action)| StageInfo {
            name: r.stage.clone(),
            status: if *action == StageAction::Skip {
                "resumed".into()
            } else {
                "ran".into()
            },
            seconds: if *action == StageAction::Skip {
                0.0
            } else {
                r.seconds
            },
            summary: r.summary.clone(),
        })
        .collect();

    let selection = selection_section(work, &train_set, sizes.repeats)?;
    let repairs = read_repair_folder(&work.join("repairs"))?;
    let repair = repair_section(&repairs, planner);

    let fine_tuning = if work.join("tuned").join(WEIGHTS_FILE).exists() {
        let before = read_run_folder(&work.join("before"))?;
        let after = read_run_folder(&work.join("after"))?;
        let (b, a) = (passed_by_task(&before), passed_by_task(&after));
        let demos = read_run_folder(&work.join("demos"))?;
        Some(FineTuningSection {
            unseen_cases: before.len(),
            policy_before: version_of(&before),
            policy_after: version_of(&after),
            original_episodes: demos.iter().filter(|r| r.success_final).count(),
            repaired_episodes: repairs.iter().map(|r| r.demos.len()).sum(),
            epochs: options.finetune.epochs,
            per_task: b
                .iter()
                .map(|(task, &(cases, passed_before))| TaskBeforeAfter {
                    task: task.clone(),
                    cases,
                    passed_before,
                    passed_after: a.get(task).map_or(0, |x| x.1),
                })
                .collect(),
        })
    } else {
        None
    };

    let mut images = BTreeMap::new();
    let mut examples = Vec::new();
    for r in pick_examples(&repairs, options.examples) {
        let Some(demo) = r.demos.iter().find(|d| d.origin == DemoMode::FromFailure) else {
            continue;
        };
        let failed_name = format!("{}.failed.png", r.id);
        let repaired_name = format!("{}.repaired.png", r.id);
        let runs = read_run_folder(&work.join("runs"))?;
        let Some(run) = runs.iter().find(|x| x.id == r.id) else {
            continue;
        };
        let Some(episode) = &run.episode else {
            continue;
        };
        images.insert(
            failed_name.clone(),
            sheet(&work.join("runs").join(episode))?,
        );
        images.insert(
            repaired_name.clone(),
            sheet(&work.join("repairs").join(&demo.file))?,
        );
        examples.push(Example {
            id: r.id.clone(),
            task: r.task.kind.as_str().to_string(),
            instruction: r.task.instruction.clone(),
            causal_relations: r
                .abstraction
                .causal_relations
                .iter()
                .map(|c| c.text.clone())
                .collect(),
            program: r.program.clone().unwrap_or_default(),
            failed_sheet: failed_name,
            repaired_sheet: repaired_name,
        });
    }
    Ok(Assembled {
        report: PipelineReport {
            vlamotor: crate::build_info::VERSION.to_string(),
            build: crate::build_info::BUILD_ID.to_string(),
            quick: options.quick,
            params,
            stages: stages_info,
            selection: Some(selection),
            repair: Some(repair),
            fine_tuning,
            examples,
        },
        images,
    })
}

/// Write `report.json`, the pictures and `report.html` into `work` (the page last, so a
/// page on disk always has its pictures); the page's and the JSON's paths.
pub fn write_report(
    work: &Path,
    assembled: &Assembled,
) -> Result<(PathBuf, PathBuf), PipelineError> {
    let images_dir = work.join(IMAGES_DIR);
    fsio::create_dir_all(&images_dir)?;
    for (name, bytes) in &assembled.images {
        fsio::write_if_changed(&images_dir.join(name), bytes)?;
    }
    let json = work.join("report.json");
    fsio::write_atomic(&json, crate::report::to_json(&assembled.report).as_bytes())?;
    let html = work.join("report.html");
    let page = crate::report::render_html(&assembled.report, &assembled.images)?;
    fsio::write_atomic(&html, page.as_bytes())?;
    Ok((html, json))
}
