//! Why a run database cannot be resumed: its fingerprint (`meta.flight`) covers the pairs and
//! the options, so a database made by an earlier irfuse, whose options lacked ones this version
//! records, is refused like one of another flight. The message says which it is, from the
//! options the database recorded (`meta.options`), so that the user is not left guessing.

use crate::Error;
use serde_json::Value;

/// The paths (`a.b.c`) where `stored` and `current` differ: keys only `current` has, keys only
/// `stored` has, and values that differ.
#[derive(Debug, Default, PartialEq)]
pub struct OptionDiff {
    pub added: Vec<String>,
    pub removed: Vec<String>,
    pub changed: Vec<String>,
}

pub fn diff(stored: &Value, current: &Value) -> OptionDiff {
    let mut d = OptionDiff::default();
    walk("", stored, current, &mut d);
    d
}

fn walk(at: &str, stored: &Value, current: &Value, d: &mut OptionDiff) {
    let name = |k: &str| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    match (stored, current) {
        (Value::Object(s), Value::Object(c)) => {
            for (k, cv) in c {
                match s.get(k) {
                    Some(sv) => walk(&name(k), sv, cv, d),
                    None => d.added.push(name(k)),
                }
            }
            for k in s.keys().filter(|k| !c.contains_key(*k)) {
                d.removed.push(name(k));
            }
        }
        (s, c) if s != c => d.changed.push(if at.is_empty() {
            "(all)".into()
        } else {
            at.to_string()
        }),
        _ => {}
    }
}

fn list(v: &[String]) -> String {
    const SHOWN: usize = 6;
    let mut s = v
        .iter()
        .take(SHOWN)
        .map(|p| format!("`{p}`"))
        .collect::<Vec<_>>()
        .join(", ");
    if v.len() > SHOWN {
        s.push_str(&format!(" and {} more", v.len() - SHOWN));
    }
    s
}

/// The refusal for a database at `path` whose fingerprint is not the flight's: `stored` is its
/// `meta.options` and `version` its `meta.irfuse_version`, `current` the options of this run.
/// It is an [`Error::BadOption`] for `db` whose message names the options `db` and `force` as
/// `` `name` `` and the recorded options that differ by their path (`` `a.b` ``), the error's
/// literal text: they are the database's record, which a front end does not spell as options.
pub fn explain(path: &str, stored: Option<&str>, version: Option<&str>, current: &str) -> Error {
    let hint = "use another `db`, or `force` to start it over (its results are discarded)";
    let made_by = version.map_or_else(String::new, |v| format!(" (irfuse {v})"));
    let (Some(stored), Ok(current)) = (
        stored.and_then(|s| serde_json::from_str::<Value>(s).ok()),
        serde_json::from_str::<Value>(current),
    ) else {
        return Error::bad_option(
            "db",
            format!(
                "{path}: this database holds another flight or was made with other options \
                 (it records no readable options){made_by}; {hint}"
            ),
        );
    };
    let d = diff(&stored, &current);
    if d.added.is_empty() && d.removed.is_empty() && d.changed.is_empty() {
        return Error::bad_option(
            "db",
            format!(
                "{path}: this database holds another flight (other frames, pairs or clock \
                 offset) with the same options; {hint}"
            ),
        );
    }
    let mut parts = Vec::new();
    if !d.added.is_empty() {
        parts.push(format!(
            "it was made by an earlier irfuse{made_by}, before the options {} existed, so this \
             version's outputs would not match its results and it cannot be resumed",
            list(&d.added)
        ));
    }
    if !d.removed.is_empty() {
        parts.push(format!(
            "it records options this irfuse does not have ({}): it was made by another version",
            list(&d.removed)
        ));
    }
    if !d.changed.is_empty() {
        parts.push(format!(
            "it was made with other options: {} differ",
            list(&d.changed)
        ));
    }
    let literal = [d.added, d.removed, d.changed].concat();
    Error::bad_option_with_literals(
        "db",
        format!(
            "{path}: this database cannot be resumed: {}; {hint}",
            parts.join("; ")
        ),
        literal,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_are_named_by_path() {
        let s = serde_json::json!({"fuse": {"register": {"t": 12}}, "old": 1});
        let c = serde_json::json!({"fuse": {"register": {"t": 20}, "thermal": {}}, "x": null});
        let d = diff(&s, &c);
        assert_eq!(d.added, vec!["fuse.thermal", "x"]);
        assert_eq!(d.removed, vec!["old"]);
        assert_eq!(d.changed, vec!["fuse.register.t"]);
        let e = explain(
            "r.sqlite",
            Some(&s.to_string()),
            Some("0.1.0"),
            &c.to_string(),
        );
        assert_eq!(e.exit_code(), 2);
        let m = e.to_string();
        assert!(m.contains("earlier irfuse (irfuse 0.1.0)"), "{m}");
        assert!(
            m.contains("`fuse.thermal`") && m.contains("`fuse.register.t`"),
            "{m}"
        );
        // A front end spells the options, not the recorded paths.
        let spelt = e.message_with_options(|n| format!("--{n}"));
        assert!(
            spelt.contains("`fuse.thermal`, `x`") && spelt.contains("`old`"),
            "{spelt}"
        );
        assert!(
            spelt.ends_with(
                "use another --db, or --force to start it over (its results are discarded)"
            ),
            "{spelt}"
        );
        let same = explain("r", Some("{}"), None, "{}").to_string();
        assert!(same.contains("another flight"), "{same}");
        assert!(explain("r", None, None, "{}")
            .to_string()
            .contains("another flight"));
    }
}
