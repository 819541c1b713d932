//! The stable diagnostic codes: their spelling, default severity and explanation live here only.

use std::fmt;
use std::str::FromStr;

use serde::{Serialize, Serializer};

use super::Severity;

/// A stable diagnostic code. Users and tools match on the kebab-case spelling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Code {
    /// The text does not parse.
    Syntax,
    /// No JSON could be recovered.
    Json,
    /// JSON of the wrong shape.
    Schema,
    /// Skill not in the registry.
    UnknownSkill,
    /// A declared parameter without default was not given.
    MissingArgument,
    /// An argument name the skill does not declare.
    UnknownArgument,
    /// The same parameter given twice.
    DuplicateArgument,
    /// A value of the wrong type.
    TypeMismatch,
    /// A bare number where a length, angle or duration is expected (DSL).
    MissingUnit,
    /// Outside the declared range.
    OutOfRange,
    /// Not an object of the scene.
    UnknownObject,
    /// A `requires` the steps before cannot make true.
    Precondition,
    /// The skill does not cover the program's task.
    NotApplicable,
    /// JSON step numbers not 1..n in order.
    StepOrder,
    /// The VLM text needed a lenient repair.
    LenientFix,
    /// A skill declaration is malformed (duplicate parameter, unknown category, bad atom…).
    InvalidDeclaration,
    /// Input larger or deeper than vlamotor accepts.
    InputLimit,
    /// A program without a single step (either form).
    EmptyProgram,
    /// Two objects of a scene occupy the same space.
    SceneOverlap,
    /// A scene object hangs above the table and above anything under it.
    SceneFloating,
    /// A scene object reaches below the table top.
    SceneSunk,
    /// A scene object stands beyond the table's edge.
    SceneOffTable,
    /// A scene object is farther from the robot's base than the arm reaches.
    SceneOutOfReach,
}

impl Code {
    /// Every code, in documentation order.
    pub const ALL: [Code; 23] = [
        Code::Syntax,
        Code::Json,
        Code::Schema,
        Code::UnknownSkill,
        Code::MissingArgument,
        Code::UnknownArgument,
        Code::DuplicateArgument,
        Code::TypeMismatch,
        Code::MissingUnit,
        Code::OutOfRange,
        Code::UnknownObject,
        Code::Precondition,
        Code::NotApplicable,
        Code::StepOrder,
        Code::LenientFix,
        Code::InvalidDeclaration,
        Code::InputLimit,
        Code::EmptyProgram,
        Code::SceneOverlap,
        Code::SceneFloating,
        Code::SceneSunk,
        Code::SceneOffTable,
        Code::SceneOutOfReach,
    ];

