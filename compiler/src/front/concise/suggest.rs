//! "Did you mean": the closest known name to a misspelt one.

/// Levenshtein distance, for "did you mean" (names are short: quadratic is fine).
pub(super) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (diag + usize::from(ca != cb))
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// The closest of `candidates` to `word`, if it is close enough to be a likely typo.
pub(crate) fn suggest<'c>(
    word: &str,
    candidates: impl Iterator<Item = &'c str>,
) -> Option<&'c str> {
    // Long inputs cannot be a typo of a short name; skip the quadratic work on them.
    if word.chars().count() > 40 {
        return None;
    }
    let lower = word.to_lowercase();
    let best = candidates
        .map(|c| (edit_distance(&lower, &c.to_lowercase()), c))
        .min_by_key(|(d, _)| *d)?;
    let allowed = if word.len() <= 4 { 1 } else { 2 };
    (best.0 <= allowed).then_some(best.1)
}

#[cfg(test)]
mod tests {
    use super::super::args::stage_mnemonics;
    use super::*;

    #[test]
    fn edit_distance_counts_single_edits() {
        assert_eq!(edit_distance("modulat", "modulate"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("swap", "swap"), 0);
        assert_eq!(suggest("modulat", stage_mnemonics()), Some("modulate"));
        assert_eq!(suggest("zzzzzzzz", stage_mnemonics()), None);
    }
}
