//! The house rules of `src/`, read off the source: the `crate::` references between top-level
//! modules form no cycle, and the runtime never reaches the evaluation harness (`eval`), directly
//! or through another module. See `docs/architecture.md`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Modules that run a live composite; none of them may depend on `eval`, even transitively.
const RUNTIME: &[&str] = &[
    "stream",
    "inverse",
    "io",
    "pipeline",
    "light",
    "blend",
    "composite",
    "bundle",
    "probe",
    "prune",
    "cut",
    "dome",
    "lens",
    "calib",
    "scene",
    "bounds",
];

/// Top-level module → the top-level modules its code names through `crate::` (comments left out:
/// a doc link is not a dependency).
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut stack = vec![Path::new("src").to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = p.strip_prefix("src").unwrap();
            let top = rel
                .components()
                .next()
                .unwrap()
                .as_os_str()
                .to_string_lossy()
                .trim_end_matches(".rs")
                .to_string();
            if top == "lib" || top == "main" {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            let deps = g.entry(top.clone()).or_default();
            for line in text.lines() {
                let code = line.split("//").next().unwrap_or_default();
                for (at, _) in code.match_indices("crate::") {
                    let rest = &code[at + "crate::".len()..];
                    let names: Vec<&str> = if let Some(group) = rest.strip_prefix('{') {
                        let group = group.split('}').next().unwrap_or_default();
                        group.split(',').collect()
                    } else {
                        vec![rest]
                    };
                    for n in names {
                        let n: String = n
                            .trim()
                            .chars()
                            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                            .collect();
                        if !n.is_empty() && n != top {
                            deps.insert(n);
                        }
                    }
                }
            }
        }
    }
    g
}

/// Everything `from` reaches.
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

#[test]
fn no_module_cycle() {
    let g = graph();
    assert!(g.len() > 20, "read too few modules: {:?}", g.keys());
    let mut cycles = Vec::new();
    for m in g.keys() {
        if reach(&g, m).contains(m) {
            let back: Vec<&String> = g[m].iter().filter(|d| reach(&g, d).contains(m)).collect();
            cycles.push(format!("{m} -> {back:?} -> ... -> {m}"));
        }
    }
    assert!(cycles.is_empty(), "module cycles:\n{}", cycles.join("\n"));
}

#[test]
fn the_runtime_does_not_reach_the_evaluation_harness() {
    let g = graph();
    assert!(g.contains_key("eval"), "no eval module read");
    for m in RUNTIME {
        assert!(g.contains_key(*m), "runtime module {m} not found in src/");
        let r = reach(&g, m);
        assert!(!r.contains("eval"), "{m} reaches eval through {r:?}");
    }
    // The checker sees dependencies at all: eval builds on the runtime.
    assert!(reach(&g, "eval").contains("pipeline") || reach(&g, "eval").contains("stream"));
}
