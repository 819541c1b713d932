//! The program checker: names, arguments, types and units, ranges, objects, typestate,
//! task coverage and step order. It never stops at the first problem.

use serde_json::{Map, Value as Json, json};

use super::typestate::{AbstractState, Hand, Unmet};
use crate::diag::{Code, Diagnostic, Location, did_you_mean, has_errors, sort_by_location};
use crate::lang::Form;
use crate::lang::ast::{Program, Step, ValueKind};
use crate::scene::Scene;
use crate::skills::args::{ArgShape, ParamShape, match_arguments};
use crate::skills::coerce::{coerce, unknown_unit};
use crate::skills::{AtomArg, Param, Predicate, Registry, SkillDef, SkillName, TypedValue};
use crate::task::TaskKind;

/// What the checker checks against besides the registry.
#[derive(Debug, Clone, Copy, Default)]
pub struct CheckOptions<'a> {
    /// The scene: object ids and its task.
    pub scene: Option<&'a Scene>,
    /// The task kind when neither the program nor the scene names one (`--task`).
    pub task: Option<TaskKind>,
    /// The object the hand holds at the start (`--holding`); empty otherwise.
    pub holding: Option<&'a str>,
}

/// The task a program is checked against.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedTask {
    /// Which task.
    pub kind: TaskKind,
    /// Object A, when known.
    pub object: Option<String>,
    /// Target B, when known.
    pub target: Option<String>,
}

/// One step whose skill and arguments checked out.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedStep {
    /// The skill.
    pub skill: SkillName,
    /// Every parameter with a value (given or default), in declared order, SI.
    pub args: Vec<(String, TypedValue)>,
    /// Names of the parameters the program wrote explicitly.
    pub explicit: Vec<String>,
}

impl CheckedStep {
    /// The value of parameter `name`.
    pub fn arg(&self, name: &str) -> Option<&TypedValue> {
        self.args.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

/// A program that passed the checker: typed, with defaults filled in.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedProgram {
    /// The task, from the program, the scene or `--task`.
    pub task: Option<ResolvedTask>,
    /// The steps.
    pub steps: Vec<CheckedStep>,
}

impl CheckedProgram {
    /// The normalised JSON program: steps numbered 1..n, explicit arguments only, SI numbers.
    pub fn to_json(&self) -> Json {
        let mut root = Map::new();
        if let Some(t) = &self.task {
            let mut task = Map::new();
            task.insert("kind".into(), json!(t.kind.as_str()));
            if let Some(o) = &t.object {
                task.insert("object".into(), json!(o));
            }
            if let Some(b) = &t.target {
                task.insert("target".into(), json!(b));
            }
            root.insert("task".into(), Json::Object(task));
        }
        let steps: Vec<Json> = self
            .steps
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let arguments: Map<String, Json> = s
                    .args
                    .iter()
                    .filter(|(n, _)| s.explicit.contains(n))
                    .map(|(n, v)| (n.clone(), v.to_json()))
                    .collect();
                json!({"step": i + 1, "skill": s.skill.as_str(), "arguments": arguments})
            })
            .collect();
        root.insert("steps".into(), Json::Array(steps));
        Json::Object(root)
    }
}

/// The checker's verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Every problem, sorted by location.
    pub diagnostics: Vec<Diagnostic>,
    /// The checked program when there is no error.
    pub program: Option<CheckedProgram>,
}

impl CheckReport {
    /// Whether there is no error (warnings allowed).
    pub fn ok(&self) -> bool {
        self.program.is_some()
    }
}

