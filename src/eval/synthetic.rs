//! Synthetic camera and probe sources: the demo's day, precomputed as keyframes and interpolated in
//! linear light, paced at a frame rate. Probe keyframes are bracketed 8-bit exposures merged to HDR.

use crate::bounds::OutOfBounds;
use crate::calib::ProbeCalib;
use crate::composite::Srgb8Encoder;
use crate::dome::Domain;
use crate::env::{Dark, MixedSky};
use crate::eval::synth::{FrameNoise, bracketed_hdr, render_probe, render_probe_near};
use crate::eval::truth::{Quadrature, render_without_object};
use crate::eval::world::percentile_green;
use crate::near::{Patch, Room};
use crate::scene::{Camera, Scene};
use crate::stream::Pacer;
use crate::stream::{CameraSource, ProbeData, ProbeImage, ProbeSource, SourceError, VideoFrame};
use glam::DVec3;
use std::sync::Arc;
use std::time::Instant;

/// Quadrature cells of a keyframe of a `size` camera: 4096 at 640×480 and below, fewer in
/// proportion to the pixels above (at least 256), so that a 1080p or 4K synthetic camera starts
/// in about the time a 640×480 one does (a 1080p keyframe at 4096 cells takes about a minute on 2
/// cores). The cost is softer sun shadows in the large synthetic frames (cells of 4.5° instead of
/// 1.8° at 4K); a source for throughput runs, not a truth.
pub fn keyframe_quadrature((w, h): (u32, u32)) -> u32 {
    let pixels = f64::from(w) * f64::from(h);
    (4096.0 * (640.0 * 480.0 / pixels).min(1.0)).max(256.0) as u32
}

/// Midpoint subdivisions of each patch in a room day's camera frames ([`Quadrature::with_near`]):
/// 16 exact sub-triangles, each shadowed by its centroid, where an occluder's cone reaches it
/// (`relight bench near` scores against 3 levels; 2 starts a 320×240 room in seconds).
pub const NEAR_TRUTH_LEVELS: u32 = 2;

/// The day, precomputed: camera frames (scaled so that 1 is the camera's full scale) and probe frames
/// (in the same units) at evenly spaced times over one period.
#[derive(Debug)]
pub struct SyntheticDay {
    /// Seconds for one day; the sequence loops.
    pub period_s: f64,
    /// Keyframes as the camera delivers them: 8-bit sRGB.
    camera: Vec<Vec<u8>>,
    probe: Vec<Vec<f32>>,
    /// Camera size.
    pub camera_size: (u32, u32),
    /// Probe size.
    pub probe_size: (u32, u32),
    /// Linear value of the camera's full scale; probe frames are divided by it too.
    pub white: f32,
}

/// A day's keyframes as they are encoded: the camera's white from the first keyframe (1.1× its
/// 99th-percentile green), each camera frame 8-bit sRGB of it, each probe frame bracketed
/// ([`bracketed_hdr`], its seed the keyframe's index) and in units of the same white.
#[derive(Default)]
struct Keyframes {
    encoder: Srgb8Encoder,
    white: Option<f32>,
    camera: Vec<Vec<u8>>,
    probe: Vec<Vec<f32>>,
}

impl Keyframes {
    /// Encode one keyframe: the camera's linear frame and the probe's.
    fn push(&mut self, img: &[[f32; 3]], probe: &[f32]) {
        let w = *self
            .white
            .get_or_insert_with(|| 1.1 * percentile_green(img, 0.99).max(1e-6));
        self.camera.push(
            img.iter()
                .flatten()
                .map(|v| self.encoder.encode(v / w))
                .collect(),
        );
        let hdr = bracketed_hdr(probe, w, 0.004, self.probe.len() as u64);
        self.probe.push(hdr.iter().map(|v| v / w).collect());
    }

    /// The day of these keyframes.
    fn day(self, period_s: f64, camera_size: (u32, u32), probe: &ProbeCalib) -> SyntheticDay {
        SyntheticDay {
            period_s,
            camera: self.camera,
            probe: self.probe,
            camera_size,
            probe_size: (probe.lens.width, probe.lens.height),
            white: self.white.unwrap_or(1.0),
        }
    }
}

