//! Recordings: camera and probe streams with their timestamps, as `relight record` writes them and the
//! replay source reads them. The format is in `docs/recording.md`.
//!
//! A recording is a directory with `camera.rlr` and `probe.rlr`. Each file is a 32-byte header —
//! magic `RLRECRD1`, pixel format (u32: 1 RGB8, 2 RGB f32), width, height (u32), 12 zero bytes — and
//! then records of `timestamp_ns: u64`, `bytes: u64`, then the pixels, all little-endian. Records are
//! appended and flushed one by one, so a recording stopped at any moment holds every complete frame;
//! a reader ignores (and reports) a trailing partial record.

use crate::stream::{
    CameraSource, Pace, ProbeData, ProbeImage, ProbeSource, SourceError, StreamClock, VideoFrame,
};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// First bytes of a stream file.
pub const MAGIC: [u8; 8] = *b"RLRECRD1";
const RGB8: u32 = 1;
const RGBF32: u32 = 2;

/// Writes one stream.
pub struct StreamWriter {
    out: BufWriter<std::fs::File>,
    path: PathBuf,
    frames: u64,
}

fn io_err(path: &Path, e: std::io::Error) -> SourceError {
    SourceError::Io {
        path: path.to_path_buf(),
        source: e,
    }
}

impl StreamWriter {
    fn create(path: &Path, format: u32, width: u32, height: u32) -> Result<Self, SourceError> {
        let file = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
        let mut out = BufWriter::new(file);
        let mut h = [0u8; 32];
        h[..8].copy_from_slice(&MAGIC);
        h[8..12].copy_from_slice(&format.to_le_bytes());
        h[12..16].copy_from_slice(&width.to_le_bytes());
        h[16..20].copy_from_slice(&height.to_le_bytes());
        out.write_all(&h)
            .and_then(|_| out.flush())
            .map_err(|e| io_err(path, e))?;
        Ok(Self {
            out,
            path: path.to_path_buf(),
            frames: 0,
        })
    }

    /// Rewrite the header's pixel format, before any record.
    fn set_format(&mut self, format: u32) -> Result<(), SourceError> {
        use std::io::{Seek, SeekFrom};
        debug_assert_eq!(self.frames, 0);
        let r = (|| {
            self.out.flush()?;
            let f = self.out.get_mut();
            f.seek(SeekFrom::Start(8))?;
            f.write_all(&format.to_le_bytes())?;
            f.seek(SeekFrom::End(0))?;
            Ok(())
        })();
        r.map_err(|e| io_err(&self.path, e))
    }

    fn record(&mut self, timestamp_ns: u64, bytes: &[u8]) -> Result<(), SourceError> {
        let r = (|| {
            self.out.write_all(&timestamp_ns.to_le_bytes())?;
            self.out.write_all(&(bytes.len() as u64).to_le_bytes())?;
            self.out.write_all(bytes)?;
            self.out.flush()
        })();
        self.frames += 1;
        r.map_err(|e| io_err(&self.path, e))
    }

    /// Frames written.
    pub fn frames(&self) -> u64 {
        self.frames
    }
}

/// Writes a recording directory.
pub struct Recorder {
    /// Camera stream.
    pub camera: StreamWriter,
    /// Probe stream.
    pub probe: StreamWriter,
    /// Whether the probe stream holds 8-bit frames (its first frame was).
    probe_8bit: bool,
}

