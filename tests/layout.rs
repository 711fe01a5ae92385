//! The crate's layout rules, checked on the source tree (README.md, "Layout"): at most 8 loose modules
//! at the top of `src/` besides `lib.rs` and `main.rs`; no source file over 900 lines; no test
//! file over 1000 lines; no import cycle between the library's top-level modules; no
//! command-line flag (`--name`) in a string literal of the library outside test code.
//!
//! The import graph comes from the `crate::` paths in the library's code (comments stripped):
//! `crate::a::b` and `crate::{a, b::c}` in a file under top-level module `m` are edges `m -> a`
//! and `m -> b`. Test code may use any module: a `#[cfg(test)] mod ... {` block (by convention
//! the end of a file) and files named `tests.rs` are left out. The binary side (`src/main.rs`, `src/cli/`) reaches the library as `irfuse::`
//! and is not part of the graph. `scripts/check-layout.sh` runs this test.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_LOOSE: usize = 8;
const MAX_SRC_LINES: usize = 900;
const MAX_TEST_LINES: usize = 1000;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The code of a Rust file with line comments (and so doc comments) removed. A `//` inside a
/// string literal on the same line is kept by only cutting at `//` outside double quotes.
fn code_of(text: &str) -> String {
    let mut out = String::new();
    for line in text.lines() {
        let mut in_str = false;
        let mut prev = '\0';
        let mut cut = line.len();
        for (i, c) in line.char_indices() {
            if c == '"' && prev != '\\' {
                in_str = !in_str;
            }
            if !in_str && c == '/' && prev == '/' {
                cut = i - 1;
                break;
            }
            prev = c;
        }
        out.push_str(&line[..cut]);
        out.push('\n');
    }
    out
}

/// `text` up to its `#[cfg(test)] mod name {` block, if it has one.
fn without_test_module(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let end = (0..lines.len())
        .find(|&i| {
            lines[i].trim() == "#[cfg(test)]"
                && lines.get(i + 1).is_some_and(|l| {
                    let l = l.trim();
                    l.contains("mod ") && l.ends_with('{')
                })
        })
        .unwrap_or(lines.len());
    lines[..end].join("\n")
}

fn ident_at(s: &str) -> &str {
    let end = s
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    &s[..end]
}

/// The top-level modules named after `crate::` in `code`.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut refs = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let before = rest[..i].chars().last();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '$') {
            continue; // e.g. `$crate::` or `mycrate::`
        }
        let s = rest.trim_start();
        if let Some(group) = s.strip_prefix('{') {
            // Top-level items of a `crate::{...}` group.
            let mut depth = 0usize;
            let mut item_start = true;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if item_start && (c.is_ascii_alphabetic() || c == '_') => {
                        item_start = false;
                        if depth == 0 {
                            refs.insert(ident_at(&group[j..]).to_string());
                        }
                    }
                    _ => {}
                }
            }
        } else {
            let id = ident_at(s);
            if !id.is_empty() {
                refs.insert(id.to_string());
            }
        }
    }
    refs
}

/// The top-level module a library file belongs to (`src/a.rs` and `src/a/...` are `a`).
fn top_module(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    (!matches!(name, "lib" | "main" | "cli")).then(|| name.to_string())
}

/// Every cycle's members, one strongly connected component (more than one module) each.
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    let nodes: Vec<&String> = graph.keys().collect();
    let reach = |from: &String| -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.clone()];
        while let Some(n) = stack.pop() {
            for m in graph.get(&n).into_iter().flatten() {
                if seen.insert(m.clone()) {
                    stack.push(m.clone());
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&String, BTreeSet<String>> =
        nodes.iter().map(|n| (*n, reach(n))).collect();
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for n in &nodes {
        if done.contains(*n) || !reaches[n].contains(*n) {
            continue;
        }
        let scc: Vec<String> = nodes
            .iter()
            .filter(|m| reaches[n].contains(**m) && reaches[*m].contains(*n))
            .map(|m| m.to_string())
            .collect();
        done.extend(scc.iter().cloned());
        out.push(scc);
    }
    out
}

fn import_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let Some(m) = top_module(&src, f) else {
            continue;
        };
        if f.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let code = code_of(&without_test_module(&std::fs::read_to_string(f).unwrap()));
        let deps = graph.entry(m.clone()).or_default();
        deps.extend(crate_refs(&code).into_iter().filter(|d| *d != m));
    }
    // Keep edges to modules only (not `crate::Result` and other root re-exports).
    let modules: BTreeSet<String> = graph.keys().cloned().collect();
    for deps in graph.values_mut() {
        deps.retain(|d| modules.contains(d));
    }
    graph
}

