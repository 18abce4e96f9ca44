//! Wrong arguments and unreadable inputs are refused before any work (issue 32): each command below
//! fails with a message naming the value at fault, and the bundle cache (`out/bundles/` under the
//! working directory) is never created, so no bake started. Before this, `relight demo --sky foo`
//! baked the 693 MB demo bundle for 89 s and only then said `unknown sky "foo"`.
//!
//! The times are printed, not asserted (a shared machine's timings are no test); each refusal here
//! takes milliseconds against a bake's minutes, and the cache's absence is what proves no bake ran.

mod common;

use assert_cmd::Command;
use std::path::Path;
use std::time::Instant;

/// Run `relight args` in `dir`, expect a failure whose standard error holds every one of `says`,
/// and no bundle cache there afterwards. Returns the seconds it took.
#[track_caller]
fn refused(dir: &Path, args: &[&str], says: &[&str]) -> f64 {
    let t0 = Instant::now();
    let out = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("runs");
    let seconds = t0.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "relight {args:?} succeeded; stderr: {stderr}"
    );
    for s in says {
        assert!(
            stderr.contains(s),
            "relight {args:?}: stderr lacks {s:?}: {stderr}"
        );
    }
    assert!(
        !dir.join("out").join("bundles").exists(),
        "relight {args:?} started a bake (out/bundles exists) before refusing"
    );
    eprintln!("{:>6.0} ms  relight {}", seconds * 1e3, args.join(" "));
    seconds
}

#[test]
fn wrong_arguments_are_refused_before_any_bake() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    common::write(d, "shadows.toml", &relight::demo::small_shadows_text());
    common::write(d, "plain.toml", &common::small_demo_text());
    // A photo of the small scene's size (its content does not matter: the refusals come first).
    relight::image_io::write_png_bytes(&d.join("photo.png"), 160, 120, &vec![90u8; 160 * 120 * 3])
        .unwrap();
    // A regular file where an output folder would have to be: unwritable even as root.
    common::write(d, "a-file", "not a directory");
    let cases: &[(&[&str], &[&str])] = &[
        (&["demo", "--sky", "foo"], &["unknown sky \"foo\""]),
        (&["demo", "--frames", "0"], &["--frames", "1 or more"]),
        (
            &["demo", "--sky", "missing.exr"],
            &["--sky missing.exr", "missing.exr"],
        ),
        (
            &["demo", "--sky", "sunny:40:60", "--rotate", "5"],
            &["--rotate 5", ".exr"],
        ),
        (
            &["demo", "--light", "shadows", "--pipeline", "plain.toml"],
            &["plain.toml", "[[scene.proxy]]"],
        ),
        (&["demo", "--out", "a-file"], &["--out a-file", "a file"]),
        (
            &["demo", "--truth-cells", "0"],
            &["--truth-cells", "1 or more"],
        ),
        (
            &["still", "shadows.toml", "photo.png", "-o", "a-file/out.png"],
            &["-o a-file/out.png"],
        ),
        (
            &["still", "shadows.toml", "photo.png", "-o", "."],
            &["-o .", "directory"],
        ),
        (
            &[
                "still",
                "shadows.toml",
                "photo.png",
                "-o",
                "out.png",
                "--albedo",
                "missing.exr",
            ],
            &["the albedo map missing.exr"],
        ),
        (
            &["still", "shadows.toml", "missing.png", "-o", "out.png"],
            &["missing.png"],
        ),
        (
            &["run", "shadows.toml", "--frames", "0"],
            &["--frames", "1 or more"],
        ),
        (
            &["run", "shadows.toml", "--report", "a-file/r.json"],
            &["--report a-file/r.json"],
        ),
        (
            &[
                "calib",
                "check",
                "shadows.toml",
                "photo.png",
                "-o",
                "c.png",
                "--sky",
                "foo",
            ],
            &["--sky foo", "unknown sky"],
        ),
        (
            &["truth", "shadows.toml", "--env", "foo", "-o", "t.exr"],
            &["unknown sky \"foo\""],
        ),
        (
            &["bench", "shadows", "--quick", "--sky", "foo"],
            &["unknown sky \"foo\""],
        ),
        (
            &["bench", "trade", "--quick", "--json", "a-file/t.json"],
            &["--json a-file/t.json"],
        ),
    ];
    let mut times: Vec<f64> = cases
        .iter()
        .map(|(args, says)| refused(d, args, says))
        .collect();
    times.sort_by(f64::total_cmp);
    eprintln!(
        "{} refusals: median {:.0} ms, slowest {:.0} ms (no bundle cache created by any)",
        times.len(),
        1e3 * times[times.len() / 2],
        1e3 * times[times.len() - 1]
    );
}