impl Recorder {
    /// Create `dir` and its two stream files.
    ///
    /// # Errors
    /// [`SourceError::Io`] naming the file.
    pub fn create(dir: &Path, camera: (u32, u32), probe: (u32, u32)) -> Result<Self, SourceError> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        Ok(Self {
            camera: StreamWriter::create(&dir.join("camera.rlr"), RGB8, camera.0, camera.1)?,
            probe: StreamWriter::create(&dir.join("probe.rlr"), RGBF32, probe.0, probe.1)?,
            probe_8bit: false,
        })
    }

    /// Append a camera frame.
    ///
    /// # Errors
    /// A write error naming the file.
    pub fn camera(&mut self, f: &VideoFrame) -> Result<(), SourceError> {
        self.camera.record(f.timestamp_ns, &f.data)
    }

    /// Append a probe frame. A stream whose first frame is 8-bit is stored as its bytes (so a
    /// replay linearizes them through the probe calibration's response, as the live run did);
    /// linear frames as f32, and an 8-bit frame in a linear stream is linearized as sRGB.
    ///
    /// # Errors
    /// A write error naming the file; a linear frame in a stream of 8-bit ones.
    pub fn probe(&mut self, p: &ProbeImage) -> Result<(), SourceError> {
        if self.probe.frames == 0 && matches!(p.data, ProbeData::Srgb8(_)) {
            self.probe.set_format(RGB8)?;
            self.probe_8bit = true;
        }
        if self.probe_8bit {
            return match &p.data {
                ProbeData::Srgb8(v) => self.probe.record(p.timestamp_ns, v),
                ProbeData::Linear(_) => Err(SourceError::Format {
                    path: self.probe.path.clone(),
                    why: "a linear probe frame in a stream of 8-bit ones".into(),
                }),
            };
        }
        let bytes: Vec<u8> = match &p.data {
            ProbeData::Linear(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ProbeData::Srgb8(v) => {
                let t = crate::color::srgb8_to_linear_table();
                v.iter()
                    .flat_map(|&b| t[b as usize].to_le_bytes())
                    .collect()
            }
        };
        self.probe.record(p.timestamp_ns, &bytes)
    }
}

/// Reads one stream, record by record.
///
/// Every size is checked against the file before anything is allocated (a header cannot claim more
/// pixels than [`crate::bounds::MAX_PIXELS`], a record cannot claim more bytes than the file has
/// left), and timestamps must not go backwards nor jump by more than
/// [`crate::bounds::MAX_TIMESTAMP_GAP_NS`].
pub struct StreamReader {
    input: BufReader<std::fs::File>,
    path: PathBuf,
    format: u32,
    file_len: u64,
    /// Bytes consumed so far (the header included).
    pos: u64,
    /// Records read since the start (or the last rewind), and the last one's timestamp.
    records: u64,
    last_ts: Option<u64>,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Set when the stream ended in a partial record (a recording that was cut).
    pub truncated: bool,
}

