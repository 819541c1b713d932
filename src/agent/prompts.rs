//! Prompt templates: embedded defaults (`prompts/*.md`), overridable from a folder, with
//! named slots `{name}` filled at request time.

use std::path::Path;

use crate::fsio;

/// Largest template file read.
const MAX_TEMPLATE_BYTES: u64 = 256 << 10;

/// The slots a template may use; any other `{…}` is left as written.
pub const SLOTS: [&str; 7] = [
    "instruction",
    "abstraction",
    "observation",
    "objects",
    "skills",
    "feedback",
    "answer_format",
];

/// The templates of the VLM planner.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prompts {
    /// The system message.
    pub system: String,
    /// The user message of an attempt.
    pub repair: String,
    /// How to answer in JSON.
    pub answer_json: String,
    /// How to answer in the DSL.
    pub answer_dsl: String,
    /// The request for a failure abstraction (`--abstraction vlm`).
    pub abstraction: String,
}

impl Default for Prompts {
    fn default() -> Self {
        Prompts {
            system: include_str!("../../prompts/system.md").to_string(),
            repair: include_str!("../../prompts/repair.md").to_string(),
            answer_json: include_str!("../../prompts/answer_json.md").to_string(),
            answer_dsl: include_str!("../../prompts/answer_dsl.md").to_string(),
            abstraction: include_str!("../../prompts/abstraction.md").to_string(),
        }
    }
}

impl Prompts {
    /// The embedded templates, with each file of the same name in `dir` taking the place of
    /// its embedded one.
    pub fn with_dir(dir: &Path) -> Result<Prompts, fsio::FileError> {
        let mut p = Prompts::default();
        for (name, slot) in [
            ("system.md", &mut p.system),
            ("repair.md", &mut p.repair),
            ("answer_json.md", &mut p.answer_json),
            ("answer_dsl.md", &mut p.answer_dsl),
            ("abstraction.md", &mut p.abstraction),
        ] {
            let path = dir.join(name);
            if path.exists() {
                *slot = fsio::read_text(&path, MAX_TEMPLATE_BYTES)?;
            }
        }
        Ok(p)
    }
}

/// `template` with every `{slot}` of [`SLOTS`] replaced by its value in `values`.
pub fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() * 2);
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        let slot = after.find('}').map(|close| &after[..close]);
        match slot.and_then(|name| {
            SLOTS
                .contains(&name)
                .then(|| values.iter().find(|(n, _)| *n == name).map(|(_, v)| *v))
                .map(|v| (name, v.unwrap_or("")))
        }) {
            Some((name, value)) => {
                out.push_str(value);
                rest = &after[name.len() + 1..];
            }
            None => {
                out.push('{');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_known_slots_are_filled() {
        let t = "a {instruction} {\"task\": 1} {unknown} {feedback}";
        assert_eq!(
            fill(t, &[("instruction", "pick"), ("feedback", "none")]),
            "a pick {\"task\": 1} {unknown} none"
        );
        assert_eq!(fill("{skills}", &[]), "");
        assert_eq!(fill("{", &[]), "{");
    }

    #[test]
    fn the_embedded_templates_use_known_slots() {
        let p = Prompts::default();
        for slot in [
            "instruction",
            "abstraction",
            "skills",
            "feedback",
            "answer_format",
        ] {
            assert!(p.repair.contains(&format!("{{{slot}}}")), "{slot}");
        }
    }
}
