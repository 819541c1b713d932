//! Reading and validating scene files.

use std::path::Path;

use super::{SCENE_FORMAT, Scene, Shape};

/// Scene files larger than this are refused before parsing (16 MiB).
pub const MAX_SCENE_BYTES: u64 = 16 * 1024 * 1024;

/// Largest extent accepted for any object, in metres: a tabletop scene has nothing bigger.
const MAX_EXTENT_M: f64 = 5.0;

/// Why a scene could not be used.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene `{origin}`: {source}")]
    #[diagnostic(code(scene::io), help("check the path and its permissions"))]
    Io {
        /// The path as given.
        origin: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_SCENE_BYTES`].
    #[error("scene `{origin}` is {bytes} bytes, more than the {max} bytes a scene may have")]
    #[diagnostic(
        code(scene::too_large),
        help("a tabletop scene is a few kilobytes; is this the right file?")
    )]
    TooLarge {
        /// The path as given.
        origin: String,
        /// Its size.
        bytes: u64,
        /// The limit.
        max: u64,
    },
    /// The text is not JSON of the scene's shape.
    #[error("scene `{origin}` line {line} column {column}: {message}")]
    #[diagnostic(
        code(scene::parse),
        help(
            "docs/scene-format.md describes every field and `vlamotor schema --of scene` prints the schema; examples/ has scenes and `vlamotor generate` makes them"
        )
    )]
    Parse {
        /// The path as given.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What serde said.
        message: String,
    },
    /// The JSON parsed but describes an impossible scene; every problem is listed.
    #[error("scene `{origin}` is invalid:\n{}", problems.iter().map(|p| format!("  - {p}")).collect::<Vec<_>>().join("\n"))]
    #[diagnostic(
        code(scene::invalid),
        help("fix every listed field; lengths are metres and angles radians")
    )]
    Invalid {
        /// The path as given.
        origin: String,
        /// One sentence per problem.
        problems: Vec<String>,
    },
}

impl Scene {
    /// Read and validate a scene file (`-` reads standard input).
    pub fn from_path(path: &Path) -> Result<Scene, SceneError> {
        if crate::fsio::is_stdio(path) {
            let origin = "<stdin>".to_string();
            let text = crate::fsio::read_text(path, MAX_SCENE_BYTES).map_err(|e| {
                let source = match e {
                    crate::fsio::FileError::Io { source, .. } => source,
                    other => std::io::Error::other(other.to_string()),
                };
                SceneError::Io {
                    origin: origin.clone(),
                    source,
                }
            })?;
            return Scene::from_json_str(&text, &origin);
        }
        let origin = path.display().to_string();
        let io = |source| SceneError::Io {
            origin: origin.clone(),
            source,
        };
        let bytes = std::fs::metadata(path).map_err(io)?.len();
        if bytes > MAX_SCENE_BYTES {
            return Err(SceneError::TooLarge {
                origin,
                bytes,
                max: MAX_SCENE_BYTES,
            });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        let mut scene = Scene::from_json_str(&text, &origin)?;
        scene.resolve_paths(path.parent().unwrap_or(Path::new("")));
        Ok(scene)
    }

    /// Resolve the paths the scene names (`robot.urdf`) against `dir`, the directory of the
    /// file the scene came from: the one rule for a path inside a scene, as for any path
    /// inside a file. [`Scene::from_path`] applies it; a caller that parsed scene text read
    /// from a file ([`Scene::from_json_str`]) calls it with that file's directory. An
    /// absolute path stays as it is.
    pub fn resolve_paths(&mut self, dir: &Path) {
        if let Some(urdf) = &self.robot.urdf {
            self.robot.urdf = Some(dir.join(urdf).to_string_lossy().into_owned());
        }
    }

    /// Parse and validate scene JSON; `origin` names it in errors (a path, `<stdin>`…).
    pub fn from_json_str(text: &str, origin: &str) -> Result<Scene, SceneError> {
        if text.len() as u64 > MAX_SCENE_BYTES {
            return Err(SceneError::TooLarge {
                origin: origin.to_string(),
                bytes: text.len() as u64,
                max: MAX_SCENE_BYTES,
            });
        }
        let scene: Scene = serde_json::from_str(text).map_err(|e| SceneError::Parse {
            origin: origin.to_string(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let problems = scene.problems();
        if problems.is_empty() {
            Ok(scene)
        } else {
            Err(SceneError::Invalid {
                origin: origin.to_string(),
                problems,
            })
        }
    }

    /// Serialise as pretty JSON, the form `from_json_str` reads back.
    pub fn to_json_string(&self) -> String {
        // Serialising plain data with finite numbers cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Every validation problem of the scene, as sentences naming the field.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.format != SCENE_FORMAT {
            out.push(format!(
                "format is {}, but this vlamotor reads format {SCENE_FORMAT}",
                self.format
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (i, obj) in self.objects.iter().enumerate() {
            let at = format!("objects[{i}] (`{}`)", obj.id);
            if !is_identifier(&obj.id) {
                out.push(format!(
                    "{at}: id must be letters, digits and `_`, not starting with a digit"
                ));
            }
            if !seen.insert(obj.id.as_str()) {
                out.push(format!("{at}: id `{}` is used twice", obj.id));
            }
            for (name, value) in obj.shape.dimensions() {
                if !value.is_finite() || value <= 0.0 || value > MAX_EXTENT_M {
                    out.push(format!(
                        "{at}: shape {name} = {value} m must be a positive length of at most {MAX_EXTENT_M} m"
                    ));
                }
            }
            if let Shape::Container { size, wall } = obj.shape {
                let min_xy = size[0].min(size[1]);
                if wall * 2.0 >= min_xy || wall >= size[2] {
                    out.push(format!(
                        "{at}: container wall {wall} m leaves no opening inside {size:?} m"
                    ));
                }
            }
            for (k, v) in obj.pose.position.iter().enumerate() {
                if !v.is_finite() || v.abs() > 100.0 {
                    out.push(format!(
                        "{at}: pose.position[{k}] = {v} is not a sensible position in metres"
                    ));
                }
            }
            if !obj.pose.yaw.is_finite() {
                out.push(format!("{at}: pose.yaw must be a finite angle in radians"));
            }
            let mass_ok = obj.mass > 0.0 && obj.mass <= 100.0;
            if !obj.fixed && !mass_ok {
                out.push(format!("{at}: mass {} kg must be in (0, 100]", obj.mass));
            }
            if !(obj.friction.is_finite() && (0.0..=10.0).contains(&obj.friction)) {
                out.push(format!(
                    "{at}: friction {} must be in [0, 10]",
                    obj.friction
                ));
            }
            if obj.color.iter().any(|c| !(0.0..=1.0).contains(c)) {
                out.push(format!(
                    "{at}: color {:?} must have components in [0, 1]",
                    obj.color
                ));
            }
        }
        if let Some(task) = &self.task {
            if self.object(&task.object).is_none() {
                out.push(format!(
                    "task.object `{}` is not an object of the scene",
                    task.object
                ));
            }
            match (&task.target, task.kind.has_target()) {
                (None, true) => {
                    out.push(format!("task.target is required for a {} task", task.kind))
                }
                (Some(t), false) => out.push(format!(
                    "task.target `{t}` is given but a {} task has no target",
                    task.kind
                )),
                (Some(t), true) if self.object(t).is_none() => {
                    out.push(format!("task.target `{t}` is not an object of the scene"));
                }
                (Some(t), true) if *t == task.object => {
                    out.push("task.target must differ from task.object".to_string());
                }
                _ => {}
            }
        }
        let t = &self.table;
        let table_values = [
            t.center[0],
            t.center[1],
            t.size[0],
            t.size[1],
            t.top_z,
            t.thickness,
        ];
        if table_values.iter().any(|v| !v.is_finite())
            || t.size.iter().any(|s| *s <= 0.0)
            || t.thickness <= 0.0
        {
            out.push(
                "table: center, size, top_z and thickness must be finite, sizes positive"
                    .to_string(),
            );
        }
        if self.robot.base.iter().any(|v| !v.is_finite())
            || self
                .robot
                .joints
                .is_some_and(|q| q.iter().any(|v| !v.is_finite()))
        {
            out.push("robot: base and joints must be finite numbers".to_string());
        }
        if let Some(cam) = &self.camera {
            if !(cam.fov_deg.is_finite() && cam.fov_deg > 0.0 && cam.fov_deg < 180.0) {
                out.push(format!(
                    "camera.fov_deg {} must be in (0, 180)",
                    cam.fov_deg
                ));
            }
            if !(1..=4096).contains(&cam.width) || !(1..=4096).contains(&cam.height) {
                out.push(format!(
                    "camera size {}×{} must be between 1 and 4096 pixels each way",
                    cam.width, cam.height
                ));
            }
            if cam.position == cam.look_at {
                out.push("camera.look_at must differ from camera.position".to_string());
            }
        }
        if !(self.lighting.intensity.is_finite() && self.lighting.intensity > 0.0) {
            out.push(format!(
                "lighting.intensity {} must be a positive multiplier",
                self.lighting.intensity
            ));
        }
        out
    }
}

/// Whether `s` is a program identifier: `[A-Za-z_][A-Za-z0-9_]*`.
pub fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"{
        "format": 1,
        "task": {"kind": "put_on", "object": "can", "target": "plate", "instruction": "put the can on the plate"},
        "objects": [
            {"id": "can", "kind": "can", "shape": {"cylinder": {"radius": 0.033, "height": 0.12}},
             "pose": {"position": [0.5, 0.1, 0.06]}},
            {"id": "plate", "kind": "plate", "shape": {"cylinder": {"radius": 0.1, "height": 0.02}},
             "pose": {"position": [0.5, -0.15, 0.01], "yaw": 0.3}}
        ]
    }"#;

    #[test]
    fn minimal_scene_reads_with_defaults() {
        let scene = Scene::from_json_str(MINIMAL, "t").unwrap();
        assert_eq!(scene.objects.len(), 2);
        assert_eq!(scene.table.top_z, 0.0);
        assert_eq!(scene.robot.start_joints(), super::super::READY_JOINTS);
        assert_eq!(scene.object_ids().collect::<Vec<_>>(), ["can", "plate"]);
        let again = Scene::from_json_str(&scene.to_json_string(), "t").unwrap();
        assert_eq!(again, scene);
    }

    #[test]
    fn unknown_field_is_a_parse_error_with_position() {
        let text = MINIMAL.replace("\"kind\": \"can\",", "\"knd\": \"can\",");
        match Scene::from_json_str(&text, "t") {
            Err(SceneError::Parse { line, message, .. }) => {
                assert_eq!(line, 5);
                assert!(message.contains("knd"), "{message}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn every_problem_is_listed() {
        let text = MINIMAL
            .replace("\"radius\": 0.033", "\"radius\": -0.033")
            .replace("\"target\": \"plate\"", "\"target\": \"plat\"");
        match Scene::from_json_str(&text, "t") {
            Err(SceneError::Invalid { problems, .. }) => {
                assert_eq!(problems.len(), 2, "{problems:?}");
                assert!(problems[0].contains("radius"));
                assert!(problems[1].contains("plat"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn identifiers() {
        assert!(is_identifier("coke_can2"));
        assert!(is_identifier("_x"));
        assert!(!is_identifier("2can"));
        assert!(!is_identifier("coke-can"));
        assert!(!is_identifier(""));
    }
}
