//! Subcommands of the `relight` binary.

mod albedo;
mod bake;
mod bounces;
mod calib;
mod check;
mod demo;
mod flicker;
mod harmonics;
mod inspect;
mod near;
mod pose;
mod progress;
mod room;
mod run;
mod sample;
mod scene_export;
mod shadows;
mod sky_export;
mod still;
mod trade;
mod truth;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// Virtual objects in video, lit and shadowed by the real, changing light.
///
/// Offline, `bake` renders the scene model under each of the dome's area lights into a bundle of
/// reference frames. `inspect` describes a bundle; `truth` renders ground truth under a continuous
/// sky; `scene export` writes the scene for checking in another 3D tool; `demo` runs it all on the
/// embedded synthetic scene. Set RUST_LOG=info for timings of each stage.
#[derive(Debug, Parser)]
#[command(name = "relight", version, about, long_about)]
pub struct Cli {
    /// Write every stage's tracing spans to FILE as a Chrome trace (open in ui.perfetto.dev).
    #[arg(long, global = true, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Composite the virtual object into one photograph, lit by the light solved from the shadows
    /// of the scene's real occluders ([[scene.proxy]]) in the photo itself: no probe (paper §3).
    /// The photo must come from the pipeline's camera (same size, same calibration).
    Still {
        /// The pipeline file (with real occluders, e.g. pipelines/shadows.toml).
        pipeline: PathBuf,
        /// The photograph (PNG or JPEG, sRGB).
        photo: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Pixels the light is solved from.
        #[arg(long, default_value_t = relight::inverse::ShadowSettings::default().max_pixels)]
        pixels: usize,
        /// The colour of the inserted shadows: `physical` (each channel by its own ratio of the
        /// solved light) or `measured` (the photo's own shift of shadow colour with darkness,
        /// measured on its real shadows and applied to the inserted ones; paper §3.4).
        #[arg(long, value_enum, default_value_t = ShadowColourArg::Physical)]
        shadow_colour: ShadowColourArg,
        /// Light the object from a probe image taken with the photo instead (linear .exr, its
        /// `chromaticities` honoured, or an 8-bit sRGB PNG/JPEG), through the pipeline's [run] probe_calib (default the demo probe).
        #[arg(long, value_name = "IMAGE")]
        probe: Option<PathBuf>,
        /// The factor from the probe image's linear values to the photo's (their exposures'
        /// ratio: 1 when both were exposed alike).
        #[arg(long, default_value_t = 1.0)]
        probe_scale: f32,
        /// The shadow surface's albedo map (`relight albedo`'s EXR) instead of the scene model's
        /// (or of the pipeline's [run] light albedo).
        #[arg(long, value_name = "EXR")]
        albedo: Option<PathBuf>,
        /// Composite even a photo that does not fit the modelled scene (the light from shadows
        /// checks that the solved light explains the photo: a photo of another scene, a moved
        /// camera or occluder is refused without it).
        #[arg(long)]
        force: bool,
    },
    /// Fit a textured shadow surface's albedo per pixel from a clip of the camera under changing
    /// light (paper §3.2): the shadows of the real occluders move over the floor, which separates
    /// its paint from the light. Writes an EXR (layer `albedo`) for `[run] light = { kind =
    /// "shadows", albedo = "FILE" }` or `relight still --albedo FILE`.
    Albedo {
        /// The pipeline file (with real occluders, e.g. pipelines/shadows.toml).
        pipeline: PathBuf,
        /// Frames from the pipeline's camera (PNG or JPEG, sRGB), or directories of them: at least
        /// 2, under different light (a few seconds of a moving sun, or a lamp moved).
        #[arg(required = true)]
        frames: Vec<PathBuf>,
        /// Output EXR.
        #[arg(short, long)]
        output: PathBuf,
        /// Alternations of light and albedo (accelerated; beside an occluder the albedo and the
        /// light it hides trade slowly: a checker floor beside a post in sun, 2.6 % off after
        /// 24).
        #[arg(long, default_value_t = 24)]
        rounds: usize,
        /// The mean albedo of the fitted ground pixels, which fixes the scale the light and
        /// albedo share (a grey card's 0.18, or the floor's known value). Default: the scene
        /// model's ground there.
        #[arg(long)]
        mean: Option<f32>,
    },
    /// Calibration tools: `relight calib check` draws the scene model's predictions on a camera
    /// frame.
    Calib {
        #[command(subcommand)]
        command: calib::CalibCommand,
    },
    /// Bake the reference frames of a pipeline's scene into a bundle; `--shard k/N` bakes one
    /// part of it (every N-th image block from block k) and `relight bake merge` joins the parts
    /// (see docs/scale.md for Kubernetes and Slurm jobs).
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Bake {
        /// The pipeline file (see pipelines/demo.toml).
        #[arg(required = true)]
        pipeline: Option<PathBuf>,
        /// Output bundle. Default: the pipeline's name with `.bundle` (`.part-K-of-N.bundle`
        /// with --shard), in the current directory.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Bake shard K of N only (K from 0: Kubernetes' JOB_COMPLETION_INDEX, or Slurm's
        /// SLURM_ARRAY_TASK_ID with --array=0-(N-1)), e.g. 0/4. The N parts, merged, are the
        /// one-process bundle byte for byte.
        #[arg(long, value_name = "K/N")]
        shard: Option<relight::bundle::Shard>,
        #[command(subcommand)]
        action: Option<BakeAction>,
    },
    /// Print a bundle's description as one JSON object.
    Inspect {
        /// The bundle.
        bundle: PathBuf,
    },
    /// Render ground-truth images (with and without the object) under a continuous environment.
    Truth {
        /// The pipeline file.
        pipeline: PathBuf,
        /// A procedural sky (sunny[:ELEV[:AZ]], sunset[:AZ], overcast) or a lat-long .exr file.
        /// An EXR's `chromaticities` (other primaries, another white) are honoured: converted to
        /// linear Rec. 709 / sRGB primaries with a D65 white on load.
        #[arg(long)]
        env: String,
        /// Output EXR with layers `with_object` and `without_object` (linear radiance).
        #[arg(short, long)]
        output: PathBuf,
        /// Quadrature cells over the dome's domain (more: finer shadows, slower; 1 or more).
        #[arg(long, default_value_t = relight::eval::truth::DEFAULT_QUADRATURE_CELLS, value_parser = check::at_least_one_u32)]
        cells: u32,
        /// Also write an sRGB PNG of each layer beside the EXR.
        #[arg(long)]
        png: bool,
    },
    /// Run the streaming pipeline of a pipeline file ([run] section: sources, sink, policy) and
    /// report rates, drops and latency.
    Run {
        /// The pipeline file (pipelines/demo.toml: synthetic 640x480 at 30 fps).
        pipeline: PathBuf,
        /// Stop after this many seconds (a number in (0, 1e7]).
        #[arg(long, value_parser = parse_duration, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Stop after this many camera frames (1 or more).
        #[arg(long, value_parser = check::at_least_one_u64)]
        frames: Option<u64>,
        /// Write the report as JSON.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Override the file's policy.
        #[arg(long, value_enum)]
        policy: Option<PolicyArg>,
        /// Seconds per window of the report's p99 latency per window (a soak's drift check).
        #[arg(long, default_value_t = 60.0, value_parser = parse_window)]
        window: f64,
        /// Where the blend and composite run, over the file's [run] backend: `cpu`, `gpu` (any
        /// adapter, a software one such as lavapipe if there is no other) or `auto` (a hardware
        /// GPU if there is one, else the CPU).
        #[arg(long, value_enum)]
        backend: Option<BackendArg>,
        /// Draw the object's silhouette (cyan) and its shadow's outline under the current light
        /// (magenta) on every output frame: misregistration live (see `relight calib check`).
        /// With the light from shadows, a frame that does not fit the modelled scene also shows
        /// the observed pixels the solved light misses (amber).
        #[arg(long)]
        overlay: bool,
    },
    /// Record the camera and probe streams of a pipeline file, with timestamps, for replay.
    /// Ctrl-C stops and keeps every complete frame.
    Record {
        /// The pipeline file.
        pipeline: PathBuf,
        /// Output directory.
        #[arg(short, long)]
        output: PathBuf,
        /// Stop after this many seconds (a number in (0, 1e7]).
        #[arg(long, value_parser = parse_duration, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Stop after this many camera frames (1 or more).
        #[arg(long, value_parser = check::at_least_one_u64)]
        frames: Option<u64>,
    },
    /// Benchmarks that users run: `bench trade` measures speed against accuracy of the light models.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
    /// Appearance sampling (paper §4): `sample plan --band B` prints where to put a point light,
    /// and with what weight, so that the object's harmonic images of band B follow by a sum.
    Sample {
        #[command(subcommand)]
        command: SampleCommand,
    },
    /// Scene utilities.
    Scene {
        #[command(subcommand)]
        command: SceneCommand,
    },
    /// The whole method on the embedded synthetic scene, scored against ground truth: no camera
    /// needed. Adaptive lighting by default (the shadows of 6400 cells for the blend of 400).
    /// Bakes the demo bundle on first use (about 2.5 min on 2 cores, cached), runs the frames,
    /// writes composites, a contact sheet (camera | composite | truth) and report.json.
    Demo {
        /// A pipeline file instead of the embedded adaptive demo (pipelines/demo-adaptive.toml:
        /// 100 coarse cells split 8x8, 400 frames per update); pipelines/demo.toml runs the
        /// paper's 400 uniform cells.
        #[arg(long)]
        pipeline: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        /// Frames to run (1 or more).
        #[arg(long, default_value_t = 24, value_parser = check::at_least_one)]
        frames: usize,
        /// `day` (sun moving, a cloud, then overcast), a procedural sky (sunny[:ELEV[:AZ]],
        /// sunset[:AZ], overcast) or a lat-long .exr file (its `chromaticities` honoured:
        /// converted to linear Rec. 709 / D65 on load).
        #[arg(long, default_value = "day")]
        sky: String,
        /// Degrees a lat-long sky turns per frame.
        #[arg(long, default_value_t = 0.0)]
        rotate: f64,
        /// Frames scored against the truth renderer (the slow part).
        #[arg(long, default_value_t = 4)]
        scored: usize,
        /// Quadrature cells of the truth renderer (1 or more).
        #[arg(long, default_value_t = 4096, value_parser = check::at_least_one_u32)]
        truth_cells: u32,
        /// Also write linear EXR composites.
        #[arg(long)]
        exr: bool,
        /// Where the light comes from: `probe` (the fisheye probe), or `shadows` (solved from the
        /// camera frames' own shadows of a real post: the embedded pipelines/shadows.toml unless
        /// --pipeline names another scene with [[scene.proxy]]).
        #[arg(long, value_enum, default_value_t = LightArg::Probe)]
        light: LightArg,
        /// Take the sun and lamps out of the dome and blend each as a disk of its own (as the
        /// pipeline file's `[run] sun` does; its settings if it has them, else the defaults).
        #[arg(long)]
        sun: bool,
    },
}

