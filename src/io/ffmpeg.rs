//! Footage through ffmpeg: any video file ffmpeg reads, decoded by an `ffmpeg` subprocess to raw
//! RGB24 on its standard output, and composites encoded by another reading raw RGB24 on its
//! standard input.
//!
//! A subprocess rather than bindings: ffmpeg's C API changes with every major version and its
//! `-sys` crates need the headers of the one installed, while the command line (`-f rawvideo
//! -pix_fmt rgb24`, `-fps_mode passthrough`) has been stable for a decade, and Debian's `ffmpeg`
//! package is one `apt-get install` away. Each frame's presentation time comes from the `showinfo`
//! filter's log line on standard error (`pts_time:`), which ffmpeg writes before the frame's bytes;
//! `-fps_mode passthrough` keeps every decoded frame, none duplicated or dropped, in order.
//!
//! What can go wrong says so with the file's name: ffmpeg not installed, a missing file, a file
//! ffmpeg cannot read (its own last words quoted), a stream that ends in the middle of a frame or
//! before the frames its container lists (a warning for the run report), an encoder that fails.

use crate::stream::{Pace, SourceError, StreamClock};
use std::collections::VecDeque;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The ffmpeg executable (on `PATH`, or `RELIGHT_FFMPEG`).
pub fn ffmpeg_program() -> PathBuf {
    std::env::var_os("RELIGHT_FFMPEG").map_or_else(|| PathBuf::from("ffmpeg"), PathBuf::from)
}

/// The ffprobe executable (beside ffmpeg in every package; `RELIGHT_FFPROBE` overrides).
pub fn ffprobe_program() -> PathBuf {
    std::env::var_os("RELIGHT_FFPROBE").map_or_else(|| PathBuf::from("ffprobe"), PathBuf::from)
}

/// Lines of ffmpeg's standard error kept for an error message.
const STDERR_LINES: usize = 8;

/// How long a frame's bytes may wait for its `showinfo` line before its time is taken from the
/// stream's frame rate instead.
const PTS_WAIT: Duration = Duration::from_secs(2);

/// The first video stream of a file, as ffprobe describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The codec's name (`h264`, `ffv1`, `png`, …).
    pub codec: String,
    /// The stream's pixel format before conversion to RGB (`yuv420p`, `rgb24`, …).
    pub pix_fmt: String,
    /// Mean frame rate, frames per second (0 when the file does not say).
    pub fps: f64,
    /// Frames the container lists, or else its duration times the frame rate (where it gives
    /// one): what a whole file decodes to.
    pub frames: Option<u64>,
}

fn not_installed(program: &Path, path: &Path, e: &std::io::Error) -> SourceError {
    SourceError::Format {
        path: path.to_path_buf(),
        why: format!(
            "cannot start {} ({e}): relight reads and writes video through ffmpeg; install it \
             (Debian and Ubuntu: apt-get install ffmpeg) or set RELIGHT_FFMPEG / RELIGHT_FFPROBE",
            program.display()
        ),
    }
}

fn rate(s: &str) -> f64 {
    match s.split_once('/') {
        Some((n, d)) => match (n.parse::<f64>(), d.parse::<f64>()) {
            (Ok(n), Ok(d)) if d > 0.0 => n / d,
            _ => 0.0,
        },
        None => s.parse().unwrap_or(0.0),
    }
}

