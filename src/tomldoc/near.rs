//! Which key a reader's unknown key is most likely a slip for: the near-miss rules and the
//! walks over what a reader asked for, shared by the TOML readers and the scene's JSON.

use std::collections::BTreeSet;

/// A key of an object (`keys`, at `parent`) that the reader never asked for but is a slip
/// for a sibling it asked for and did not find: `(key, sibling)`.
pub(crate) fn slip(
    asked: &BTreeSet<String>,
    parent: &str,
    keys: &[&str],
) -> Option<(String, String)> {
    let child = |k: &str| {
        if parent.is_empty() {
            k.to_string()
        } else {
            format!("{parent}.{k}")
        }
    };
    let absent: Vec<&str> = asked_under(asked, parent)
        .filter(|a| !keys.contains(a))
        .collect();
    keys.iter()
        .filter(|k| !asked.contains(&child(k)))
        .find_map(|k| nearest(k, absent.iter().copied()).map(|m| (k.to_string(), m.to_string())))
}

/// The keys a reader asked for directly under `parent` ("" for the root), present or not.
pub(crate) fn asked_under<'s>(
    asked: &'s BTreeSet<String>,
    parent: &str,
) -> impl Iterator<Item = &'s str> {
    let prefix = if parent.is_empty() {
        String::new()
    } else {
        format!("{parent}.")
    };
    asked
        .iter()
        .filter_map(move |a| a.strip_prefix(prefix.as_str()))
        .filter(|a| !a.contains(['.', '[']))
}

/// Of `candidates`, the one `key` is most likely a slip for, if any is near.
pub(crate) fn nearest<'c>(key: &str, candidates: impl Iterator<Item = &'c str>) -> Option<&'c str> {
    candidates
        .filter(|c| is_near(key, c))
        .min_by_key(|c| strsim::damerau_levenshtein(key, c))
}

/// Whether `a` reads as a slip of the keyboard for `b`: a letter or two off, or the same
/// but for case and underscores. The JSON readers use it too.
pub(crate) fn is_near(a: &str, b: &str) -> bool {
    if a == b {
        return false;
    }
    let fold = |s: &str| s.replace('_', "").to_ascii_lowercase();
    // A plural for a singular (`symmetries`, `grasps`), a unit left off or added (`mass`
    // for `mass_kg`, `width_mm` for `width`).
    let singular = |s: &str| {
        let f = fold(s);
        match f.strip_suffix("ies") {
            Some(stem) => format!("{stem}y"),
            None => f.strip_suffix('s').map(str::to_string).unwrap_or(f),
        }
    };
    let unit_of = |long: &str, short: &str| {
        long.strip_prefix(short)
            .is_some_and(|rest| rest.starts_with('_') && rest.len() <= 4)
    };
    if fold(a) == fold(b) || singular(a) == singular(b) || unit_of(a, b) || unit_of(b, a) {
        return true;
    }
    let d = strsim::damerau_levenshtein(a, b);
    if d > 2.min(b.len() / 3) {
        return false;
    }
    // Two letters off in one short word is another word (`min_` for `max_`), not a slip.
    let (ta, tb): (Vec<&str>, Vec<&str>) = (a.split('_').collect(), b.split('_').collect());
    let swapped_word = d == 2
        && ta.len() == tb.len()
        && ta.iter().zip(&tb).filter(|(x, y)| x != y).count() == 1
        && ta.iter().zip(&tb).any(|(x, y)| x != y && y.len() <= 3);
    !swapped_word
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slip_is_near_and_another_word_is_not() {
        assert!(is_near("urdff", "urdf"));
        assert!(is_near("aproach_mm", "approach_mm"));
        assert!(is_near("tcpmms", "tcp_mm_s"));
        assert!(!is_near("name", "type"));
        assert!(!is_near("t", "q"));
        assert!(!is_near("urdf", "urdf"));
        assert!(is_near("symmetries", "symmetry"));
        assert!(is_near("grasps", "grasp"));
        assert!(is_near("mass", "mass_kg"));
        assert!(is_near("width_mm", "width"));
        assert!(is_near("aproch_mm", "approach_mm"));
        assert!(!is_near("min_opening_mm", "max_opening_mm"));
        assert!(!is_near("top", "bottom"));
    }
}
