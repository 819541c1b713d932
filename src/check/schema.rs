//! JSON Schemas of the program form, built from the live registry (so a user's skill
//! appears in them), in three profiles:
//!
//! - `strict`: accepted by OpenAI structured outputs (root object, every object closed with
//!   `additionalProperties: false`, every property required, optional ones nullable,
//!   no `default`/`oneOf`/`allOf`/`if`; per-skill step objects under `anyOf` with `skill`
//!   a one-value `enum`).
//! - `portable`: plain JSON Schema 2020-12 for providers with looser support (vLLM,
//!   Ollama): optional arguments may be left out, defaults documented.
//! - `validation`: dispatches on `skill` with `if`/`then` so a validator reports errors
//!   against the one skill meant, and accepts strings with units ("6 cm").

use serde_json::{Map, Value as Json, json};

use crate::scene::Scene;
use crate::skills::{Param, Registry, SkillDef, Type};
use crate::task::TaskKind;

/// Which schema to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Profile {
    /// OpenAI strict structured outputs.
    Strict,
    /// Plain JSON Schema for other providers.
    Portable,
    /// Per-skill dispatch for precise validation errors.
    Validation,
}

/// Build the schema; with a scene, object parameters are restricted to its object ids.
pub fn program_schema(registry: &Registry, profile: Profile, scene: Option<&Scene>) -> Json {
    let objects: Option<Vec<String>> = scene.map(|s| s.object_ids().map(str::to_string).collect());
    let ctx = Ctx { profile, objects };
    let steps_items = match profile {
        Profile::Strict | Profile::Portable => {
            json!({"anyOf": registry.iter().map(|d| ctx.step(d)).collect::<Vec<_>>()})
        }
        Profile::Validation => ctx.dispatching_step(registry),
    };
    let task = ctx.task();
    let mut root = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "Repair program",
        "description": "A repair program: the task and the ordered skill calls. Numbers are SI (metres, radians, seconds).",
        "type": "object",
        "properties": {
            "task": match profile {
                Profile::Strict => json!({"anyOf": [task, {"type": "null"}]}),
                _ => task,
            },
            "steps": {"type": "array", "items": steps_items, "minItems": 1, "maxItems": crate::lang::parser::MAX_STEPS},
        },
        "required": match profile {
            Profile::Strict => json!(["task", "steps"]),
            _ => json!(["steps"]),
        },
        "additionalProperties": false,
    });
    if profile == Profile::Validation
        && let Some(m) = root.as_object_mut()
    {
        let steps: Map<String, Json> = registry
            .iter()
            .map(|d| (d.name.to_string(), ctx.step(d)))
            .collect();
        m.insert("$defs".into(), json!({"steps": steps}));
    }
    if profile == Profile::Strict
        && let Some(m) = root.as_object_mut()
    {
        // Strict providers want the bare schema: no `$schema`, no `title`.
        m.remove("$schema");
        m.remove("title");
    }
    root
}

struct Ctx {
    profile: Profile,
    objects: Option<Vec<String>>,
}

impl Ctx {
    fn task(&self) -> Json {
        let kinds: Vec<&str> = TaskKind::ALL.iter().map(|k| k.as_str()).collect();
        let target = match self.profile {
            Profile::Strict => {
                json!({"type": ["string", "null"], "description": "Target B; null for pick_up."})
            }
            _ => json!({"type": "string", "description": "Target B; absent for pick_up."}),
        };
        json!({
            "type": "object",
            "properties": {
                "kind": {"type": "string", "enum": kinds},
                "object": self.object_schema(false),
                "target": target,
            },
            "required": if self.profile == Profile::Strict { json!(["kind", "object", "target"]) } else { json!(["kind", "object"]) },
            "additionalProperties": false,
        })
    }

