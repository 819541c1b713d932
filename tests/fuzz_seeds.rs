//! The fuzz targets' seeds, replayed through the targets' own bodies (`fuzz/src/lib.rs`).
//!
//! The fuzzer needs a toolchain flag and hours; this test needs neither. It keeps every
//! crash the fuzzer ever found fixed (crashes are kept under `fuzz/seeds/TARGET/`), keeps
//! the seeds valid as the formats change (a seed the tool refuses teaches the fuzzer
//! nothing about the accepted format), and keeps `fuzz/seeds.list` pointing at files that
//! exist.

#[path = "../fuzz/src/lib.rs"]
mod targets;

use std::path::{Path, PathBuf};

/// A fuzz target's body.
type Body = fn(&[u8]);

/// Every target of `fuzz/Cargo.toml`, with its body.
const TARGETS: [(&str, Body); 7] = [
    ("scene", targets::scene),
    ("skill_file", targets::skill_file),
    ("urdf", targets::urdf),
    ("arrays", targets::arrays),
    ("records", targets::records),
    ("program_roundtrip", targets::program_roundtrip),
    ("vlm_check", targets::vlm_check),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Paths matching `pattern`, relative to the root, with `*` standing for any run of
/// characters within one component.
fn expand(pattern: &str) -> Vec<PathBuf> {
    let mut found = vec![root()];
    for component in pattern.split('/') {
        let mut next = Vec::new();
        for dir in &found {
            if !component.contains('*') {
                let path = dir.join(component);
                if path.exists() {
                    next.push(path);
                }
                continue;
            }
            let Ok(entries) = std::fs::read_dir(dir) else {
                continue;
            };
            for entry in entries.flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                if wildcard_match(component, &name) {
                    next.push(entry.path());
                }
            }
        }
        found = next;
    }
    found.retain(|p| p.is_file());
    found.sort();
    found
}

fn wildcard_match(pattern: &str, name: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if parts.len() == 1 {
        return pattern == name;
    }
    if !name.starts_with(first) || name.len() < first.len() + last.len() {
        return false;
    }
    let mut rest = &name[first.len()..name.len() - last.len()];
    if !name.ends_with(last) {
        return false;
    }
    for middle in &parts[1..parts.len() - 1] {
        match rest.find(middle) {
            Some(at) => rest = &rest[at + middle.len()..],
            None => return false,
        }
    }
    true
}

/// `(target, pattern)` lines of `fuzz/seeds.list`.
fn seed_lines() -> Vec<(String, String)> {
    let list = std::fs::read_to_string(root().join("fuzz/seeds.list")).unwrap();
    list.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (target, pattern) = l.split_once(' ').unwrap();
            (target.to_string(), pattern.trim().to_string())
        })
        .collect()
}

fn seeds_of(target: &str) -> Vec<PathBuf> {
    let mut seeds: Vec<PathBuf> = seed_lines()
        .into_iter()
        .filter(|(t, _)| t == target)
        .flat_map(|(_, pattern)| expand(&pattern))
        .collect();
    seeds.extend(expand(&format!("fuzz/seeds/{target}/*")));
    seeds
}

#[test]
fn every_target_of_the_fuzz_crate_is_replayed_here() {
    let manifest = std::fs::read_to_string(root().join("fuzz/Cargo.toml")).unwrap();
    let declared: Vec<&str> = manifest
        .lines()
        .filter_map(|l| l.strip_prefix("name = \""))
        .filter_map(|l| l.strip_suffix('"'))
        .filter(|name| *name != "vlamotor-fuzz")
        .collect();
    let here: Vec<&str> = TARGETS.iter().map(|(name, _)| *name).collect();
    assert_eq!(declared, here);
    for (target, pattern) in seed_lines() {
        assert!(
            here.contains(&target.as_str()),
            "seeds.list names an unknown target `{target}`"
        );
        assert!(
            !expand(&pattern).is_empty(),
            "seeds.list: `{pattern}` matches no file"
        );
    }
}

#[test]
fn every_seed_runs_through_its_target() {
    for (target, body) in TARGETS {
        let seeds = seeds_of(target);
        assert!(seeds.len() >= 2, "{target} has {} seeds", seeds.len());
        for seed in seeds {
            let bytes = std::fs::read(&seed).unwrap();
            let outcome = std::panic::catch_unwind(|| body(&bytes));
            assert!(
                outcome.is_ok(),
                "fuzz target {target} panics on {}",
                seed.display()
            );
        }
    }
}

/// Text of a seed file.
fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

#[test]
fn the_format_seeds_are_files_the_tool_accepts() {
    for seed in seeds_of("scene") {
        let origin = seed.display().to_string();
        vlamotor::scene::Scene::from_json_str(&read(&seed), &origin)
            .unwrap_or_else(|e| panic!("{origin}: {e}"));
    }
    for seed in seeds_of("skill_file") {
        vlamotor::lang::decl::parse_skill_file(&read(&seed))
            .unwrap_or_else(|e| panic!("{}: {e:?}", seed.display()));
    }
    for seed in seeds_of("urdf") {
        vlamotor::robot::Robot::from_urdf_str(&read(&seed), None)
            .unwrap_or_else(|e| panic!("{}: {e}", seed.display()));
    }
    for seed in seeds_of("arrays") {
        let bytes = std::fs::read(&seed).unwrap();
        vlamotor::select::ArrayFile::from_bytes(&seed, &bytes, Some("latents"))
            .unwrap_or_else(|e| panic!("{}: {e}", seed.display()));
    }
    let mut kinds = Vec::new();
    for seed in seeds_of("records") {
        let name = seed.file_name().unwrap().to_string_lossy().into_owned();
        let text = read(&seed);
        let kind = name.split('.').rev().nth(1).unwrap_or_default().to_string();
        let accepted = match kind.as_str() {
            "run" => vlamotor::campaign::record::RunRecord::from_json_str(&text).err(),
            "episode" => vlamotor::campaign::trace::EpisodeTrace::from_json_str(&text).err(),
            "state" => vlamotor::sim::state::SimState::from_json_str(&text)
                .err()
                .map(|e| e.to_string()),
            "repair" => vlamotor::agent::repair::RepairRecord::from_json_str(&text).err(),
            "index" => serde_json::from_str::<vlamotor::campaign::generate::PoolIndex>(&text)
                .err()
                .map(|e| e.to_string()),
            "ids" => vlamotor::agent::folder::IdsFile::from_json_str(&text).err(),
            // A crash kept as a regression need not be a valid record.
            _ => continue,
        };
        assert_eq!(accepted, None, "{name} is refused");
        kinds.push(kind);
    }
    kinds.sort();
    assert_eq!(kinds, ["episode", "ids", "index", "repair", "run", "state"]);
}
