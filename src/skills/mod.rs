//! The skill library: declarations loaded from `skills/*.skill` (embedded) and user
//! directories, validated into [`SkillDef`]s and held in a [`Registry`].
//!
//! Skills are data, not code: the core operations their bodies use are declared once in
//! [`core`], and adding a skill is adding a file.

pub mod args;
pub mod coerce;
pub mod core;
pub mod def;
pub mod load;
pub mod registry;
pub mod types;

pub use def::{Atom, AtomArg, Category, Covers, Param, Predicate, SkillDef, SkillName};
pub use load::{FileReport, SkillSource};
pub use registry::{Registry, RegistryError};
pub use types::{Range, Type, TypedValue};
