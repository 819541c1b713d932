//! Typing a literal against a declared type: units to SI, names to objects, words to members.
//!
//! One function, [`coerce`], serves declaration defaults and program arguments, so a
//! default and an argument are held to the same rules.

use super::types::{Type, TypedValue};
use crate::diag::{Code, Diagnostic, did_you_mean};
use crate::lang::Form;
use crate::lang::ast::{Value, ValueKind};
use crate::lang::units::{Dimension, Unit, format_number};
use crate::task::TaskKind;

/// Type `value` as `ty`; `what` names it in messages ("argument `width` of
/// `change_gripper_width`"). Null must be handled by the caller.
pub fn coerce(value: &Value, ty: &Type, form: Form, what: &str) -> Result<TypedValue, Diagnostic> {
    let found = value.kind.describe();
    let mismatch = |help: Option<String>| {
        let d = Diagnostic::new(
            Code::TypeMismatch,
            format!(
                "{what} must be {}, found {} `{found}`",
                ty.describe(),
                value.kind.noun()
            ),
        )
        .at_opt(value.location.clone())
        .expected(ty.describe())
        .found(found.clone());
        match help {
            Some(h) => d.help(h),
            None => d,
        }
    };
    if let Some(dimension) = ty.dimension() {
        return match &value.kind {
            ValueKind::Quantity(q) => {
                let Some(unit) = Unit::from_symbol(&q.unit) else {
                    return Err(unknown_unit(value, &q.unit, Some(dimension)));
                };
                if unit.dimension() != dimension {
                    return Err(mismatch(Some(format!(
                        "`{found}` is {} {}; write the {} in {}",
                        article(unit.dimension().noun()),
                        unit.dimension().noun(),
                        dimension.noun(),
                        dimension.spelling_hint()
                    ))));
                }
                finite(unit.to_si(q.value), value, what).map(|v| typed(dimension, v))
            }
            ValueKind::Number(n) => match form {
                Form::Json => finite(*n, value, what).map(|v| typed(dimension, v)),
                Form::Dsl => Err(missing_unit(value, *n, dimension, what)),
            },
            _ => Err(mismatch(Some(format!(
                "write {} in {}",
                article_noun(dimension),
                dimension.spelling_hint()
            )))),
        };
    }
    match (ty, &value.kind) {
        (Type::Number, ValueKind::Number(n)) => finite(*n, value, what).map(TypedValue::Number),
        (Type::Number, ValueKind::Quantity(_)) => Err(mismatch(Some(
            "this parameter is dimensionless: write the number without a unit".into(),
        ))),
        (Type::Bool, ValueKind::Bool(b)) => Ok(TypedValue::Bool(*b)),
        (Type::Object, ValueKind::Ident(id)) => Ok(TypedValue::Object(id.clone())),
        (Type::Object, ValueKind::Str(s))
            if form == Form::Dsl && crate::scene::is_identifier(s) =>
        {
            Err(mismatch(Some(format!(
                "object ids are names: write `{s}` without quotes"
            ))))
        }
        (Type::Task, ValueKind::Ident(word)) => {
            word.parse::<TaskKind>().map(TypedValue::Task).map_err(|_| {
                let names = TaskKind::ALL.map(TaskKind::as_str);
                let suggestions = did_you_mean(word, names);
                mismatch(None)
                    .expected(names.join(" | "))
                    .suggest(suggestions)
            })
        }
        (Type::OneOf(members), ValueKind::Ident(word)) => {
            if members.contains(word) {
                Ok(TypedValue::Word(word.clone()))
            } else {
                let suggestions = did_you_mean(word, members.iter().map(String::as_str));
                Err(Diagnostic::new(
                    Code::TypeMismatch,
                    format!(
                        "{what} must be one of {}, found `{word}`",
                        members.join(", ")
                    ),
                )
                .at_opt(value.location.clone())
                .expected(members.join(" | "))
                .found(word.clone())
                .suggest(suggestions))
            }
        }
        (Type::Bool, ValueKind::Ident(word))
            if matches!(word.as_str(), "True" | "False" | "yes" | "no") =>
        {
            Err(mismatch(Some("write `true` or `false`".into())))
        }
        (Type::Bool, ValueKind::Str(word)) if matches!(word.trim(), "true" | "false") => {
            Err(mismatch(Some(format!(
                "a boolean is written without quotes: `{}`",
                word.trim()
            ))))
        }
        (Type::Object, ValueKind::Number(_) | ValueKind::Quantity(_)) => Err(mismatch(Some(
            "name an object of the scene, e.g. `coke_can`".into(),
        ))),
        _ => Err(mismatch(None)),
    }
}

fn typed(dimension: Dimension, v: f64) -> TypedValue {
    match dimension {
        Dimension::Length => TypedValue::Length(v),
        Dimension::Angle => TypedValue::Angle(v),
        Dimension::Duration => TypedValue::Duration(v),
    }
}

fn finite(v: f64, value: &Value, what: &str) -> Result<f64, Diagnostic> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(
            Diagnostic::new(Code::TypeMismatch, format!("{what} is not a finite number"))
                .at_opt(value.location.clone())
                .expected("a finite number")
                .found(value.kind.describe()),
        )
    }
}

fn article(noun: &str) -> &'static str {
    if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    }
}

fn article_noun(d: Dimension) -> String {
    format!("{} {}", article(d.noun()), d.noun())
}

