//! The library's layers, as ARCHITECTURE.md draws them, enforced: a module refers only to
//! modules of lower layers (`crate::…` paths, grouped `use crate::{…}` imports included).
//! A new module must be given a layer here, so the house stays as drawn.

use std::collections::BTreeMap;
use std::path::Path;

/// Every library module and its layer, lowest first.
const LAYERS: &[(&str, u32)] = &[
    // Foundations: no dependencies on the rest.
    ("task", 0),
    ("rng", 0),
    ("fsio", 0),
    ("net", 0),
    ("build_info", 0),
    ("diag", 0),
    ("scene", 1),
    ("lang", 2),
    ("robot", 2),
    ("skills", 3),
    ("motion", 3),
    ("render", 3),
    ("select", 3),
    ("check", 4),
    ("sim", 4),
    ("exec", 5),
    ("campaign", 6),
    ("agent", 7),
    ("snapshot", 7),
    ("export", 8),
    ("pipeline", 10),
    ("report", 9),
    ("formats", 11),
];

/// The top-level modules `text` refers to through `crate::`.
fn referenced(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("crate::") {
        rest = &rest[at + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // `use crate::{a::X, b, c::{…}}`: the names at the group's top level.
            let mut depth = 0;
            let mut item = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.push(item.trim().split("::").next().unwrap_or("").to_string());
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                if depth == 0 {
                    item.push(c);
                }
            }
            out.push(item.trim().split("::").next().unwrap_or("").to_string());
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            out.push(name);
        }
    }
    out.retain(|n| !n.is_empty());
    out
}

fn sources(path: &Path, out: &mut Vec<std::path::PathBuf>) {
    if path.is_dir() {
        for entry in std::fs::read_dir(path).unwrap().flatten() {
            sources(&entry.path(), out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_path_buf());
    }
}

#[test]
fn modules_use_only_lower_layers() {
    let layers: BTreeMap<&str, u32> = LAYERS.iter().copied().collect();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut violations = Vec::new();
    for entry in std::fs::read_dir(&src).unwrap().flatten() {
        let path = entry.path();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        if ["lib", "main", "cli"].contains(&name.as_str()) {
            continue;
        }
        let layer = *layers
            .get(name.as_str())
            .unwrap_or_else(|| panic!("module `{name}` has no layer in tests/layering.rs"));
        let mut files = Vec::new();
        sources(&path, &mut files);
        for file in files {
            let text = std::fs::read_to_string(&file).unwrap();
            for used in referenced(&text) {
                if used == name {
                    continue;
                }
                match layers.get(used.as_str()) {
                    Some(&l) if l < layer => {}
                    Some(&l) => violations.push(format!(
                        "{}: `{name}` (layer {layer}) uses `{used}` (layer {l})",
                        file.strip_prefix(&src).unwrap_or(&file).display()
                    )),
                    None => violations.push(format!(
                        "{}: `{name}` uses `{used}`, which is not a library module",
                        file.strip_prefix(&src).unwrap_or(&file).display()
                    )),
                }
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn grouped_imports_are_seen() {
    assert_eq!(
        referenced("use crate::{a::X, b, c::{d, e}};\nlet x = crate::f::g();"),
        ["a", "b", "c", "f"]
    );
}
