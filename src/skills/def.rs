//! A validated skill: what the registry holds and the checker and interpreter use.

use std::collections::BTreeSet;
use std::fmt;

use serde::Serialize;

use super::types::{Range, Type, TypedValue};
use crate::lang::decl::CallExpr;
use crate::task::TaskKind;

/// A skill's name, as programs call it.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct SkillName(String);

impl SkillName {
    /// Wrap a name (validated by the loader as an identifier).
    pub fn new(name: impl Into<String>) -> SkillName {
        SkillName(name.into())
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for SkillName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The three categories of the repair library.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Category {
    /// Re-estimate what the robot believes.
    Perception,
    /// Move the end effector.
    Motion,
    /// Act on objects: grasp, place, release.
    Interaction,
}

impl Category {
    /// Parse a category name.
    pub fn from_name(s: &str) -> Option<Category> {
        Some(match s {
            "perception" => Category::Perception,
            "motion" => Category::Motion,
            "interaction" => Category::Interaction,
            _ => return None,
        })
    }

    /// The name.
    pub fn as_str(self) -> &'static str {
        match self {
            Category::Perception => "perception",
            Category::Motion => "motion",
            Category::Interaction => "interaction",
        }
    }
}

/// What a skill's `covers` line means, for listings (`vlamotor skills`, human and JSON).
///
/// Kept beside [`Covers::applies_to`], the rule it describes, so the two cannot drift.
pub const COVERS_DOC: &str = "`covers` names the tasks a skill is meant for; using it in a \
program of another task is a `not-applicable` warning. Every task (pick_up, move_to, put_on, \
put_into) begins by picking its object up, so a skill that covers pick_up serves all four: \
`change_gripper_width` covers pick_up and belongs in a put_on repair too. `covers all` is \
every task outright.";

/// Which task primitives a skill applies to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Covers {
    /// Every task.
    All,
    /// These primitives.
    Tasks(BTreeSet<TaskKind>),
}

impl Covers {
    /// Whether the skill applies to a program whose task is `task`.
    ///
    /// Every task starts by picking its object up, so a skill that covers `pick_up`
    /// applies to all four tasks; otherwise the task itself must be covered.
    pub fn applies_to(&self, task: TaskKind) -> bool {
        match self {
            Covers::All => true,
            Covers::Tasks(tasks) => tasks.contains(&task) || tasks.contains(&TaskKind::PickUp),
        }
    }

    /// The tasks the skill may be used in, in [`TaskKind::ALL`] order: what `covers`
    /// means once `pick_up`'s place at the start of every task is taken into account.
    pub fn applicable_tasks(&self) -> Vec<TaskKind> {
        TaskKind::ALL
            .into_iter()
            .filter(|&t| self.applies_to(t))
            .collect()
    }

    /// Names for listings: `["all"]` or the task names.
    pub fn names(&self) -> Vec<&'static str> {
        match self {
            Covers::All => vec!["all"],
            Covers::Tasks(t) => t.iter().map(|k| k.as_str()).collect(),
        }
    }
}

/// One declared parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Its name.
    pub name: String,
    /// Its type.
    pub ty: Type,
    /// May be left out; then it has no value.
    pub optional: bool,
    /// Value when not given.
    pub default: Option<TypedValue>,
    /// Allowed values, SI.
    pub range: Option<Range>,
}

impl Param {
    /// Must be given by every call.
    pub fn required(&self) -> bool {
        !self.optional && self.default.is_none()
    }

    /// What argument matching needs to know.
    pub fn shape(&self) -> super::args::ParamShape<'_> {
        super::args::ParamShape {
            name: &self.name,
            required: self.required(),
        }
    }
}

/// The typestate predicates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Predicate {
    /// The gripper holds nothing.
    HandEmpty,
    /// The gripper holds an object.
    Holding,
    /// The object's pose has been perceived since it last moved.
    Located,
}

impl Predicate {
    /// Parse a predicate name.
    pub fn from_name(s: &str) -> Option<Predicate> {
        Some(match s {
            "hand_empty" => Predicate::HandEmpty,
            "holding" => Predicate::Holding,
            "located" => Predicate::Located,
            _ => return None,
        })
    }

    /// The name.
    pub fn as_str(self) -> &'static str {
        match self {
            Predicate::HandEmpty => "hand_empty",
            Predicate::Holding => "holding",
            Predicate::Located => "located",
        }
    }

    /// Whether the predicate takes an object argument.
    pub fn takes_object(self) -> bool {
        !matches!(self, Predicate::HandEmpty)
    }
}

/// The argument of a state atom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AtomArg {
    /// `hand_empty`.
    None,
    /// A parameter of the skill (`holding(object)`).
    Param(String),
    /// `holding(any)`: some object.
    Any,
}

/// A `requires` / `ensures` atom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Atom {
    /// The predicate.
    pub predicate: Predicate,
    /// Its argument.
    pub arg: AtomArg,
}

impl fmt::Display for Atom {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.arg {
            AtomArg::None => f.write_str(self.predicate.as_str()),
            AtomArg::Param(p) => write!(f, "{}({p})", self.predicate.as_str()),
            AtomArg::Any => write!(f, "{}(any)", self.predicate.as_str()),
        }
    }
}

/// A validated skill declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillDef {
    /// Its name.
    pub name: SkillName,
    /// The doc comment, lines joined with newlines.
    pub doc: String,
    /// Perception, motion or interaction.
    pub category: Category,
    /// Task primitives it applies to.
    pub covers: Covers,
    /// Parameters in declared order.
    pub params: Vec<Param>,
    /// State it needs.
    pub requires: Vec<Atom>,
    /// State it establishes.
    pub ensures: Vec<Atom>,
    /// The body, type-checked against the core and the other skills.
    pub body: Vec<CallExpr>,
    /// Where it was declared (`skills/retry_grasp.skill` for built-ins, a path otherwise).
    pub origin: String,
}

impl SkillDef {
    /// The parameter called `name`.
    pub fn param(&self, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| p.name == name)
    }

    /// The first line of the doc comment.
    pub fn summary(&self) -> &str {
        self.doc.lines().next().unwrap_or("")
    }

    /// The signature as people and models read it:
    /// `name(param: type? = default in lo..hi, …)`.
    pub fn signature(&self) -> String {
        let params: Vec<String> = self
            .params
            .iter()
            .map(|p| {
                let mut s = format!("{}: {}", p.name, p.ty);
                if p.optional {
                    s.push('?');
                }
                if let Some(d) = &p.default {
                    s.push_str(&format!(" = {d}"));
                }
                if let Some(r) = p.range {
                    s.push_str(&format!(" in {}", r.describe_human(p.ty.dimension())));
                }
                s
            })
            .collect();
        format!("{}({})", self.name, params.join(", "))
    }
}
