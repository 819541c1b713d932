//! Summaries of record folders, for `vlamotor report` and the end of `test` and `repair`:
//! counts per status, per task, per attempt count and per error signal, with stable JSON
//! field names.

use std::collections::BTreeMap;

use serde::Serialize;

use super::repair::{RepairRecord, RepairStatus};
use crate::campaign::pool::builds_of;
use crate::campaign::record::{ErrorRecord, RunRecord};

/// Per task, in a folder of run records.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct TaskRuns {
    /// Cases recorded.
    pub done: usize,
    /// Cases that succeed at the final step.
    pub passed: usize,
}

/// A folder of run records (`vlamotor test`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunsSummary {
    /// Cases of the campaign (the pool's, when the folder says; else the records').
    pub cases: usize,
    /// Cases recorded.
    pub done: usize,
    /// Succeeded at the final step.
    pub passed: usize,
    /// Failed.
    pub failed: usize,
    /// Could not be run (a policy server that did not answer, a scene the simulator
    /// refused): error records without a run record; the next `test` tries them again.
    pub errored: usize,
    /// Per task.
    pub by_task: BTreeMap<String, TaskRuns>,
    /// Per first failing predicate, `task: predicate`.
    pub by_failure: BTreeMap<String, usize>,
    /// Builds of vlamotor that wrote the records → records; more than one means the
    /// folder mixes builds.
    pub builds: BTreeMap<String, usize>,
}

/// Summarise run records and error records; `cases` is the campaign's size when known.
pub fn summarize_runs(
    records: &[RunRecord],
    errors: &[ErrorRecord],
    cases: Option<usize>,
) -> RunsSummary {
    let done: std::collections::BTreeSet<&str> = records.iter().map(|r| r.id.as_str()).collect();
    // An error record beside a run record is stale (the case ran later): not errored.
    let errored = errors
        .iter()
        .filter(|e| !done.contains(e.id.as_str()))
        .count();
    let mut s = RunsSummary {
        cases: cases
            .unwrap_or(records.len() + errored)
            .max(records.len() + errored),
        done: records.len(),
        errored,
        builds: builds_of(records),
        ..RunsSummary::default()
    };
    for r in records {
        let t = s.by_task.entry(r.task.as_str().to_string()).or_default();
        t.done += 1;
        if r.success_final {
            t.passed += 1;
            s.passed += 1;
        } else {
            s.failed += 1;
        }
        if let Some(f) = &r.failure {
            *s.by_failure
                .entry(format!("{}: {f}", r.task.as_str()))
                .or_default() += 1;
        }
    }
    s
}

/// Per task, in a folder of repair records.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct TaskRepairs {
    /// Cases.
    pub cases: usize,
    /// Repaired.
    pub repaired: usize,
    /// Unrecoverable.
    pub unrecoverable: usize,
}

/// A folder of repair records (`vlamotor repair`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RepairsSummary {
    /// Cases recorded.
    pub cases: usize,
    /// A program succeeded.
    pub repaired: usize,
    /// Every attempt failed.
    pub failed: usize,
    /// The failure's state could not be repaired.
    pub unrecoverable: usize,
    /// The planner could not be reached.
    pub errored: usize,
    /// Share of the recoverable cases (repaired + failed) that were repaired.
    pub repaired_share: Option<f64>,
    /// Repaired cases whose converted trajectory replayed successfully.
    pub replayed: usize,
    /// Demonstrations kept.
    pub demos: usize,
    /// Repaired cases by the attempt that succeeded (`"1"`, `"2"`, …).
    pub attempts: BTreeMap<String, usize>,
    /// Per task.
    pub by_task: BTreeMap<String, TaskRepairs>,
    /// Every attempt's run-time error signal (`grasp-missed`, …; `check-failed` for answers
    /// that never checked).
    pub by_error_signal: BTreeMap<String, usize>,
    /// Cases by the failure kind of their abstraction, with how many were repaired.
    pub by_failure: BTreeMap<String, TaskRepairs>,
    /// Mean wall time per repaired case, seconds.
    pub seconds_per_repaired: Option<f64>,
    /// Model tokens, when the server reported them.
    pub tokens: Option<(u64, u64)>,
}

/// Summarise repair records.
pub fn summarize_repairs(records: &[RepairRecord]) -> RepairsSummary {
    let mut s = RepairsSummary {
        cases: records.len(),
        ..RepairsSummary::default()
    };
    let mut repaired_ms = 0.0;
    let mut tokens: Option<(u64, u64)> = None;
    for r in records {
        let t = s
            .by_task
            .entry(r.task.kind.as_str().to_string())
            .or_default();
        t.cases += 1;
        let kind = r
            .abstraction
            .failure
            .map_or("none", |k| k.as_str())
            .to_string();
        let f = s.by_failure.entry(kind).or_default();
        f.cases += 1;
        match r.status {
            RepairStatus::Repaired => {
                s.repaired += 1;
                t.repaired += 1;
                f.repaired += 1;
                repaired_ms += r.wall_ms;
                *s.attempts.entry(r.attempts.len().to_string()).or_default() += 1;
            }
            RepairStatus::Failed => s.failed += 1,
            RepairStatus::Unrecoverable => {
                s.unrecoverable += 1;
                t.unrecoverable += 1;
                f.unrecoverable += 1;
            }
            RepairStatus::Errored => s.errored += 1,
        }
        if r.replay_success == Some(true) {
            s.replayed += 1;
        }
        s.demos += r.demos.len();
        for a in &r.attempts {
            let signal = match (&a.run, &a.program) {
                (Some(run), _) => run.error_signal.as_ref().map(|e| e.kind.clone()),
                (None, None) if a.planner_error.is_none() => Some("check-failed".to_string()),
                _ => None,
            };
            if let Some(k) = signal {
                *s.by_error_signal.entry(k).or_default() += 1;
            }
            for e in &a.exchanges {
                if let Some(t) = e.tokens {
                    let sum = tokens.get_or_insert((0, 0));
                    sum.0 += t.prompt;
                    sum.1 += t.completion;
                }
            }
        }
    }
    let recoverable = s.repaired + s.failed;
    s.repaired_share =
        (recoverable > 0).then(|| (s.repaired as f64 / recoverable as f64 * 1e4).round() / 1e4);
    s.seconds_per_repaired =
        (s.repaired > 0).then(|| (repaired_ms / s.repaired as f64 / 10.0).round() / 100.0);
    s.tokens = tokens;
    s
}