/// `relight run --backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BackendArg {
    Cpu,
    Gpu,
    Auto,
}

/// `relight demo --light`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LightArg {
    /// The light probe.
    Probe,
    /// The camera frames' shadows.
    Shadows,
}

/// Pipeline policies as the command line names them.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PolicyArg {
    /// Bounded latency, drops counted.
    Live,
    /// Every frame in order, deterministic.
    Lossless,
}

/// `relight still --shadow-colour`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ShadowColourArg {
    /// Each channel darkened by its own ratio.
    Physical,
    /// The photo's measured shift.
    Measured,
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Speed against accuracy, on one run: uniform domes of 100–6400 cells, the paper's threshold
    /// pruning, error-budget pruning, ambient fill, the adaptive cut at 100–800 frames and at
    /// error budgets, and the cut of a bundle whose fine level covers only a year's sun path and
    /// the room's lamps; each timed per lighting update and scored against the truth renderer
    /// (object pixels and shadow ratio separately), with each declared error bound checked.
    /// Bakes the bundles it needs on first use (cached in out/bundles; about 13 min once on 2
    /// cores, then about 5 min a run), prints the table, writes OUT/trade.csv and OUT/trade.svg
    /// (error against time, one curve per method, the Pareto front dashed).
    Trade(trade::TradeArgs),
    /// The light recovered from the shadows of real occluders in the camera image (no probe)
    /// against the probe, on known skies: object and shadow-ratio error against the truth renderer
    /// at each camera noise, with half the shadow hidden, with the lit floor saturated and with no
    /// shadow in view; the solver's regularization, effective parameters, residual and time.
    Shadows(shadows::ShadowsArgs),
    /// Diffuse interreflection: the demo baked with 0, 1, 2 bounces (`[bake] bounces`), each
    /// blended with the sky's own cell radiances and scored against the truth renderer with 2
    /// bounces (path-traced, 256 paths a pixel); bake time, bundle bytes and blend time per bounce
    /// count; OUT/ring.png, the floor by the red ring composited with each bundle beside the truth.
    /// Bakes on first use (cached in out/bundles); --quick on the 160x120 demo.
    Bounces(bounces::BouncesArgs),
    /// The band-limited light model (paper §4): harmonic images of the demo's diffuse object
    /// projected from its bundle's 400 cell frames, relit by the SH coefficients of each sky's
    /// cell radiances at bands B = 2…16 (B² images an update), scored against the truth renderer
    /// beside the cells themselves. --quick on the 160x120 demo.
    Harmonics(harmonics::HarmonicsArgs),
    /// Steady light: the live pipeline on a static sky with the synthetic sources' sensor noise,
    /// with and without the light filter (`[run] light_filter`): the composite's flicker in the
    /// shadows and on the object, its response to a step of the sky's light, and the camera's
    /// own noise through the composite. Bakes on first use; --quick on the 160x120 demo.
    Flicker(flicker::FlickerArgs),
    /// Near light (paper §2.1): a room's lamps and walls as patches at a finite distance, each
    /// patch's radiance from the probe frame through the radiance map, against the distant model
    /// of the same frame (every probe pixel at infinity), with the object moved across the room;
    /// object and shadow-ratio error against the truth renderer's near sources, the patches'
    /// trace time and bytes beside the bundle's. The synthetic room around the shadows scene;
    /// --quick at 160x120.
    Near(near::NearArgs),
    /// Camera pose from a checkerboard against the known pose, on frames the truth renderer draws
    /// with the board on the ground: board sizes, distances, sensor noise and blur.
    Pose(pose::BenchPoseArgs),
}

