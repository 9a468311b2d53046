//! Command-line definitions (clap).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

pub use btfeval::estimate::AutoBasis;
pub use btfeval::material::SynthPreset;
pub use btfeval::simulate::SimStrategy;

#[derive(Parser, Debug)]
#[command(
    name = "btf",
    version,
    about = "Material-based sparse BTF sampling and reconstruction",
    long_about = "Material-based sparse BTF sampling and reconstruction.\n\n\
        The workflow: measure a few slices, plan a sparse set of (light, view) pairs (`btf plan`), \
        measure them, and reconstruct every missing image per pixel (`btf reconstruct`). \
        `btf demo` runs the whole chain on a built-in synthetic material."
)]
pub struct Cli {
    /// Log progress and timings (or set BTF_LOG=debug).
    #[arg(long, short, global = true)]
    pub verbose: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the whole chain on the built-in synthetic material: synthesise a full BTF,
    /// plan, pick the planned images, reconstruct, and report the error against the truth.
    Demo(DemoArgs),
    /// Write the built-in procedural BTF (height-field relief, GGX specular + diffuse,
    /// cast shadows) as an archive in UBO2003 naming.
    Synth(SynthArgs),
    /// List the direction pairs a rig measures first: the axial and diagonal slices.
    SliceDirections(SliceDirectionsArgs),
    /// Cut the slice archive (what `plan --slices` reads) out of a full archive: one EXR per
    /// slice direction, interpolated in azimuth where the layout has no such direction.
    SliceArchive(SliceArchiveArgs),
    /// Make a sampling plan (JSON) from slices: which (light, view) pairs to measure.
    Plan(PlanArgs),
    /// Reconstruct the full BTF from the planned images of an archive (EXR-folder output).
    Reconstruct(ReconstructArgs),
    /// Estimate the reconstruction error of a plan from its measured images alone
    /// (cross-validation over the measured pairs, and its validation pairs), and pick the
    /// interpolation as auto does.
    Estimate(EstimateArgs),
    /// Compare two 8-bit images (PNG): MSE, PSNR, mean ΔE76 and CIEDE2000 (sRGB D65 → L*a*b*)
    /// and SSIM (Wang et al. 2004, Gaussian 11×11 σ 1.5, per channel, averaged).
    Compare(CompareArgs),
    /// Render the BTF on a sphere under four point lights (left, right, top, bottom), from a
    /// full archive, or directly from the planned images and the plan.
    Render(RenderArgs),
    /// Simulated measurement: full BTF → slices → plan → planned images → reconstruction,
    /// compared with the full BTF (renders and mean ABRDF) and timed.
    Simulate(SimulateArgs),
    /// Describe an archive: format, layout, image size, value range.
    Info(InfoArgs),
    /// Measure operator build time, reconstruction throughput and error for each
    /// interpolation, beside scipy's CloughTocher2DInterpolator in the same run.
    Bench(BenchArgs),
    /// Run a cluster coordinator: plans, ingests tiles into object storage, leases them to
    /// workers over gRPC, retries, and persists job state (resumes jobs after a restart).
    Coordinator(CoordinatorArgs),
    /// Run a cluster worker: leases tiles from a coordinator, reconstructs them, writes EXRs.
    Worker(WorkerArgs),
    /// Submit a reconstruction job to a coordinator and follow it with a progress bar.
    Submit(SubmitArgs),
    /// Print the status of a coordinator's jobs (tile counts, throughput, ETA).
    Status(StatusArgs),
    /// Cancel a job on a coordinator.
    Cancel(CancelArgs),
    /// Turn a finished job's output (tile EXRs + manifest in object storage) into a full BTF.
    Export(ExportArgs),
    /// Learned bases: learn one from full archives, write the built-in one, or describe a
    /// basis file.
    #[command(subcommand)]
    Basis(BasisCommand),
    /// Speed against error: strategies × sample fractions × interpolations through the
    /// simulated measurement, with SVG plots, a table (report.md) and report.json.
    Sweep(SweepArgs),
    /// Health probe for containers (no shell needed): exit 0 when the coordinator answers an
    /// authenticated request, or (with --tcp) when a TCP port accepts connections.
    Health(HealthArgs),
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Full archive (default: the synthetic material).
    #[arg(long, short)]
    pub input: Option<PathBuf>,
    #[command(flatten)]
    pub material: MaterialArgs,
    /// Output folder for report.md, report.json and the plots.
    #[arg(long)]
    pub report: PathBuf,
    /// Strategies, comma-separated: basis (for the learned basis), paper (the published planner), hybrid (this project's
    /// planner, for --scene), hybrid-generic (the same for no scene), adaptive (measured in
    /// rounds, for no scene), uniform, uniform-scene (a lattice over the pairs the scene
    /// uses), random.
    #[arg(long, default_value = "paper,hybrid,hybrid-generic,uniform,uniform-scene,random")]
    pub strategies: String,
    #[command(flatten)]
    pub scene: ScoredSceneArgs,
    /// Sample fractions in percent of all pairs, comma-separated.
    #[arg(long, default_value = "10,15,20,25,30")]
    pub fractions: String,
    /// Interpolations, comma-separated.
    #[arg(long, default_value = "linear,natural,cubic")]
    pub interpolations: String,
    /// Basis file for the basis and basis+residual interpolations and the basis strategy
    /// (default: the built-in basis).
    #[arg(long)]
    pub basis: Option<PathBuf>,
    /// Render size in pixels.
    #[arg(long, default_value_t = 64)]
    pub render_size: usize,
    /// Seed of the random strategy.
    #[arg(long, default_value_t = 1)]
    pub random_seed: u64,
}

