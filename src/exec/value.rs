//! Values during grounding: typed arguments plus poses.

use crate::robot::Pose;
use crate::skills::TypedValue;
use crate::task::TaskKind;

/// A value an expression evaluates to.
#[derive(Debug, Clone, PartialEq)]
pub enum Val {
    /// An end-effector (TCP) pose in the robot base frame.
    Pose(Pose),
    /// Metres.
    Length(f64),
    /// Radians.
    Angle(f64),
    /// Seconds.
    Duration(f64),
    /// Dimensionless.
    Number(f64),
    /// Boolean.
    Bool(bool),
    /// An object id.
    Object(String),
    /// A task kind.
    Task(TaskKind),
    /// An enumeration member (approach directions…).
    Word(String),
    /// An optional parameter that was not given.
    Absent,
}

impl From<&TypedValue> for Val {
    fn from(v: &TypedValue) -> Val {
        match v {
            TypedValue::Object(s) => Val::Object(s.clone()),
            TypedValue::Length(x) => Val::Length(*x),
            TypedValue::Angle(x) => Val::Angle(*x),
            TypedValue::Duration(x) => Val::Duration(*x),
            TypedValue::Number(x) => Val::Number(*x),
            TypedValue::Bool(b) => Val::Bool(*b),
            TypedValue::Task(t) => Val::Task(*t),
            TypedValue::Word(w) => Val::Word(w.clone()),
        }
    }
}

impl Val {
    /// The pose, if this is one.
    pub fn pose(&self) -> Option<Pose> {
        match self {
            Val::Pose(p) => Some(*p),
            _ => None,
        }
    }

    /// A scalar (length, angle, duration, number).
    pub fn scalar(&self) -> Option<f64> {
        match self {
            Val::Length(x) | Val::Angle(x) | Val::Duration(x) | Val::Number(x) => Some(*x),
            _ => None,
        }
    }

    /// An object id.
    pub fn object(&self) -> Option<&str> {
        match self {
            Val::Object(s) => Some(s),
            _ => None,
        }
    }

    /// An enumeration member.
    pub fn word(&self) -> Option<&str> {
        match self {
            Val::Word(s) => Some(s),
            _ => None,
        }
    }
}
