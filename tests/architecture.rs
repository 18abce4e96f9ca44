//! The house rules of `src/`, read off the source, and `docs/architecture.md` kept true by them:
//! - the `crate::` references between top-level modules form no cycle, and every module imports only
//!   modules of its own layer or a lower one in the doc's layer table, which names every module;
//! - the runtime (`pipeline` and all it imports) is the set the doc writes, and never reaches the
//!   evaluation harness (`eval`);
//! - no two files of `src/` import each other through a loop (a folder's `mod.rs` re-exporting its
//!   files with `pub use` is not an import);
//! - no function in `src/` is longer than 150 lines.
//!
//! Each checker is a function of the source texts, tried first on a small made-up tree that breaks
//! its rule, so that a checker that sees nothing fails too.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Longest function allowed in `src/`, lines from its `fn` to its closing brace.
const MAX_FUNCTION_LINES: usize = 150;

/// Every `.rs` file under `src/`, by its path relative to `src/` (`pipeline/run.rs`).
fn sources() -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![Path::new("src").to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == "rs") {
                let rel = p
                    .strip_prefix("src")
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.insert(rel, std::fs::read_to_string(&p).unwrap());
            }
        }
    }
    out
}

/// A line without its `//` comment (doc links are not dependencies). Good enough for this source:
/// no string literal of `src/` holds `//` before code that matters here.
fn code(line: &str) -> &str {
    line.split("//").next().unwrap_or_default()
}

/// The text of a file before its `#[cfg(test)]` module (tests may reach anywhere in the crate).
fn non_test(text: &str) -> &str {
    text.split("#[cfg(test)]").next().unwrap_or_default()
}

/// The identifier at the start of `s`.
fn ident(s: &str) -> String {
    s.trim()
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect()
}

/// Top-level module → the top-level modules its code names through `crate::`.
fn module_graph(files: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (rel, text) in files {
        let top = rel
            .split('/')
            .next()
            .unwrap()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" || top == "main" {
            continue;
        }
        let deps = g.entry(top.clone()).or_default();
        for line in text.lines() {
            let code = code(line);
            for (at, _) in code.match_indices("crate::") {
                let rest = &code[at + "crate::".len()..];
                let names: Vec<String> = match rest.strip_prefix('{') {
                    Some(group) => group
                        .split('}')
                        .next()
                        .unwrap_or_default()
                        .split(',')
                        .map(ident)
                        .collect(),
                    None => vec![ident(rest)],
                };
                deps.extend(names.into_iter().filter(|n| !n.is_empty() && *n != top));
            }
        }
    }
    g
}