/// Describe the first video stream of `path`.
///
/// # Errors
/// [`SourceError`] naming the file: missing, ffprobe absent, or no video stream ffmpeg can read.
pub fn probe_video(path: &Path) -> Result<VideoInfo, SourceError> {
    if let Err(e) = std::fs::metadata(path) {
        return Err(SourceError::Io {
            path: path.to_path_buf(),
            source: e,
        });
    }
    let program = ffprobe_program();
    let out = Command::new(&program)
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .arg(
            "stream=width,height,codec_name,pix_fmt,avg_frame_rate,r_frame_rate,nb_frames:\
             format=duration",
        )
        .args(["-of", "json"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| not_installed(&program, path, &e))?;
    let format = |why: String| SourceError::Format {
        path: path.to_path_buf(),
        why,
    };
    if !out.status.success() {
        return Err(format(format!(
            "ffprobe cannot read it ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let j: serde_json::Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| format(format!("ffprobe's description does not parse: {e}")))?;
    let Some(s) = j["streams"].as_array().and_then(|a| a.first()) else {
        return Err(format("no video stream in the file".into()));
    };
    let dim = |k: &str| {
        s[k].as_u64()
            .and_then(|v| u32::try_from(v).ok())
            .unwrap_or(0)
    };
    let (width, height) = (dim("width"), dim("height"));
    crate::bounds::image("video frame", width.into(), height.into())
        .map_err(|e| format(format!("its video stream: {e}")))?;
    let text = |k: &str| s[k].as_str().unwrap_or("").to_string();
    let fps = match rate(&text("avg_frame_rate")) {
        f if f > 0.0 => f,
        _ => rate(&text("r_frame_rate")),
    };
    Ok(VideoInfo {
        width,
        height,
        codec: text("codec_name"),
        pix_fmt: text("pix_fmt"),
        fps,
        frames: text("nb_frames").parse().ok().or_else(|| {
            let duration: f64 = j["format"]["duration"].as_str()?.parse().ok()?;
            (duration.is_finite() && duration > 0.0 && fps > 0.0)
                .then(|| (duration * fps).round() as u64)
        }),
    })
}

/// What ffmpeg's standard error said: each frame's presentation time, in order, and the last
/// lines of everything else.
#[derive(Default)]
struct Stderr {
    /// Presentation times, nanoseconds.
    pts: VecDeque<u64>,
    /// The filter's time base (`config in time_base: N/D`): `pts` × N/D seconds, exact where
    /// `pts_time` is printed to six digits.
    time_base: Option<(i128, i128)>,
    tail: VecDeque<String>,
}

/// A video file's frames as RGB24, in order, with their presentation times.
pub struct VideoDecoder {
    path: PathBuf,
    info: VideoInfo,
    child: Child,
    stdout: BufReader<ChildStdout>,
    stderr: Arc<(Mutex<Stderr>, std::sync::Condvar)>,
    /// Frames read.
    pub frames: u64,
    ended: bool,
    warnings: Vec<String>,
}

impl VideoDecoder {
    /// Start decoding `path`.
    ///
    /// # Errors
    /// [`SourceError`] naming the file (see [`probe_video`]), or ffmpeg that does not start.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let info = probe_video(path)?;
        let program = ffmpeg_program();
        let mut child = Command::new(&program)
            .args(["-hide_banner", "-nostdin", "-loglevel", "info", "-i"])
            .arg(path)
            .args([
                "-map",
                "0:v:0",
                "-vf",
                "showinfo",
                "-fps_mode",
                "passthrough",
            ])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| not_installed(&program, path, &e))?;
        let (Some(stdout), Some(err)) = (child.stdout.take(), child.stderr.take()) else {
            return Err(SourceError::Format {
                path: path.to_path_buf(),
                why: "ffmpeg started without its pipes".into(),
            });
        };
        let stderr = Arc::new((Mutex::new(Stderr::default()), std::sync::Condvar::new()));
        let shared = stderr.clone();
        std::thread::spawn(move || read_stderr(err, &shared));
        Ok(Self {
            path: path.to_path_buf(),
            info,
            child,
            stdout: BufReader::with_capacity(1 << 20, stdout),
            stderr,
            frames: 0,
            ended: false,
            warnings: Vec::new(),
        })
    }

    /// The stream's description.
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// Fill `rgb` (3·width·height bytes) with the next frame; its presentation time in
    /// nanoseconds from the stream's start, or `None` at the end.
    ///
    /// # Errors
    /// [`SourceError`] naming the file when ffmpeg fails before the first frame (a file it cannot
    /// decode); a failure later ends the stream with a warning ([`Self::warnings`]).
    pub fn next(&mut self, rgb: &mut [u8]) -> Result<Option<u64>, SourceError> {
        if self.ended {
            return Ok(None);
        }
        let mut got = 0;
        while got < rgb.len() {
            match self.stdout.read(&mut rgb[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(SourceError::Io {
                        path: self.path.clone(),
                        source: e,
                    });
                }
            }
        }
        if got < rgb.len() {
            self.finish(got)?;
            return Ok(None);
        }
        let pts = self.pts();
        self.frames += 1;
        Ok(Some(pts))
    }

    /// The presentation time of the frame just read, nanoseconds (from `showinfo`, else the
    /// frame rate).
    fn pts(&self) -> u64 {
        let (lock, cv) = &*self.stderr;
        let Ok(guard) = lock.lock() else {
            return self.nominal_pts();
        };
        let (mut guard, _) = cv
            .wait_timeout_while(guard, PTS_WAIT, |s| s.pts.is_empty())
            .unwrap_or_else(|e| e.into_inner());
        guard.pts.pop_front().unwrap_or_else(|| self.nominal_pts())
    }

    fn nominal_pts(&self) -> u64 {
        let fps = if self.info.fps > 0.0 {
            self.info.fps
        } else {
            30.0
        };
        (self.frames as f64 / fps * 1e9).round() as u64
    }

    /// The stream ended after `partial` bytes of a frame: wait for ffmpeg and say what was lost.
    fn finish(&mut self, partial: usize) -> Result<(), SourceError> {
        self.ended = true;
        let status = self.child.wait().map_err(|e| SourceError::Io {
            path: self.path.clone(),
            source: e,
        })?;
        let tail = self
            .stderr
            .0
            .lock()
            .map(|s| s.tail.iter().cloned().collect::<Vec<_>>().join(" | "))
            .unwrap_or_default();
        if !status.success() && self.frames == 0 {
            return Err(SourceError::Format {
                path: self.path.clone(),
                why: format!("ffmpeg could not decode it ({status}): {tail}"),
            });
        }
        let name = self.path.display();
        if !status.success() {
            self.warnings.push(format!(
                "{name}: ffmpeg stopped after {} frames ({status}): {tail}",
                self.frames
            ));
        }
        if partial > 0 {
            self.warnings.push(format!(
                "{name}: the stream ends in the middle of frame {} ({partial} of {} bytes); \
                 that frame is lost",
                self.frames,
                3 * self.info.width as usize * self.info.height as usize
            ));
        }
        if let Some(listed) = self.info.frames
            && self.frames < listed
        {
            self.warnings.push(format!(
                "{name}: decoded {} of the {listed} frames its container lists (or its \
                     duration makes at its rate); the last {} are lost (a file cut short?)",
                self.frames,
                listed - self.frames
            ));
        }
        Ok(())
    }

    /// What went wrong without stopping the stream.
    pub fn warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }
}

impl Drop for VideoDecoder {
    fn drop(&mut self) {
        if !self.ended {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// Read ffmpeg's standard error: `showinfo`'s `pts_time:` of each frame into the queue, the other
/// lines into the tail.
fn read_stderr(err: std::process::ChildStderr, shared: &(Mutex<Stderr>, std::sync::Condvar)) {
    use std::io::BufRead;
    let reader = std::io::BufReader::new(err);
    for line in reader.split(b'\n') {
        let Ok(line) = line else { break };
        let line = String::from_utf8_lossy(&line);
        let Ok(mut s) = shared.0.lock() else { break };
        if line.contains("Parsed_showinfo") {
            let field = |key: &str| {
                line.split(key)
                    .nth(1)
                    .and_then(|r| r.split([' ', ',']).find(|t| !t.is_empty()))
                    .map(str::to_string)
            };
            if line.contains("config in time_base:") {
                s.time_base = field("time_base:").and_then(|tb| {
                    let (n, d) = tb.split_once('/')?;
                    let (n, d) = (n.parse::<i128>().ok()?, d.parse::<i128>().ok()?);
                    (n > 0 && d > 0).then_some((n, d))
                });
            } else if let Some(pts) = field(" pts:") {
                let exact = pts
                    .parse::<i128>()
                    .ok()
                    .zip(s.time_base)
                    .map(|(p, (n, d))| {
                        // Rounded to the nearest nanosecond, as frame k at `fps` is timed elsewhere.
                        ((2 * p * n * 1_000_000_000 + d) / (2 * d)).max(0) as u64
                    });
                let approx = || {
                    field("pts_time:")
                        .and_then(|t| t.parse::<f64>().ok())
                        .filter(|t| t.is_finite() && *t >= 0.0)
                        .map(|t| (t * 1e9).round() as u64)
                };
                if let Some(t) = exact.or_else(approx) {
                    s.pts.push_back(t);
                    shared.1.notify_all();
                }
            }
        } else if !line.trim().is_empty() {
            if s.tail.len() == STDERR_LINES {
                s.tail.pop_front();
            }
            s.tail.push_back(line.trim().to_string());
        }
    }
    shared.1.notify_all();
}

/// A video file as a paced, optionally looping stream of RGB24 frames: what the `video` camera
/// and probe sources share.
pub struct VideoStream {
    path: PathBuf,
    decoder: VideoDecoder,
    clock: StreamClock,
    looped: bool,
    /// Stream time added to this pass's presentation times (the earlier passes' spans).
    offset_ns: u64,
    last_ns: u64,
    /// Frames delivered, over every pass.
    pub seq: u64,
    warnings: Vec<String>,
}

impl VideoStream {
    /// Open `path`, paced by `pace`, starting over at its end if `looped`.
    ///
    /// # Errors
    /// As [`VideoDecoder::open`].
    pub fn open(path: &Path, pace: Pace, looped: bool) -> Result<Self, SourceError> {
        Ok(Self {
            path: path.to_path_buf(),
            decoder: VideoDecoder::open(path)?,
            clock: StreamClock::new(pace),
            looped,
            offset_ns: 0,
            last_ns: 0,
            seq: 0,
            warnings: Vec::new(),
        })
    }

    /// Frame size.
    pub fn size(&self) -> (u32, u32) {
        (self.decoder.info.width, self.decoder.info.height)
    }

    /// The stream's description.
    pub fn info(&self) -> &VideoInfo {
        &self.decoder.info
    }

    /// One line for the run report: the file and its stream.
    pub fn describe(&self) -> String {
        let i = &self.decoder.info;
        format!(
            "video {} ({}x{} {} {}, {:.3} fps)",
            self.path.display(),
            i.width,
            i.height,
            i.codec,
            i.pix_fmt,
            i.fps
        )
    }

    /// The next frame into `rgb`, paced; its stream time, or `None` at the end.
    ///
    /// # Errors
    /// As [`VideoDecoder::next`].
    pub fn next(&mut self, rgb: &mut [u8]) -> Result<Option<u64>, SourceError> {
        let pts = match self.decoder.next(rgb)? {
            Some(t) => t,
            None if self.looped && self.decoder.frames > 0 => {
                let frames = self.decoder.frames;
                self.warnings.extend(self.decoder.warnings());
                let fps = if self.decoder.info.fps > 0.0 {
                    self.decoder.info.fps
                } else {
                    30.0
                };
                self.offset_ns = self.last_ns + (1e9 / fps).round() as u64;
                self.decoder = VideoDecoder::open(&self.path)?;
                match self.decoder.next(rgb)? {
                    Some(t) => t,
                    None => {
                        return Err(SourceError::Format {
                            path: self.path.clone(),
                            why: format!(
                                "gave {frames} frames, then none when started over for the loop"
                            ),
                        });
                    }
                }
            }
            None => return Ok(None),
        };
        let ts = pts.saturating_add(self.offset_ns);
        self.last_ns = ts;
        self.clock.wait(ts);
        self.seq += 1;
        Ok(Some(ts))
    }

    /// What went wrong without stopping the stream, over every pass.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = self.warnings.clone();
        w.extend(self.decoder.warnings());
        w
    }
}

/// How a [`VideoEncoder`] encodes.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VideoQuality {
    /// H.264 at CRF 18 in 4:2:0, which every player plays (visually lossless, not bit-exact).
    #[default]
    Playable,
    /// H.264 in RGB at QP 0 (`libx264rgb`): bit-exact frames, for footage to be processed again.
    Lossless,
}

/// Composites encoded to a video file by an ffmpeg subprocess reading RGB24 frames.
pub struct VideoEncoder {
    path: PathBuf,
    child: Child,
    stdin: Option<ChildStdin>,
    stderr: Arc<(Mutex<Stderr>, std::sync::Condvar)>,
    frame_bytes: usize,
}

impl VideoEncoder {
    /// Start encoding `width × height` frames at `fps` into `path` (its container from its
    /// extension, overwritten if there).
    ///
    /// # Errors
    /// [`SourceError`] naming the file: ffmpeg absent, or its directory missing.
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        quality: &VideoQuality,
    ) -> Result<Self, SourceError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| SourceError::Io {
                path: dir.to_path_buf(),
                source: e,
            })?;
        }
        let program = ffmpeg_program();
        let codec: &[&str] = match quality {
            VideoQuality::Playable => &["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"],
            VideoQuality::Lossless => &["-c:v", "libx264rgb", "-qp", "0", "-preset", "ultrafast"],
        };
        let mut child = Command::new(&program)
            .args(["-hide_banner", "-nostdin", "-loglevel", "error", "-y"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
            .arg(format!("{width}x{height}"))
            .arg("-r")
            .arg(format!("{fps}"))
            .args(["-i", "-"])
            .args(codec)
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| not_installed(&program, path, &e))?;
        let stderr = Arc::new((Mutex::new(Stderr::default()), std::sync::Condvar::new()));
        if let Some(err) = child.stderr.take() {
            let shared = stderr.clone();
            std::thread::spawn(move || read_stderr(err, &shared));
        }
        Ok(Self {
            path: path.to_path_buf(),
            stdin: child.stdin.take(),
            child,
            stderr,
            frame_bytes: 3 * width as usize * height as usize,
        })
    }

    fn failed(&mut self, what: String) -> SourceError {
        let _ = self.stdin.take();
        let status = self.child.wait().map(|s| s.to_string()).unwrap_or_default();
        let tail = self
            .stderr
            .0
            .lock()
            .map(|s| s.tail.iter().cloned().collect::<Vec<_>>().join(" | "))
            .unwrap_or_default();
        SourceError::Format {
            path: self.path.clone(),
            why: format!("{what}: ffmpeg {status}: {tail}"),
        }
    }

    /// Encode one frame (`3·width·height` bytes).
    ///
    /// # Errors
    /// [`SourceError`] naming the file when ffmpeg has stopped (its own message quoted).
    pub fn write(&mut self, rgb: &[u8]) -> Result<(), SourceError> {
        if rgb.len() != self.frame_bytes {
            return Err(SourceError::Format {
                path: self.path.clone(),
                why: format!(
                    "a frame of {} bytes, but the encoder was started for {}",
                    rgb.len(),
                    self.frame_bytes
                ),
            });
        }
        let res = match self.stdin.as_mut() {
            Some(s) => s.write_all(rgb),
            None => Err(std::io::Error::other("the encoder was already finished")),
        };
        res.map_err(|e| self.failed(format!("writing a frame ({e})")))
    }

    /// Close the stream and wait for ffmpeg, its exit status checked.
    ///
    /// # Errors
    /// [`SourceError`] naming the file when ffmpeg did not finish the file.
    pub fn finish(&mut self) -> Result<(), SourceError> {
        let Some(stdin) = self.stdin.take() else {
            return Ok(());
        };
        drop(stdin);
        let status = self.child.wait().map_err(|e| SourceError::Io {
            path: self.path.clone(),
            source: e,
        })?;
        if status.success() {
            Ok(())
        } else {
            Err(self.failed("finishing the file".into()))
        }
    }
}

impl Drop for VideoEncoder {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}