impl StreamReader {
    /// Open and check the header.
    ///
    /// # Errors
    /// [`SourceError`] naming the file and what is wrong with it.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
        let meta = file.metadata().map_err(|e| io_err(path, e))?;
        if !meta.is_file() {
            return Err(SourceError::Format {
                path: path.to_path_buf(),
                why: "not a regular file (a device, pipe or directory)".into(),
            });
        }
        let file_len = meta.len();
        let mut input = BufReader::new(file);
        let mut h = [0u8; 32];
        input.read_exact(&mut h).map_err(|e| io_err(path, e))?;
        let bad = |why: String| SourceError::Format {
            path: path.to_path_buf(),
            why,
        };
        if h[..8] != MAGIC {
            return Err(bad(format!(
                "starts with {:?}, expected {:?}",
                &h[..8],
                MAGIC
            )));
        }
        let u = |at: usize| u32::from_le_bytes([h[at], h[at + 1], h[at + 2], h[at + 3]]);
        let (format, width, height) = (u(8), u(12), u(16));
        if format != RGB8 && format != RGBF32 {
            return Err(bad(format!(
                "pixel format {format}, expected 1 (RGB8) or 2 (RGB f32)"
            )));
        }
        crate::bounds::image("frame size in the header", width.into(), height.into())
            .map_err(|e| bad(e.to_string()))?;
        Ok(Self {
            input,
            path: path.to_path_buf(),
            format,
            file_len,
            pos: 32,
            records: 0,
            last_ts: None,
            width,
            height,
            truncated: false,
        })
    }

    fn frame_bytes(&self) -> usize {
        3 * self.width as usize * self.height as usize * if self.format == RGB8 { 1 } else { 4 }
    }

    /// The next record into `buf`: its timestamp, or `None` at the end (a partial record at the end
    /// sets [`Self::truncated`]).
    ///
    /// # Errors
    /// A read error, a record whose size does not match the header, or a timestamp that goes back
    /// or jumps by more than [`crate::bounds::MAX_TIMESTAMP_GAP_NS`].
    pub fn next(&mut self, buf: &mut Vec<u8>) -> Result<Option<u64>, SourceError> {
        let mut head = [0u8; 16];
        match read_full(&mut self.input, &mut head).map_err(|e| io_err(&self.path, e))? {
            0 => return Ok(None),
            16 => {}
            _ => {
                self.truncated = true;
                return Ok(None);
            }
        }
        self.pos += 16;
        let ts = u64::from_le_bytes(head[..8].try_into().unwrap_or_default());
        let len = u64::from_le_bytes(head[8..].try_into().unwrap_or_default());
        let bad = |why: String| SourceError::Format {
            path: self.path.clone(),
            why,
        };
        if len != self.frame_bytes() as u64 {
            return Err(bad(format!(
                "record {} is {len} bytes, frames of {}x{} are {}",
                self.records,
                self.width,
                self.height,
                self.frame_bytes()
            )));
        }
        if let Some(last) = self.last_ts {
            if ts < last {
                return Err(bad(format!(
                    "record {}: timestamp {ts} ns is before the previous record's {last} ns \
                     (timestamps must not go back)",
                    self.records
                )));
            }
            if ts - last > crate::bounds::MAX_TIMESTAMP_GAP_NS {
                return Err(bad(format!(
                    "record {}: timestamp {ts} ns is {:.1} s after the previous record's, more than \
                     the {} s allowed",
                    self.records,
                    (ts - last) as f64 * 1e-9,
                    crate::bounds::MAX_TIMESTAMP_GAP_NS / 1_000_000_000
                )));
            }
        }
        // A record cannot hold more than the file has left: a cut file must not allocate a frame.
        if self.pos + len > self.file_len {
            self.truncated = true;
            return Ok(None);
        }
        buf.resize(len as usize, 0);
        if read_full(&mut self.input, buf).map_err(|e| io_err(&self.path, e))? != buf.len() {
            self.truncated = true;
            return Ok(None);
        }
        self.pos += len;
        self.records += 1;
        self.last_ts = Some(ts);
        Ok(Some(ts))
    }

    /// Start over (for looping).
    ///
    /// # Errors
    /// A seek error.
    pub fn rewind(&mut self) -> Result<(), SourceError> {
        use std::io::Seek;
        self.pos = 32;
        self.records = 0;
        self.last_ts = None;
        self.input
            .seek(std::io::SeekFrom::Start(32))
            .map(|_| ())
            .map_err(|e| io_err(&self.path, e))
    }
}

/// Read until `buf` is full or the stream ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// The shortest time one pass of a looped stream may take, 1 ms: a stream of one frame, or of
/// equal timestamps, still moves stream time forward by at least this per loop, so a lossless
/// run that waits for a later timestamp gets there (at 1 ms a loop, not 1 ns).
const MIN_LOOP_STEP_NS: u64 = 1_000_000;

struct Replay {
    reader: StreamReader,
    clock: StreamClock,
    looped: bool,
    seq: u64,
    scratch: Vec<u8>,
    offset_ns: u64,
    /// The first pass's first and last timestamps and record count, for the loop period.
    first_ns: Option<u64>,
    last_ns: u64,
    pass_records: u64,
}

impl Replay {
    fn open(path: &Path, pace: Pace, looped: bool) -> Result<Self, SourceError> {
        Ok(Self {
            reader: StreamReader::open(path)?,
            clock: StreamClock::new(pace),
            looped,
            seq: 0,
            scratch: Vec::new(),
            offset_ns: 0,
            first_ns: None,
            last_ns: 0,
            pass_records: 0,
        })
    }

    /// Stream time one pass adds when the stream loops: its span plus one mean frame interval (so
    /// the first frame of the next pass follows the last at the stream's own rate), at least
    /// [`MIN_LOOP_STEP_NS`] a frame.
    fn loop_period_ns(&self) -> u64 {
        let first = self.first_ns.unwrap_or(0);
        let span = self.last_ns.saturating_sub(first);
        let n = self.pass_records.max(1);
        let interval = if n > 1 { span / (n - 1) } else { 0 };
        (span + interval).max(n * MIN_LOOP_STEP_NS)
    }

    fn describe(&self) -> String {
        format!(
            "replay {} ({}x{})",
            self.reader.path.display(),
            self.reader.width,
            self.reader.height
        )
    }

