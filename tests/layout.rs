//! The layout's rules, read from the source (docs/testing.md): no source
//! file over 800 lines, no function over 150, no two files that import each
//! other (a cycle of `use` between the files of a crate), and a run
//! directory's file names spelled in one place.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 800;
const MAX_FN_LINES: usize = 150;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Every crate's `src/` (the root package's included).
fn crate_srcs() -> Vec<PathBuf> {
    let mut v = vec![root().join("src")];
    for e in std::fs::read_dir(root().join("crates")).unwrap().flatten() {
        v.push(e.path().join("src"));
    }
    v.sort();
    v
}

/// The source files that are not tests: every crate's `src/`, the benches
/// and the examples.
fn sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for d in crate_srcs() {
        rs_files(&d, &mut files);
    }
    rs_files(&root().join("benches"), &mut files);
    rs_files(&root().join("examples"), &mut files);
    files.sort();
    files
}

/// The lines of a file without its unit tests: an item under
/// `#[cfg(test)]` (a `mod tests;` declaration, or a `mod tests { … }` block
/// up to its closing brace at the start of a line) is left out.
fn code_lines(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut lines = text.lines();
    while let Some(l) = lines.next() {
        if !l.starts_with("#[cfg(test)]") {
            out.push(l);
            continue;
        }
        match lines.next() {
            Some(item) if item.ends_with(';') => {}
            Some(_) => {
                for m in lines.by_ref() {
                    if m == "}" {
                        break;
                    }
                }
            }
            None => {}
        }
    }
    out
}

/// Each function's name and length in lines, from its `fn` line to the
/// closing brace at the same indentation.
fn functions(lines: &[&str]) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let Some(rest) = [
            "fn ",
            "pub fn ",
            "pub(crate) fn ",
            "pub(super) fn ",
            "const fn ",
        ]
        .iter()
        .find_map(|p| t.strip_prefix(p)) else {
            continue;
        };
        if l.ends_with(';') {
            continue; // a trait's declaration
        }
        let indent = l.len() - t.len();
        let close = format!("{}}}", " ".repeat(indent));
        let end = lines[i..].iter().position(|m| *m == close).unwrap_or(0);
        let name = rest.split(['(', '<']).next().unwrap_or("").to_owned();
        out.push((name, i + 1, end + 1));
    }
    out
}

#[test]
fn no_source_file_is_over_800_lines_and_no_function_over_150() {
    let mut long = Vec::new();
    for f in sources() {
        let text = std::fs::read_to_string(&f).unwrap();
        let n = text.lines().count();
        let rel = f.strip_prefix(root()).unwrap().display().to_string();
        if n > MAX_FILE_LINES {
            long.push(format!("{rel}: {n} lines"));
        }
        for (name, at, len) in functions(&code_lines(&text)) {
            if len > MAX_FN_LINES {
                long.push(format!("{rel}:{at}: fn {name} is {len} lines"));
            }
        }
    }
    assert!(long.is_empty(), "too long:\n{}", long.join("\n"));
}

#[test]
fn the_function_counter_counts() {
    // A hand count: the counter is what the rule above trusts.
    let src =
        "fn a() {\n    x();\n}\n\n    pub fn b(\n        y: u8,\n    ) -> u8 {\n        y\n    }\n";
    let lines: Vec<&str> = src.lines().collect();
    assert_eq!(
        functions(&lines),
        [("a".to_owned(), 1, 3), ("b".to_owned(), 5, 5)]
    );
}

/// The module path of a file under a crate's `src/` (`a/b.rs`, `a/b/mod.rs`
/// → `a::b`; `lib.rs`, `main.rs` → the root).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts.join("::")
}

/// The modules a file's code names through `crate::` or `super::` paths
/// (its own unit tests left out), resolved to the longest known module.
fn imports(module: &str, code: &str, known: &BTreeSet<String>) -> BTreeSet<String> {
    let parent = |m: &str| {
        m.rsplit_once("::")
            .map_or(String::new(), |(p, _)| p.to_owned())
    };
    let mut out = BTreeSet::new();
    // A child module named by a relative path (`use child::X`, `child::f()`).
    for child in known.iter().filter(|k| *k != module && parent(k) == module) {
        let name = child.rsplit("::").next().unwrap();
        let pat = format!("{name}::");
        let named = code.match_indices(&pat).any(|(i, _)| {
            !code[..i]
                .chars()
                .last()
                .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':')
        });
        if named {
            out.insert(child.clone());
        }
    }
    for (prefix, base) in [("crate::", String::new()), ("super::", parent(module))] {
        let mut rest = code;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().last();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let path: Vec<&str> = rest
                .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .next()
                .unwrap_or("")
                .split("::")
                .filter(|s| !s.is_empty())
                .collect();
            let mut best = base.clone();
            for n in 1..=path.len() {
                let cand = [base.as_str()]
                    .into_iter()
                    .chain(path[..n].iter().copied())
                    .filter(|s| !s.is_empty())
                    .collect::<Vec<_>>()
                    .join("::");
                if known.contains(&cand) {
                    best = cand;
                }
            }
            if best != module {
                out.insert(best);
            }
        }
    }
    out
}

