//! Sharded bakes (issue 15): `relight bake --shard k/N` parts, merged, are the one-process bundle
//! byte for byte (the bake time aside: the one field outside every checksum); the merge refuses
//! incomplete, duplicated and foreign parts with the file at fault; N processes at once work.

mod common;

use relight::bundle::{BAKE_SECONDS_AT, Bundle, Shard, merge};
use relight::config::Pipeline;
use std::path::{Path, PathBuf};

fn bake(p: &Pipeline, path: &Path, shard: Option<Shard>) -> f64 {
    relight::cache::bake_shard_to(p, path, shard, &|_| {})
        .expect("bake")
        .0
        .seconds
}

/// The file's bytes with the bake time zeroed, and the bake time.
fn content(path: &Path) -> (Vec<u8>, f64) {
    let mut b = std::fs::read(path).unwrap();
    let at = BAKE_SECONDS_AT..BAKE_SECONDS_AT + 8;
    let seconds = f64::from_le_bytes(b[at.clone()].try_into().unwrap());
    b[at].fill(0);
    (b, seconds)
}

fn shard(index: u32, count: u32) -> Option<Shard> {
    Some(Shard { index, count })
}

/// Shards ×4 (given to the merge out of order) equal one bake, direct light and with a bounce
/// (RGB transport, the bounce estimator's stopping rule per pixel; on a flat and a nested dome),
/// and the merged bundle opens
/// and blends as the whole one does.
#[test]
fn four_shards_merged_are_the_one_process_bundle() {
    let dir = tempfile::tempdir().unwrap();
    let bounced = Pipeline::from_str(
        &common::Fixture::small_demo()
            .add("bake.bounces", 1)
            .add("bake.bounce_samples", 16)
            .text(),
        Path::new("tests/small-demo.toml"),
    )
    .unwrap();
    // A nested dome with bounces: its cells' white planes share their values, which the merge
    // must carry over as they are.
    let nested = common::nested_bounce(4, 16, 0.0);
    // With a bounce basis: the parts keep one bounce source per coarse cell, and the merge makes
    // the basis from all their blocks, as one process does after its last.
    let basis = common::nested_bounce(4, 16, 0.05);
    for (name, p) in [
        ("direct", common::small_demo()),
        ("bounced", bounced),
        ("nested-bounced", nested),
        ("nested-basis", basis),
    ] {
        let whole = dir.path().join(format!("{name}.bundle"));
        bake(&p, &whole, None);
        let mut parts: Vec<PathBuf> = Vec::new();
        let mut part_seconds = 0.0;
        for k in [2, 0, 3, 1] {
            let path = dir.path().join(format!("{name}.part-{k}.bundle"));
            part_seconds += bake(&p, &path, shard(k, 4));
            // A part is a bundle of its own blocks' pixels.
            let b = Bundle::open(&path).expect("a part opens");
            assert_eq!(b.meta().shard, shard(k, 4));
            assert!(b.bounce_basis().is_none(), "{name}: a part has no basis");
            parts.push(path);
        }
        let merged = dir.path().join(format!("{name}.merged.bundle"));
        merge(&parts, &merged).expect("merge");
        let ((a, _), (m, seconds)) = (content(&whole), content(&merged));
        assert_eq!(a.len(), m.len(), "{name}: sizes differ");
        assert!(
            a == m,
            "{name}: merged parts differ from the one-process bake"
        );
        assert!(
            (seconds - part_seconds).abs() < 1e-9,
            "{name}: bake time {seconds} is not the parts' sum {part_seconds}"
        );
        let b = Bundle::open(&merged).expect("the merged bundle opens");
        assert_eq!(b.meta().shard, None);
        assert_eq!(b.bounce_basis().is_some(), name == "nested-basis", "{name}");
    }
}

