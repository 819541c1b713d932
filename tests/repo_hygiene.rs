//! What no tracked file may say: the names of two design documents the repository does not
//! have. Messages that pointed at them sent users to nothing; the formats are documented in
//! docs/ and printed by `vlamotor schema --of`.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The tracked files (`git ls-files`), or, outside a git checkout, every file but the build
/// output and git's own.
fn tracked(root: &Path) -> Vec<PathBuf> {
    if let Ok(out) = Command::new("git")
        .args(["ls-files", "-z"])
        .current_dir(root)
        .output()
        && out.status.success()
    {
        return out
            .stdout
            .split(|b| *b == 0)
            .filter(|p| !p.is_empty())
            .map(|p| root.join(String::from_utf8_lossy(p).as_ref()))
            .collect();
    }
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            let name = entry.file_name();
            if name == ".git" || name == "target" {
                continue;
            }
            if path.is_dir() {
                walk(&path, out);
            } else {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(root, &mut out);
    out
}

#[test]
fn no_file_names_the_missing_design_documents() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Spelt in pieces, so this file does not name them either.
    let names = [["DES", "IGN"].concat(), ["REFER", "ENCE"].concat()].map(|n| format!("{n}.md"));
    let files = tracked(root);
    assert!(
        files.len() > 100,
        "{} files: not the repository?",
        files.len()
    );
    let mut found = Vec::new();
    for path in files {
        // A file deleted in the work tree but still tracked, or binary data, says nothing.
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        let text = String::from_utf8_lossy(&bytes);
        for (n, line) in text.lines().enumerate() {
            if names.iter().any(|name| line.contains(name.as_str())) {
                let shown = path.strip_prefix(root).unwrap_or(&path).display();
                found.push(format!("{shown}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "point at docs/ or `vlamotor schema --of` instead:\n{}",
        found.join("\n")
    );
}
