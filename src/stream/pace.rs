//! Pacing: sleeping until a frame is due.

use crate::bounds::OutOfBounds;
use std::time::{Duration, Instant};

/// Sleep until `deadline`. No spin: the kernel's timer wakes a sleeper about 50–100 µs late
/// (its timer slack), which is 0.3 % of a 30 fps frame interval and shows only as that much jitter
/// in a synthetic source's capture times, while a spin for the last few hundred microseconds
/// would burn them on a core the pipeline's stages need.
pub fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
}

/// Frame `seq` is due at `seq / fps` seconds after the first call; [`Pacer::wait`] sleeps until then.
#[derive(Debug, Clone)]
pub struct Pacer {
    fps: f64,
    start: Option<Instant>,
    seq: u64,
}

impl Pacer {
    /// Frames at `fps`; `key` names the setting in the error.
    ///
    /// # Errors
    /// [`OutOfBounds`] outside [`crate::bounds::MIN_FPS`]`..=`[`crate::bounds::MAX_FPS`].
    pub fn new(key: &str, fps: f64) -> Result<Self, OutOfBounds> {
        Ok(Self {
            fps: crate::bounds::fps(key, fps)?,
            start: None,
            seq: 0,
        })
    }

    /// Wait for the next frame's time; returns its sequence number and stream time in seconds.
    pub fn wait(&mut self) -> (u64, f64) {
        let start = *self.start.get_or_insert_with(Instant::now);
        let (seq, t) = (self.seq, self.seq as f64 / self.fps);
        // `fps` is bounded, so `t` is finite and non-negative; a run of 10^9 frames at the slowest
        // rate is 10^10 s, well inside a `Duration`.
        sleep_until(start + Duration::try_from_secs_f64(t).unwrap_or(Duration::MAX / 4));
        self.seq += 1;
        (seq, t)
    }
}

/// How a file source (a recording, a video file, an image sequence) is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Pace {
    /// Deliver frames at their recorded times (counted from the first frame's), as live.
    #[default]
    Timestamps,
    /// As fast as the pipeline takes them (every frame, deterministic with `policy = "lossless"`).
    Fast,
}

/// A file source's clock: under [`Pace::Timestamps`], [`StreamClock::wait`] sleeps until a
/// frame's stream time, counted from the first frame's, has passed since that frame was asked
/// for; under [`Pace::Fast`] it returns at once.
#[derive(Debug, Clone)]
pub struct StreamClock {
    pace: Pace,
    start: Option<(Instant, u64)>,
}

impl StreamClock {
    /// A clock that has not started.
    pub fn new(pace: Pace) -> Self {
        Self { pace, start: None }
    }

    /// Wait for the frame of stream time `ts_ns`.
    pub fn wait(&mut self, ts_ns: u64) {
        if self.pace == Pace::Timestamps {
            let (t0, ts0) = *self.start.get_or_insert((Instant::now(), ts_ns));
            sleep_until(t0 + Duration::from_nanos(ts_ns.saturating_sub(ts0)));
        }
    }
}