/// Everything `from` reaches in `g`.
fn reach(g: &BTreeMap<String, BTreeSet<String>>, from: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![from.to_string()];
    while let Some(m) = todo.pop() {
        for d in g.get(&m).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

/// The cycles of `g`: for each node on one, the nodes it points to that lead back to it.
fn cycles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<String> {
    let mut out = Vec::new();
    for m in g.keys() {
        if reach(g, m).contains(m) {
            let back: Vec<&String> = g[m].iter().filter(|d| reach(g, d).contains(m)).collect();
            out.push(format!("{m} -> {back:?} -> ... -> {m}"));
        }
    }
    out
}

/// The module path of a file (`pipeline/run.rs` → `[pipeline, run]`, `bundle/mod.rs` → `[bundle]`).
fn module_path(rel: &str) -> Vec<String> {
    let mut segs: Vec<String> = rel
        .trim_end_matches(".rs")
        .split('/')
        .map(String::from)
        .collect();
    if segs.last().is_some_and(|s| s == "mod") {
        segs.pop();
    }
    if segs == ["lib"] || segs == ["main"] {
        segs.clear();
    }
    segs
}

/// Every path that `text` names from `crate::`, `super::` or `self::`, as absolute module paths
/// (with the item names after them), `me` being the file's own module.
fn named_paths(text: &str, me: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for line in text.lines() {
        let code = code(line);
        for head in ["crate::", "super::", "self::"] {
            for (at, _) in code.match_indices(head) {
                if code[..at]
                    .chars()
                    .next_back()
                    .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
                {
                    continue;
                }
                let mut base: Vec<String> = match head {
                    "crate::" => Vec::new(),
                    "super::" => me[..me.len().saturating_sub(1)].to_vec(),
                    _ => me.to_vec(),
                };
                let mut rest = &code[at + head.len()..];
                while let Some(r) = rest.strip_prefix("super::") {
                    base.pop();
                    rest = r;
                }
                let mut prefix = base;
                loop {
                    let id = ident(rest);
                    if id.is_empty() {
                        break;
                    }
                    prefix.push(id.clone());
                    rest = &rest[rest.find(&id).unwrap() + id.len()..];
                    match rest.strip_prefix("::") {
                        Some(r) => rest = r,
                        None => break,
                    }
                }
                match rest.strip_prefix('{') {
                    Some(group) => {
                        for item in group.split('}').next().unwrap_or_default().split(',') {
                            let mut p = prefix.clone();
                            p.extend(
                                item.split("::")
                                    .map(ident)
                                    .filter(|s| !s.is_empty() && s != "self"),
                            );
                            out.push(p);
                        }
                    }
                    None => out.push(prefix),
                }
            }
        }
    }
    out
}

/// File → the files it imports: each named path resolved to the file of its longest module
/// prefix, through a `mod.rs`'s `pub use` re-exports to the file that defines the item; a
/// `mod.rs` also imports a child it names as `child::` in its code. `pub use` lines themselves
/// (a folder's facade) are not imports.
fn file_graph(files: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let by_module: BTreeMap<Vec<String>, &String> =
        files.keys().map(|f| (module_path(f), f)).collect();
    let resolve = |segs: &[String]| -> Option<(&String, Vec<String>)> {
        (0..=segs.len())
            .rev()
            .find_map(|k| by_module.get(&segs[..k]).map(|f| (*f, segs[k..].to_vec())))
    };
    // (file, item) → the file a `pub use` there takes `item` from.
    let mut reexports: BTreeMap<(String, String), String> = BTreeMap::new();
    for (rel, text) in files {
        let me = module_path(rel);
        for stmt in non_test(text).split(';') {
            let Some(at) = stmt
                .find("pub use ")
                .or_else(|| stmt.find("pub(crate) use "))
            else {
                continue;
            };
            let body = &stmt[at..];
            let body = &body[body.find("use ").unwrap() + 4..];
            let body = body.trim();
            let (base, rest) = if let Some(r) = body.strip_prefix("crate::") {
                (Vec::new(), r)
            } else if let Some(r) = body.strip_prefix("self::") {
                (me.clone(), r)
            } else if let Some(r) = body.strip_prefix("super::") {
                (me[..me.len().saturating_sub(1)].to_vec(), r)
            } else {
                (me.clone(), body)
            };
            let (prefix, items): (&str, Vec<&str>) = match rest.split_once('{') {
                Some((p, g)) => (p, g.trim_end_matches('}').split(',').collect()),
                None => match rest.rsplit_once("::") {
                    Some((p, i)) => (p, vec![i]),
                    None => ("", vec![rest]),
                },
            };
            for item in items {
                let (path, name) = match item.split_once(" as ") {
                    Some((p, n)) => (p.trim(), n.trim()),
                    None => (
                        item.trim(),
                        item.trim().rsplit("::").next().unwrap_or_default(),
                    ),
                };
                let mut segs = base.clone();
                segs.extend(
                    prefix
                        .split("::")
                        .chain(path.split("::"))
                        .map(ident)
                        .filter(|s| !s.is_empty()),
                );
                if let Some((f, _)) = resolve(&segs) {
                    reexports.insert((rel.clone(), ident(name)), f.clone());
                }
            }
        }
    }
    let children = |me: &[String]| -> Vec<String> {
        by_module
            .keys()
            .filter(|m| m.len() == me.len() + 1 && m[..me.len()] == *me)
            .map(|m| m.last().unwrap().clone())
            .collect()
    };
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (rel, text) in files {
        let me = module_path(rel);
        // Each statement up to a `pub use` that ends it (the facade's re-exports left out).
        let body: String = non_test(text)
            .split(';')
            .map(|s| {
                let facade = [s.starts_with("pub use "), s.starts_with("pub(crate) use ")];
                let at = s
                    .find("\npub use ")
                    .or_else(|| s.find("\npub(crate) use "))
                    .or(facade.iter().any(|f| *f).then_some(0));
                &s[..at.unwrap_or(s.len())]
            })
            .collect::<Vec<_>>()
            .join(";");
        let deps = g.entry(rel.clone()).or_default();
        for segs in named_paths(&body, &me) {
            if let Some((mut f, rest)) = resolve(&segs) {
                if let Some(via) = rest
                    .first()
                    .and_then(|i| reexports.get(&(f.clone(), i.clone())))
                {
                    f = via;
                }
                if f != rel {
                    deps.insert(f.clone());
                }
            }
        }
        if rel.ends_with("mod.rs") || rel == "lib.rs" {
            for child in children(&me) {
                let named = body.lines().any(|l| {
                    let c = code(l);
                    c.match_indices(&format!("{child}::")).any(|(at, _)| {
                        !c[..at]
                            .chars()
                            .next_back()
                            .is_some_and(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == ':')
                    })
                });
                let mut path = me.clone();
                path.push(child);
                if let (true, Some(f)) = (named, by_module.get(&path)) {
                    deps.insert((*f).clone());
                }
            }
        }
    }
    g
}

/// The functions of `text` longer than `limit` lines, as `(name, first line, lines)`.
fn long_functions(text: &str, limit: usize) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let c = code(line);
        let Some(at) = c.find("fn ") else {
            continue;
        };
        if c[..at]
            .chars()
            .next_back()
            .is_some_and(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        {
            continue;
        }
        let name = ident(&c[at + 3..]);
        if name.is_empty() {
            continue;
        }
        // Its body: from the first `{` to the brace that closes it (a `;` first: no body).
        let (mut depth, mut opened) = (0i32, false);
        for (j, l) in lines.iter().enumerate().skip(i) {
            for ch in code(l).chars() {
                match ch {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if !opened && code(l).trim_end().ends_with(';') {
                break;
            }
            if opened && depth <= 0 {
                if j - i + 1 > limit {
                    out.push((name.clone(), i + 1, j - i + 1));
                }
                break;
            }
        }
    }
    out
}

/// The layer table of `docs/architecture.md`, bottom up: each row's modules.
fn layers(doc: &str) -> Vec<(String, Vec<String>)> {
    let start = doc
        .find("## The layers, bottom up")
        .expect("the layer table's heading");
    doc[start..]
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| layer"))
        .take_while(|l| !l.is_empty())
        .map(|l| {
            let cells: Vec<&str> = l.split('|').collect();
            let modules = cells[2]
                .split('`')
                .skip(1)
                .step_by(2)
                .map(String::from)
                .collect();
            (cells[1].trim().to_string(), modules)
        })
        .collect()
}

/// The modules the doc's runtime sentence names (`The runtime is … .`).
fn runtime_in_doc(doc: &str) -> BTreeSet<String> {
    let at = doc.find("The runtime is").expect("the runtime sentence");
    let sentence = &doc[at..at + doc[at..].find(". ").expect("its end")];
    let sentence = sentence.split("None of these").next().unwrap();
    sentence
        .split('`')
        .skip(1)
        .step_by(2)
        .map(String::from)
        .collect()
}

/// Imports from a module to one in a layer further up the table (a lower layer may not import a
/// higher one).
fn upward_imports(
    g: &BTreeMap<String, BTreeSet<String>>,
    table: &[(String, Vec<String>)],
) -> Vec<String> {
    let layer_of: BTreeMap<&str, usize> = table
        .iter()
        .enumerate()
        .flat_map(|(i, (_, ms))| ms.iter().map(move |m| (m.as_str(), i)))
        .collect();
    let mut out = Vec::new();
    for (m, deps) in g {
        for d in deps {
            if let (Some(&lm), Some(&ld)) = (layer_of.get(m.as_str()), layer_of.get(d.as_str()))
                && ld > lm
            {
                out.push(format!(
                    "{m} ({}) imports {d} ({}), a layer above it",
                    table[lm].0, table[ld].0
                ));
            }
        }
    }
    out
}

fn made_up(files: &[(&str, &str)]) -> BTreeMap<String, String> {
    files
        .iter()
        .map(|(p, t)| (p.to_string(), t.to_string()))
        .collect()
}

#[test]
fn the_checkers_see_what_they_check() {
    // Two siblings importing each other, one through its folder's re-export: a loop.
    let tree = made_up(&[
        ("a/mod.rs", "mod x;\nmod y;\npub use x::Thing;\n"),
        ("a/x.rs", "use super::y::other;\npub struct Thing;"),
        ("a/y.rs", "use super::Thing;\npub fn other() {}"),
        ("b.rs", "use crate::a::Thing;"),
    ]);
    let g = file_graph(&tree);
    assert_eq!(cycles(&g).len(), 2, "{g:?}");
    assert!(g["b.rs"].contains("a/x.rs"), "{g:?}");
    // The facade alone is no loop.
    let tree = made_up(&[
        (
            "a/mod.rs",
            "mod x;\nmod y;\npub use x::Thing;\npub use y::other;\n",
        ),
        ("a/x.rs", "use super::y::other;\npub struct Thing;"),
        ("a/y.rs", "pub fn other() {}"),
    ]);
    assert!(cycles(&file_graph(&tree)).is_empty());
    // A top-level import up the table.
    let g = module_graph(&made_up(&[
        ("low.rs", "use crate::high::X;"),
        ("high.rs", ""),
    ]));
    let table = vec![
        ("bottom".to_string(), vec!["low".to_string()]),
        ("top".to_string(), vec!["high".to_string()]),
    ];
    assert_eq!(upward_imports(&g, &table).len(), 1);
    // A function of 151 lines, and one of 150.
    let long = format!("fn long() {{\n{}}}\n", "    x();\n".repeat(149));
    let ok = format!("fn ok() {{\n{}}}\n", "    x();\n".repeat(148));
    assert_eq!(long_functions(&long, MAX_FUNCTION_LINES).len(), 1);
    assert!(long_functions(&ok, MAX_FUNCTION_LINES).is_empty());
}

#[test]
fn no_module_cycle() {
    let g = module_graph(&sources());
    assert!(g.len() > 20, "read too few modules: {:?}", g.keys());
    let c = cycles(&g);
    assert!(c.is_empty(), "module cycles:\n{}", c.join("\n"));
}

#[test]
fn no_loop_of_imports_among_files() {
    let files = sources();
    let g = file_graph(&files);
    // The reader sees imports at all: the run imports its stages.
    assert!(
        g["pipeline/run.rs"].contains("pipeline/stages.rs"),
        "{:?}",
        g["pipeline/run.rs"]
    );
    let c = cycles(&g);
    assert!(
        c.is_empty(),
        "loops of imports among files:\n{}",
        c.join("\n")
    );
}

#[test]
fn every_module_is_in_its_layer_and_imports_only_below() {
    let doc = std::fs::read_to_string("docs/architecture.md").unwrap();
    let table = layers(&doc);
    assert!(table.len() > 8, "read too few layers: {table:?}");
    let g = module_graph(&sources());
    let mapped: BTreeSet<&String> = table.iter().flat_map(|(_, ms)| ms).collect();
    let missing: Vec<&String> = g.keys().filter(|m| !mapped.contains(m)).collect();
    assert!(
        missing.is_empty(),
        "modules missing from docs/architecture.md's table: {missing:?}"
    );
    let gone: Vec<&&String> = mapped.iter().filter(|m| !g.contains_key(**m)).collect();
    assert!(
        gone.is_empty(),
        "modules in the table but not in src/: {gone:?}"
    );
    let up = upward_imports(&g, &table);
    assert!(up.is_empty(), "{}", up.join("\n"));
}

#[test]
fn the_runtime_is_the_docs_and_does_not_reach_the_evaluation_harness() {
    let g = module_graph(&sources());
    assert!(g.contains_key("eval"), "no eval module read");
    let mut runtime = reach(&g, "pipeline");
    runtime.insert("pipeline".into());
    assert!(
        !runtime.contains("eval"),
        "the runtime reaches eval: {runtime:?}"
    );
    let doc = std::fs::read_to_string("docs/architecture.md").unwrap();
    assert_eq!(
        runtime_in_doc(&doc),
        runtime,
        "docs/architecture.md's runtime sentence against what pipeline imports"
    );
    // The checker sees dependencies at all: eval builds on the runtime.
    assert!(reach(&g, "eval").contains("pipeline"));
}

#[test]
fn no_function_longer_than_150_lines() {
    let mut long = Vec::new();
    for (rel, text) in sources() {
        for (name, at, n) in long_functions(&text, MAX_FUNCTION_LINES) {
            long.push(format!("src/{rel}:{at}: fn {name} is {n} lines"));
        }
    }
    assert!(
        long.is_empty(),
        "functions longer than {MAX_FUNCTION_LINES} lines (split them by what they do):\n{}",
        long.join("\n")
    );
}