/// A cycle in `graph`, if there is one.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            return Some(path[i..].to_vec());
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_owned());
        for m in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, g, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|n| visit(n, graph, &mut Vec::new(), &mut done))
}

#[test]
fn no_two_source_files_import_each_other() {
    let mut found = Vec::new();
    for src in crate_srcs() {
        let mut files = Vec::new();
        rs_files(&src, &mut files);
        let known: BTreeSet<String> = files.iter().map(|f| module_of(&src, f)).collect();
        let mut graph = BTreeMap::new();
        for f in &files {
            let m = module_of(&src, f);
            let text = std::fs::read_to_string(f).unwrap();
            // Doc links name modules without importing them.
            let code: Vec<&str> = code_lines(&text)
                .into_iter()
                .filter(|l| !l.trim_start().starts_with("//"))
                .collect();
            let code = code.join("\n");
            graph.insert(m.clone(), imports(&m, &code, &known));
        }
        if let Some(c) = cycle(&graph) {
            found.push(format!("{}: {}", src.display(), c.join(" → ")));
        }
    }
    assert!(found.is_empty(), "import cycles:\n{}", found.join("\n"));
}

#[test]
fn the_cycle_finder_finds_a_cycle_of_two() {
    let known: BTreeSet<String> = ["", "a", "a::b", "c"].map(String::from).into();
    assert_eq!(
        imports("a::b", "use super::X; use crate::c::Y;", &known),
        ["a", "c"].map(String::from).into()
    );
    let mut g = BTreeMap::new();
    g.insert("a".to_owned(), ["a::b".to_owned()].into());
    g.insert("a::b".to_owned(), BTreeSet::new());
    assert_eq!(cycle(&g), None);
    g.insert("a::b".to_owned(), ["a".to_owned()].into());
    assert_eq!(cycle(&g), Some(vec!["a".to_owned(), "a::b".to_owned()]));
}

#[test]
fn a_run_directorys_file_names_are_spelled_in_one_place() {
    let owner = root().join("crates/protocol/src/run_dir.rs");
    for name in [
        "\"run.mcap\"",
        "\"run.unfinished.mcap\"",
        "-summary.json",
        "\"misses.json\"",
        "\"layout.json\"",
        "\"controller.log\"",
        "\".npd-run.lock\"",
        "\".peers-joined\"",
        ".hgrm\"",
        ".hlog\"",
    ] {
        let spelled: Vec<String> = sources()
            .into_iter()
            .filter(|f| {
                let text = std::fs::read_to_string(f).unwrap();
                code_lines(&text)
                    .iter()
                    .any(|l| l.contains(name) && !l.trim_start().starts_with("//"))
            })
            .map(|f| f.strip_prefix(root()).unwrap().display().to_string())
            .collect();
        assert_eq!(
            spelled,
            [owner.strip_prefix(root()).unwrap().display().to_string()],
            "{name}"
        );
    }
}

/// The crate folders in the order of the README's layout table.
fn readme_crates() -> Vec<String> {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let table = readme
        .split("## Layout")
        .nth(1)
        .expect("README has a Layout section");
    table
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter_map(|l| l.strip_prefix("| `crates/"))
        .map(|l| l.split('/').next().unwrap().to_owned())
        .collect()
}

