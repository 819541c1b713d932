//! The skill registry: built-in declarations, plus user directories that add or override.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::def::{SkillDef, SkillName};
use super::load::{FileReport, SkillSource, load_sources};
use super::types::Type;
use crate::lang::printer::{ParamSig, Signatures};

include!(concat!(env!("OUT_DIR"), "/embedded_skills.rs"));

/// Largest declaration file accepted (256 KiB).
pub const MAX_SKILL_FILE_BYTES: u64 = 256 * 1024;

/// Every skill a program may call.
#[derive(Debug, Clone, PartialEq)]
pub struct Registry {
    skills: BTreeMap<SkillName, SkillDef>,
}

/// A `--skills` directory could not be read.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum RegistryError {
    /// Reading the directory or a file failed.
    #[error("cannot read skill declarations in `{path}`: {source}")]
    #[diagnostic(code(skills::io), help("--skills takes a directory of *.skill files"))]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file is too large to be a declaration.
    #[error(
        "`{path}` is {bytes} bytes, more than the {MAX_SKILL_FILE_BYTES} a declaration file may have"
    )]
    #[diagnostic(code(skills::too_large))]
    TooLarge {
        /// The path.
        path: PathBuf,
        /// Its size.
        bytes: u64,
    },
}

impl Registry {
    /// The built-in skills only. Their declarations are tested to load cleanly.
    pub fn builtin() -> Registry {
        Registry::from_sources(Vec::new()).0
    }

    /// Built-ins plus every `*.skill` file in `dirs` (a file may override a built-in).
    /// Declaration problems come back as reports; the valid skills still load.
    pub fn with_dirs(dirs: &[PathBuf]) -> Result<(Registry, Vec<FileReport>), RegistryError> {
        let mut user = Vec::new();
        for dir in dirs {
            user.extend(read_dir(dir)?);
        }
        Ok(Registry::from_sources(user))
    }

    /// Built-ins plus the given user sources, in order.
    pub fn from_sources(user: Vec<SkillSource>) -> (Registry, Vec<FileReport>) {
        let mut sources: Vec<SkillSource> = EMBEDDED_SKILLS
            .iter()
            .map(|(name, text)| SkillSource {
                origin: format!("skills/{name}"),
                text: (*text).to_string(),
            })
            .collect();
        let overridable = sources.len();
        sources.extend(user);
        let (skills, reports) = load_sources(&sources, overridable);
        (Registry { skills }, reports)
    }

    /// The skill called `name`.
    pub fn get(&self, name: &str) -> Option<&SkillDef> {
        self.skills.get(&SkillName::new(name))
    }

    /// Every skill, by name.
    pub fn iter(&self) -> impl Iterator<Item = &SkillDef> {
        self.skills.values()
    }

    /// Every skill name.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.skills.keys().map(SkillName::as_str)
    }

    /// How many skills there are.
    pub fn len(&self) -> usize {
        self.skills.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.skills.is_empty()
    }
}

fn read_dir(dir: &Path) -> Result<Vec<SkillSource>, RegistryError> {
    let io = |source| RegistryError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "skill"))
        .collect();
    paths.sort();
    let mut out = Vec::new();
    for path in paths {
        let io = |source| RegistryError::Io {
            path: path.clone(),
            source,
        };
        let bytes = std::fs::metadata(&path).map_err(io)?.len();
        if bytes > MAX_SKILL_FILE_BYTES {
            return Err(RegistryError::TooLarge { path, bytes });
        }
        let text = std::fs::read_to_string(&path).map_err(io)?;
        out.push(SkillSource {
            origin: path.display().to_string(),
            text,
        });
    }
    Ok(out)
}

impl Signatures for Registry {
    fn params(&self, skill: &str) -> Option<Vec<ParamSig>> {
        self.get(skill).map(|def| {
            def.params
                .iter()
                .map(|p| ParamSig {
                    name: p.name.clone(),
                    positional: p.required()
                        || matches!(p.ty, Type::Object | Type::Task | Type::OneOf(_)),
                    dimension: p.ty.dimension(),
                })
                .collect()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_skills_load_cleanly() {
        let (registry, reports) = Registry::from_sources(Vec::new());
        assert!(reports.is_empty(), "{reports:#?}");
        assert_eq!(
            registry.len(),
            16,
            "{:?}",
            registry.names().collect::<Vec<_>>()
        );
        let width = registry.get("change_gripper_width").unwrap();
        assert_eq!(
            width.params[0].range,
            Some(crate::skills::Range {
                min: 0.0,
                max: 0.08
            })
        );
        assert!(width.summary().starts_with("Set the gripper opening"));
    }

    #[test]
    fn user_file_adds_and_overrides_and_bad_files_report() {
        let user = vec![
            SkillSource {
                origin: "mine/push.skill".into(),
                text: "/// Push A sideways.\nskill push_object(object: object, distance: length = 5 cm in 0 cm..20 cm)\n  category motion\n  covers all\n{\n  move_linear(offset(pose_of(object), distance, 0 cm, 0 cm))\n}\n".into(),
            },
            SkillSource {
                origin: "mine/bad.skill".into(),
                text: "skill wobble(x: lenght, y: length = 3 in 0 cm..1 cm)\n  category moton\n{\n  move_to(grasp_pse(x))\n  teleport(x)\n}\n".into(),
            },
            SkillSource {
                origin: "mine/release.skill".into(),
                text: "/// Override.\nskill release_object()\n  category interaction\n  covers put_on\n  requires holding(any)\n  ensures hand_empty\n{\n  open_gripper()\n}\n".into(),
            },
        ];
        let (registry, reports) = Registry::from_sources(user);
        assert!(registry.get("push_object").is_some());
        assert!(registry.get("wobble").is_none());
        assert_eq!(registry.get("release_object").unwrap().params.len(), 0);
        assert_eq!(reports.len(), 1, "{reports:#?}");
        let codes: Vec<_> = reports[0]
            .diagnostics
            .iter()
            .map(|d| d.code.as_str())
            .collect();
        assert_eq!(
            codes,
            ["invalid-declaration", "missing-unit", "invalid-declaration"],
            "{reports:#?}"
        );
        assert_eq!(reports[0].diagnostics[0].suggestions, ["length"]);
    }
}