impl SyntheticDay {
    /// Render `keyframes` keyframes of the demo's day as `camera` sees `scene` (sky over `domain`)
    /// and as `probe` sees the sky.
    ///
    /// # Errors
    /// If the truth renderer's quadrature cannot be built.
    pub fn new(
        camera: &Camera,
        scene: &Scene,
        domain: Domain,
        probe: &ProbeCalib,
        keyframes: usize,
        period_s: f64,
    ) -> Result<Self, crate::dome::DomeError> {
        let keyframes = keyframes.max(2);
        let mut keys = Keyframes::default();
        for k in 0..keyframes {
            let sky = MixedSky::day(k as f64 / keyframes as f64);
            let q = Quadrature::new(&sky, domain, keyframe_quadrature(camera.size()))?;
            keys.push(
                &render_without_object(camera, scene, &q),
                &render_probe(&sky, probe, 1),
            );
        }
        Ok(keys.day(period_s, camera.size(), probe))
    }

    /// The day of a room's near sources (`[near]`): its lamps ([`Room::lamps`]) dimmed and
    /// brightened in turn over the period, lamp `j` of `n` at `0.55 + 0.45 cos 2π(t − j/n)` of its
    /// emission, the rest of the room at its own; the camera frames from the truth renderer's
    /// near sources ([`Quadrature::with_near`], [`NEAR_TRUTH_LEVELS`]), the probe's as a fisheye at
    /// `at` sees the room ([`render_probe_near`]), bracketed as the sky's are. The light is
    /// linear in the emissions: each group (the room, each lamp) is rendered once and the
    /// keyframes mix them.
    ///
    /// # Errors
    /// If the truth renderer's quadrature cannot be built over `domain`.
    pub fn room(
        (camera, scene): (&Camera, &Scene),
        domain: Domain,
        (room, at): (&Room, DVec3),
        probe: &ProbeCalib,
        keyframes: usize,
        period_s: f64,
    ) -> Result<Self, crate::dome::DomeError> {
        let keyframes = keyframes.max(2);
        let lamps = room.lamps(crate::near::LAMP_FACTOR);
        let mut group = vec![0usize; room.patches.len()];
        for (j, g) in lamps.iter().enumerate() {
            for &i in g {
                group[i] = j + 1;
            }
        }
        let mut cams = Vec::new();
        let mut probes = Vec::new();
        for g in 0..=lamps.len() {
            let only: Vec<Patch> = room
                .patches
                .iter()
                .zip(&group)
                .map(|(p, &k)| Patch {
                    radiance: if k == g { p.radiance } else { DVec3::ZERO },
                    ..*p
                })
                .collect();
            let lit: Vec<Patch> = only
                .iter()
                .zip(&group)
                .filter(|&(_, &k)| k == g)
                .map(|(p, _)| *p)
                .collect();
            let q = Quadrature::new(&Dark, domain, 64)?.with_near(&lit, NEAR_TRUTH_LEVELS);
            cams.push(render_without_object(camera, scene, &q));
            // Every patch in the probe's view (a lamp hides the wall behind it), only the group's lit.
            probes.push(render_probe_near(&Dark, &only, probe, at, 1));
        }
        let dimmer = |g: usize, t: f64| -> f32 {
            if g == 0 {
                return 1.0;
            }
            let phase = (g - 1) as f64 / lamps.len() as f64;
            (0.55 + 0.45 * (std::f64::consts::TAU * (t - phase)).cos()) as f32
        };
        let mut keys = Keyframes::default();
        for k in 0..keyframes {
            let t = k as f64 / keyframes as f64;
            let mut img = vec![[0.0f32; 3]; cams[0].len()];
            let mut hdr = vec![0.0f32; probes[0].len()];
            for g in 0..cams.len() {
                let d = dimmer(g, t);
                for (o, v) in img.iter_mut().zip(&cams[g]) {
                    for c in 0..3 {
                        o[c] += d * v[c];
                    }
                }
                for (o, v) in hdr.iter_mut().zip(&probes[g]) {
                    *o += d * v;
                }
            }
            keys.push(&img, &hdr);
        }
        Ok(keys.day(period_s, camera.size(), probe))
    }

    /// Keyframes around time `t` seconds and the interpolation weight.
    fn keys(&self, t: f64) -> (usize, usize, f32) {
        let n = self.camera.len();
        let x = (t / self.period_s).rem_euclid(1.0) * n as f64;
        let a = (x as usize).min(n - 1);
        (a, (a + 1) % n, (x - a as f64) as f32)
    }