    /// The stable spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Code::Syntax => "syntax",
            Code::Json => "json",
            Code::Schema => "schema",
            Code::UnknownSkill => "unknown-skill",
            Code::MissingArgument => "missing-argument",
            Code::UnknownArgument => "unknown-argument",
            Code::DuplicateArgument => "duplicate-argument",
            Code::TypeMismatch => "type-mismatch",
            Code::MissingUnit => "missing-unit",
            Code::OutOfRange => "out-of-range",
            Code::UnknownObject => "unknown-object",
            Code::Precondition => "precondition",
            Code::NotApplicable => "not-applicable",
            Code::StepOrder => "step-order",
            Code::LenientFix => "lenient-fix",
            Code::InvalidDeclaration => "invalid-declaration",
            Code::InputLimit => "input-limit",
            Code::EmptyProgram => "empty-program",
            Code::SceneOverlap => "scene-overlap",
            Code::SceneFloating => "scene-floating",
            Code::SceneSunk => "scene-sunk",
            Code::SceneOffTable => "scene-off-table",
            Code::SceneOutOfReach => "scene-out-of-reach",
        }
    }

    /// The severity a diagnostic of this code has unless a caller overrides it.
    pub fn default_severity(self) -> Severity {
        match self {
            Code::NotApplicable
            | Code::StepOrder
            | Code::LenientFix
            | Code::SceneOverlap
            | Code::SceneFloating
            | Code::SceneSunk
            | Code::SceneOffTable
            | Code::SceneOutOfReach => Severity::Warning,
            _ => Severity::Error,
        }
    }

    /// One paragraph for `vlamotor explain CODE`.
    pub fn explain(self) -> &'static str {
        match self {
            Code::Syntax => {
                "The program text does not follow the Repair grammar. A program has one skill call per line, \
                 `skill(arg, name: value)`, optional `# comments` and an optional first line `task kind(object[, target])`. \
                 The diagnostic points at the first character the parser could not accept (not where it gave up \
                 backtracking) and lists what it expected there. Every line is parsed on its own after a failure, so \
                 one bad line does not hide the problems of the others. Unknown units such as `3 inch` are reported here too."
            }
            Code::Json => {
                "No JSON document could be recovered from the text, even after the lenient repairs that `vlm-check` \
                 applies (code fences, prose, comments, trailing commas, single or smart quotes, unquoted keys, \
                 truncated brackets). Ask the model to answer with the JSON object only."
            }
            Code::Schema => {
                "The JSON parsed but has the wrong shape: the root must be an object with a `steps` array (a bare \
                 array of steps is accepted with a warning), each step an object with a string `skill` and an object \
                 `arguments`, and `task` an object with `kind`, `object` and, except for pick_up, `target`. \
                 The path is a JSON Pointer to the offending value. `vlamotor schema` prints the exact schema."
            }
            Code::UnknownSkill => {
                "The skill is not in the registry: neither one of the built-in skills (`vlamotor skills` lists them) \
                 nor one declared in a `--skills` directory. The closest names are suggested when one is clearly \
                 closest. In a skill declaration's body the same code reports an unknown core operation or skill."
            }
            Code::MissingArgument => {
                "A parameter that has no default was not given. Arguments are positional in declared order, then \
                 `name: value`; `vlamotor skills` shows each skill's parameters and defaults."
            }
            Code::UnknownArgument => {
                "A named argument does not match any parameter of the skill, or more positional arguments were given \
                 than the skill has parameters. The closest parameter name is suggested."
            }
            Code::DuplicateArgument => {
                "The same parameter was given twice, for example once by position and once by name. Keep one."
            }
            Code::TypeMismatch => {
                "The value has the wrong type for its parameter: an angle where a length is expected, a number where \
                 an object is expected, a word that is not a member of an enumeration, a task name that is not \
                 pick_up, move_to, put_on or put_into. Lengths take m, cm or mm; angles deg or rad; durations s or ms."
            }
            Code::MissingUnit => {
                "A bare number was written where a length, an angle or a duration is expected. In the DSL, units are \
                 required because unit confusion is the mistake types catch best: write `0.02 m` or `2 cm`, `15 deg`. \
                 In JSON, bare numbers are SI (metres, radians, seconds) and strings such as \"2 cm\" are accepted."
            }
            Code::OutOfRange => {
                "The value is outside the range the skill declares, for example a gripper width of 12 cm when the \
                 Panda's gripper opens 8 cm, or an offset beyond ±20 cm. The expected range is given in SI units."
            }
            Code::UnknownObject => {
                "The identifier is not an object of the scene (given with `--scene`) nor the program's task. The \
                 closest object ids are suggested. Without a scene, object ids are only checked against the task header."
            }
            Code::Precondition => {
                "A skill `requires` a state (such as `holding(any)` or `hand_empty`) that no earlier step makes true. \
                 The checker tracks the abstract state step by step from the start state (hand empty, or holding the \
                 object given with `--holding`), applying each skill's `ensures`. Add the step that establishes it."
            }
            Code::NotApplicable => {
                "The skill does not cover the program's task. Every task involves picking up its object, so skills \
                 that cover pick_up apply to all four tasks; skills that cover only placing (put_on, put_into) or a \
                 target do not apply to a pick_up task. This is a warning: the program can still run."
            }
            Code::StepOrder => {
                "The JSON `step` numbers are not 1, 2, …, n in order. Steps run in array order regardless; the \
                 numbers are renumbered in the normalised program. This is a warning."
            }
            Code::LenientFix => {
                "`vlm-check` had to repair the model's text before it could read it: a markdown fence or prose \
                 stripped, a trailing comma or comment removed, single or smart quotes replaced, keys quoted, \
                 truncated output closed. A repair that loses nothing of the program is a warning; `--strict` makes \
                 them errors so a pipeline can insist on clean output. A repair that loses what the model wrote is \
                 always an error and quotes the lost text: an answer cut off (the unfinished last step or call is \
                 dropped, found `truncated`), or a skill call or step left out because prose separates it from the \
                 program (found `dropped-call`). The rule is the same for JSON and Repair text."
            }
            Code::InvalidDeclaration => {
                "A skill declaration is malformed: a duplicate parameter, an unknown parameter type, category or \
                 covered task, a default outside its range or of the wrong type, a state atom that names no parameter, \
                 or a body that calls skills recursively. The declaration is skipped; the others still load."
            }
            Code::EmptyProgram => {
                "The program has no steps: an empty `.repair` file or model answer, one with only comments \
                 or a task header, or JSON with an empty `steps` array. The rule is the same for both forms, and \
                 the JSON schema says it too (`minItems: 1`). A repair that does nothing cannot fix a failure; \
                 ask for the steps."
            }
            Code::SceneOverlap => {
                "Two objects of the scene occupy the same space: their solids interpenetrate by more than 1 mm \
                 (a container's walls and floor count, its inside does not). Up to 1 cm it is a warning: the \
                 simulator pushes them apart when it starts, and they jump. Deeper it is an error: where the \
                 objects end up is the solver's choice, so a run or a grounding from that scene means nothing, \
                 and `run`, `ground` and `test` refuse it. Move one of them."
            }
            Code::SceneFloating => {
                "An object's bottom is more than 5 mm above the table top and above every object under it, so \
                 it drops when the simulation starts. A warning: the object lands somewhere near. Set its \
                 position z to its support's top plus half its height (a box's centre is its position)."
            }
            Code::SceneSunk => {
                "An object reaches more than 5 mm below the table top. A warning while its centre is above the \
                 top (the simulator pushes it up); an error when its centre is below the top, since the object \
                 is then under the table, where no run can mean anything. The message gives the position z it \
                 should have."
            }
            Code::SceneOffTable => {
                "An object's centre is beyond the table's edge, so it falls (a fixed object stays where it \
                 is, but the arm cannot put anything on it from the table). A warning."
            }
            Code::SceneOutOfReach => {
                "A movable object is farther from the robot's base axis (horizontally) than the Panda reaches \
                 at table height, 0.855 m, so no grasp can reach it. A warning: the program is checked and \
                 run, and the motion will fail with ik-unreachable."
            }
            Code::InputLimit => {
                "The input is larger or more deeply nested than vlamotor accepts (1 MiB of text, 64 levels of \
                 nesting, 1000 steps). A repair program is a few hundred bytes; the model is probably looping."
            }
        }
    }
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for Code {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.as_str())
    }
}