#[derive(Args, Debug)]
pub struct HealthArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Only check that this host:port accepts TCP connections.
    #[arg(long)]
    pub tcp: Option<String>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
}

/// How to reach a coordinator.
#[derive(Args, Debug, Clone)]
pub struct ConnectArgs {
    /// Coordinator address (host:port, or an http:// / https:// URL).
    #[arg(long, env = "BTF_COORDINATOR", default_value = "127.0.0.1:50051")]
    pub coordinator: String,
    /// File holding the shared cluster token (default: the BTF_CLUSTER_TOKEN variable).
    #[arg(long, env = "BTF_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// CA certificate (PEM) to verify the coordinator's TLS certificate; enables TLS.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Server name to verify in the coordinator's certificate (default: from the address).
    #[arg(long)]
    pub tls_domain: Option<String>,
}

#[derive(Args, Debug)]
pub struct CoordinatorArgs {
    /// Address to listen on. Loopback by default; another interface without TLS also needs
    /// --allow-plaintext-network (the token would cross the network in the clear).
    #[arg(long, env = "BTF_LISTEN", default_value = "127.0.0.1:50051")]
    pub listen: String,
    /// Listen on a non-loopback address without TLS (a private container network, say);
    /// logged as a warning.
    #[arg(long, env = "BTF_ALLOW_PLAINTEXT_NETWORK")]
    pub allow_plaintext_network: bool,
    /// Store URL for job records (file path, file:// or s3://bucket/prefix); a coordinator
    /// restarted with the same state resumes unfinished jobs.
    #[arg(long, env = "BTF_STATE", default_value = "btf-cluster-state")]
    pub state: String,
    /// File holding the shared cluster token (default: the BTF_CLUSTER_TOKEN variable).
    #[arg(long, env = "BTF_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// File holding the clients' token (submit, cancel). With it the cluster token only lets
    /// workers work, and a worker cannot submit jobs; without it one token does both.
    #[arg(long, env = "BTF_CLIENT_TOKEN_FILE")]
    pub client_token_file: Option<PathBuf>,
    /// TLS certificate (PEM); with --tls-key enables TLS.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Seconds without a heartbeat after which a worker loses its leases.
    #[arg(long, default_value_t = 6.0)]
    pub heartbeat_timeout_s: f64,
    /// Seconds a lease lasts unless a heartbeat extends it.
    #[arg(long, default_value_t = 30.0)]
    pub lease_timeout_s: f64,
    /// Seconds an unreachable or failing object store pauses a job (ingest, commits, resume,
    /// tiles) before the job fails; a fault found at submit fails at once.
    #[arg(long, env = "BTF_STORE_OUTAGE_BUDGET_S", default_value_t = 300.0)]
    pub store_outage_budget_s: f64,
    /// Leases one worker may hold at once, whatever it asks for.
    #[arg(long, default_value_t = 4)]
    pub max_leases_per_worker: usize,
    /// Ingests that run at once (each holds a band of images in memory); later jobs wait.
    #[arg(long, default_value_t = 2)]
    pub max_concurrent_ingests: usize,
}

#[derive(Args, Debug)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Reconstruction threads (default: all cores).
    #[arg(long, env = "BTF_WORKER_THREADS")]
    pub threads: Option<usize>,
    /// Name shown in the coordinator's logs (default: the host name).
    #[arg(long, env = "BTF_WORKER_NAME")]
    pub name: Option<String>,
    /// Store URL this worker may write to (the store or anything below it); repeat, or
    /// comma-separate in BTF_ALLOW_STORES. Without one the worker writes wherever the
    /// coordinator sends it, and says so at start.
    #[arg(long = "allow-store", env = "BTF_ALLOW_STORES", value_delimiter = ',')]
    pub allow_stores: Vec<String>,
    /// Seconds a failing store operation is retried (the lease kept alive) before the tile
    /// is reported as failed for storage.
    #[arg(long, env = "BTF_STORE_OUTAGE_BUDGET_S", default_value_t = 300.0)]
    pub store_outage_budget_s: f64,
}