#[derive(Debug, Subcommand)]
enum SampleCommand {
    /// The light directions (elevation on an arc, azimuth on a turntable) and quadrature weights
    /// of the Driscoll–Healy sampling theorem for band B, and how many images that is (4B²).
    Plan(sample::PlanArgs),
    /// The simulated rig: the pipeline's scene under a point light (or an extended source) at
    /// each direction of the plan for band B, as linear EXR images, one per direction.
    Rig(sample::RigArgs),
    /// Harmonic images H_lm (l < B) from images taken on the plan for band B, by the plan's
    /// quadrature (extended sources: their Funk–Hecke eigenvalues divided out), as EXR layers.
    Harmonics(sample::HarmonicsArgs),
}

#[derive(Debug, Subcommand)]
enum SceneCommand {
    /// Write the scene's meshes (procedural ones too) as OBJ and the camera as JSON.
    Export {
        /// The pipeline file.
        pipeline: PathBuf,
        /// Output directory.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write a procedural sky (`sunny:ELEV:AZ`, `overcast`, `room`, …) as a lat-long HDR map
    /// (linear EXR), in the layout `--env DIR` and `--sky FILE.exr` read: a test map shaped like a
    /// downloaded HDRI, with its sun or lamps in texels rather than as disks.
    Sky {
        /// The sky, as `--sky` names it.
        name: String,
        /// Output EXR.
        #[arg(short, long)]
        output: PathBuf,
        /// Width in texels (the height is half).
        #[arg(long, default_value_t = 2048)]
        width: u32,
        /// Directions averaged per texel, per side.
        #[arg(long, default_value_t = 4)]
        supersample: u32,
    },
}

/// `relight bake merge`.
#[derive(Debug, Subcommand)]
pub enum BakeAction {
    /// Join the parts of a sharded bake (`relight bake --shard k/N`, every shard once, in any
    /// order) into the bundle one process would have baked.
    Merge {
        /// The part bundles.
        #[arg(required = true, num_args = 1..)]
        parts: Vec<PathBuf>,
        /// The merged bundle.
        #[arg(short, long)]
        output: PathBuf,
    },
}

/// Run one subcommand.
///
/// # Errors
/// Whatever the subcommand reports, with the file and value at fault.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Calib { command } => calib::run(&command),
        Command::Bake {
            action: Some(BakeAction::Merge { parts, output }),
            ..
        } => bake::merge(&parts, &output),
        Command::Bake {
            pipeline,
            output,
            shard,
            action: None,
        } => bake::run(&pipeline.expect("clap requires it"), output, shard),
        Command::Albedo {
            pipeline,
            frames,
            output,
            rounds,
            mean,
        } => albedo::run(&albedo::AlbedoArgs {
            pipeline: &pipeline,
            frames: &frames,
            output: &output,
            rounds,
            mean,
        }),
        Command::Inspect { bundle } => inspect::run(&bundle),
        Command::Truth {
            pipeline,
            env,
            output,
            cells,
            png,
        } => truth::run(&pipeline, &env, &output, cells, png),
        Command::Bench { command } => bench(command),
        Command::Sample {
            command: SampleCommand::Plan(args),
        } => sample::plan(&args),
        Command::Sample {
            command: SampleCommand::Rig(args),
        } => sample::rig(&args),
        Command::Sample {
            command: SampleCommand::Harmonics(args),
        } => sample::harmonics(&args),
        Command::Scene {
            command: SceneCommand::Export { pipeline, output },
        } => scene_export::run(&pipeline, &output),
        Command::Scene {
            command:
                SceneCommand::Sky {
                    name,
                    output,
                    width,
                    supersample,
                },
        } => sky_export::run(&name, &output, width, supersample),
        Command::Still {
            pipeline,
            photo,
            output,
            pixels,
            shadow_colour,
            probe,
            probe_scale,
            albedo,
            force,
        } => still::run(&still::StillArgs {
            force,
            pipeline: &pipeline,
            photo: &photo,
            output: &output,
            pixels,
            measured_colour: shadow_colour == ShadowColourArg::Measured,
            probe: probe.as_deref().map(|p| (p, probe_scale)),
            albedo: albedo.as_deref(),
        }),
        Command::Run {
            pipeline,
            duration,
            frames,
            report,
            policy,
            window,
            backend,
            overlay,
        } => run::run_pipeline(&run::RunArgs {
            pipeline,
            duration,
            frames,
            report,
            window,
            overlay,
            policy: policy.map(|p| match p {
                PolicyArg::Live => relight::pipeline::Policy::Live,
                PolicyArg::Lossless => relight::pipeline::Policy::Lossless,
            }),
            backend: backend.map(|b| match b {
                BackendArg::Cpu => relight::gpu::Backend::Cpu,
                BackendArg::Gpu => relight::gpu::Backend::Gpu,
                BackendArg::Auto => relight::gpu::Backend::Auto,
            }),
        })
        .map(|_| ()),
        Command::Record {
            pipeline,
            output,
            duration,
            frames,
        } => run::record(&pipeline, &output, duration, frames),
        Command::Demo {
            pipeline,
            out,
            frames,
            sky,
            rotate,
            scored,
            truth_cells,
            exr,
            light,
            sun,
        } => demo::run(&demo::DemoArgs {
            shadows: light == LightArg::Shadows,
            sun,
            pipeline,
            out,
            frames,
            sky,
            rotate,
            scored,
            truth_cells,
            exr,
        }),
    }
}

/// Run one benchmark.
fn bench(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Trade(args) => trade::run(&args).map(|_| ()),
        BenchCommand::Shadows(args) => shadows::run(&args).map(|_| ()),
        BenchCommand::Bounces(args) => bounces::run(&args).map(|_| ()),
        BenchCommand::Harmonics(args) => harmonics::run(&args).map(|_| ()),
        BenchCommand::Flicker(args) => flicker::run(&args).map(|_| ()),
        BenchCommand::Pose(args) => pose::bench(&args).map(|_| ()),
        BenchCommand::Near(args) => near::run(&args).map(|_| ()),
    }
}

/// `--duration`: finite, positive, at most [`relight::bounds::MAX_DURATION_S`].
fn parse_duration(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number of seconds: {e}"))?;
    relight::bounds::seconds("--duration", v).map_err(|e| e.to_string())?;
    Ok(v)
}

/// `--window`: a number of seconds in [1, 1e7].
fn parse_window(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number of seconds: {e}"))?;
    relight::bounds::real("--window", v, 1.0, relight::bounds::MAX_DURATION_S)
        .map_err(|e| e.to_string())
}