/// What went wrong at run time: the kind of a run's error signal (`vlamotor run`, the
/// repair loop). Defined here, beside the diagnostic codes, so that every stable spelling
/// and its `explain` paragraph live in one place; `exec::feedback` re-exports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorKind {
    /// No joint configuration reaches a target pose.
    IkUnreachable,
    /// No collision-free motion was found.
    NoPath,
    /// The arm would hit (or hit) something.
    Collision,
    /// The fingers closed without holding the object.
    GraspMissed,
    /// The object slid in the grasp.
    GraspSlipped,
    /// The object fell out of the gripper.
    ObjectDropped,
    /// The object was released away from the target region.
    PlacementMisaligned,
    /// The task's success checker is not satisfied at the end.
    TaskNotMet,
    /// A step needs something the world does not offer (an object to place while holding nothing…).
    InvalidState,
}

impl ErrorKind {
    /// Every kind, in documentation order.
    pub const ALL: [ErrorKind; 9] = [
        ErrorKind::IkUnreachable,
        ErrorKind::NoPath,
        ErrorKind::Collision,
        ErrorKind::GraspMissed,
        ErrorKind::GraspSlipped,
        ErrorKind::ObjectDropped,
        ErrorKind::PlacementMisaligned,
        ErrorKind::TaskNotMet,
        ErrorKind::InvalidState,
    ];