#[derive(Args, Debug)]
pub struct SubmitArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// The measured images: archive path on the coordinator's machine, or an object-store
    /// URL of an archive zip (s3://bucket/key.zip).
    #[arg(long, short)]
    pub input: String,
    /// Plan JSON (read here, sent inline). Without it the coordinator plans from --slices,
    /// or from slices cut out of the input (a full archive).
    #[arg(long, short)]
    pub plan: Option<PathBuf>,
    /// Slice archive (path on the coordinator's machine) to plan from.
    #[arg(long)]
    pub slices: Option<String>,
    /// Planner when the coordinator plans: hybrid, paper, adaptive (every round measured by
    /// the input's images, so the input must hold them), uniform or all.
    #[arg(long, default_value = "hybrid")]
    pub planner: String,
    /// Pairs the coordinator's plan should hold (about).
    #[arg(long)]
    pub target_samples: Option<u32>,
    /// Output store URL for this job (path, file://, or s3://bucket/prefix).
    #[arg(long, short)]
    pub output: String,
    #[command(flatten)]
    pub interp: InterpolationArgs,
    /// Job id (default: generated).
    #[arg(long)]
    pub job_id: Option<String>,
    /// Attempts per tile before the job fails.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: u32,
    /// Compression of the tile EXRs: rle (fast), zip (29 % smaller, 4.7× slower to encode)
    /// or none.
    #[arg(long, default_value = "rle", value_parser = tile_compression_parser())]
    pub tile_compression: btfstore::tile_output::TileCompression,
    /// Replace an earlier job's reconstruction at --output (its objects are removed once this
    /// job's manifest is written), and write beside files this tool did not write (they are
    /// never removed). Without it such an output is refused and nothing is changed.
    #[arg(long)]
    pub overwrite: bool,
    /// Return after submitting instead of following the job.
    #[arg(long)]
    pub no_wait: bool,
    /// Do not estimate the job's error at ingest (the manifest then has no estimated_rmse);
    /// saves decoding the planned images once more (--interpolation auto estimates anyway:
    /// it chooses by the estimates).
    #[arg(long)]
    pub no_estimate: bool,
    /// Print the final status as one JSON line.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// One job (default: all).
    #[arg(long)]
    pub job: Option<String>,
    /// JSON output.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct CancelArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// The job to cancel (its id, as `submit` printed it).
    #[arg(long)]
    pub job: String,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The job's output store URL (as given to `btf submit --output`).
    #[arg(long)]
    pub from: String,
    /// Output archive: a .zip (an EXR zip, or with --form jpeg-zip a JPEG zip) or a folder
    /// (EXR folder).
    #[arg(long, short)]
    pub output: PathBuf,
    /// The archive form (default: from the output's name: .zip → exr-zip, else exr-folder).
    #[arg(long, value_enum)]
    pub form: Option<OutputForm>,
    /// Exposure of --form jpeg-zip (default: 0.92 / 99.5th percentile of the values).
    #[arg(long)]
    pub exposure: Option<f32>,
    /// Memory for the output BTF, in GiB: it is assembled in memory up to half of this, and a
    /// larger one streams through a file on disk beside the output (any size runs).
    #[arg(long, default_value_t = 1.0)]
    pub max_memory_gib: f64,
    /// Compression of the output EXRs: zip (smallest), rle (fast) or none (fastest, largest).
    #[arg(long, default_value = "zip", value_parser = tile_compression_parser())]
    pub compression: btfio::codec::ExrCompression,
}

pub use btfeval::output::OutputForm;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Archive to write (a .zip file, or a folder for exr-folder).
    #[arg(long, short)]
    pub output: PathBuf,
    #[command(flatten)]
    pub material: MaterialArgs,
    #[arg(long, value_enum, default_value_t = OutputForm::ExrZip)]
    pub form: OutputForm,
    /// Exposure for JPEG output; default: 0.92 / (99.5th percentile), as the shared data.
    #[arg(long)]
    pub exposure: Option<f32>,
    /// Write only the pairs of this plan (JSON, as `btf plan` writes): the
    /// archive a rig leaves after measuring it, which `reconstruct`,
    /// `estimate`, `render` and `submit` read. Makes archive-scale inputs
    /// without rendering every pair.
    #[arg(long, value_name = "PLAN")]
    pub only_plan: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
pub struct MaterialArgs {
    /// Image size in pixels (one seamless period).
    #[arg(long, default_value_t = 32)]
    pub size: usize,
    /// Seed of the procedural relief and colours.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Built-in material: default (glossy metal on the relief tops, rough dielectric
    /// between), sharp (lacquer-like clear coat, GGX α 0.03), broad (α 0.35 / 0.7),
    /// anisotropic (brushed: α 0.05 along x, 0.30 across), diffuse (matte, deep relief).
    #[arg(long, value_enum, default_value_t = SynthPreset::Default)]
    pub material: SynthPreset,
    /// GGX roughness of the glossy part (or of the coat, for `sharp`), overriding the preset's.
    #[arg(long)]
    pub roughness: Option<f64>,
    /// Relief height (peak to peak, in periods), overriding the preset's; deeper = more shadowing.
    #[arg(long)]
    pub relief: Option<f64>,
    /// Roughness across x / along x of the glossy highlight (1 = isotropic), overriding the preset's.
    #[arg(long)]
    pub anisotropy: Option<f64>,
    /// Direction layout as elevation rings "θ:count,…" (e.g. "0:1,20:8,45:16,70:20");
    /// default: UBO2003 (81 directions). Non-UBO2003 archives carry a layout.json.
    #[arg(long)]
    pub rings: Option<String>,
}

impl MaterialArgs {
    /// The material as the library takes it.
    pub fn spec(&self) -> btfeval::MaterialSpec {
        btfeval::MaterialSpec {
            size: self.size,
            seed: self.seed,
            material: self.material,
            roughness: self.roughness,
            relief: self.relief,
            anisotropy: self.anisotropy,
            rings: self.rings.clone(),
        }
    }
}