    fn object_schema(&self, nullable: bool) -> Json {
        let mut s = match &self.objects {
            Some(ids) => json!({"type": "string", "enum": ids}),
            None => json!({"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_]*$"}),
        };
        if nullable {
            nullable_type(&mut s);
            if let Some(Json::Array(e)) = s.get_mut("enum") {
                e.push(Json::Null);
            }
        }
        s
    }

    fn step(&self, def: &SkillDef) -> Json {
        let mut properties = Map::new();
        let mut required = Vec::new();
        for p in &def.params {
            let strict_optional = self.profile == Profile::Strict && !p.required();
            properties.insert(p.name.clone(), self.param(p, strict_optional));
            if p.required() || self.profile == Profile::Strict {
                required.push(p.name.clone());
            }
        }
        let arguments = json!({
            "type": "object",
            "properties": properties,
            "required": required,
            "additionalProperties": false,
        });
        let mut step_required = vec!["step", "skill", "arguments"];
        if self.profile != Profile::Strict {
            step_required.retain(|k| *k != "step");
        }
        json!({
            "type": "object",
            "description": def.summary(),
            "properties": {
                "step": {"type": "integer", "minimum": 1},
                "skill": {"type": "string", "enum": [def.name.as_str()]},
                "arguments": arguments,
            },
            "required": step_required,
            "additionalProperties": false,
        })
    }

    fn param(&self, p: &Param, nullable: bool) -> Json {
        let mut s = match &p.ty {
            Type::Object => self.object_schema(false),
            Type::Length | Type::Angle | Type::Duration | Type::Number => {
                let mut n = json!({"type": "number"});
                if let Some(r) = p.range {
                    n["minimum"] = json!(r.min);
                    n["maximum"] = json!(r.max);
                }
                if self.profile == Profile::Validation && p.ty.dimension().is_some() {
                    let units = match p.ty.dimension() {
                        Some(crate::lang::units::Dimension::Length) => "m|cm|mm",
                        Some(crate::lang::units::Dimension::Angle) => "deg|rad",
                        _ => "s|ms",
                    };
                    n = json!({"anyOf": [n, {"type": "string", "pattern": format!("^[-+]?[0-9]*\\.?[0-9]+ ?({units})$")}]});
                }
                n
            }
            Type::Bool => json!({"type": "boolean"}),
            Type::Task => {
                json!({"type": "string", "enum": TaskKind::ALL.iter().map(|k| k.as_str()).collect::<Vec<_>>()})
            }
            Type::OneOf(members) => json!({"type": "string", "enum": members}),
            Type::Pose => json!({}),
        };
        if nullable {
            nullable_type(&mut s);
            if let Some(Json::Array(e)) = s.get_mut("enum") {
                e.push(Json::Null);
            }
        }
        let mut description = match p.ty.dimension() {
            Some(d) => format!("{} in {}", d.noun(), d.si_symbol()),
            None => p.ty.to_string(),
        };
        if let Some(d) = &p.default {
            description.push_str(&format!("; default {d}"));
        }
        if let Some(m) = s.as_object_mut() {
            m.insert("description".into(), json!(description));
            if self.profile != Profile::Strict
                && let Some(d) = &p.default
            {
                m.insert("default".into(), d.to_json());
            }
        }
        s
    }

    fn dispatching_step(&self, registry: &Registry) -> Json {
        let names: Vec<&str> = registry.names().collect();
        let branches: Vec<Json> = registry
            .iter()
            .map(|d| {
                json!({
                    "if": {"properties": {"skill": {"const": d.name.as_str()}}, "required": ["skill"]},
                    "then": {"$ref": format!("#/$defs/steps/{}", d.name)},
                })
            })
            .collect();
        json!({
            "type": "object",
            "properties": {"skill": {"type": "string", "enum": names}},
            "required": ["skill"],
            "allOf": branches,
        })
    }
}

fn nullable_type(schema: &mut Json) {
    if let Some(t) = schema
        .get("type")
        .and_then(Json::as_str)
        .map(str::to_string)
    {
        schema["type"] = json!([t, "null"]);
    }
}
