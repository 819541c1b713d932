//! The syntax tree shared by the DSL and the JSON form.
//!
//! Nodes keep where they came from ([`Location`]: byte spans for DSL text, JSON
//! Pointers for JSON) and the text as written (numbers, units), so the printer can
//! reproduce a program and diagnostics can point into it. Nothing here is typed:
//! units and names are resolved by the checker against the skill registry.

use crate::diag::Location;

/// Which surface syntax a program was read from; it decides what a bare number means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Form {
    /// `*.repair` text: bare numbers are dimensionless, quantities need units.
    Dsl,
    /// The JSON form: bare numbers are SI (metres, radians, seconds).
    Json,
}

/// A whole Repair program.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The syntax it was read from.
    pub form: Form,
    /// The optional `task kind(object[, target])` header.
    pub task: Option<TaskHeader>,
    /// The steps, in execution order.
    pub steps: Vec<Step>,
    /// Comment lines before the task header (or before the first step's own comments).
    pub leading_comments: Vec<String>,
    /// Comment lines after the last step.
    pub trailing_comments: Vec<String>,
}

/// `task put_on(coke_can, blue_plate)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskHeader {
    /// The task kind as written (validated by the checker).
    pub kind: Ident,
    /// Object A.
    pub object: Ident,
    /// Target B, if written.
    pub target: Option<Ident>,
    /// The whole header.
    pub location: Option<Location>,
    /// A comment at the end of the header line.
    pub trailing_comment: Option<String>,
}

/// A name with its location.
#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    /// The name.
    pub name: String,
    /// Where it was written.
    pub location: Option<Location>,
}

impl Ident {
    /// A name without a location (built by tools, not parsed).
    pub fn synthetic(name: impl Into<String>) -> Ident {
        Ident {
            name: name.into(),
            location: None,
        }
    }
}

/// One skill call.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The skill's name.
    pub skill: Ident,
    /// Arguments in written order (positional ones first in well-formed DSL).
    pub args: Vec<Arg>,
    /// The whole call.
    pub location: Option<Location>,
    /// Comment lines right above the step.
    pub comments: Vec<String>,
    /// A comment at the end of the step's line.
    pub trailing_comment: Option<String>,
    /// The `step` number written in JSON, if any (checked for order).
    pub number: Option<StepNumber>,
}

/// A JSON `step` field as written.
#[derive(Debug, Clone, PartialEq)]
pub struct StepNumber {
    /// The value, if it was an integer.
    pub value: Option<i64>,
    /// Where.
    pub location: Option<Location>,
}

/// One argument: positional (`can`) or named (`dy: -1 cm`).
#[derive(Debug, Clone, PartialEq)]
pub struct Arg {
    /// The parameter name for named arguments.
    pub name: Option<Ident>,
    /// The value.
    pub value: Value,
    /// The whole argument.
    pub location: Option<Location>,
}

/// A literal value with its location.
#[derive(Debug, Clone, PartialEq)]
pub struct Value {
    /// What was written.
    pub kind: ValueKind,
    /// Where.
    pub location: Option<Location>,
}

/// The literal forms of the language.
#[derive(Debug, Clone, PartialEq)]
pub enum ValueKind {
    /// A number with a unit word: `6 cm`, `-15 deg`, or a JSON string `"6 cm"`.
    Quantity(Quantity),
    /// A bare number.
    Number(f64),
    /// An identifier: an object id, an enum member, a task kind.
    Ident(String),
    /// A string literal.
    Str(String),
    /// `true` / `false`.
    Bool(bool),
    /// JSON `null`: the argument is absent (allowed for optional parameters).
    Null,
}

/// A number followed by a unit word, kept as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Quantity {
    /// The numeric value in the written unit.
    pub value: f64,
    /// The number exactly as written, for faithful printing.
    pub number_text: String,
    /// The unit word as written (maybe not a known unit).
    pub unit: String,
}

impl ValueKind {
    /// How the value reads in a message: `6 cm`, `coke_can`, `"text"`, `true`.
    pub fn describe(&self) -> String {
        match self {
            ValueKind::Quantity(q) => format!("{} {}", q.number_text, q.unit),
            ValueKind::Number(n) => crate::lang::units::format_number(*n),
            ValueKind::Ident(s) => s.clone(),
            ValueKind::Str(s) => format!("{s:?}"),
            ValueKind::Bool(b) => b.to_string(),
            ValueKind::Null => "null".to_string(),
        }
    }

    /// The kind of literal, for type-mismatch messages: "a length", "a number"…
    pub fn noun(&self) -> String {
        match self {
            ValueKind::Quantity(q) => match crate::lang::units::Unit::from_symbol(&q.unit) {
                Some(u) => format!("{} {}", article(u.dimension().noun()), u.dimension().noun()),
                None => "a quantity".to_string(),
            },
            ValueKind::Number(_) => "a number".to_string(),
            ValueKind::Ident(_) => "a name".to_string(),
            ValueKind::Str(_) => "a string".to_string(),
            ValueKind::Bool(_) => "a boolean".to_string(),
            ValueKind::Null => "null".to_string(),
        }
    }
}

fn article(noun: &str) -> &'static str {
    if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    }
}
