//! The TOML files read through serde derive (the daemon's sections, camsim's scenarios):
//! their errors and their ignored keys as `ReadError`s, the near field added to serde's
//! unknown-field message, and the line of a path for the checks made after the read.

use toml::de::{DeTable, DeValue};

use super::{nearest, Doc, ReadError, Res};

/// A TOML file read through serde derive (the daemon's sections, camsim's scenarios), its
/// errors as `ReadError`: the field's path as serde walked it (`controller.retry_max_s`,
/// `part[0]` for a field missing from the first `[[part]]`) and the line toml found the
/// problem on.
pub fn from_str<T: serde::de::DeserializeOwned>(text: &str, file: &str) -> Res<T> {
    from_str_noting(text, file).map(|(value, _)| value)
}

/// As `from_str`, with the keys serde passed over (a struct without
/// `deny_unknown_fields` ignores them, as formats.md §0 says), each at its line, for the
/// caller to warn of: a misspelt `depth_sigm_mm` would otherwise take the default in
/// silence.
pub fn from_str_noting<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &str,
) -> Res<(T, Vec<ReadError>)> {
    let doc = Doc::new(text, file);
    let fail = |e: &toml::de::Error, path: String| ReadError {
        file: file.to_string(),
        path,
        line: e.span().map(|s| doc.line_of(s.start)),
        message: with_near_field(&doc.with_key(e)),
    };
    let de = toml::Deserializer::parse(text).map_err(|e| fail(&e, String::new()))?;
    let mut ignored = Vec::new();
    let mut note = |p: serde_ignored::Path| ignored.push(indexed(&p.to_string()));
    let ignoring = serde_ignored::Deserializer::new(de, &mut note);
    let value = serde_path_to_error::deserialize(ignoring).map_err(|e| {
        let path = e.path().to_string();
        fail(e.inner(), if path == "." { String::new() } else { path })
    })?;
    let unread = ignored
        .into_iter()
        .map(|path| ReadError {
            file: file.to_string(),
            line: line_of_path(text, &path),
            path,
            message: "unknown key, ignored".to_string(),
        })
        .collect();
    Ok((value, unread))
}

/// serde_ignored's `part.0.colour` in formats.md's form, `part[0].colour`.
fn indexed(path: &str) -> String {
    let mut out = String::new();
    for segment in path.split('.') {
        if !segment.is_empty() && segment.bytes().all(|b| b.is_ascii_digit()) {
            out.push_str(&format!("[{segment}]"));
        } else {
            if !out.is_empty() {
                out.push('.');
            }
            out.push_str(segment);
        }
    }
    out
}

/// serde's "unknown field `finsh`, expected one of `state_dir`, …" with the field it is
/// most likely a slip for put first. Only an addition: any other wording is left as it is.
fn with_near_field(message: &str) -> String {
    let hint = (|| {
        let rest = message.strip_prefix("unknown field `")?;
        let (field, expected) = rest.split_once("`, expected ")?;
        // "one of `a`, `b`, `c`", "`a` or `b`", "`a`"
        let list = expected.strip_prefix("one of ").unwrap_or(expected);
        let keys = list
            .split(", ")
            .flat_map(|k| k.split(" or "))
            .map(|k| k.trim_matches('`'));
        let near = nearest(field, keys)?;
        Some(format!(
            "unknown field `{field}` (misspelt `{near}`?), expected {expected}"
        ))
    })();
    hint.unwrap_or_else(|| message.to_string())
}

/// The line of the key at `path` (`daemon.camera`, `daemon.fixed[1].id`) in `text`: for
/// the checks made after a serde read, which keeps no lines. None when the text does not
/// parse or has no such key.
pub fn line_of_path(text: &str, path: &str) -> Option<usize> {
    let root = DeTable::parse(text).ok()?.into_inner();
    let mut value = &DeValue::Table(root);
    let mut line = None;
    let doc = Doc::new(text, "");
    for segment in path.split('.') {
        let mut parts = segment.split('[');
        let key = parts.next()?;
        let DeValue::Table(t) = value else {
            return None;
        };
        let (k, v) = t.get_key_value(key)?;
        line = Some(doc.line_of(k.span().start));
        value = v.get_ref();
        for index in parts {
            let i: usize = index.strip_suffix(']')?.parse().ok()?;
            let DeValue::Array(a) = value else {
                return None;
            };
            let item = a.get(i)?;
            line = Some(doc.line_of(item.span().start));
            value = item.get_ref();
        }
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_finds_its_key_in_tables_and_arrays_of_tables() {
        let text = "[daemon]\ncamera = \"top\"\n\n[[daemon.fixed]]\nid = \"a\"\n\n[[daemon.fixed]]\nid = \"b\"\npose = { t = [0, 0, 0], q = [1, 0, 0, 0] }\n";
        assert_eq!(line_of_path(text, "daemon.camera"), Some(2));
        assert_eq!(line_of_path(text, "daemon.fixed[1].id"), Some(8));
        assert_eq!(line_of_path(text, "daemon.fixed[1].pose.q"), Some(9));
        assert_eq!(line_of_path(text, "daemon.fixed[2].id"), None);
        assert_eq!(line_of_path(text, "daemon.catalog"), None);
        assert_eq!(line_of_path("[daemon", "daemon"), None);
    }

    #[test]
    fn serdes_unknown_field_is_told_the_near_one() {
        #[derive(Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Two {
            finish: Option<String>,
            keep_demos: Option<u32>,
        }
        #[derive(Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Three {
            finish: Option<String>,
            keep_demos: Option<u32>,
            camera: Option<String>,
        }
        let e = from_str::<Two>("finsh = \"idle\"\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.toml:1: finsh: unknown field `finsh` (misspelt `finish`?), expected `finish` or `keep_demos`"
        );
        let e = from_str::<Three>("keep_demo = 3\n", "c.toml").unwrap_err();
        assert!(
            e.to_string()
                .contains("unknown field `keep_demo` (misspelt `keep_demos`?), expected one of "),
            "{e}"
        );
        let e = from_str::<Three>("colour = 1\n", "c.toml").unwrap_err();
        assert!(!e.to_string().contains("misspelt"), "{e}");
    }
}
