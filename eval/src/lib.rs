//! `btfeval`: everything between an archive and a number or a picture, as a
//! library the `btf` command line (and any other front end, such as a
//! Python binding) calls. It knows no command-line types.
//!
//! * [`reconstruct`]: a plan's operator compiled once, applied tile by tile
//!   to an archive's planned images;
//! * [`banded`]: outputs larger than memory written a band of views at a
//!   time, from every pixel's planned samples in memory;
//! * [`estimate`]: the error estimated from the planned images alone, and
//!   the choice of `auto`;
//! * [`basis`]: the built-in or a file's basis, fitted to a plan;
//! * [`difference`]: a reconstruction against its reference (RMSE, PSNR);
//! * [`evaluate`]: plans scored against the truth, the lattice floor and
//!   the greedy ceiling;
//! * [`render`]: sphere renders under four lights, from a full BTF or
//!   straight from the samples;
//! * [`metrics`]: image metrics (MSE, PSNR, ΔE76, CIEDE2000, SSIM);
//! * [`output`]: the archive form a full BTF is written in (EXR folder or zip, JPEG zip);
//! * [`plan_files`]: a plan as the JSON and CSV files a rig acts on;
//! * [`errors`]: an error chain as one message, as the CLI prints it;
//! * [`scene`]: the pairs a scene uses, as plan weights;
//! * [`material`]: the built-in synthetic materials as a specification;
//! * [`simulate`]: simulated measurement (SPEC §9): plans from the truth,
//!   renders and scores.

#![warn(missing_docs)]
pub mod banded;
pub mod basis;
pub mod difference;
pub mod errors;
pub mod estimate;
pub mod evaluate;
pub mod material;
pub mod metrics;
pub mod output;
pub mod plan_files;
pub mod reconstruct;
pub mod render;
pub mod scene;
pub mod simulate;

pub use difference::{compare, compare_streamed, BtfDifference};
pub use material::{MaterialSpec, SynthPreset};
pub use reconstruct::ReconstructOptions;