/// Check a program; `prior` are diagnostics from reading it (syntax, schema, lenient fixes),
/// which are merged into the report.
pub fn check_program(
    program: &Program,
    registry: &Registry,
    options: &CheckOptions<'_>,
    prior: Vec<Diagnostic>,
) -> CheckReport {
    let mut checker = Checker {
        registry,
        options,
        form: program.form,
        diagnostics: prior,
    };
    let task = checker.resolve_task(program);
    let objects = checker.known_objects(program);
    let mut state = AbstractState::start(
        options.holding.map(str::to_string),
        objects.clone().unwrap_or_default(),
    );
    if let (Some(h), Some(objs)) = (options.holding, &objects)
        && !objs.iter().any(|o| o == h)
    {
        checker.diagnostics.push(
            Diagnostic::new(
                Code::UnknownObject,
                format!("the object held at the start, `{h}`, is not an object of the scene"),
            )
            .suggest(did_you_mean(h, objs.iter().map(String::as_str)))
            .operator_help("`--holding` names the object held at the start"),
        );
    }
    let mut steps = Vec::new();
    for (index, step) in program.steps.iter().enumerate() {
        if let Some(checked) =
            checker.check_step(index, step, task.as_ref(), objects.as_deref(), &mut state)
        {
            steps.push(checked);
        }
    }
    if program.form == Form::Json {
        checker.check_step_order(program);
    }
    if program.steps.is_empty() {
        // One rule for both forms: `{"steps": []}`, a header alone and an empty file are
        // all a program that does nothing, which no task is repaired by (the schema's
        // `minItems: 1` says the same to a model under structured outputs).
        checker.diagnostics.push(
            Diagnostic::new(Code::EmptyProgram, "the program has no steps")
                .expected("at least one skill call")
                .help("write the repair's steps, one skill call each"),
        );
    }
    let mut diagnostics = checker.diagnostics;
    sort_by_location(&mut diagnostics);
    let ok = !has_errors(&diagnostics) && steps.len() == program.steps.len();
    CheckReport {
        program: ok.then_some(CheckedProgram { task, steps }),
        diagnostics,
    }
}

struct Checker<'a> {
    registry: &'a Registry,
    options: &'a CheckOptions<'a>,
    form: Form,
    diagnostics: Vec<Diagnostic>,
}

