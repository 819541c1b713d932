//! Types of skill parameters and body expressions, and typed values in SI units.

use std::fmt;

use crate::lang::units::{Dimension, format_number, format_si};
use crate::task::TaskKind;

/// The type of a parameter or of a body expression.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Type {
    /// An object id of the scene.
    Object,
    /// Metres.
    Length,
    /// Radians.
    Angle,
    /// Seconds.
    Duration,
    /// A dimensionless number.
    Number,
    /// `true` / `false`.
    Bool,
    /// One of the four task kinds.
    Task,
    /// One of a closed set of words, `one_of(top, side)`.
    OneOf(Vec<String>),
    /// An end-effector pose (body expressions only).
    Pose,
}

impl Type {
    /// The dimension of quantity types.
    pub fn dimension(&self) -> Option<Dimension> {
        match self {
            Type::Length => Some(Dimension::Length),
            Type::Angle => Some(Dimension::Angle),
            Type::Duration => Some(Dimension::Duration),
            _ => None,
        }
    }

    /// Parse a type name written in a declaration (`one_of` is handled by the caller).
    pub fn from_name(name: &str) -> Option<Type> {
        Some(match name {
            "object" => Type::Object,
            "length" => Type::Length,
            "angle" => Type::Angle,
            "duration" => Type::Duration,
            "number" => Type::Number,
            "bool" => Type::Bool,
            "task" => Type::Task,
            "pose" => Type::Pose,
            _ => return None,
        })
    }

    /// Names a declaration may use for parameter types.
    pub const PARAM_TYPE_NAMES: [&'static str; 7] = [
        "object", "length", "angle", "duration", "number", "bool", "task",
    ];

    /// Whether a value of type `self` may be passed where `expected` is wanted.
    /// A `one_of` fits a wider `one_of` that contains all of its members.
    pub fn fits(&self, expected: &Type) -> bool {
        match (self, expected) {
            (Type::OneOf(a), Type::OneOf(b)) => a.iter().all(|m| b.contains(m)),
            (a, b) => a == b,
        }
    }

    /// "a length", "one of top, side"…
    pub fn describe(&self) -> String {
        match self {
            Type::OneOf(members) => format!("one of {}", members.join(", ")),
            Type::Object => "an object id".to_string(),
            Type::Angle => "an angle".to_string(),
            other => format!("a {other}"),
        }
    }
}

impl fmt::Display for Type {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Type::Object => f.write_str("object"),
            Type::Length => f.write_str("length"),
            Type::Angle => f.write_str("angle"),
            Type::Duration => f.write_str("duration"),
            Type::Number => f.write_str("number"),
            Type::Bool => f.write_str("bool"),
            Type::Task => f.write_str("task"),
            Type::Pose => f.write_str("pose"),
            Type::OneOf(m) => write!(f, "one_of({})", m.join(", ")),
        }
    }
}

/// A checked argument value, quantities in SI units.
#[derive(Debug, Clone, PartialEq)]
pub enum TypedValue {
    /// An object id.
    Object(String),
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
    /// A task kind.
    Task(TaskKind),
    /// A member of an enumeration.
    Word(String),
}

impl TypedValue {
    /// The numeric SI value of quantities and numbers.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            TypedValue::Length(v)
            | TypedValue::Angle(v)
            | TypedValue::Duration(v)
            | TypedValue::Number(v) => Some(*v),
            _ => None,
        }
    }

    /// The JSON form of the value (SI numbers, strings for names).
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            TypedValue::Object(s) | TypedValue::Word(s) => serde_json::json!(s),
            TypedValue::Task(t) => serde_json::json!(t.as_str()),
            TypedValue::Bool(b) => serde_json::json!(b),
            TypedValue::Length(v)
            | TypedValue::Angle(v)
            | TypedValue::Duration(v)
            | TypedValue::Number(v) => serde_json::Number::from_f64(*v)
                .map_or(serde_json::Value::Null, serde_json::Value::Number),
        }
    }
}

impl fmt::Display for TypedValue {
    /// SI quantities print in the unit a person reads best (`6 cm`, `90 deg`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TypedValue::Object(s) | TypedValue::Word(s) => f.write_str(s),
            TypedValue::Task(t) => write!(f, "{t}"),
            TypedValue::Bool(b) => write!(f, "{b}"),
            TypedValue::Length(v) => f.write_str(&format_si(*v, Dimension::Length)),
            TypedValue::Angle(v) => f.write_str(&format_si(*v, Dimension::Angle)),
            TypedValue::Duration(v) => f.write_str(&format_si(*v, Dimension::Duration)),
            TypedValue::Number(v) => f.write_str(&format_number(*v)),
        }
    }
}

/// An inclusive range of a numeric parameter, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

impl Range {
    /// Whether `v` lies in the range (with a relative tolerance for unit conversion noise).
    pub fn contains(&self, v: f64) -> bool {
        let eps = 1e-9 * (1.0 + self.min.abs().max(self.max.abs()));
        v >= self.min - eps && v <= self.max + eps
    }

    /// `0 m..0.08 m`: SI, as the JSON output promises.
    pub fn describe_si(&self, dimension: Option<Dimension>) -> String {
        let unit = dimension
            .map(|d| format!(" {}", d.si_symbol()))
            .unwrap_or_default();
        format!(
            "{}{unit}..{}{unit}",
            format_number(self.min),
            format_number(self.max)
        )
    }

    /// `0 cm..8 cm`: for people.
    pub fn describe_human(&self, dimension: Option<Dimension>) -> String {
        match dimension {
            Some(d) => format!("{}..{}", format_si(self.min, d), format_si(self.max, d)),
            None => format!("{}..{}", format_number(self.min), format_number(self.max)),
        }
    }
}