#[test]
fn no_import_cycle_between_top_level_modules() {
    let graph = import_graph();
    assert!(graph.len() > 5, "the graph looks empty: {graph:?}");
    let found = cycles(&graph);
    let explain: Vec<String> = found
        .iter()
        .map(|scc| {
            let edges: Vec<String> = scc
                .iter()
                .flat_map(|a| {
                    graph[a]
                        .iter()
                        .filter(|b| scc.contains(b))
                        .map(move |b| format!("{a} -> {b}"))
                })
                .collect();
            format!("{{{}}}: {}", scc.join(", "), edges.join(", "))
        })
        .collect();
    assert!(found.is_empty(), "import cycles:\n{}", explain.join("\n"));
}

#[test]
fn at_most_eight_loose_modules() {
    let mut loose: Vec<String> = std::fs::read_dir(root().join("src"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "rs"))
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .filter(|n| n != "lib.rs" && n != "main.rs")
        .collect();
    loose.sort();
    assert!(
        loose.len() <= MAX_LOOSE,
        "{} loose modules at the top of src/ (at most {MAX_LOOSE}): {loose:?}",
        loose.len()
    );
}

fn long_files(dir: &str, max: usize) -> Vec<String> {
    let mut files = Vec::new();
    rust_files(&root().join(dir), &mut files);
    assert!(!files.is_empty(), "no Rust files under {dir}");
    files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).unwrap().lines().count();
            (n > max).then(|| format!("{} ({n} lines)", f.display()))
        })
        .collect()
}

#[test]
fn no_source_file_over_900_lines() {
    let long = long_files("src", MAX_SRC_LINES);
    assert!(long.is_empty(), "over {MAX_SRC_LINES} lines: {long:?}");
}

#[test]
fn no_test_file_over_1000_lines() {
    let long = long_files("tests", MAX_TEST_LINES);
    assert!(long.is_empty(), "over {MAX_TEST_LINES} lines: {long:?}");
}

#[test]
fn the_checker_finds_refs_and_cycles() {
    let code = code_of(
        "use crate::a::b;\nuse crate::{c, d::{e, f}, Result};\n// crate::g\nlet x = \"//\"; crate::h::i();\n$crate::j",
    );
    let refs: Vec<String> = crate_refs(&code).into_iter().collect();
    assert_eq!(refs, ["Result", "a", "c", "d", "h"]);
    let kept = without_test_module(
        "use crate::a;\n#[cfg(test)]\nmod tests;\n#[cfg(test)]\nmod tests {\n    use crate::b;\n}",
    );
    assert_eq!(crate_refs(&kept).into_iter().collect::<Vec<_>>(), ["a"]);
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (a, b) in [("x", "y"), ("y", "z"), ("z", "x"), ("z", "w")] {
        g.entry(a.into()).or_default().insert(b.into());
        g.entry(b.into()).or_default();
    }
    assert_eq!(
        cycles(&g),
        vec![vec!["x".to_string(), "y".into(), "z".into()]]
    );
}

