//! "Did you mean": edit distance over the names in scope.

/// Edit distance (optimal string alignment: insertions, deletions, substitutions and
/// transpositions of neighbours each cost 1), by characters. `fornt` is 1 from `front`.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let width = b.len() + 1;
    let mut d = vec![0usize; (a.len() + 1) * width];
    for (i, row) in d.chunks_mut(width).enumerate() {
        row[0] = i;
    }
    for (j, cell) in d.iter_mut().take(width).enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[(i - 1) * width + j] + 1)
                .min(d[i * width + j - 1] + 1)
                .min(d[(i - 1) * width + j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[(i - 2) * width + j - 2] + 1);
            }
            d[i * width + j] = v;
        }
    }
    d[a.len() * width + b.len()]
}

/// Candidates close to `name`, best first; empty when nothing is clearly close.
///
/// A candidate qualifies when its distance is at most a third of the longer name
/// (at least 1, at most 4), or when one name contains the other as a `_`-separated
/// part (`grasp` → `retry_grasp`). Only candidates at the best distance are kept, so
/// a suggestion is offered only when it is clearly the best.
pub fn did_you_mean<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let lower = name.to_ascii_lowercase();
    let mut scored: Vec<(usize, &str)> = candidates
        .into_iter()
        .filter_map(|c| {
            let (n, m) = (lower.chars().count(), c.chars().count());
            let limit = (n.max(m) / 3).clamp(1, 4);
            let part = !lower.is_empty()
                && lower.len() >= 4
                && (c.split('_').any(|p| p == lower) || lower.split('_').any(|p| p == c));
            // Lengths that differ by more than the limit put the distance past it: skipping
            // them keeps the cost linear in the name, however long a name an input holds.
            let d = if n.abs_diff(m) > limit {
                usize::MAX
            } else {
                edit_distance(&lower, &c.to_ascii_lowercase())
            };
            if d == 0 && c != name {
                Some((0, c))
            } else if d > 0 && d <= limit {
                Some((d, c))
            } else if part {
                Some((limit + 1, c))
            } else {
                None
            }
        })
        .collect();
    scored.sort();
    scored.dedup();
    let Some(&(best, _)) = scored.first() else {
        return Vec::new();
    };
    scored
        .into_iter()
        .filter(|(d, _)| *d == best)
        .take(3)
        .map(|(_, c)| c.to_string())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances() {
        assert_eq!(edit_distance("", ""), 0);
        assert_eq!(edit_distance("abc", ""), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("rety_grasp", "retry_grasp"), 1);
        assert_eq!(edit_distance("fornt", "front"), 1);
    }

    #[test]
    fn a_huge_name_is_compared_in_linear_time() {
        // A 1 MiB name against names of 10–20 characters: the length bound skips the
        // quadratic distance (which would take a 1 MiB × 20 table per candidate).
        let huge = "x".repeat(1 << 20);
        assert!(did_you_mean(&huge, ["retry_grasp", "release_object"]).is_empty());
    }

    #[test]
    fn suggestions_only_when_clear() {
        let skills = ["retry_grasp", "release_object", "relocalize_object"];
        assert_eq!(did_you_mean("rety_grasp", skills), ["retry_grasp"]);
        assert_eq!(did_you_mean("grasp", skills), ["retry_grasp"]);
        assert!(did_you_mean("fly_away", skills).is_empty());
        assert_eq!(did_you_mean("Retry_Grasp", skills), ["retry_grasp"]);
        assert!(did_you_mean("retry_grasp", skills).is_empty());
    }
}