impl Default for MaterialArgs {
    /// The defaults of the command line: the default material, 32 px, seed 1, UBO2003.
    fn default() -> Self {
        Self {
            size: 32,
            seed: 1,
            rings: None,
            material: SynthPreset::Default,
            roughness: None,
            relief: None,
            anisotropy: None,
        }
    }
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum Strategy {
    /// Material-based (default): the paper's slice analysis sets the sample count and finds
    /// sharp highlights; placement = specular neighbourhoods + lattice + greedy on the
    /// approximate ABRDF.
    Hybrid,
    /// The paper's method as published: slice candidates, τ1/τ2 filtering, border,
    /// Robinson–Ren refinement.
    Paper,
    /// The hybrid's analysis, measured in rounds: each round is placed with what the
    /// earlier rounds measured (trust in the slice model, then where the measurements'
    /// cubic, linear and natural-neighbour interpolations disagree). See --measured.
    Adaptive,
    /// A regular lattice on the HU image plus the 40 border samples.
    Uniform,
    /// For a learned basis (--basis, default the built-in): the border, the pairs that pin
    /// the basis fit down best (pivoted QR on the basis), then a lattice fill.
    Basis,
    /// Every pair (reconstruction returns the input exactly).
    All,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// A full archive: the slices are cut out of its mean ABRDF (simulated measurement),
    /// and with --verbose the plan is judged on it against a lattice and a ceiling.
    #[arg(long, short, conflicts_with = "slices")]
    pub input: Option<PathBuf>,
    /// A slice archive (measured slice images, named as `btf slice-directions` lists).
    #[arg(long)]
    pub slices: Option<PathBuf>,
    /// Layout to plan for when the layout does not come from --input.
    #[arg(long, default_value = "ubo2003")]
    pub layout: String,
    #[arg(long, value_enum, default_value_t = Strategy::Hybrid)]
    pub strategy: Strategy,
    /// About how many pairs the plan should hold (scales τ1 and τ2 for `paper`; the budget
    /// for `hybrid`; required for `uniform`, default 1500 there).
    #[arg(long, alias = "samples")]
    pub target_samples: Option<usize>,
    /// τ1: minimum angular distance between redundant samples, degrees.
    #[arg(long, default_value_t = 15.0)]
    pub tau1: f64,
    /// τ2: minimum reflectance difference between redundant samples, of 255 (of the
    /// approximate ABRDF's dynamic range).
    #[arg(long, default_value_t = 5.0)]
    pub tau2: f64,
    /// Robinson–Ren refinement: trial positions per sample (0 = no refinement).
    #[arg(long, default_value_t = 10)]
    pub refine_m: usize,
    /// Hybrid: share of the budget left after the border and the priors that is laid out
    /// as a lattice where the slices' contrast does not fully trust their model (raised
    /// towards 1 when the model carries little; adaptive: of round 0).
    #[arg(long, default_value_t = 0.5)]
    pub lattice_fraction: f64,
    /// Hybrid and adaptive: the same share where the slices' contrast fully trusts their
    /// product model (0.35 measured better there; 0.5 = the planner before 2026-12-18).
    #[arg(long, default_value_t = 0.35)]
    pub trusted_lattice_fraction: f64,
    /// Hybrid (not `--scene`): where the slices give the greedy no share (the plan is the
    /// border, the priors and a lattice), lay the lattice farthest-point first or as the
    /// uniform plan's regular lattice, whichever interpolates the slices' product model
    /// better; `false` = always farthest-point (the planner before 2026-12-18)
    #[arg(long, default_value_t = true, default_missing_value = "true", num_args = 0..=1, action = clap::ArgAction::Set)]
    pub lattice_choice: bool,
    /// Hybrid and adaptive: at most this share of the budget goes to the physical priors
    /// (mirror / retro-reflection neighbourhoods sized from the slices' peak widths); 0 = none.
    #[arg(long, default_value_t = 0.6)]
    pub prior_share: f64,
    /// Hybrid and adaptive (not `--scene`): the model of the ABRDF the greedy places on:
    /// `auto` (the slices' product model together with the microfacet lobe fitted to the
    /// slices where the lobe explains them, else the product model alone), `lobe` (the
    /// fitted lobe alone), or `slices` (the product model alone, as before the fit).
    #[arg(long, default_value = "auto", value_parser = ["auto", "lobe", "slices"])]
    pub greedy_model: String,
    /// Hybrid (not `--scene`): what takes the greedy's share where the slices' contrast does
    /// not trust their product model (e.g. a highlight off both slice lines): `basis` (the
    /// built-in learned basis fitted to the slices, as far as the product model shows
    /// structure a lattice misses; learned and cached on first use) or `lattice` (as before).
    /// Adaptive with `--adaptive-model basis`: with `basis`, round 0's lattice shrinks from
    /// --lattice-fraction towards --trusted-lattice-fraction by that basis's share.
    #[arg(long, default_value = "basis", value_parser = ["basis", "lattice"])]
    pub low_contrast_model: String,
    /// Hybrid: cap on any elevation-pair block's sample density, in multiples of a uniform
    /// plan's (0 = no cap).
    #[arg(long, default_value_t = 1.5)]
    pub max_block_density: f64,
    /// What the reconstruction is for: none (every direction pair alike), sphere (the
    /// four-light sphere renders of `simulate`/`render`, SPEC §9) or a CSV file of
    /// configurations `theta_i,phi_i,theta_v,phi_v[,weight]` (degrees, local frame).
    /// With a scene the hybrid planner places samples where the scene looks.
    #[arg(long, default_value = "none")]
    pub scene: String,
    /// Hybrid with a scene: share of the budget laid out as a lattice over all pairs
    /// (the rest of the BTF stays reconstructible); the rest goes where the scene looks.
    #[arg(long, default_value_t = 0.25)]
    pub scene_lattice_fraction: f64,
    /// Adaptive with --slices: an archive (zip or folder, UBO naming) of the images measured
    /// so far; the plan then continues with the next round. Without it the plan is round 0.
    #[arg(long)]
    pub measured: Option<PathBuf>,
    /// Adaptive: rounds after round 1 (default 4; 10 with --target-rmse/--target-psnr, so
    /// that measuring stops closer to the target).
    #[arg(long)]
    pub adaptive_rounds: Option<usize>,
    /// Adaptive: stop measuring once the per-pixel RMSE of the unmeasured pairs estimated from
    /// the measured images (as `btf estimate` reports it, linear units, --interpolation) is at
    /// most 0.8 × this (the estimate's safety margin); --target-samples (default 30 % of the
    /// pairs) is then the cap.
    #[arg(long, conflicts_with = "target_psnr")]
    pub target_rmse: Option<f64>,
    /// Adaptive: --target-rmse as a PSNR in dB with peak 1 (RMSE = 10^(−PSNR/20)).
    #[arg(long)]
    pub target_psnr: Option<f64>,
    /// Also measure this many validation pairs, drawn at random (stratified over the layout)
    /// from the pairs the plan leaves unmeasured. `btf estimate` (and every estimate
    /// `reconstruct`, `simulate` and the cluster print) then predicts them from the other
    /// pairs, which measures the error of the unmeasured pairs without the bias of holding
    /// out planned ones; the reconstruction uses them as measured pairs. They come on top of
    /// the plan's count: give --target-samples N−K to keep N in all. With --strategy adaptive
    /// --slices only once every round is measured.
    #[arg(long, default_value_t = 0)]
    pub validation_pairs: usize,
    /// Seed of the validation pairs' draw.
    #[arg(long, default_value_t = 1, requires = "validation_pairs")]
    pub validation_seed: u64,
    /// Adaptive: write the directions of the round still to measure as CSV
    /// (theta_i,phi_i,theta_v,phi_v, degrees).
    #[arg(long)]
    pub next_round: Option<PathBuf>,
    /// Interpolation the plan is placed for (hybrid) and judged with first (--verbose).
    #[arg(long, default_value = "cubic", value_parser = interpolation_parser(false))]
    pub interpolation: String,
    /// Basis file for --strategy basis, for the adaptive rounds of --adaptive-model basis and
    /// for the fit to low-contrast slices (hybrid, and adaptive round 0; default: the built-in basis).
    #[arg(long)]
    pub basis: Option<PathBuf>,
    /// Adaptive: what the rounds after round 0 place on: `basis` (a learned basis refitted
    /// to everything measured so far each round, beside the slices' models, each weighted by
    /// its error on the measured pairs) or `committee` (the slices' models × trust, then the
    /// disagreement of cubic, linear and natural-neighbour interpolations; as before the
    /// basis rounds).
    #[arg(long, default_value = "basis", value_parser = ["basis", "committee"])]
    pub adaptive_model: String,
    /// --strategy basis: pivoted-QR pairs (the rest of the budget is a lattice fill).
    #[arg(long, default_value_t = 64)]
    pub basis_pivots: usize,
    /// --strategy basis with slices (--input or --slices): at most this share of the budget
    /// goes to the mirror / retro-reflection neighbourhoods the slices show, before the pivots
    /// (default none: at 0.15 it helped on 16 and hurt on 12 of 39 measured cells,
    /// docs/results/2026-12-16-basis.md).
    #[arg(long, default_value_t = planner::basis::design::DEFAULT_PRIOR_SHARE)]
    pub basis_prior_share: f64,
    /// Plan file to write.
    #[arg(long, short)]
    pub output: PathBuf,
    /// What --output holds: json (the plan `reconstruct` and `submit` read, with each
    /// pair's directions) or csv (the list a rig measures: one row per pair,
    /// index,light_index,view_index,theta_i,phi_i,theta_v,phi_v,image_name in degrees).
    /// Plans are deterministic: the same command with the other format gives the same pairs.
    #[arg(long, value_enum, default_value_t = ListFormat::Json)]
    pub format: ListFormat,
    /// Image file extension of the CSV's image names (jpg as the UBO2003 archives, or exr).
    #[arg(long, default_value = "jpg")]
    pub image_ext: String,
    /// Also write the planner's report (step timings, counts, quality) as JSON.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum ListFormat {
    Csv,
    Json,
}

#[derive(Args, Debug)]
pub struct SliceArchiveArgs {
    /// A full archive (every pair the cut needs: the ring directions around the slices).
    #[arg(long, short)]
    pub input: PathBuf,
    /// The slice archive to write (a zip of half-float EXRs named as `slice-directions` lists).
    #[arg(long, short)]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct SliceDirectionsArgs {
    #[arg(long, value_enum, default_value_t = ListFormat::Csv)]
    pub format: ListFormat,
}

#[derive(Args, Debug, Clone)]
pub struct InterpolationArgs {
    /// cubic (= cubic-local: Clough–Tocher C1 with least-squares vertex gradients, one sparse
    /// operator), cubic-global (Clough–Tocher with scipy's global gradients, solved exactly),
    /// linear (barycentric), natural (Sibson natural neighbour), basis (a learned basis
    /// fitted per pixel, see --basis) or basis+residual (the basis plus a linear
    /// interpolation of its residual); for `reconstruct`, `render --plan`, `simulate`, `demo`
    /// and `submit` (the coordinator chooses at ingest) also auto: the one of
    /// linear, natural, cubic-local, basis and basis+residual by the errors estimated from the
    /// planned images (as `btf estimate` reports it): on a hybrid or adaptive plan the
    /// interpolation it was placed for unless another is estimated lower in 95 % of the
    /// bootstrap resamples; else the lowest estimate; a basis where it is estimated at most 0.8×
    /// the lowest interpolation. Default auto: 0.4–1.6 dB better than cubic-local on average
    /// on nine of ten materials, 0.03 dB worse on the diffuse one, worst cell 0.22 dB
    /// (docs/results/2026-12-18-auto-default.md); `cubic` for the fixed Clough–Tocher.
    #[arg(long, default_value = "auto", value_parser = interpolation_parser(true))]
    pub interpolation: String,
    /// Targets outside the samples' convex hull: error, or nearest (copy the nearest sample).
    #[arg(long, default_value = "error", value_parser = outside_parser())]
    pub outside: planner::OutsideHull,
    /// Clamp reconstructed values to the pixel's sample range (sample-range), to the range of
    /// the samples of each target's own triangle (local: shape-preserving next to sharp peaks),
    /// or keep them (none); non-negative only removes negative values (the basis
    /// reconstructions' clamp). Default local: it never measured worse than sample-range
    /// (docs/results/2026-12-15-planner-priors.md).
    #[arg(long, default_value = "local", value_parser = clamp_parser())]
    pub clamp: planner::ValueClamp,
    /// Tile size in pixels (tiles are the unit of work). Default: 64 in a single process; on a
    /// cluster (`--workers`, `submit`) the largest power of two up to 64 whose output
    /// (pixels × pairs × 12 B) fits 128 MiB — 32 px for 6561 pairs, 16 px for 22801 — so a
    /// worker's memory stays bounded whatever the layout.
    #[arg(long)]
    pub tile: Option<usize>,
    /// Memory for whole BTFs, in GiB. `reconstruct` (default 1) holds its output in memory up
    /// to half of this and streams a larger one through a file on disk beside the output, so
    /// any size runs; `render`, `simulate` and `demo` (default 12) refuse a larger BTF.
    #[arg(long)]
    pub max_memory_gib: Option<f64>,
    /// Basis file (`btf basis learn`) for --interpolation basis / basis+residual (and
    /// auto); default: the built-in basis (learned from procedural materials on first use,
    /// then cached).
    #[arg(long)]
    pub basis: Option<PathBuf>,
    /// When auto also considers the basis reconstructions: material-plans (plans placed for
    /// the material: basis, hybrid, adaptive, paper; on a sparse lattice the basis mispredicts
    /// unseen highlights and its estimate cannot tell), always, or never. A basis is chosen
    /// only when its estimate is at most 0.8× the best interpolation's.
    #[arg(long, value_enum, default_value_t = AutoBasis::MaterialPlans)]
    pub auto_basis: AutoBasis,
    /// Basis vectors the fit uses (default: chosen by cross-validation over the measured
    /// pairs among 8–128).
    #[arg(long)]
    pub basis_rank: Option<usize>,
    /// Relative ridge weight of the basis fit (default: chosen by cross-validation among
    /// 1e-5–1e-1).
    #[arg(long)]
    pub basis_ridge: Option<f64>,
}

#[derive(Args, Debug)]
pub struct ReconstructArgs {
    /// Archive with (at least) the planned images: UBO2003 JPEG zip, EXR zip or EXR folder.
    #[arg(long, short)]
    pub input: PathBuf,
    /// Plan JSON: {"layout": "ubo2003", "pairs": [[light, view], ...]}.
    #[arg(long, short)]
    pub plan: PathBuf,
    /// Output archive, one image per pair in UBO naming: a folder of half-float EXRs, or a
    /// .zip (an EXR zip; with --form jpeg-zip a JPEG zip, as the UBO2003 archives).
    #[arg(long, short)]
    pub output: PathBuf,
    /// The archive form (default: from the output's name: .zip → exr-zip, else exr-folder).
    #[arg(long, value_enum)]
    pub form: Option<OutputForm>,
    /// Exposure of --form jpeg-zip (default: 0.92 / 99.5th percentile of the values).
    #[arg(long)]
    pub exposure: Option<f32>,
    #[command(flatten)]
    pub interp: InterpolationArgs,
    /// A full archive to compare the reconstruction with (prints RMSE and PSNR).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Reconstruct on an embedded cluster: a coordinator and N gRPC workers in this process
    /// (tiles through object storage, as on a real cluster). 0: single process, no cluster.
    #[arg(long, default_value_t = 0)]
    pub workers: usize,
    /// Object store for the embedded cluster's tiles (default: a temporary folder).
    #[arg(long)]
    pub store: Option<String>,
    /// Compression of the cluster's tile EXRs: rle (fast), zip (29 % smaller, 4.7× slower
    /// to encode) or none (--compression, when given, sets it too).
    #[arg(long, default_value = "rle", value_parser = tile_compression_parser())]
    pub tile_compression: btfstore::tile_output::TileCompression,
    /// Compression of every EXR written: the output archive's (default zip) and, with
    /// --workers, the cluster's tiles (default rle): rle (fast), zip (smallest) or none
    /// (fastest, largest).
    #[arg(long, value_parser = tile_compression_parser())]
    pub compression: Option<btfio::codec::ExrCompression>,
    /// Skip the error estimate printed after the reconstruction (cross-validated from the
    /// planned images; about a second); `--interpolation auto` (the default) estimates anyway.
    #[arg(long)]
    pub no_estimate: bool,
    /// Print one JSON object as the last line of stdout (interpolation, estimate, timings,
    /// output, and with --reference the error); the text lines go to stderr.
    #[arg(long)]
    pub json: bool,
    /// How an output over half of --max-memory-gib is streamed: bands (every pixel's planned
    /// samples in memory, the output computed and written a band of views at a time), file
    /// (through a file on disk beside the output), or auto (bands when the samples and one
    /// view fit in --max-memory-gib, the form is fixed in advance (EXR, or JPEG with --exposure),
    /// there is no --reference and the interpolation is
    /// not cubic-global, whose gradient solve would repeat per band; else file).
    /// The files written are the same.
    #[arg(long, value_enum, default_value_t = StreamVia::Auto)]
    pub stream_via: StreamVia,
}

/// How `reconstruct` streams an output larger than memory.
#[derive(Copy, Clone, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StreamVia {
    /// Bands where they fit, else a file.
    Auto,
    /// A band of views at a time from the planned samples in memory.
    Bands,
    /// Through a file on disk.
    File,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Full archive, or (with --plan) an archive holding the planned images.
    #[arg(long, short)]
    pub input: PathBuf,
    /// Render directly from the plan's samples: only the operator rows and texels the scene
    /// touches are evaluated, never the full BTF.
    #[arg(long, short)]
    pub plan: Option<PathBuf>,
    /// Output folder for render-{left,right,top,bottom}.png.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Image size in pixels.
    #[arg(long, default_value_t = 256)]
    pub size: usize,
    /// Exposure (default: 1 for 8-bit input, else 0.92 / 99.5th percentile of the renders).
    #[arg(long)]
    pub exposure: Option<f64>,
    #[command(flatten)]
    pub interp: InterpolationArgs,
}

