//! Running fuzz cases in child processes, so that an abort (a failed allocation, a stack overflow)
//! or a hang is counted against the case that caused it instead of ending the run.
//!
//! The child ([`child`]) runs a range of cases in order and writes one line per case to stdout:
//! `S <case>` before it starts and `R <case> <o|e|p> <message>` when it ends. The supervisor
//! ([`supervise`]) reads them with a per-case time limit. A child that dies between `S k` and
//! `R k` aborted on case `k`; one that prints nothing for [`Limits::case_timeout`] hung on it and is
//! killed. Either way a new child goes on from `k + 1`. Children run under `ulimit -v` (a memory
//! cap), so an input that asks for a huge allocation fails fast instead of swapping.

use super::{Kind, Outcome, Seeds, Tally, Target};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// How children run.
#[derive(Debug, Clone)]
pub struct Limits {
    /// A case that takes longer is a timeout.
    pub case_timeout: Duration,
    /// Address-space cap of a child, KiB (`ulimit -v`).
    pub memory_kib: u64,
    /// Children run at once (each takes a contiguous share of the cases).
    pub workers: usize,
}

/// Run cases `from..to` of `kind` and report each on stdout (the child side). Seeds are made in
/// `dir` once and reused by later children.
///
/// # Errors
/// If the seeds cannot be made or stdout is closed.
pub fn child(kind: Kind, from: u64, to: u64, dir: &Path) -> Result<(), String> {
    // A panic is reported through the protocol; the default hook's message would only add noise.
    std::panic::set_hook(Box::new(|_| {}));
    let seeds = Seeds::cached(dir).map_err(|e| e.to_string())?;
    let target =
        Target::new(kind, &seeds, &dir.join(format!("child-{from}"))).map_err(|e| e.to_string())?;
    let out = std::io::stdout();
    let mut out = out.lock();
    for case in from..to {
        writeln!(out, "S {case}")
            .and_then(|_| out.flush())
            .map_err(|e| e.to_string())?;
        let (tag, msg) = match target.run(case) {
            Outcome::Ok => ('o', String::new()),
            Outcome::Error(_) => ('e', String::new()),
            Outcome::Panic(m) => ('p', m.replace('\n', " ")),
        };
        writeln!(out, "R {case} {tag} {msg}")
            .and_then(|_| out.flush())
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Run `cases` cases of `kind` in children of `exe` (invoked as `exe <args…> <kind> <from> <to>
/// <dir>`, which must call [`child`]), and count what happened. `progress` is called with the
/// number of cases done so far.
pub fn supervise(
    kind: Kind,
    cases: u64,
    exe: &Path,
    args: &[String],
    dir: &Path,
    limits: &Limits,
    progress: &(dyn Fn(u64) + Sync),
) -> Tally {
    let workers = limits.workers.max(1) as u64;
    // Made once here, so children only read them.
    if let Err(e) = Seeds::cached(dir) {
        let mut t = Tally::default();
        t.bug(0, e.to_string());
        return t;
    }
    let done = std::sync::atomic::AtomicU64::new(0);
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let (from, to) = (w * cases / workers, (w + 1) * cases / workers);
                let done = &done;
                s.spawn(move || {
                    let tick = || {
                        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                        if n.is_multiple_of(256) || n == cases {
                            progress(n);
                        }
                    };
                    run_range(kind, from, to, exe, args, dir, limits, &tick)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    let mut all = Tally::default();
    for t in tallies {
        all.cases += t.cases;
        all.ok += t.ok;
        all.errors += t.errors;
        all.panics += t.panics;
        all.aborts += t.aborts;
        all.timeouts += t.timeouts;
        for (c, b) in t.bugs {
            all.bug(c, b);
        }
    }
    all
}

enum Line {
    Started(u64),
    Result(u64, Outcome),
}

fn parse_line(l: &str) -> Option<Line> {
    let mut it = l.splitn(4, ' ');
    let tag = it.next()?;
    let case: u64 = it.next()?.parse().ok()?;
    match tag {
        "S" => Some(Line::Started(case)),
        "R" => {
            let o = match it.next()? {
                "o" => Outcome::Ok,
                "e" => Outcome::Error(String::new()),
                _ => Outcome::Panic(it.next().unwrap_or_default().to_string()),
            };
            Some(Line::Result(case, o))
        }
        _ => None,
    }
}

#[allow(clippy::too_many_arguments)]
fn run_range(
    kind: Kind,
    from: u64,
    to: u64,
    exe: &Path,
    args: &[String],
    dir: &Path,
    limits: &Limits,
    tick: &dyn Fn(),
) -> Tally {
    let mut tally = Tally::default();
    let mut next = from;
    while next < to {
        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg(format!(
                "ulimit -v {} && exec \"$0\" \"$@\"",
                limits.memory_kib
            ))
            .arg(exe)
            .args(args)
            .args([
                kind.name().to_string(),
                next.to_string(),
                to.to_string(),
                dir.display().to_string(),
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null());
        let Ok(mut child) = cmd.spawn() else {
            tally.bug(next, "cannot start a child process".into());
            break;
        };
        let Some(stdout) = child.stdout.take() else {
            break;
        };
        let (tx, rx) = mpsc::channel();
        let reader = std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(l) = parse_line(&line)
                    && tx.send(l).is_err()
                {
                    break;
                }
            }
        });
        let mut started: Option<u64> = None;
        // Seeds are made by the first child: give it longer than a case.
        let mut wait = limits.case_timeout + Duration::from_secs(60);
        loop {
            match rx.recv_timeout(wait) {
                Ok(Line::Started(c)) => {
                    started = Some(c);
                    wait = limits.case_timeout;
                }
                Ok(Line::Result(c, o)) => {
                    tally.add(c, &o);
                    started = None;
                    next = c + 1;
                    tick();
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let _ = child.kill();
                    if let Some(c) = started {
                        tally.cases += 1;
                        tally.timeouts += 1;
                        tally.bug(c, format!("timeout: over {:?}", limits.case_timeout));
                        next = c + 1;
                        tick();
                    } else {
                        tally.bug(next, "child printed nothing".into());
                        next = to;
                    }
                    break;
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    let status = child.wait().ok();
                    if let Some(c) = started {
                        tally.cases += 1;
                        tally.aborts += 1;
                        tally.bug(c, format!("abort: child ended with {status:?}"));
                        next = c + 1;
                        tick();
                    } else if next < to {
                        tally.bug(next, format!("child ended early with {status:?}"));
                        next = to;
                    }
                    break;
                }
            }
        }
        let _ = child.wait();
        let _ = reader.join();
    }
    tally
}

impl Seeds {
    /// The seeds in `dir/seeds`, made there on first use and read back afterwards.
    ///
    /// # Errors
    /// [`super::SeedError`] if they cannot be made or read.
    pub fn cached(dir: &Path) -> Result<Self, super::SeedError> {
        let d: PathBuf = dir.join("seeds");
        let marker = d.join("ready");
        if !marker.exists() {
            std::fs::create_dir_all(&d).map_err(super::seed_err)?;
            let s = Seeds::new(&d)?;
            std::fs::write(&marker, b"").map_err(super::seed_err)?;
            return Ok(s);
        }
        Seeds::new_from_files(&d)
    }
}
