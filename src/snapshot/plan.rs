//! The snapshot bodies: a grounded plan, and a physics run's outcome, as stable text.
//!
//! One fact per line, so a line diff says exactly which value moved, and every number at
//! a fixed precision ([`POSITION_MM_DECIMALS`] and the others), so the text is the same on
//! any machine up to the last rounded digit (which [`super::diff`] tolerates).

use std::fmt::Write as _;

use crate::exec::interp::{OpTrace, PoseOut};
use crate::exec::run::RunReport;
use crate::exec::{ErrorSignal, RunTrace, StepStatus};

/// Positions and gripper openings are written in millimetres with this many decimals (0.1 mm).
pub const POSITION_MM_DECIMALS: usize = 1;
/// Joint angles are written in radians with this many decimals (1 mrad).
pub const ANGLE_RAD_DECIMALS: usize = 3;
/// Times and durations are written in seconds with this many decimals (1 ms).
pub const TIME_S_DECIMALS: usize = 3;
/// Quaternion components are written with this many decimals (1e-4, about 0.2 mrad).
pub const QUATERNION_DECIMALS: usize = 4;

/// `v` rounded to `decimals` places, without a minus sign on a value that rounds to zero
/// (a `-0.0` on one machine and `0.0` on another must not differ).
pub fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => s,
    }
}

fn list(values: impl IntoIterator<Item = f64>, decimals: usize) -> String {
    values
        .into_iter()
        .map(|v| fixed(v, decimals))
        .collect::<Vec<_>>()
        .join(", ")
}

fn status(s: StepStatus) -> &'static str {
    match s {
        StepStatus::Ok => "ok",
        StepStatus::Failed => "failed",
        StepStatus::Skipped => "skipped",
    }
}

/// The quaternion [x, y, z, w] at [`QUATERNION_DECIMALS`], with the sign that makes the
/// first non-zero written component of (w, x, y, z) positive: q and −q are one rotation.
/// The sign is chosen after rounding, so a w of −3e-6 written as 0 cannot flip it.
pub fn quaternion_text(q: [f64; 4]) -> String {
    let mut parts: Vec<String> = q.iter().map(|c| fixed(*c, QUATERNION_DECIMALS)).collect();
    let first = [3, 0, 1, 2]
        .into_iter()
        .map(|i| &parts[i])
        .find(|p| p.bytes().any(|b| b.is_ascii_digit() && b != b'0'));
    if first.is_some_and(|p| p.starts_with('-')) {
        parts = q.iter().map(|c| fixed(-*c, QUATERNION_DECIMALS)).collect();
    }
    parts.join(", ")
}

fn pose_lines(out: &mut String, pose: &PoseOut) {
    let _ = writeln!(
        out,
        "    tcp position: {} mm",
        list(pose.position.map(|m| m * 1000.0), POSITION_MM_DECIMALS)
    );
    let _ = writeln!(
        out,
        "    tcp quaternion: {} (x, y, z, w)",
        quaternion_text(pose.quaternion)
    );
}

fn op_lines(out: &mut String, k: usize, op: &OpTrace) {
    let _ = writeln!(out, "  op {k} {} (from {})", op.op, op.from);
    if let Some(pose) = &op.target {
        pose_lines(out, pose);
    }
    if let Some(joints) = &op.joints {
        let _ = writeln!(
            out,
            "    joints: {} rad",
            list(joints.iter().copied(), ANGLE_RAD_DECIMALS)
        );
    }
    if let Some(n) = op.waypoints {
        let _ = writeln!(out, "    waypoints: {n}");
    }
    if let Some(d) = op.duration_s {
        let _ = writeln!(out, "    duration: {} s", fixed(d, TIME_S_DECIMALS));
    }
    if let Some(w) = op.gripper {
        let _ = writeln!(
            out,
            "    gripper opening: {} mm",
            fixed(w * 1000.0, POSITION_MM_DECIMALS)
        );
    }
    if let Some(note) = &op.note {
        let _ = writeln!(out, "    note: {}", one_line(note));
    }
}

