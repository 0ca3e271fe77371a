//! Command-line arguments (clap derive).

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "dafc",
    version,
    about = "Compile DAFStereoNets stereo networks to ONNX and run them on CPU"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the 19 variants with their settings and parameter counts.
    List,
    /// Export a variant to ONNX.
    Export(ExportArgs),
    /// Show a model's inputs, outputs, ops, custom-op attributes and metadata.
    Inspect(InspectArgs),
    /// Run a model: a stereo pair to a disparity map, or any model on .npy inputs.
    Run(RunArgs),
    /// Run a stereo model over many pairs (a list file, or the matching files of two folders),
    /// write every disparity map and score them against ground truths (EPE, >1/2/3 px, D1).
    Eval(EvalArgs),
    /// Run a model on tract, on onnxruntime with dafc's kernels and on onnxruntime with function
    /// bodies only, and compare them (and an expected output).
    Check(CheckArgs),
    /// Time a model: warm-up, median and p90, peak memory, and with --profile the time by op
    /// type.
    Bench(BenchArgs),
    /// Write a model with dafc's load-time rewrites applied (the 3×3×3 convolutions as
    /// Winograd convolutions), for onnxruntime hosts that load libdafc_ort.so. `run`, `bench`
    /// and `check` do this by themselves at load.
    Optimize(OptimizeArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum PrecisionArg {
    Fp32,
    Fp16,
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum RuntimeArg {
    Tract,
    Ort,
}

/// Where and how a model runs (`run`, `eval`, `bench`).
#[derive(Debug, Args)]
pub struct SessionArgs {
    #[arg(long, value_enum, default_value_t = RuntimeArg::Tract)]
    pub runtime: RuntimeArg,
    /// Threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run the model as the file says: no load-time rewrites (3×3×3 convolutions on dafc's
    /// Winograd kernel, transposed convolutions on its polyphase kernel), e.g. to compare.
    #[arg(long)]
    pub no_rewrite: bool,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Variant name, e.g. `psmnet-sga` (see `dafc list`).
    pub variant: String,
    /// Trained weights: a PyTorch checkpoint (.pth/.tar/.pt, zip or legacy) or .safetensors.
    /// Without it, deterministic synthetic weights are used (and the model says so).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Fill parameters missing from --weights with synthetic values instead of failing.
    #[arg(long)]
    pub allow_missing: bool,
    #[arg(long, conflicts_with = "dynamic")]
    pub height: Option<usize>,
    #[arg(long, conflicts_with = "dynamic")]
    pub width: Option<usize>,
    /// Symbolic N, H and W (the size rule is checked at run time).
    #[arg(long)]
    pub dynamic: bool,
    /// Maximum disparity (default 192, as the paper's runs).
    #[arg(long, default_value_t = 192)]
    pub max_disp: usize,
    /// SABF spatial sigma (window 2·int(3σ+1)+1).
    #[arg(long, default_value_t = 0.5)]
    pub sigma_s: f32,
    /// SABF range sigma.
    #[arg(long, default_value_t = 0.1)]
    pub sigma_r: f32,
    /// DFN/PAC kernel size.
    #[arg(long, default_value_t = 5)]
    pub kernel_size: usize,
    /// SABF/DFN/PAC dilation.
    #[arg(long, default_value_t = 2)]
    pub dilation: usize,
    /// fp16 = float16 storage, float32 compute. Modules the variant is known to be sensitive to
    /// stay float32 (see `--keep-fp32`).
    #[arg(long, value_enum, default_value_t = PrecisionArg::Fp32)]
    pub precision: PrecisionArg,
    /// With fp16: comma-separated module prefixes kept in float32 (e.g. `sga_costAgg,dres`), or
    /// `none` to store every parameter in fp16. Default: the variant's own list (psmnet-sga and
    /// gcnet-sga keep their cost aggregation; the others none).
    #[arg(long, value_name = "PREFIXES")]
    pub keep_fp32: Option<String>,
    /// Leave out the custom ops' function bodies (the model then needs dafc's kernels).
    #[arg(long)]
    pub no_functions: bool,
    /// Keep BatchNormalization nodes instead of folding them into the convolutions.
    #[arg(long)]
    pub no_fold_bn: bool,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    pub model: PathBuf,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    pub model: PathBuf,
    /// Left image (PNG); with --right, runs the stereo pipeline.
    #[arg(long, requires = "right")]
    pub left: Option<PathBuf>,
    #[arg(long, requires = "left")]
    pub right: Option<PathBuf>,
    /// Disparity output: .pfm, .npy, or .png (KITTI's 16-bit format: disparity · 256, 0 = none)
    /// (stereo mode).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Colour PNG of the disparity (stereo mode).
    #[arg(long)]
    pub color: Option<PathBuf>,
    /// Ground-truth disparity of the left image (.pfm, .npy, or KITTI .png; ∞, NaN or 0 = no
    /// value): print the end-point error, the >1/2/3 px error rates and KITTI's D1 (stereo mode).
    #[arg(long, requires = "left")]
    pub gt: Option<PathBuf>,
    /// Generic mode: NAME=FILE.npy for each graph input.
    #[arg(long = "input", value_name = "NAME=FILE.npy", conflicts_with_all = ["left", "right"])]
    pub inputs: Vec<String>,
    /// Generic mode: write DIR/<output>.npy for every graph output.
    #[arg(long)]
    pub output_dir: Option<PathBuf>,
    #[command(flatten)]
    pub session: SessionArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum DispFormatArg {
    /// KITTI's 16-bit PNG (disparity · 256, 0 = no value)
    Png,
    /// Middlebury's float PFM
    Pfm,
    /// float32 [H,W] .npy
    Npy,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    pub model: PathBuf,
    /// A text file with one pair per line, `LEFT RIGHT [GT]` (paths relative to the file's
    /// folder, separated by white space; `#` starts a comment).
    #[arg(long, conflicts_with_all = ["left_dir", "right_dir", "gt_dir"], required_unless_present = "left_dir")]
    pub pairs: Option<PathBuf>,
    /// Every .png in this folder is a left image, paired by file name with --right-dir (and
    /// --gt-dir), e.g. KITTI's image_2.
    #[arg(long, requires = "right_dir")]
    pub left_dir: Option<PathBuf>,
    /// The right images, with the left images' file names (e.g. KITTI's image_3).
    #[arg(long, requires = "left_dir")]
    pub right_dir: Option<PathBuf>,
    /// The ground truths, with the left images' file names (e.g. KITTI's disp_occ_0).
    #[arg(long, requires = "left_dir")]
    pub gt_dir: Option<PathBuf>,
    /// Write each pair's disparity map into this folder, named after its left image.
    #[arg(long)]
    pub output_dir: Option<PathBuf>,
    /// The file format of those maps.
    #[arg(long, value_enum, default_value_t = DispFormatArg::Png, requires = "output_dir")]
    pub format: DispFormatArg,
    /// Also write one CSV row per pair (name, files, sizes, seconds, pixels with a value, EPE,
    /// >1/2/3 px, D1; empty figures without a ground truth), as each pair finishes.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub session: SessionArgs,
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    pub model: PathBuf,
    /// NAME=FILE.npy for each graph input (default: the stereo fixture-like random inputs).
    #[arg(long = "input", value_name = "NAME=FILE.npy")]
    pub inputs: Vec<String>,
    /// Expected first output (.npy, or .pfm for a disparity map).
    #[arg(long)]
    pub expect: Option<PathBuf>,
    /// Max abs difference allowed between runtimes and against --expect.
    #[arg(long, default_value_t = 1e-3)]
    pub tolerance: f32,
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run the model as the file says: no load-time rewrites (3×3×3 convolutions on dafc's
    /// Winograd kernel, transposed convolutions on its polyphase kernel), e.g. to compare.
    #[arg(long)]
    pub no_rewrite: bool,
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    pub model: PathBuf,
    #[command(flatten)]
    pub session: SessionArgs,
    /// Timed iterations (after one warm-up run).
    #[arg(long, default_value_t = 5)]
    pub iters: usize,
    /// After the timed runs, one more run timed by op type (tract: every node of its plan;
    /// onnxruntime: its profiler).
    #[arg(long)]
    pub profile: bool,
    /// Also write the figures as JSON to this file (for scripts/bench_zoo.py).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct OptimizeArgs {
    pub model: PathBuf,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
}