    /// The camera frame at `t`: its two keyframes' bytes mixed in 8-bit fixed point,
    /// `(a·(256 − f) + b·f + 128) >> 8` (`f` the mix in 256ths). Mixing the encoded bytes instead
    /// of the linear values keeps a 1080p or 4K source under a millisecond a frame (the loop
    /// vectorizes), where encoding every byte took a core; the frames between keyframes are a
    /// smooth transition either way, and nothing scores them pixel by pixel.
    pub fn camera_at(&self, t: f64, out: &mut [u8]) {
        let (a, b, f) = self.keys(t);
        let f = (f * 256.0).round().clamp(0.0, 256.0) as u16;
        for ((o, &x), &y) in out.iter_mut().zip(&self.camera[a]).zip(&self.camera[b]) {
            *o = ((u16::from(x) * (256 - f) + u16::from(y) * f + 128) >> 8) as u8;
        }
    }

    /// The probe frame at `t` (linear, in units of the camera's white): its two keyframes mixed.
    pub fn probe_at(&self, t: f64, out: &mut [f32]) {
        let (a, b, f) = self.keys(t);
        for ((o, x), y) in out.iter_mut().zip(&self.probe[a]).zip(&self.probe[b]) {
            *o = x + f * (y - x);
        }
    }
}

/// Paced camera frames of a [`SyntheticDay`], with per-frame sensor noise
/// ([`FrameNoise`], [`SyntheticCamera::with_noise`]; none by default here, the stated sensor's
/// from a pipeline file).
pub struct SyntheticCamera {
    day: Arc<SyntheticDay>,
    pacer: Pacer,
    noise: Option<Arc<FrameNoise>>,
}

impl SyntheticCamera {
    /// Frames at `fps`.
    ///
    /// # Errors
    /// [`OutOfBounds`] when `fps` is outside [`crate::bounds::MIN_FPS`]`..=`[`crate::bounds::MAX_FPS`].
    pub fn new(day: Arc<SyntheticDay>, fps: f64) -> Result<Self, OutOfBounds> {
        Ok(Self {
            day,
            pacer: Pacer::new("[run.camera] fps", fps)?,
            noise: None,
        })
    }

    /// With sensor noise (seeded by each frame's sequence number).
    pub fn with_noise(mut self, noise: Option<Arc<FrameNoise>>) -> Self {
        self.noise = noise;
        self
    }
}

impl CameraSource for SyntheticCamera {
    fn size(&self) -> (u32, u32) {
        self.day.camera_size
    }

    fn describe(&self) -> String {
        let (w, h) = self.day.camera_size;
        format!("the synthetic day's camera ({w}x{h})")
    }

    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError> {
        let (seq, t) = self.pacer.wait();
        self.day.camera_at(t, &mut frame.data);
        if let Some(n) = &self.noise {
            n.apply_srgb8(&mut frame.data, seq);
        }
        frame.seq = seq;
        frame.timestamp_ns = (t * 1e9) as u64;
        frame.captured = Instant::now();
        Ok(true)
    }
}

/// Paced probe frames of a [`SyntheticDay`], with per-frame sensor noise in each bracketed
/// exposure ([`FrameNoise::apply_bracketed`], [`SyntheticProbe::with_noise`]).
pub struct SyntheticProbe {
    day: Arc<SyntheticDay>,
    pacer: Pacer,
    noise: Option<Arc<FrameNoise>>,
}

impl SyntheticProbe {
    /// Frames at `fps`.
    ///
    /// # Errors
    /// [`OutOfBounds`] when `fps` is outside [`crate::bounds::MIN_FPS`]`..=`[`crate::bounds::MAX_FPS`].
    pub fn new(day: Arc<SyntheticDay>, fps: f64) -> Result<Self, OutOfBounds> {
        Ok(Self {
            day,
            pacer: Pacer::new("[run.probe] fps", fps)?,
            noise: None,
        })
    }

    /// With sensor noise (seeded by each frame's sequence number).
    pub fn with_noise(mut self, noise: Option<Arc<FrameNoise>>) -> Self {
        self.noise = noise;
        self
    }
}

impl ProbeSource for SyntheticProbe {
    fn size(&self) -> (u32, u32) {
        self.day.probe_size
    }

    fn describe(&self) -> String {
        let (w, h) = self.day.probe_size;
        format!("the synthetic day's probe ({w}x{h}, HDR)")
    }

    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError> {
        let (seq, t) = self.pacer.wait();
        let n = 3 * img.width as usize * img.height as usize;
        if !matches!(&img.data, ProbeData::Linear(v) if v.len() == n) {
            img.data = ProbeData::Linear(vec![0.0; n]);
        }
        if let ProbeData::Linear(v) = &mut img.data {
            self.day.probe_at(t, v);
            if let Some(n) = &self.noise {
                n.apply_bracketed(v, seq);
            }
        }
        img.seq = seq;
        img.timestamp_ns = (t * 1e9) as u64;
        img.captured = Instant::now();
        Ok(true)
    }
}