    /// The stable spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::IkUnreachable => "ik-unreachable",
            ErrorKind::NoPath => "no-path",
            ErrorKind::Collision => "collision",
            ErrorKind::GraspMissed => "grasp-missed",
            ErrorKind::GraspSlipped => "grasp-slipped",
            ErrorKind::ObjectDropped => "object-dropped",
            ErrorKind::PlacementMisaligned => "placement-misaligned",
            ErrorKind::TaskNotMet => "task-not-met",
            ErrorKind::InvalidState => "invalid-state",
        }
    }

    /// One paragraph for `vlamotor explain KIND`.
    pub fn explain(self) -> &'static str {
        match self {
            ErrorKind::IkUnreachable => {
                "A runtime error signal: no joint configuration of the arm reaches a pose a step asks for. \
                 The closed-form solver's branches and seeded restarts were all tried; the message gives \
                 the residual. The target is out of reach or needs an impossible wrist orientation: move it \
                 closer, make offsets and clearances smaller, or approach from another side."
            }
            ErrorKind::NoPath => {
                "A runtime error signal: the motion planner found no collision-free motion to a reachable \
                 pose. A straight Cartesian line and then RRT-Connect were tried within their budget. Something blocks every way there, often the held object or a neighbour: add \
                 a waypoint, raise the clearance, or approach from another side."
            }
            ErrorKind::Collision => {
                "A runtime error signal: a link of the arm other than the fingers touched an object, or \
                 planning found that the motion would. Fingers may touch what they grasp, and a held \
                 object may touch its target. Raise the clearance of the approach or pre-place, or add a \
                 waypoint around the obstacle."
            }
            ErrorKind::GraspMissed => {
                "A runtime error signal: the fingers closed but do not hold the object with both pads. \
                 The message says why: the gripper was opened narrower than the object (the fingers \
                 landed on it), the fingers closed on nothing or beside it, or only one finger touches it. \
                 The hand holds nothing afterwards. Open the gripper wider than the object, recenter the \
                 grasp point, or relocalize the object first."
            }
            ErrorKind::GraspSlipped => {
                "A runtime error signal: the held object slid in the grasp. It moved more than 1 cm \
                 against the hand while being carried, so it is no longer where the hand holds it. Grasp lower or \
                 more centrally, stabilize the grasp before moving, or move more slowly."
            }
            ErrorKind::ObjectDropped => {
                "A runtime error signal: the object fell out of the gripper. It left the fingers while \
                 the hand carried it and is more than 3 cm from where it should be; the hand holds nothing \
                 afterwards. Grasp it \
                 again where it lies (relocalize it first), lower and more centrally."
            }
            ErrorKind::PlacementMisaligned => {
                "A runtime error signal: the object was put down away from the target. Every step ran \
                 and the object was released, but it rests off the plate, outside the basket or not near \
                 the target; the state deviation's target offset says by how much in x, y and z. Correct the place offset \
                 by that amount. A program that never grasps the object reports task-not-met instead."
            }
            ErrorKind::TaskNotMet => {
                "A runtime error signal: every step ran, but the task is not done at the end. The message \
                 lists the success checker's predicates that fail (for example `grasped` or `lifted` for \
                 pick_up, or a put_on whose object was never picked up). Add the steps the task still needs."
            }
            ErrorKind::InvalidState => {
                "A runtime error signal: a step asks for something the world does not offer. Examples: \
                 an object that is not there, a pose that cannot be computed, or a skill that expands too \
                 deeply. The message names the step's problem; check the objects and \
                 the order of the steps."
            }
        }
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ErrorKind {
    type Err = UnknownCode;

    fn from_str(s: &str) -> Result<ErrorKind, UnknownCode> {
        ErrorKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownCode(s.to_string()))
    }
}

/// The paragraph `vlamotor explain NAME` prints: for a diagnostic code or a runtime error
/// signal's kind (the two sets of spellings do not overlap).
pub fn explain(name: &str) -> Option<&'static str> {
    name.parse::<Code>()
        .map(Code::explain)
        .or_else(|_| name.parse::<ErrorKind>().map(ErrorKind::explain))
        .ok()
}

/// The text is not a diagnostic code.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a diagnostic code")]
pub struct UnknownCode(pub String);

impl FromStr for Code {
    type Err = UnknownCode;

    fn from_str(s: &str) -> Result<Code, UnknownCode> {
        Code::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| UnknownCode(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_are_unique_and_parse_back() {
        let mut seen = std::collections::BTreeSet::new();
        for code in Code::ALL {
            assert!(seen.insert(code.as_str()));
            assert_eq!(code.as_str().parse::<Code>(), Ok(code));
            assert!(code.explain().len() > 80);
            assert_eq!(explain(code.as_str()), Some(code.explain()));
        }
        for kind in ErrorKind::ALL {
            assert!(
                seen.insert(kind.as_str()),
                "{kind} is also a diagnostic code"
            );
            assert_eq!(kind.as_str().parse::<ErrorKind>(), Ok(kind));
            assert!(kind.explain().len() > 80);
            assert_eq!(explain(kind.as_str()), Some(kind.explain()));
            // The serialised spelling (run reports, repair records) is the explained one.
            assert_eq!(
                serde_json::to_value(kind).ok(),
                Some(serde_json::Value::from(kind.as_str()))
            );
        }
        assert_eq!(explain("no-such-code"), None);
    }
}