/// The merge names what is wrong: a shard missing, one given twice, a whole bundle among the
/// parts, a part of another bake (another seed), and no parts at all.
#[test]
fn the_merge_refuses_incomplete_duplicate_and_foreign_parts() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let part = |k: u32, n: u32, p: &Pipeline, tag: &str| {
        let path = dir.path().join(format!("{tag}-{k}-of-{n}.bundle"));
        bake(p, &path, shard(k, n));
        path
    };
    let (a, b, c) = (
        part(0, 3, &p, "a"),
        part(1, 3, &p, "a"),
        part(2, 3, &p, "a"),
    );
    let out = dir.path().join("out.bundle");
    let err = |parts: &[PathBuf]| merge(parts, &out).unwrap_err().to_string();
    let e = err(&[a.clone(), c.clone()]);
    assert!(e.contains("missing shards 1/3"), "{e}");
    let e = err(&[a.clone(), b.clone(), b.clone(), c.clone()]);
    assert!(
        e.contains("shard 1/3 is given twice") && e.contains(&*b.to_string_lossy()),
        "{e}"
    );
    let whole = dir.path().join("whole.bundle");
    bake(&p, &whole, None);
    let e = err(&[a.clone(), whole.clone()]);
    assert!(
        e.contains("not a part") && e.contains(&*whole.to_string_lossy()),
        "{e}"
    );
    let other = Pipeline::from_str(
        &common::Fixture::small_demo().set("bake.seed", 2).text(),
        Path::new("tests/small-demo.toml"),
    )
    .unwrap();
    let foreign = part(1, 3, &other, "b");
    let e = err(&[a.clone(), foreign.clone(), c.clone()]);
    assert!(
        e.contains("another bake") && e.contains(&*foreign.to_string_lossy()),
        "{e}"
    );
    let e = err(&[a.clone(), part(1, 2, &p, "c"), c.clone()]);
    assert!(e.contains("is shard 1/2"), "{e}");
    assert!(err(&[]).contains("no parts"));
    assert!(!out.exists(), "a refused merge leaves no bundle");
    // The shard's own syntax.
    for bad in ["4/4", "1", "a/2", "0/0", "1/5000"] {
        let e = bad.parse::<Shard>().unwrap_err();
        assert!(e.contains("k/N"), "{bad}: {e}");
    }
    assert_eq!("3/4".parse::<Shard>(), Ok(Shard { index: 3, count: 4 }));
}