impl Checker<'_> {
    /// The program's task: its header, else the scene's, else `--task`.
    fn resolve_task(&mut self, program: &Program) -> Option<ResolvedTask> {
        let scene_task = self.options.scene.and_then(|s| s.task.as_ref());
        let Some(header) = &program.task else {
            if let Some(t) = scene_task {
                return Some(ResolvedTask {
                    kind: t.kind,
                    object: Some(t.object.clone()),
                    target: t.target.clone(),
                });
            }
            return self.options.task.map(|kind| ResolvedTask {
                kind,
                object: None,
                target: None,
            });
        };
        let kind = match header.kind.name.parse::<TaskKind>() {
            Ok(k) => k,
            Err(_) => {
                let names = TaskKind::ALL.map(TaskKind::as_str);
                self.diagnostics.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        format!("`{}` is not a task kind", header.kind.name),
                    )
                    .at_opt(header.kind.location.clone())
                    .expected(names.join(" | "))
                    .found(header.kind.name.clone())
                    .suggest(did_you_mean(&header.kind.name, names)),
                );
                return None;
            }
        };
        match (&header.target, kind.has_target()) {
            (None, true) => self.diagnostics.push(
                Diagnostic::new(
                    Code::MissingArgument,
                    format!("a {kind} task needs a target: `task {kind}(object, target)`"),
                )
                .at_opt(header.location.clone()),
            ),
            (Some(t), false) => self.diagnostics.push(
                Diagnostic::new(
                    Code::UnknownArgument,
                    format!("a pick_up task has no target, but `{}` is given", t.name),
                )
                .at_opt(t.location.clone())
                .help("write `task pick_up(object)`"),
            ),
            _ => {}
        }
        if let Some(st) = scene_task
            && (st.kind != kind || st.object != header.object.name)
        {
            self.diagnostics.push(
                Diagnostic::new(
                    Code::NotApplicable,
                    format!(
                        "the program's task `{kind}({})` differs from the scene's `{}({})`",
                        header.object.name, st.kind, st.object
                    ),
                )
                .at_opt(header.location.clone())
                .help("the program's task header wins; check that the scene is the right one"),
            );
        }
        if let Some(scene) = self.options.scene {
            for id in std::iter::once(&header.object).chain(header.target.as_ref()) {
                if scene.object(&id.name).is_none() {
                    self.diagnostics.push(unknown_object(
                        &id.name,
                        id.location.clone(),
                        scene.object_ids(),
                    ));
                }
            }
        }
        Some(ResolvedTask {
            kind,
            object: Some(header.object.name.clone()),
            target: header.target.as_ref().map(|t| t.name.clone()),
        })
    }

    /// Object ids a program may name: the scene's, else the task header's; `None` when unknown.
    fn known_objects(&self, program: &Program) -> Option<Vec<String>> {
        if let Some(scene) = self.options.scene {
            return Some(scene.object_ids().map(str::to_string).collect());
        }
        program.task.as_ref().map(|t| {
            std::iter::once(t.object.name.clone())
                .chain(t.target.as_ref().map(|t| t.name.clone()))
                .collect()
        })
    }

    fn check_step(
        &mut self,
        index: usize,
        step: &Step,
        task: Option<&ResolvedTask>,
        objects: Option<&[String]>,
        state: &mut AbstractState,
    ) -> Option<CheckedStep> {
        let Some(def) = self.registry.get(&step.skill.name) else {
            let suggestions = did_you_mean(&step.skill.name, self.registry.names());
            let guess = match suggestions.as_slice() {
                [one] => self.registry.get(one),
                _ => None,
            };
            let mut d = Diagnostic::new(
                Code::UnknownSkill,
                format!("`{}` is not a skill", step.skill.name),
            )
            .at_opt(step.skill.location.clone())
            .found(step.skill.name.clone());
            if suggestions.is_empty() {
                d = d.help("`vlamotor skills` lists every skill");
            }
            self.diagnostics.push(d.suggest(suggestions));
            // Best guess: check the arguments against the suggested skill, else for units only.
            match guess {
                Some(def) => {
                    let mut scratch = state.clone();
                    let _ = self.check_args(step, def, objects, index, &mut scratch, false);
                }
                None => self.check_units_only(step),
            }
            return None;
        };
        if let Some(t) = task
            && !def.covers.applies_to(t.kind)
        {
            self.diagnostics.push(
                Diagnostic::new(
                    Code::NotApplicable,
                    format!(
                        "`{}` does not apply to a {} task (it covers {})",
                        def.name,
                        t.kind,
                        def.covers.names().join(", ")
                    ),
                )
                .at_opt(step.skill.location.clone())
                .help("the step can still run; check that it is the repair you meant"),
            );
        }
        self.check_args(step, def, objects, index, state, true)
    }

    fn check_args(
        &mut self,
        step: &Step,
        def: &SkillDef,
        objects: Option<&[String]>,
        index: usize,
        state: &mut AbstractState,
        track_state: bool,
    ) -> Option<CheckedStep> {
        let before = self.diagnostics.len();
        let shapes: Vec<ParamShape<'_>> = def.params.iter().map(Param::shape).collect();
        let args: Vec<ArgShape<'_>> = step
            .args
            .iter()
            .map(|a| ArgShape {
                name: a.name.as_ref(),
                location: a.location.as_ref(),
            })
            .collect();
        let (slots, problems) =
            match_arguments(def.name.as_str(), &shapes, &args, step.location.as_ref());
        self.diagnostics.extend(problems);
        let mut values = Vec::new();
        let mut explicit = Vec::new();
        for (param, slot) in def.params.iter().zip(&slots) {
            let given = slot
                .and_then(|i| step.args.get(i))
                .filter(|a| a.value.kind != ValueKind::Null);
            let Some(arg) = given else {
                if slot.is_some() && param.required() {
                    self.diagnostics.push(
                        Diagnostic::new(
                            Code::MissingArgument,
                            format!(
                                "`{}` needs its `{}` argument, found null",
                                def.name, param.name
                            ),
                        )
                        .at_opt(step.location.clone()),
                    );
                }
                if let Some(d) = &param.default {
                    values.push((param.name.clone(), d.clone()));
                }
                continue;
            };
            let what = format!("`{}` of `{}`", param.name, def.name);
            match coerce(&arg.value, &param.ty, self.form, &what) {
                Err(d) => self.diagnostics.push(d),
                Ok(v) => {
                    if let (Some(range), Some(x)) = (param.range, v.as_f64())
                        && !range.contains(x)
                    {
                        let dim = param.ty.dimension();
                        self.diagnostics.push(
                            Diagnostic::new(
                                Code::OutOfRange,
                                format!("{what} is {v}, outside {}", range.describe_human(dim)),
                            )
                            .at_opt(arg.value.location.clone())
                            .expected(range.describe_si(dim))
                            .found(
                                TypedValue::Number(x).to_string()
                                    + &dim
                                        .map(|d| format!(" {}", d.si_symbol()))
                                        .unwrap_or_default(),
                            )
                            .help(range_help(
                                self.form,
                                &arg.value.kind,
                                &v,
                                x,
                                range,
                            )),
                        );
                        continue;
                    }
                    if let (TypedValue::Object(id), Some(objs)) = (&v, objects)
                        && !objs.iter().any(|o| o == id)
                    {
                        self.diagnostics.push(unknown_object(
                            id,
                            arg.value.location.clone(),
                            objs.iter().map(String::as_str),
                        ));
                        continue;
                    }
                    explicit.push(param.name.clone());
                    values.push((param.name.clone(), v));
                }
            }
        }
        if track_state {
            self.check_typestate(step, def, index, &values, state);
        }
        let ok = !self.diagnostics[before..].iter().any(Diagnostic::is_error);
        ok.then(|| CheckedStep {
            skill: def.name.clone(),
            args: values,
            explicit,
        })
    }

    fn check_typestate(
        &mut self,
        step: &Step,
        def: &SkillDef,
        index: usize,
        values: &[(String, TypedValue)],
        state: &mut AbstractState,
    ) {
        let bind = |p: &str| {
            values
                .iter()
                .find(|(n, _)| n == p)
                .and_then(|(_, v)| match v {
                    TypedValue::Object(o) => Some(o.clone()),
                    _ => None,
                })
        };
        for atom in &def.requires {
            if let Err(unmet) = state.check(atom, &bind) {
                let call = format!("`{}`", def.name);
                let by = match &state.hand_changed_by {
                    Some((n, skill)) => format!("step {n} (`{skill}`)"),
                    None => "the start state".to_string(),
                };
                // `--holding` changes the start state only: no help once a step has released.
                let not_holding =
                    matches!(unmet, Unmet::NotHolding(_)) && state.hand_changed_by.is_none();
                let (message, help) = match unmet {
                    Unmet::HandNotEmpty(held) => (
                        format!("{call} needs an empty hand, but {by} left it holding `{held}`"),
                        "release first: `release_object()`".to_string(),
                    ),
                    Unmet::NotHolding(wanted) => {
                        let what = wanted
                            .as_ref()
                            .map_or("something".to_string(), |w| format!("`{w}`"));
                        let it = wanted.map_or("the object".to_string(), |w| format!("`{w}`"));
                        let grasp = self.grasping_skill();
                        let since = if state.hand_changed_by.is_some() {
                            format!("and {by} released it")
                        } else {
                            "and no step before it grasps".to_string()
                        };
                        (
                            format!("{call} needs the hand to hold {what}, {since}"),
                            // The program's author can only add steps: the start
                            // state is the operator's to change (`operator_help`).
                            match grasp {
                                Some(g) => format!(
                                    "add a step before it that grasps {it}, e.g. `{g}(...)`"
                                ),
                                None => format!("add a step before it that grasps {it}"),
                            },
                        )
                    }
                    Unmet::HoldingOther { wanted, held } => (
                        format!("{call} needs the hand to hold `{wanted}`, but it holds `{held}`"),
                        format!("name `{held}`, or release it and grasp `{wanted}`"),
                    ),
                    Unmet::NotLocated(x) => (
                        format!("{call} needs `{x}` to have been perceived"),
                        format!("add `relocalize_object({x})` before it"),
                    ),
                };
                let diagnostic = Diagnostic::new(Code::Precondition, message)
                    .at_opt(
                        step.skill
                            .location
                            .clone()
                            .or_else(|| step.location.clone()),
                    )
                    .expected(match (&atom.arg, bind_atom(atom, &bind)) {
                        (AtomArg::Param(_), Some(o)) => {
                            format!("{}({o})", atom.predicate.as_str())
                        }
                        _ => atom.to_string(),
                    })
                    .found(match &state.hand {
                        Hand::Empty => "hand_empty".to_string(),
                        Hand::Holding(x) => format!("holding({x})"),
                    })
                    .help(help);
                let diagnostic = if not_holding {
                    diagnostic.operator_help(
                        "if the hand already holds the object when the program starts, \
                         check with `--holding OBJECT`",
                    )
                } else {
                    diagnostic
                };
                self.diagnostics.push(diagnostic);
            }
        }
        for atom in &def.ensures {
            state.apply(atom, &bind, index + 1, def.name.as_str());
        }
    }

    /// A skill that ensures `holding(...)`, to suggest when something must be held.
    fn grasping_skill(&self) -> Option<String> {
        self.registry
            .iter()
            .find(|d| {
                d.ensures.iter().any(|a| {
                    a.predicate == Predicate::Holding && matches!(a.arg, AtomArg::Param(_))
                }) && d
                    .requires
                    .iter()
                    .any(|a| a.predicate == Predicate::HandEmpty)
            })
            .map(|d| d.name.to_string())
    }

    /// For a step whose skill is unknown: still report unknown units.
    fn check_units_only(&mut self, step: &Step) {
        for arg in &step.args {
            if let ValueKind::Quantity(q) = &arg.value.kind
                && crate::lang::units::Unit::from_symbol(&q.unit).is_none()
            {
                self.diagnostics
                    .push(unknown_unit(&arg.value, &q.unit, None));
            }
        }
    }

    fn check_step_order(&mut self, program: &Program) {
        for (i, step) in program.steps.iter().enumerate() {
            let Some(number) = &step.number else { continue };
            if number.value != Some(i as i64 + 1) {
                let found = number
                    .value
                    .map_or("a non-integer".to_string(), |v| v.to_string());
                self.diagnostics.push(
                    Diagnostic::new(
                        Code::StepOrder,
                        format!(
                            "step number {found} at position {}; steps run in array order",
                            i + 1
                        ),
                    )
                    .at_opt(number.location.clone())
                    .expected((i + 1).to_string())
                    .found(found)
                    .help("number the steps 1, 2, …, n in order"),
                );
                break;
            }
        }
    }
}

