//! The soak, at CI length: `relight run` on the small demo for 30 s, as a user runs it, with the
//! report's memory samples and latency windows. The bench-length soak is the same command on
//! `pipelines/demo.toml` for 600 s (docs/bad-input.md, "Soak").

use assert_cmd::Command;

/// Resident memory may grow by at most this from the start-up sample to the end: the issue's
/// bound, 1 MiB. A leak of one camera frame per second (57 kB at 160×120) would pass it only for
/// the first 17 s, and this run lasts 28 s past start-up.
const GROWTH_KIB: i64 = 1024;

#[test]
fn thirty_seconds_of_live_pipeline_hold_memory_flat() {
    let dir = tempfile::tempdir().unwrap();
    let pipeline = dir.path().join("soak.toml");
    std::fs::write(&pipeline, relight::demo::small_demo_text()).unwrap();
    let report = dir.path().join("report.json");
    Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args([
            "run",
            "soak.toml",
            "--duration",
            "30",
            "--window",
            "10",
            "--report",
            report.to_str().unwrap(),
        ])
        .assert()
        .success();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let m = &r["memory"];
    let (start, end) = (
        m["rss_start_kib"].as_i64().expect("rss_start_kib"),
        m["rss_end_kib"].as_i64().expect("rss_end_kib"),
    );
    eprintln!(
        "RSS {start} KiB after start-up, {end} KiB at the end; windows {}",
        r["windows"]
    );
    assert!(end - start <= GROWTH_KIB, "RSS grew {} KiB", end - start);
    // Three 10 s windows (the last may be short), each with frames and a p99.
    let w = r["windows"].as_array().expect("windows");
    assert!(w.len() >= 3, "{w:?}");
    assert!(
        w.iter()
            .all(|w| w["frames"].as_u64() > Some(0) && w["latency_p99_ms"].as_f64() > Some(0.0)),
        "{w:?}"
    );
    assert_eq!(
        r["warnings"].as_array().map(Vec::len),
        Some(0),
        "{}",
        r["warnings"]
    );
}