/// The scene of the commands that score renders (`simulate`, `sweep`).
#[derive(Args, Debug, Clone)]
pub struct ScoredSceneArgs {
    /// Scene the planner (hybrid) and uniform-scene plan for: sphere (default: the
    /// renders this command scores), none (every pair alike) or a configuration CSV
    /// (see `btf plan --scene`).
    #[arg(long, default_value = "sphere")]
    pub scene: String,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Full archive (default: the synthetic material).
    #[arg(long, short)]
    pub input: Option<PathBuf>,
    #[command(flatten)]
    pub material: MaterialArgs,
    #[arg(long, value_enum, default_value_t = SimStrategy::Hybrid)]
    pub strategy: SimStrategy,
    /// Pairs in the plan (default: the planner's choice; 1500 for uniform and random).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Seed of the random strategy.
    #[arg(long, default_value_t = 1)]
    pub random_seed: u64,
    /// Evaluate this plan file instead of planning (overrides --strategy).
    #[arg(long)]
    pub plan: Option<PathBuf>,
    #[command(flatten)]
    pub scene: ScoredSceneArgs,
    #[command(flatten)]
    pub interp: InterpolationArgs,
    /// Render size in pixels.
    #[arg(long, default_value_t = 128)]
    pub render_size: usize,
    /// Write PNGs (renders, differences ×10, sampling pattern, mean ABRDFs) and report.json here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Print the results as one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct EstimateArgs {
    /// Archive holding (at least) the planned images.
    #[arg(long, short)]
    pub input: PathBuf,
    /// The plan (JSON) the images were measured for.
    #[arg(long, short)]
    pub plan: PathBuf,
    /// Interpolation to estimate, or auto: estimate linear, natural, cubic-local, basis
    /// and basis+residual and report auto's choice (see `reconstruct --interpolation`).
    #[arg(long, default_value = "auto", value_parser = interpolation_parser(true))]
    pub interpolation: String,
    /// Basis file for the basis reconstructions (default: the built-in basis).
    #[arg(long)]
    pub basis: Option<PathBuf>,
    /// When auto also estimates the basis reconstructions (as for `reconstruct`).
    #[arg(long, value_enum, default_value_t = AutoBasis::MaterialPlans)]
    pub auto_basis: AutoBasis,
    /// Clamp of the reconstruction being estimated.
    #[arg(long, default_value = "local", value_parser = clamp_parser())]
    pub clamp: planner::ValueClamp,
    /// Cross-validation folds (groups of measured pairs held out in turn).
    #[arg(long, default_value_t = 10)]
    pub folds: usize,
    /// At most this many pixels are predicted (an even subsample of a central crop of at
    /// most 64×64 px).
    #[arg(long, default_value_t = 1024)]
    pub max_pixels: usize,
    /// Print one JSON object on the last line of stdout (logs go to stderr).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The reference image (8-bit PNG, e.g. a render).
    pub a: PathBuf,
    /// The image compared with it (8-bit PNG of the same size).
    pub b: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// A BTF archive (UBO2003 JPEG zip, EXR zip or folder, UBO2014 `.btf`).
    pub archive: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Working folder for the synthetic archive, plan and reconstruction.
    #[arg(long, default_value = "btf-demo")]
    pub workdir: PathBuf,
    #[command(flatten)]
    pub material: MaterialArgs,
    /// How to plan (as `btf plan --strategy`): hybrid (default), paper, adaptive,
    /// uniform, basis or all.
    #[arg(long, value_enum, default_value_t = Strategy::Hybrid)]
    pub strategy: Strategy,
    /// Pairs in the plan (default: as many as the planner finds the material needs; 1500 for uniform).
    #[arg(long)]
    pub samples: Option<usize>,
    #[command(flatten)]
    pub interp: InterpolationArgs,
    /// Print the summary as one JSON line.
    #[arg(long)]
    pub json: bool,
    /// Reconstruct on an embedded cluster of N gRPC workers (tiles through an object store
    /// in the working folder); 0: single process.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Full archive to benchmark on (default: the synthetic material).
    #[arg(long)]
    pub input: Option<PathBuf>,
    #[command(flatten)]
    pub material: MaterialArgs,
    /// Pairs in the plan.
    #[arg(long, default_value_t = 1500)]
    pub samples: usize,
    /// The plan: uniform (a lattice) or basis (pivoted QR on the basis, then a lattice fill).
    #[arg(long, default_value = "uniform")]
    pub strategy: String,
    /// Basis file for basis, basis+residual and --strategy basis (default: the built-in basis).
    #[arg(long)]
    pub basis: Option<PathBuf>,
    /// Basis vectors of the fit (default: chosen by cross-validation).
    #[arg(long)]
    pub basis_rank: Option<usize>,
    /// Interpolations to measure, comma-separated (also basis, basis+residual).
    #[arg(long, default_value = "linear,natural,cubic-local,cubic-global")]
    pub interpolations: String,
    /// Repeat each kernel run until at least this many seconds have passed.
    #[arg(long, default_value_t = 1.0)]
    pub min_seconds: f64,
    /// Python with numpy + scipy for the reference timing (default: .venv/bin/python if present).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Pixels given to scipy (it is slow; its rate is per pixel).
    #[arg(long, default_value_t = 64)]
    pub scipy_pixels: usize,
    /// Skip the scipy reference.
    #[arg(long)]
    pub no_scipy: bool,
    /// Print the results as one JSON line at the end.
    #[arg(long)]
    pub json: bool,
    /// Instead of the kernels: time every step a lab runs (synth unless --input, plan,
    /// reconstruct in one process and with --workers, export), each as its own process
    /// with its peak RSS, beside the time this disk takes to write the same bytes.
    #[arg(long)]
    pub end_to_end: bool,
    /// --end-to-end: EXR compressions to measure, comma-separated (rle, zip, none).
    #[arg(long, default_value = "zip,none")]
    pub compressions: String,
    /// --end-to-end: embedded workers of the cluster step.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// --end-to-end: folder for the input, plan and outputs (default:
    /// `target/bench-end-to-end-<size>`).
    #[arg(long)]
    pub workdir: Option<PathBuf>,
    /// --end-to-end: keep the outputs (they are deleted once compared).
    #[arg(long)]
    pub keep: bool,
}

