//! The four task primitives every layer talks about.
//!
//! This is vocabulary, not behaviour: the language uses it for `task` headers and
//! `covers` clauses, scenes for their task, the simulator for its success checkers.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One of the four tabletop tasks (VLATest's task set).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// Pick up object A.
    PickUp,
    /// Move object A near object B.
    MoveTo,
    /// Put object A on object B.
    PutOn,
    /// Put object A into container B.
    PutInto,
}

impl TaskKind {
    /// Every task kind, in a fixed order.
    pub const ALL: [TaskKind; 4] = [
        TaskKind::PickUp,
        TaskKind::MoveTo,
        TaskKind::PutOn,
        TaskKind::PutInto,
    ];

    /// The spelling used in programs, scenes and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            TaskKind::PickUp => "pick_up",
            TaskKind::MoveTo => "move_to",
            TaskKind::PutOn => "put_on",
            TaskKind::PutInto => "put_into",
        }
    }

    /// Whether the task has a target object B besides the manipulated object A.
    pub fn has_target(self) -> bool {
        !matches!(self, TaskKind::PickUp)
    }
}

impl fmt::Display for TaskKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The text was not one of the four task names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a task kind (expected pick_up, move_to, put_on or put_into)")]
pub struct UnknownTaskKind(pub String);

impl FromStr for TaskKind {
    type Err = UnknownTaskKind;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        TaskKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownTaskKind(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for kind in TaskKind::ALL {
            assert_eq!(kind.as_str().parse::<TaskKind>(), Ok(kind));
            let json = serde_json::to_string(&kind).unwrap();
            assert_eq!(json, format!("\"{}\"", kind.as_str()));
        }
        assert!("pick".parse::<TaskKind>().is_err());
    }
}