    fn warnings(&self) -> Vec<String> {
        if self.reader.truncated {
            vec![format!(
                "{}: the recording ends in a partial record (cut while it was written?); replayed \
                 its {} complete frames",
                self.reader.path.display(),
                self.reader.records.max(self.pass_records)
            )]
        } else {
            Vec::new()
        }
    }

    /// The next record's (stream) timestamp, paced; `None` at the end.
    fn advance(&mut self) -> Result<Option<u64>, SourceError> {
        let ts = match self.reader.next(&mut self.scratch)? {
            Some(ts) => ts,
            None if self.looped && self.seq > 0 => {
                self.reader.rewind()?;
                if self.pass_records > 0 {
                    self.offset_ns += self.loop_period_ns();
                    self.pass_records = 0;
                    self.first_ns = None;
                }
                match self.reader.next(&mut self.scratch)? {
                    Some(ts) => ts,
                    None => return Ok(None),
                }
            }
            None => return Ok(None),
        };
        // First and last timestamps of this pass, in the file's own time.
        self.first_ns.get_or_insert(ts);
        self.last_ns = ts;
        self.pass_records += 1;
        let ts = ts.saturating_add(self.offset_ns);
        self.clock.wait(ts);
        self.seq += 1;
        Ok(Some(ts))
    }
}

/// Camera frames from a recording.
pub struct ReplayCamera(Replay);

impl ReplayCamera {
    /// Open `dir/camera.rlr`.
    ///
    /// # Errors
    /// [`SourceError`] naming the file.
    pub fn open(dir: &Path, pace: Pace, looped: bool) -> Result<Self, SourceError> {
        let r = Replay::open(&dir.join("camera.rlr"), pace, looped)?;
        if r.reader.format != RGB8 {
            return Err(SourceError::Format {
                path: dir.join("camera.rlr"),
                why: "camera streams are RGB8".into(),
            });
        }
        Ok(Self(r))
    }
}

impl CameraSource for ReplayCamera {
    fn size(&self) -> (u32, u32) {
        (self.0.reader.width, self.0.reader.height)
    }

    fn describe(&self) -> String {
        self.0.describe()
    }

    fn warnings(&self) -> Vec<String> {
        self.0.warnings()
    }

    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError> {
        let Some(ts) = self.0.advance()? else {
            return Ok(false);
        };
        frame.data.copy_from_slice(&self.0.scratch);
        frame.seq = self.0.seq - 1;
        frame.timestamp_ns = ts;
        frame.captured = Instant::now();
        Ok(true)
    }
}

/// Probe frames from a recording.
pub struct ReplayProbe(Replay);

impl ReplayProbe {
    /// Open `dir/probe.rlr`.
    ///
    /// # Errors
    /// [`SourceError`] naming the file.
    pub fn open(dir: &Path, pace: Pace, looped: bool) -> Result<Self, SourceError> {
        Ok(Self(Replay::open(&dir.join("probe.rlr"), pace, looped)?))
    }
}

impl ProbeSource for ReplayProbe {
    fn size(&self) -> (u32, u32) {
        (self.0.reader.width, self.0.reader.height)
    }

    fn describe(&self) -> String {
        self.0.describe()
    }

    fn warnings(&self) -> Vec<String> {
        self.0.warnings()
    }

    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError> {
        let Some(ts) = self.0.advance()? else {
            return Ok(false);
        };
        let n = 3 * img.width as usize * img.height as usize;
        let bytes = &self.0.scratch;
        if self.0.reader.format == RGB8 {
            let mut v = match std::mem::replace(&mut img.data, ProbeData::Linear(Vec::new())) {
                ProbeData::Srgb8(v) => v,
                ProbeData::Linear(_) => Vec::new(),
            };
            v.clear();
            v.extend_from_slice(bytes);
            img.data = ProbeData::Srgb8(v);
        } else {
            if !matches!(&img.data, ProbeData::Linear(v) if v.len() == n) {
                img.data = ProbeData::Linear(vec![0.0; n]);
            }
            if let ProbeData::Linear(v) = &mut img.data {
                for (x, b) in v.iter_mut().zip(bytes.chunks_exact(4)) {
                    *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
        }
        img.seq = self.0.seq - 1;
        img.timestamp_ns = ts;
        img.captured = Instant::now();
        Ok(true)
    }
}
