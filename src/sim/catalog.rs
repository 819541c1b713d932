//! The object catalog: what a `cube`, a `can` or a `basket` is, physically.
//!
//! The catalog is `assets/objects.json`, embedded in the binary, so scene generators and
//! users can write `{"kind": "can"}`-level scenes and get realistic sizes, masses and
//! friction. Lookups are case-insensitive and accept each entry's aliases (`fruit` → `apple`).
//! The JSON is parsed on each call (it is a few kilobytes; no global cache, no global state).

use serde::{Deserialize, Serialize};

use crate::scene::{ObjectPose, SceneObject, Shape};

/// The embedded catalog text.
pub const CATALOG_JSON: &str = include_str!("../../assets/objects.json");

/// One kind of object with its default physical properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CatalogEntry {
    /// Canonical kind name (`can`), the `kind` written into scenes.
    pub kind: String,
    /// A short human description, for instructions and documentation.
    pub description: String,
    /// Other names accepted by [`object`].
    #[serde(default)]
    pub aliases: Vec<String>,
    /// Geometry, upright along z.
    pub shape: Shape,
    /// Mass in kilograms.
    pub mass: f64,
    /// Coulomb friction coefficient (multiplied with the other surface's in contacts).
    pub friction: f64,
    /// Default linear RGB colour.
    pub color: [f64; 3],
}

impl CatalogEntry {
    /// A scene object of this kind standing upright on a table whose top is `table_top_z`,
    /// centred at `xy` and turned by `yaw` radians.
    pub fn scene_object(&self, id: &str, xy: [f64; 2], yaw: f64, table_top_z: f64) -> SceneObject {
        let half_z = self.shape.half_extents()[2];
        SceneObject {
            id: id.to_string(),
            kind: self.kind.clone(),
            shape: self.shape.clone(),
            pose: ObjectPose {
                position: [xy[0], xy[1], table_top_z + half_z],
                yaw,
            },
            color: self.color,
            mass: self.mass,
            friction: self.friction,
            fixed: false,
        }
    }

    fn answers_to(&self, name: &str) -> bool {
        self.kind.eq_ignore_ascii_case(name)
            || self.aliases.iter().any(|a| a.eq_ignore_ascii_case(name))
    }
}

/// The whole catalog file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Catalog {
    /// File format version (1).
    pub format: u32,
    /// Free text describing the file.
    #[serde(default)]
    pub note: String,
    /// Every entry, in file order.
    pub objects: Vec<CatalogEntry>,
}

impl Catalog {
    /// The embedded catalog.
    pub fn embedded() -> Catalog {
        Catalog::shared().clone()
    }

    /// The embedded catalog, parsed once per process (scene generation asks for it per case).
    pub fn shared() -> &'static Catalog {
        static CATALOG: std::sync::OnceLock<Catalog> = std::sync::OnceLock::new();
        CATALOG.get_or_init(|| {
            // The embedded file is fixed at build time and parsed by a unit test, so failure
            // here is a bug in the shipped asset; an empty catalog keeps callers running.
            serde_json::from_str(CATALOG_JSON).unwrap_or(Catalog {
                format: 1,
                note: String::new(),
                objects: Vec::new(),
            })
        })
    }

    /// The entry whose kind or alias is `name` (case-insensitive).
    pub fn get(&self, name: &str) -> Option<&CatalogEntry> {
        let name = name.trim();
        self.objects
            .iter()
            .find(|e| e.kind.eq_ignore_ascii_case(name))
            .or_else(|| self.objects.iter().find(|e| e.answers_to(name)))
    }

    /// Canonical kinds, in file order.
    pub fn kinds(&self) -> impl Iterator<Item = &str> {
        self.objects.iter().map(|e| e.kind.as_str())
    }
}

/// The embedded catalog entry for `kind` (or one of its aliases), if there is one.
pub fn object(kind: &str) -> Option<CatalogEntry> {
    Catalog::shared().get(kind).cloned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    #[test]
    fn embedded_catalog_parses_and_every_entry_is_a_valid_object() {
        let catalog: Catalog = serde_json::from_str(CATALOG_JSON).expect("catalog parses");
        assert!(catalog.objects.len() >= 9);
        let objects: Vec<SceneObject> = catalog
            .objects
            .iter()
            .enumerate()
            .map(|(i, e)| e.scene_object(&format!("o{i}"), [0.3, 0.0], 0.0, 0.0))
            .collect();
        let scene = Scene::with_objects(objects);
        assert_eq!(scene.problems(), Vec::<String>::new());
    }

    #[test]
    fn required_kinds_exist_and_aliases_resolve() {
        for kind in [
            "cube",
            "small_box",
            "can",
            "bottle",
            "sphere",
            "plate",
            "bowl",
            "basket",
            "open_box",
            "sponge",
        ] {
            assert!(object(kind).is_some(), "{kind}");
        }
        assert_eq!(object("Fruit").map(|e| e.kind), Some("apple".to_string()));
        assert_eq!(
            object(" cylinder ").map(|e| e.kind),
            Some("can".to_string())
        );
        assert!(object("unicorn").is_none());
        assert!(matches!(
            object("bowl").map(|e| e.shape),
            Some(Shape::Container { .. })
        ));
    }

    #[test]
    fn graspable_objects_fit_between_the_fingers() {
        // The Panda opens 8 cm; everything a task picks up must be narrower along some side.
        for kind in [
            "cube",
            "small_box",
            "can",
            "bottle",
            "sphere",
            "apple",
            "sponge",
        ] {
            let e = object(kind).expect("kind exists");
            let h = e.shape.half_extents();
            assert!(2.0 * h[0].min(h[1]) < 0.08, "{kind} is too wide to grasp");
        }
    }

    #[test]
    fn template_stands_on_the_table() {
        let can = object("can").expect("can");
        let o = can.scene_object("coke", [0.4, 0.1], 0.5, 0.02);
        assert!((o.pose.position[2] - (0.02 + 0.061)).abs() < 1e-12);
        assert_eq!(o.kind, "can");
    }
}