/// Help for an out-of-range value; catches the classic slip of centimetres written as JSON metres.
fn range_help(
    form: Form,
    written: &ValueKind,
    value: &TypedValue,
    x: f64,
    range: crate::skills::Range,
) -> String {
    use crate::lang::units::format_number;
    if form == Form::Json
        && matches!(written, ValueKind::Number(_))
        && matches!(value, TypedValue::Length(_))
        && range.contains(x / 100.0)
    {
        return format!(
            "numbers in JSON are metres: for {} cm write {} (or the string \"{} cm\")",
            format_number(x),
            format_number(x / 100.0),
            format_number(x)
        );
    }
    format!(
        "use a value within {}",
        range.describe_human(value_dimension(value))
    )
}

fn value_dimension(value: &TypedValue) -> Option<crate::lang::units::Dimension> {
    use crate::lang::units::Dimension;
    match value {
        TypedValue::Length(_) => Some(Dimension::Length),
        TypedValue::Angle(_) => Some(Dimension::Angle),
        TypedValue::Duration(_) => Some(Dimension::Duration),
        _ => None,
    }
}

/// The object a parameter atom names, once bound to the step's arguments.
fn bind_atom(atom: &crate::skills::Atom, bind: &dyn Fn(&str) -> Option<String>) -> Option<String> {
    match &atom.arg {
        AtomArg::Param(p) => bind(p),
        _ => None,
    }
}