/// The `missing-unit` diagnostic, with the two spellings a person would choose.
fn missing_unit(value: &Value, n: f64, dimension: Dimension, what: &str) -> Diagnostic {
    // Offer the readings a person would mean: small numbers are metres, larger ones centimetres.
    let (a, b) = match dimension {
        Dimension::Length if n.abs() < 1.0 => (
            format!("{} m", format_number(n)),
            format!("{} cm", format_number(n * 100.0)),
        ),
        Dimension::Length => (
            format!("{} cm", format_number(n)),
            format!("{} mm", format_number(n)),
        ),
        Dimension::Angle if n.abs() > std::f64::consts::TAU => (
            format!("{} deg", format_number(n)),
            format!("{} rad", format_number(n.to_radians())),
        ),
        Dimension::Angle => (
            format!("{} deg", format_number(n)),
            format!("{} rad", format_number(n)),
        ),
        Dimension::Duration => (
            format!("{} s", format_number(n)),
            format!("{} ms", format_number(n * 1000.0)),
        ),
    };
    Diagnostic::new(
        Code::MissingUnit,
        format!(
            "{what} is {} but `{}` has no unit",
            article_noun(dimension),
            format_number(n)
        ),
    )
    .at_opt(value.location.clone())
    .expected(format!(
        "{} with a unit ({})",
        article_noun(dimension),
        dimension.spelling_hint()
    ))
    .found(format_number(n))
    .help(format!("write {a} or {b}"))
}

/// `syntax` diagnostic for a unit word the language does not know.
pub fn unknown_unit(value: &Value, unit: &str, dimension: Option<Dimension>) -> Diagnostic {
    let candidates: Vec<&str> = Unit::ALL
        .iter()
        .filter(|u| dimension.is_none_or(|d| u.dimension() == d))
        .map(|u| u.symbol())
        .collect();
    let mut suggestions = did_you_mean(unit, candidates.iter().copied());
    if suggestions.is_empty() {
        suggestions = match unit {
            "in" | "inch" | "inches" | "ft" | "feet" => vec!["cm".to_string()],
            "degree" | "degrees" | "°" => vec!["deg".to_string()],
            "meter" | "meters" | "metre" | "metres" => vec!["m".to_string()],
            "sec" | "secs" | "second" | "seconds" => vec!["s".to_string()],
            _ => Vec::new(),
        };
    }
    Diagnostic::new(Code::Syntax, format!("`{unit}` is not a unit"))
        .at_opt(value.location.clone())
        .expected(candidates.join(", "))
        .found(unit.to_string())
        .suggest(suggestions)
        .help("lengths take m, cm or mm; angles deg or rad; durations s or ms")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lang::ast::Quantity;

    fn q(value: f64, unit: &str) -> Value {
        Value {
            kind: ValueKind::Quantity(Quantity {
                value,
                number_text: format_number(value),
                unit: unit.into(),
            }),
            location: None,
        }
    }
    fn v(kind: ValueKind) -> Value {
        Value {
            kind,
            location: None,
        }
    }

    #[test]
    fn quantities_to_si() {
        assert_eq!(
            coerce(&q(6.0, "cm"), &Type::Length, Form::Dsl, "w"),
            Ok(TypedValue::Length(0.06))
        );
        assert_eq!(
            coerce(&q(90.0, "deg"), &Type::Angle, Form::Dsl, "a"),
            Ok(TypedValue::Angle(std::f64::consts::FRAC_PI_2))
        );
        assert_eq!(
            coerce(&v(ValueKind::Number(0.06)), &Type::Length, Form::Json, "w"),
            Ok(TypedValue::Length(0.06))
        );
    }

    #[test]
    fn errors_have_the_right_codes() {
        let e = coerce(&v(ValueKind::Number(0.02)), &Type::Length, Form::Dsl, "w").unwrap_err();
        assert_eq!(e.code, Code::MissingUnit);
        assert_eq!(e.help.as_deref(), Some("write 0.02 m or 2 cm"));
        assert_eq!(
            coerce(&q(5.0, "deg"), &Type::Length, Form::Dsl, "w")
                .unwrap_err()
                .code,
            Code::TypeMismatch
        );
        let e = coerce(&q(5.0, "inch"), &Type::Length, Form::Dsl, "w").unwrap_err();
        assert_eq!(
            (e.code, e.suggestions.as_slice()),
            (Code::Syntax, &["cm".to_string()][..])
        );
        assert_eq!(
            coerce(&v(ValueKind::Number(3.0)), &Type::Object, Form::Dsl, "o")
                .unwrap_err()
                .code,
            Code::TypeMismatch
        );
        let e = coerce(
            &v(ValueKind::Str("true".into())),
            &Type::Bool,
            Form::Json,
            "b",
        )
        .unwrap_err();
        assert_eq!(e.code, Code::TypeMismatch);
        assert_eq!(
            e.help.as_deref(),
            Some("a boolean is written without quotes: `true`")
        );
        let members = Type::OneOf(vec!["top".into(), "front".into()]);
        let e = coerce(
            &v(ValueKind::Ident("fornt".into())),
            &members,
            Form::Dsl,
            "d",
        )
        .unwrap_err();
        assert_eq!(e.suggestions, ["front"]);
        let e = coerce(
            &v(ValueKind::Ident("put".into())),
            &Type::Task,
            Form::Dsl,
            "k",
        )
        .unwrap_err();
        assert_eq!(e.code, Code::TypeMismatch);
        assert!(
            coerce(
                &v(ValueKind::Number(f64::INFINITY)),
                &Type::Length,
                Form::Json,
                "w"
            )
            .is_err()
        );
    }
}