/// The string literals of Rust source `text` that count as the library's own, with the line
/// each starts on: comments, the strings of `#[ignore = ...]` attributes and the items behind a
/// `#[cfg(test)]` attribute (a test module, a test helper) are left out. Normal, byte and raw
/// strings are read with their escapes; a `'"'` is a char, `'a` a lifetime.
fn string_literals(text: &str) -> Vec<(usize, String)> {
    let c: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut line = 1;
    let mut i = 0;
    // Depth of `{}`; `skip`: inside a `#[cfg(test)]` item, whose `}` brings the depth back to
    // it; `skip_pending`: after the attribute, before the item's `{` (or `;`).
    let mut depth = 0usize;
    let mut skip: Option<usize> = None;
    let mut skip_pending = false;
    // Inside `#[...]`: its bracket depth and whether it is an `ignore` attribute.
    let mut attr: Option<(usize, bool)> = None;
    let starts = |i: usize, s: &str| s.chars().enumerate().all(|(k, x)| c.get(i + k) == Some(&x));
    while i < c.len() {
        let ch = c[i];
        if ch == '\n' {
            line += 1;
            i += 1;
            continue;
        }
        if starts(i, "//") {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
            continue;
        }
        if starts(i, "/*") {
            let mut nest = 0usize;
            while i < c.len() {
                if starts(i, "/*") {
                    nest += 1;
                    i += 2;
                } else if starts(i, "*/") {
                    nest -= 1;
                    i += 2;
                    if nest == 0 {
                        break;
                    }
                } else {
                    line += usize::from(c[i] == '\n');
                    i += 1;
                }
            }
            continue;
        }
        // A string: `"`, `b"`, `r"`, `r#"`, `br#"` (not part of an identifier).
        let ident_before = i > 0 && (c[i - 1].is_alphanumeric() || c[i - 1] == '_');
        let mut j = i;
        if !ident_before && c[j] == 'b' {
            j += 1;
        }
        let raw = !ident_before && c.get(j) == Some(&'r');
        if raw {
            j += 1;
        }
        let mut hashes = 0;
        while raw && c.get(j) == Some(&'#') {
            hashes += 1;
            j += 1;
        }
        if c.get(j) == Some(&'"') && (j == i || !ident_before) {
            let start_line = line;
            let mut s = String::new();
            j += 1;
            while j < c.len() {
                if raw {
                    if c[j] == '"' && (1..=hashes).all(|k| c.get(j + k) == Some(&'#')) {
                        j += 1 + hashes;
                        break;
                    }
                } else if c[j] == '\\' {
                    s.push(c[j]);
                    if let Some(&n) = c.get(j + 1) {
                        s.push(n);
                        line += usize::from(n == '\n');
                    }
                    j += 2;
                    continue;
                } else if c[j] == '"' {
                    j += 1;
                    break;
                }
                line += usize::from(c[j] == '\n');
                s.push(c[j]);
                j += 1;
            }
            let in_ignore = attr.is_some_and(|(_, ignore)| ignore);
            if skip.is_none() && !skip_pending && !in_ignore {
                out.push((start_line, s));
            }
            i = j;
            continue;
        }
        if ch == '\'' {
            // A char literal ('x', '\n', '\u{..}', '"'), else a lifetime or label.
            if c.get(i + 1) == Some(&'\\') {
                let end = (i + 3..c.len()).find(|&k| c[k] == '\'').unwrap_or(c.len());
                i = end + 1;
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3;
            } else {
                i += 1;
            }
            continue;
        }
        if starts(i, "#[") || starts(i, "#![") {
            let open = if c[i + 1] == '!' { i + 2 } else { i + 1 };
            let body: String = c[open + 1..].iter().take(40).collect();
            let body = body.trim_start();
            if attr.is_none() {
                if body.starts_with("cfg(test)]") && skip.is_none() {
                    skip_pending = true;
                }
                attr = Some((0, body.starts_with("ignore")));
            }
            i = open;
            continue;
        }
        match ch {
            '[' => {
                if let Some((d, _)) = &mut attr {
                    *d += 1;
                }
            }
            ']' => {
                if let Some((d, ignore)) = attr {
                    attr = (d > 1).then_some((d - 1, ignore));
                }
            }
            '{' => {
                if skip_pending && attr.is_none() {
                    skip_pending = false;
                    skip = Some(depth);
                }
                depth += 1;
            }
            '}' => {
                depth = depth.saturating_sub(1);
                if skip == Some(depth) {
                    skip = None;
                }
            }
            ';' if skip_pending && attr.is_none() => skip_pending = false,
            _ => {}
        }
        i += 1;
    }
    out
}

/// Whether `s` holds a command-line flag: `--` followed by a letter.
fn names_a_flag(s: &str) -> bool {
    s.match_indices("--")
        .any(|(k, _)| s[k + 2..].starts_with(|c: char| c.is_ascii_alphabetic()))
}

/// Library messages name options by their library name (`` `edge_strength` ``), never by a
/// flag of the binary, which spells them itself (`irfuse::Error::message_with_options`): no
/// string literal of the library (outside `src/main.rs`, `src/cli/` and test code) holds
/// `--<letter>`.
#[test]
fn library_strings_name_no_command_line_flag() {
    let src = root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut found = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        if rel == Path::new("main.rs")
            || rel.starts_with("cli")
            || f.file_name().is_some_and(|n| n == "tests.rs")
        {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        for (line, s) in string_literals(&text) {
            if names_a_flag(&s) {
                found.push(format!("{}:{line}: {s:?}", f.display()));
            }
        }
    }
    assert!(files.len() > 20, "the source tree looks empty");
    assert!(
        found.is_empty(),
        "library strings that name a command-line flag (name the option as `name`, an \
         irfuse::Error::BadOption, and let the CLI spell it):\n{}",
        found.join("\n")
    );
}

#[test]
fn the_flag_finder_reads_strings_and_leaves_test_code_out() {
    let text = r####"
// "--comment"
/* "--block" /* "--nested" */ */
fn f<'a>(x: &'a str) -> char {
    let q = '"';
    let s = "one --flag\
             two";
    let e = "escaped \" --quote";
    let r = r#"raw "--raw""#;
    let b = b"--bytes";
    let n = "-- 1 -x --";
    let fmt = format!("{x}--{x}");
    '\''
}
#[ignore = "run with --ignored"]
#[error("--attr {0}")]
struct E;
#[cfg(test)]
fn helper() { let h = "--helper"; if true { "{" }; }
#[cfg(test)]
mod tests;
const AFTER: &str = "--after";
#[cfg(test)]
mod tests {
    const T: &str = "--test";
}
"####;
    let found: Vec<(usize, String)> = string_literals(text)
        .into_iter()
        .filter(|(_, s)| names_a_flag(s))
        .collect();
    let expect = [
        (6, "one --flag\\\n             two"),
        (8, "escaped \\\" --quote"),
        (9, "raw \"--raw\""),
        (10, "--bytes"),
        (16, "--attr {0}"),
        (22, "--after"),
    ];
    let expect: Vec<(usize, String)> = expect.iter().map(|(l, s)| (*l, s.to_string())).collect();
    assert_eq!(found, expect);
}