fn unknown_object<'a>(
    id: &str,
    location: Option<Location>,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Diagnostic {
    let candidates: Vec<&str> = candidates.into_iter().collect();
    Diagnostic::new(
        Code::UnknownObject,
        format!("`{id}` is not an object of the scene"),
    )
    .at_opt(location)
    .expected(if candidates.is_empty() {
        "an object id".to_string()
    } else {
        candidates.join(", ")
    })
    .found(id.to_string())
    .suggest(did_you_mean(id, candidates.iter().copied()))
}

impl CheckReport {
    /// The JSON verdict: `{"ok", "program", "diagnostics"}`; `source` resolves
    /// DSL spans to line and column.
    pub fn to_json(&self, source: Option<crate::diag::render::Source<'_>>) -> Json {
        json!({
            "ok": self.ok(),
            "program": self.program.as_ref().map(CheckedProgram::to_json),
            "diagnostics": self.diagnostics.iter().map(|d| crate::diag::render::to_json(d, source)).collect::<Vec<_>>(),
        })
    }
}

/// Read program text of `form` and check it: the one entry point for files and tools.
pub fn check_text(
    text: &str,
    form: Form,
    registry: &Registry,
    options: &CheckOptions<'_>,
) -> CheckReport {
    let read = super::input::read_program(text, form);
    match read.program {
        Some(program) => check_program(&program, registry, options, read.diagnostics),
        None => CheckReport {
            diagnostics: read.diagnostics,
            program: None,
        },
    }
}
