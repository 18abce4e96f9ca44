//! The mutation fuzzer at test length: a few thousand cases of every input kind, in this process.
//! A panic is counted and fails the test; an abort or a hang would end or stall the test binary
//! (the bench-length run, `cargo bench --bench fuzz`, supervises children and counts those).

use relight::fuzz::{Kind, Outcome, Seeds, Tally, Target};
use std::collections::BTreeMap;

/// Cases per kind: 3000 × 7 kinds run in ≈ 10 s (release) and reach every check of the parsers
/// seen in the bench-length runs' error messages.
const CASES: u64 = 3000;

#[test]
fn no_input_panics_any_parser() {
    let dir = tempfile::tempdir().unwrap();
    let seeds = Seeds::new(dir.path()).expect("seeds");
    let mut report = String::new();
    let mut failed = Vec::new();
    for kind in Kind::ALL {
        let target = Target::new(kind, &seeds, dir.path()).unwrap();
        let mut tally = Tally::default();
        // What the clean errors said, by their first words: shows the mutations reach past the
        // first check (a fuzzer stopped by a checksum would show one line).
        let mut said: BTreeMap<String, u64> = BTreeMap::new();
        for case in 0..CASES {
            let o = target.run(case);
            if let Outcome::Error(e) = &o {
                let head: String = e
                    .split(": ")
                    .last()
                    .unwrap_or_default()
                    .chars()
                    .filter(|c| !c.is_ascii_digit())
                    .take(40)
                    .collect();
                *said.entry(head).or_default() += 1;
            }
            tally.add(case, &o);
        }
        report.push_str(&format!(
            "{}: {} cases, {} ok, {} errors ({} distinct), {} panics\n",
            kind.name(),
            tally.cases,
            tally.ok,
            tally.errors,
            said.len(),
            tally.panics
        ));
        // Every kind must both parse some mutants and refuse others, in several ways.
        assert!(
            tally.ok > 0 && said.len() >= 5,
            "{}: {tally:?} {said:?}",
            kind.name()
        );
        if tally.panics > 0 {
            failed.push((kind.name(), tally.bugs.clone()));
        }
    }
    println!("{report}");
    assert!(failed.is_empty(), "panics: {failed:?}");
}

#[test]
fn cases_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let seeds = Seeds::new(dir.path()).expect("seeds");
    for kind in Kind::ALL {
        let t = Target::new(kind, &seeds, dir.path()).unwrap();
        for case in [0, 1, 977] {
            assert_eq!(t.input(case), t.input(case), "{} case {case}", kind.name());
        }
        assert_ne!(t.input(1), t.input(2), "{}", kind.name());
    }
}
