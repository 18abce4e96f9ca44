//! The mutation fuzzer at bench length: every input kind relight parses, ≥ 10^5 cases each by
//! default, each case in a supervised child process (so aborts and hangs are counted, not fatal).
//!
//! `cargo bench --bench fuzz` (all kinds, 100 000 cases each; about 25 min on 2 cores), or
//! `cargo bench --bench fuzz -- --cases 5000 --kinds bundle,exr`. Prints one row per kind: cases,
//! parsed, clean errors, panics, aborts, timeouts, and the first bugs found with their case
//! numbers (case `k` is the same input on every machine: `relight::fuzz::Target::input`).

use relight::fuzz::supervise::{Limits, child, supervise};
use relight::fuzz::{Kind, Tally};
use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    if args.first().is_some_and(|a| a == "child") {
        let kind = Kind::from_name(&args[1]).expect("kind");
        let (from, to) = (args[2].parse().expect("from"), args[3].parse().expect("to"));
        if let Err(e) = child(kind, from, to, std::path::Path::new(&args[4])) {
            eprintln!("fuzz child: {e}");
            std::process::exit(2);
        }
        return;
    }
    let mut cases = 100_000u64;
    let mut kinds: Vec<Kind> = Kind::ALL.to_vec();
    let mut limits = Limits {
        case_timeout: Duration::from_secs(10),
        memory_kib: 4 << 20,
        workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().cloned().unwrap_or_default();
        match a.as_str() {
            "--cases" => cases = val().parse().expect("--cases N"),
            "--kinds" => {
                kinds = val()
                    .split(',')
                    .map(|k| Kind::from_name(k).unwrap_or_else(|| panic!("unknown kind {k}")))
                    .collect()
            }
            "--timeout-s" => {
                limits.case_timeout = Duration::from_secs(val().parse().expect("--timeout-s N"))
            }
            "--memory-gib" => limits.memory_kib = val().parse::<u64>().expect("GiB") << 20,
            "--workers" => limits.workers = val().parse().expect("--workers N"),
            "--help" | "-h" => {
                println!(
                    "cargo bench --bench fuzz -- [--cases N] [--kinds a,b] [--timeout-s S] \
                     [--memory-gib G] [--workers W]\nkinds: {}",
                    Kind::ALL.map(Kind::name).join(", ")
                );
                return;
            }
            other => panic!("unknown argument {other} (try --help)"),
        }
    }
    let exe = std::env::current_exe().expect("own path");
    let dir = tempfile::tempdir().expect("scratch dir");
    println!(
        "fuzz: {cases} cases per kind, {} workers, {:?} a case, {} GiB a child",
        limits.workers,
        limits.case_timeout,
        limits.memory_kib >> 20
    );
    let mut rows: Vec<(Kind, Tally, f64)> = Vec::new();
    for kind in kinds {
        let bar = indicatif::ProgressBar::new(cases).with_message(kind.name());
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg:12} {bar:40} {pos}/{len} {eta}")
                .expect("style"),
        );
        let t0 = Instant::now();
        let tally = supervise(
            kind,
            cases,
            &exe,
            &["child".to_string()],
            dir.path(),
            &limits,
            &|n| bar.set_position(n),
        );
        bar.finish_and_clear();
        rows.push((kind, tally, t0.elapsed().as_secs_f64()));
    }
    println!(
        "\n| kind | cases | ok | clean errors | panics | aborts | timeouts | seconds |\n|---|---|---|---|---|---|---|---|"
    );
    for (k, t, s) in &rows {
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {s:.0} |",
            k.name(),
            t.cases,
            t.ok,
            t.errors,
            t.panics,
            t.aborts,
            t.timeouts
        );
    }
    for (k, t, _) in &rows {
        for (case, what) in &t.bugs {
            println!("{} case {case}: {what}", k.name());
        }
    }
    let bugs: u64 = rows
        .iter()
        .map(|(_, t, _)| t.panics + t.aborts + t.timeouts)
        .sum();
    let short = rows.iter().any(|(_, t, _)| t.cases != cases);
    if bugs > 0 || short {
        eprintln!(
            "fuzz: {bugs} bugs{}",
            if short {
                ", some cases did not run"
            } else {
                ""
            }
        );
        std::process::exit(1);
    }
}
