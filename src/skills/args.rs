//! Matching call arguments to declared parameters: positional in order, then by name.
//!
//! Shared by the program checker and the declaration checker so both report the same
//! `missing-argument`, `unknown-argument` and `duplicate-argument` diagnostics.

use crate::diag::{Code, Diagnostic, Location, did_you_mean};
use crate::lang::ast::Ident;

/// What matching needs to know about a parameter.
#[derive(Debug, Clone, Copy)]
pub struct ParamShape<'a> {
    /// Its name.
    pub name: &'a str,
    /// Must be given (no default, not optional).
    pub required: bool,
}

/// What matching needs to know about an argument.
#[derive(Debug, Clone, Copy)]
pub struct ArgShape<'a> {
    /// The name of a named argument.
    pub name: Option<&'a Ident>,
    /// Where the argument is.
    pub location: Option<&'a Location>,
}

/// For each parameter, the index of the argument that gives it.
pub type Slots = Vec<Option<usize>>;

/// Match `args` to `params` of `callee`; `call_location` is used for missing arguments.
/// Returns the slots and every problem found.
pub fn match_arguments(
    callee: &str,
    params: &[ParamShape<'_>],
    args: &[ArgShape<'_>],
    call_location: Option<&Location>,
) -> (Slots, Vec<Diagnostic>) {
    let mut slots: Slots = vec![None; params.len()];
    let mut diagnostics = Vec::new();
    let mut positional = 0;
    let mut seen_named = false;
    for (i, arg) in args.iter().enumerate() {
        let index = match arg.name {
            None => {
                if seen_named {
                    diagnostics.push(
                        Diagnostic::new(
                            Code::UnknownArgument,
                            "a positional argument follows a named one",
                        )
                        .at_opt(arg.location.cloned())
                        .help("write positional arguments first, then `name: value`"),
                    );
                }
                let index = positional;
                positional += 1;
                if index >= params.len() {
                    let max = params.len();
                    diagnostics.push(
                        Diagnostic::new(
                            Code::UnknownArgument,
                            format!(
                                "`{callee}` takes {max} parameter{}, this is argument {}",
                                if max == 1 { "" } else { "s" },
                                index + 1
                            ),
                        )
                        .at_opt(arg.location.cloned())
                        .expected(signature(callee, params))
                        .help("remove the extra argument, or name it if it belongs to a parameter"),
                    );
                    continue;
                }
                index
            }
            Some(name) => {
                seen_named = true;
                match params.iter().position(|p| p.name == name.name) {
                    Some(index) => index,
                    None => {
                        let suggestions = did_you_mean(&name.name, params.iter().map(|p| p.name));
                        let mut d = Diagnostic::new(
                            Code::UnknownArgument,
                            format!("`{callee}` has no parameter `{}`", name.name),
                        )
                        .at_opt(name.location.clone().or_else(|| arg.location.cloned()))
                        .expected(signature(callee, params))
                        .found(name.name.clone());
                        d = d.suggest(suggestions);
                        diagnostics.push(d);
                        continue;
                    }
                }
            }
        };
        match slots[index] {
            Some(_) => diagnostics.push(
                Diagnostic::new(
                    Code::DuplicateArgument,
                    format!(
                        "parameter `{}` of `{callee}` is given twice",
                        params[index].name
                    ),
                )
                .at_opt(arg.location.cloned())
                .help("keep one of the two arguments"),
            ),
            None => slots[index] = Some(i),
        }
    }
    for (param, slot) in params.iter().zip(&slots) {
        if slot.is_none() && param.required {
            diagnostics.push(
                Diagnostic::new(
                    Code::MissingArgument,
                    format!("`{callee}` needs its `{}` argument", param.name),
                )
                .at_opt(call_location.cloned())
                .expected(signature(callee, params))
                .help(format!("add `{}: ...`", param.name)),
            );
        }
    }
    (slots, diagnostics)
}

/// `skill(a, b, c?)`: the call shape for messages; optional parameters get a `?`.
pub fn signature(callee: &str, params: &[ParamShape<'_>]) -> String {
    let list: Vec<String> = params
        .iter()
        .map(|p| {
            if p.required {
                p.name.to_string()
            } else {
                format!("{}?", p.name)
            }
        })
        .collect();
    format!("{callee}({})", list.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shapes<'a>(names: &'a [Option<Ident>]) -> Vec<ArgShape<'a>> {
        names
            .iter()
            .map(|n| ArgShape {
                name: n.as_ref(),
                location: None,
            })
            .collect()
    }

    #[test]
    fn positional_then_named() {
        let params = [
            ParamShape {
                name: "target",
                required: true,
            },
            ParamShape {
                name: "dx",
                required: false,
            },
            ParamShape {
                name: "dy",
                required: false,
            },
        ];
        let names = [None, Some(Ident::synthetic("dy"))];
        let (slots, d) = match_arguments("place_with_offset", &params, &shapes(&names), None);
        assert!(d.is_empty());
        assert_eq!(slots, [Some(0), None, Some(1)]);
    }

    #[test]
    fn every_problem_is_reported() {
        let params = [
            ParamShape {
                name: "object",
                required: true,
            },
            ParamShape {
                name: "clearance",
                required: false,
            },
        ];
        let names = [
            Some(Ident::synthetic("clearence")),
            None,
            None,
            Some(Ident::synthetic("clearance")),
            None,
        ];
        let (_, d) = match_arguments("move_to_pregrasp", &params, &shapes(&names), None);
        // clearence (unknown), three positional arguments after a named one, the second
        // positional fills `clearance` so the named `clearance` is a duplicate, and the
        // third positional is one too many.
        let count = |code| d.iter().filter(|d| d.code == code).count();
        assert_eq!(count(Code::UnknownArgument), 5, "{d:?}");
        assert_eq!(count(Code::DuplicateArgument), 1, "{d:?}");
        assert_eq!(d[0].suggestions, ["clearance"]);
        assert!(
            d.iter().any(
                |d| d.code == Code::UnknownArgument && d.message.contains("takes 2 parameters")
            )
        );
    }

    #[test]
    fn missing_and_duplicate() {
        let params = [ParamShape {
            name: "width",
            required: true,
        }];
        let (_, d) = match_arguments("change_gripper_width", &params, &[], None);
        assert_eq!(d[0].code, Code::MissingArgument);
        let names = [None, Some(Ident::synthetic("width"))];
        let (_, d) = match_arguments("change_gripper_width", &params, &shapes(&names), None);
        assert_eq!(d[0].code, Code::DuplicateArgument);
    }
}