/// As a cluster runs it: N `relight bake --shard k/N` processes at once, then `relight bake
/// merge`, equal to `relight bake` of the same file.
#[test]
fn shards_in_parallel_processes_merge_to_the_bundle() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("small-demo.toml");
    std::fs::write(&file, common::small_demo_text()).unwrap();
    let exe = assert_cmd::cargo::cargo_bin("relight");
    let whole = dir.path().join("whole.bundle");
    let status = std::process::Command::new(&exe)
        .args([
            "bake".as_ref(),
            file.as_os_str(),
            "-o".as_ref(),
            whole.as_os_str(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let n = 3;
    let children: Vec<_> = (0..n)
        .map(|k| {
            std::process::Command::new(&exe)
                .current_dir(dir.path())
                .args(["bake", "small-demo.toml", "--shard", &format!("{k}/{n}")])
                .spawn()
                .unwrap()
        })
        .collect();
    for mut c in children {
        assert!(c.wait().unwrap().success());
    }
    // The default part names, as docs/scale.md's jobs rely on.
    let parts: Vec<PathBuf> = (0..n)
        .map(|k| {
            dir.path()
                .join(format!("small-demo.part-{k}-of-{n}.bundle"))
        })
        .collect();
    let merged = dir.path().join("merged.bundle");
    let status = std::process::Command::new(&exe)
        .args(["bake", "merge"])
        .args(&parts)
        .args(["-o".as_ref(), merged.as_os_str()])
        .status()
        .unwrap();
    assert!(status.success());
    assert!(
        content(&whole).0 == content(&merged).0,
        "merged parts differ"
    );
}

/// The job files of docs/scale.md, run as the cluster would: the fields that matter checked
/// (an Indexed Job whose completions, parallelism and `--shard …/N` agree, on the volume the
/// merge reads; a Slurm array of as many tasks), then each job's own shell command executed here
/// with its index variable set — four shard processes at once, then the merge — and the result
/// compared with `relight bake` of the same pipeline.
#[test]
fn the_kubernetes_and_slurm_jobs_bake_and_merge_the_bundle() {
    use yaml_rust2::{Yaml, YamlLoader};
    let exe = assert_cmd::cargo::cargo_bin("relight");
    let path_var = format!(
        "{}:{}",
        exe.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let whole_dir = tempfile::tempdir().unwrap();
    let whole = whole_dir.path().join("whole.bundle");
    relight::cache::bake_shard_to(&common::small_demo(), &whole, None, &|_| {}).unwrap();
    // Run `script` with `sh -c` in a fresh data directory for every index at once, then `merge`;
    // the merged bundle must be the whole one.
    let run = |scripts: &[(String, Vec<(&str, String)>)], merge: &str, what: &str| {
        let data = tempfile::tempdir().unwrap();
        std::fs::write(data.path().join("pipeline.toml"), common::small_demo_text()).unwrap();
        let at = data.path().to_string_lossy().to_string();
        let children: Vec<_> = scripts
            .iter()
            .map(|(s, env)| {
                std::process::Command::new("sh")
                    .arg("-c")
                    .arg(s.replace("/data", &at))
                    .current_dir(data.path())
                    .env("PATH", &path_var)
                    .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
                    .spawn()
                    .unwrap()
            })
            .collect();
        for mut c in children {
            assert!(c.wait().unwrap().success(), "{what}: a shard failed");
        }
        let status = std::process::Command::new("sh")
            .arg("-c")
            .arg(merge.replace("/data", &at))
            .current_dir(data.path())
            .env("PATH", &path_var)
            .status()
            .unwrap();
        assert!(status.success(), "{what}: the merge failed");
        assert!(
            content(&data.path().join("scene.bundle")).0 == content(&whole).0,
            "{what}: the merged bundle differs from the one-process bake"
        );
    };
    // Kubernetes.
    let read = |name: &str| std::fs::read_to_string(format!("docs/jobs/{name}")).unwrap();
    let job = &YamlLoader::load_from_str(&read("relight-bake.yaml")).unwrap()[0];
    let merge_job = &YamlLoader::load_from_str(&read("relight-merge.yaml")).unwrap()[0];
    assert_eq!(job["kind"].as_str(), Some("Job"));
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let n = spec["completions"].as_i64().expect("completions");
    assert_eq!(spec["parallelism"].as_i64(), Some(n));
    let pod = &spec["template"]["spec"];
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"));
    let container = &pod["containers"][0];
    let script = container["args"][0]
        .as_str()
        .expect("the bake's script")
        .to_string();
    assert!(
        script.contains(&format!("--shard \"$JOB_COMPLETION_INDEX/{n}\"")),
        "{script}"
    );
    let mount = |c: &Yaml| {
        c["volumeMounts"][0]["mountPath"]
            .as_str()
            .map(str::to_string)
    };
    let claim = |p: &Yaml| {
        p["volumes"][0]["persistentVolumeClaim"]["claimName"]
            .as_str()
            .map(str::to_string)
    };
    let merge_pod = &merge_job["spec"]["template"]["spec"];
    assert_eq!(mount(container).as_deref(), Some("/data"));
    assert_eq!(mount(&merge_pod["containers"][0]), mount(container));
    assert_eq!(claim(merge_pod), claim(pod));
    assert!(claim(pod).is_some());
    let merge = merge_pod["containers"][0]["args"][0]
        .as_str()
        .expect("the merge's script");
    assert!(
        merge.contains(&format!("parts/part-*-of-{n}.bundle")),
        "{merge}"
    );
    let shards: Vec<_> = (0..n)
        .map(|k| {
            (
                script.clone(),
                vec![("JOB_COMPLETION_INDEX", k.to_string())],
            )
        })
        .collect();
    run(&shards, merge, "the Kubernetes jobs");
    // Slurm: the array's range and the shard count agree; the script after its #SBATCH lines.
    let sbatch = read("relight-bake.sbatch");
    let array = sbatch
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array="))
        .expect("an array");
    let (lo, hi) = array.split_once('-').expect("a range");
    let (lo, hi): (i64, i64) = (lo.parse().unwrap(), hi.parse().unwrap());
    assert_eq!(lo, 0);
    let n = hi + 1;
    assert!(
        sbatch.contains(&format!("--shard \"$SLURM_ARRAY_TASK_ID/{n}\"")),
        "{sbatch}"
    );
    let merge = read("relight-merge.sbatch");
    assert!(
        merge.contains(&format!("parts/part-*-of-{n}.bundle")),
        "{merge}"
    );
    let shards: Vec<_> = (lo..=hi)
        .map(|k| (sbatch.clone(), vec![("SLURM_ARRAY_TASK_ID", k.to_string())]))
        .collect();
    run(&shards, &merge, "the Slurm jobs");
}