#[test]
fn the_readmes_layout_table_lists_every_crate_and_dependencies_point_up_it() {
    let listed = readme_crates();
    let mut folders: Vec<String> = std::fs::read_dir(root().join("crates"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    folders.sort();
    let mut sorted = listed.clone();
    sorted.sort();
    assert_eq!(
        sorted, folders,
        "the README's layout table and crates/ differ"
    );
    for (i, c) in listed.iter().enumerate() {
        let toml =
            std::fs::read_to_string(root().join("crates").join(c).join("Cargo.toml")).unwrap();
        let deps = toml
            .split("[dependencies]")
            .nth(1)
            .unwrap_or("")
            .split("\n[")
            .next()
            .unwrap();
        for d in deps.lines().filter_map(|l| l.strip_prefix("npd-")) {
            let d = d.split(['.', ' ', '=']).next().unwrap();
            let j = listed.iter().position(|x| x == d);
            assert!(
                j.is_some_and(|j| j < i),
                "npd-{c} depends on npd-{d}, which is not above it in the README's table"
            );
        }
    }
}

/// Every file the README's layout table names in a crate's row (`law.rs`,
/// `plant/`) is in that crate's `src/`, so the table cannot name a file that
/// moved.
#[test]
fn every_file_the_readmes_layout_table_names_exists() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let table = readme.split("## Layout").nth(1).unwrap();
    let mut missing = Vec::new();
    for row in table.lines().take_while(|l| !l.starts_with("## ")) {
        let Some(dir) = row
            .strip_prefix("| `")
            .and_then(|r| r.split('`').next())
            .filter(|d| d.starts_with("crates/") || *d == "src/")
        else {
            continue;
        };
        let src = if dir == "src/" {
            root().join("src")
        } else {
            root().join(dir).join("src")
        };
        let named = row.split('`').skip(3).step_by(2);
        for name in named.filter(|n| n.ends_with(".rs") || n.ends_with('/')) {
            if !src.join(name).exists() {
                missing.push(format!("{dir}: {name}"));
            }
        }
    }
    assert!(missing.is_empty(), "the layout table names {missing:?}");
}

/// GitHub's anchor of a heading (github-slugger): lower case, every
/// character but letters, digits, `-`, `_` and spaces dropped, spaces to
/// `-`; a repeated anchor gets `-1`, `-2`, ….
fn anchors(md: &str) -> BTreeSet<String> {
    let mut seen = BTreeMap::<String, usize>::new();
    let mut out = BTreeSet::new();
    for line in prose_lines(md) {
        let Some(text) = line.strip_prefix('#').map(|t| t.trim_start_matches('#')) else {
            continue;
        };
        let slug: String = text
            .trim()
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | ' '))
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let n = seen.entry(slug.clone()).or_insert(0);
        out.insert(if *n == 0 {
            slug.clone()
        } else {
            format!("{slug}-{n}")
        });
        *n += 1;
    }
    out
}

/// The lines of a Markdown file outside fenced code blocks.
fn prose_lines(md: &str) -> impl Iterator<Item = &str> {
    let mut fenced = false;
    md.lines().filter(move |l| {
        if l.trim_start().starts_with("```") {
            fenced = !fenced;
            return false;
        }
        !fenced
    })
}

/// The targets of the inline links and images of a Markdown file, outside
/// code.
fn link_targets(md: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in prose_lines(md) {
        // Inline code spans are not links.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        for part in prose.split("](").skip(1) {
            if let Some(target) = part.split(')').next() {
                out.push(target.split_whitespace().next().unwrap_or("").to_owned());
            }
        }
    }
    out
}

fn markdown_files() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md")];
    for dir in ["docs", "configs/robots", "scripts/pinocchio-bench"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap().flatten() {
            if e.path().extension().is_some_and(|x| x == "md") {
                files.push(e.path());
            }
        }
    }
    files.sort();
    files
}

#[test]
fn the_anchor_of_a_heading_is_githubs() {
    let md = "# Size and speed\n## Coming back to a log: `npd info`, `npd report`\n\
              ```\n# not a heading\n```\n### Measured (2026-12-17)\n## Size and speed\n\
              ## foo_bar × 2\n";
    let expect = [
        "size-and-speed",
        "coming-back-to-a-log-npd-info-npd-report",
        "measured-2026-12-17",
        "size-and-speed-1",
        "foo_bar--2",
    ];
    assert_eq!(anchors(md), expect.iter().map(|s| s.to_string()).collect());
    let links = "[a](x.md#b) `[no](c.md)` ![img](p.png \"title\") [w](https://x.org/a)";
    assert_eq!(link_targets(links), ["x.md#b", "p.png", "https://x.org/a"]);
}

/// Every relative link of the README and the docs names a file that exists,
/// and an anchor, where it has one, that the file's headings give.
#[test]
fn every_link_in_the_docs_resolves() {
    let mut broken = Vec::new();
    for file in markdown_files() {
        let md = std::fs::read_to_string(&file).unwrap();
        let rel = file.strip_prefix(root()).unwrap().display().to_string();
        for target in link_targets(&md) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let dest = if path.is_empty() {
                file.clone()
            } else {
                file.parent().unwrap().join(path)
            };
            if !dest.exists() {
                broken.push(format!("{rel}: {target} (no such file)"));
            } else if !anchor.is_empty()
                && !anchors(&std::fs::read_to_string(&dest).unwrap_or_default()).contains(anchor)
            {
                broken.push(format!("{rel}: {target} (no such heading)"));
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}