/// Messages and notes are free text; a line break in one would read as two facts.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn error_line(out: &mut String, what: &str, error: Option<&ErrorSignal>, duration_s: f64) {
    match error {
        None => {
            let _ = writeln!(out, "{what}: ok, {} s", fixed(duration_s, TIME_S_DECIMALS));
        }
        Some(e) => {
            let _ = writeln!(
                out,
                "{what}: {} at step {}: {}",
                e.kind.as_str(),
                e.step,
                one_line(&e.message)
            );
        }
    }
}

/// The body of a plan snapshot: every step with its status and end time, every core
/// operation with the skill it came from, its TCP target, final joints, waypoint count,
/// duration, gripper opening and note, and the plan's outcome.
pub fn plan_text(trace: &RunTrace) -> String {
    let mut out = String::new();
    for step in &trace.steps {
        // The end time on a line of its own: a step's header stays the same when an
        // earlier step takes longer, so it anchors the diff.
        let _ = writeln!(
            out,
            "step {} {}: {}",
            step.step,
            step.skill,
            status(step.status)
        );
        let _ = writeln!(
            out,
            "  ends at: {} s",
            fixed(step.end_time_s, TIME_S_DECIMALS)
        );
        for (k, op) in step.ops.iter().enumerate() {
            op_lines(&mut out, k + 1, op);
        }
    }
    error_line(&mut out, "plan", trace.error.as_ref(), trace.duration_s);
    out
}

/// The body of a physics snapshot: each step's outcome, the task verdict with every
/// predicate, and the error signal. No trajectories and no measured values: those move
/// with the simulator's floating point, the verdicts do not.
pub fn physics_text(run: &RunReport) -> String {
    let mut out = String::new();
    for step in &run.steps {
        let _ = writeln!(
            out,
            "step {} {}: {}",
            step.step,
            step.skill,
            status(step.status)
        );
    }
    match &run.checker {
        None => {
            let _ = writeln!(out, "task: none");
        }
        Some(c) => {
            let target = c
                .target
                .as_deref()
                .map(|t| format!(" -> {t}"))
                .unwrap_or_default();
            let _ = writeln!(
                out,
                "task {} of {}{target}: final {}, any {}",
                c.kind, c.object, c.success_final, c.success_any
            );
            for p in &c.predicates {
                let _ = writeln!(out, "  predicate {}: {}", p.name, p.holds);
            }
        }
    }
    let _ = writeln!(out, "success: {}", run.success);
    let error = run.feedback.as_ref().map(|f| &f.error_signal);
    match error {
        None => {
            let _ = writeln!(out, "error: none");
        }
        Some(e) => {
            let _ = writeln!(
                out,
                "error: {} at step {}: {}",
                e.kind.as_str(),
                e.step,
                one_line(&e.message)
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_never_writes_a_negative_zero() {
        assert_eq!(fixed(-0.00004, 4), "0.0000");
        assert_eq!(fixed(-0.0, 1), "0.0");
        assert_eq!(fixed(-0.00006, 4), "-0.0001");
        assert_eq!(fixed(123.44999, 1), "123.4");
    }

    #[test]
    fn a_quaternion_is_written_with_one_sign() {
        // w first: −q reads as q.
        assert_eq!(
            quaternion_text([0.1, 0.2, 0.3, -0.9]),
            "-0.1000, -0.2000, -0.3000, 0.9000"
        );
        // A half turn: w rounds to zero, so x decides, and a tiny negative w is not −0.
        assert_eq!(
            quaternion_text([-1.0, 0.0, 0.0, -0.00001]),
            "1.0000, 0.0000, 0.0000, 0.0000"
        );
        assert_eq!(
            quaternion_text([0.0, -0.6, 0.8, 0.0]),
            "0.0000, 0.6000, -0.8000, 0.0000"
        );
    }
}