#[derive(Subcommand, Debug)]
pub enum BasisCommand {
    /// Learn a basis from full archives (every pixel and channel of each is one library
    /// ABRDF): the leading right singular vectors of the unit-normalised ABRDFs.
    Learn(BasisLearnArgs),
    /// Write the built-in basis (learned from twelve procedural materials) to a file.
    Builtin(BasisBuiltinArgs),
    /// Describe a basis file: layout, vectors, captured energy, provenance.
    Info(BasisInfoArgs),
}

#[derive(Args, Debug)]
pub struct BasisLearnArgs {
    /// Full archives (all pairs present, one layout), any format `btf` reads.
    #[arg(long, short, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Basis vectors to keep.
    #[arg(long, default_value_t = 128)]
    pub k: usize,
    /// At most this many pixels per archive (an even subsample).
    #[arg(long, default_value_t = 1024)]
    pub max_pixels: usize,
    /// Seed of the randomised SVD.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Basis file to write (.btfbasis).
    #[arg(long, short)]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct BasisBuiltinArgs {
    /// Layout: ubo2003, or elevation rings "θ:count,…".
    #[arg(long, default_value = "ubo2003")]
    pub layout: String,
    #[arg(long, short)]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct BasisInfoArgs {
    pub basis: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// `--interpolation`: one of the reconstructions' names (and `auto` where
/// `with_auto`); clap refuses anything else (exit 2) and lists them in `--help`.
pub fn interpolation_parser(with_auto: bool) -> clap::builder::PossibleValuesParser {
    let mut names: Vec<&'static str> = planner::Interpolation::ALL_NAMES
        .iter()
        .chain(planner::Interpolation::BASIS_NAMES)
        .copied()
        .collect();
    if with_auto {
        names.push("auto");
    }
    clap::builder::PossibleValuesParser::new(names)
}

fn outside_parser() -> impl clap::builder::TypedValueParser<Value = planner::OutsideHull> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(planner::OutsideHull::NAMES)
        .map(|s| s.parse::<planner::OutsideHull>().expect("a listed name parses"))
}

fn clamp_parser() -> impl clap::builder::TypedValueParser<Value = planner::ValueClamp> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(planner::ValueClamp::NAMES)
        .map(|s| s.parse::<planner::ValueClamp>().expect("a listed name parses"))
}

fn tile_compression_parser() -> impl clap::builder::TypedValueParser<Value = btfstore::tile_output::TileCompression> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(btfstore::tile_output::TileCompression::NAMES).map(|s| {
        s.parse::<btfstore::tile_output::TileCompression>()
            .expect("a listed name parses")
    })
}
