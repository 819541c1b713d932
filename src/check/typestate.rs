//! The abstract robot state the checker tracks from step to step.

use std::collections::BTreeSet;

use crate::skills::{Atom, AtomArg, Predicate};

/// What the hand holds, as far as the checker can tell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hand {
    /// Nothing.
    Empty,
    /// This object.
    Holding(String),
}

/// The abstract state: the hand, perceived objects, and which step last changed the hand.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AbstractState {
    /// What the hand holds.
    pub hand: Hand,
    /// Objects perceived since the start.
    pub located: BTreeSet<String>,
    /// 1-based step that last changed the hand, `None` for the start state.
    pub hand_changed_by: Option<(usize, String)>,
}

/// Why a `requires` atom does not hold.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Unmet {
    /// Needs an empty hand, but it holds this object.
    HandNotEmpty(String),
    /// Needs the hand to hold something (or this object), but it is empty.
    NotHolding(Option<String>),
    /// Holds another object than the one required.
    HoldingOther {
        /// Required.
        wanted: String,
        /// Held.
        held: String,
    },
    /// The object was never perceived.
    NotLocated(String),
}

impl AbstractState {
    /// The start state: hand empty (or holding `holding`), every given object perceived.
    pub fn start(
        holding: Option<String>,
        located: impl IntoIterator<Item = String>,
    ) -> AbstractState {
        AbstractState {
            hand: holding.map_or(Hand::Empty, Hand::Holding),
            located: located.into_iter().collect(),
            hand_changed_by: None,
        }
    }

    /// Check one `requires` atom; `bind` maps parameter names to object ids.
    pub fn check(&self, atom: &Atom, bind: &dyn Fn(&str) -> Option<String>) -> Result<(), Unmet> {
        let arg = match &atom.arg {
            AtomArg::Param(p) => bind(p),
            AtomArg::None | AtomArg::Any => None,
        };
        match (atom.predicate, &self.hand) {
            (Predicate::HandEmpty, Hand::Empty) => Ok(()),
            (Predicate::HandEmpty, Hand::Holding(x)) => Err(Unmet::HandNotEmpty(x.clone())),
            (Predicate::Holding, Hand::Empty) => Err(Unmet::NotHolding(arg)),
            (Predicate::Holding, Hand::Holding(held)) => match arg {
                Some(wanted) if wanted != *held => Err(Unmet::HoldingOther {
                    wanted,
                    held: held.clone(),
                }),
                _ => Ok(()),
            },
            (Predicate::Located, _) => match arg {
                Some(x) if !self.located.contains(&x) => Err(Unmet::NotLocated(x)),
                _ => Ok(()),
            },
        }
    }

    /// Apply one `ensures` atom made true by step `step` (1-based) of skill `skill`.
    pub fn apply(
        &mut self,
        atom: &Atom,
        bind: &dyn Fn(&str) -> Option<String>,
        step: usize,
        skill: &str,
    ) {
        let arg = match &atom.arg {
            AtomArg::Param(p) => bind(p),
            AtomArg::None | AtomArg::Any => None,
        };
        match atom.predicate {
            Predicate::HandEmpty => {
                self.hand = Hand::Empty;
                self.hand_changed_by = Some((step, skill.to_string()));
            }
            Predicate::Holding => {
                if let Some(x) = arg {
                    self.hand = Hand::Holding(x);
                    self.hand_changed_by = Some((step, skill.to_string()));
                }
            }
            Predicate::Located => {
                if let Some(x) = arg {
                    self.located.insert(x);
                }
            }
        }
    }
}
