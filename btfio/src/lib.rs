//! `btfio`: BTF archives in and out, shared by the CLI, the coordinator and
//! the workers.
//!
//! * [`archive`]: reading UBO2003-named image archives (JPEG or EXR, zip or
//!   folder) lazily, image by image or tile by tile;
//! * [`writer`]: writing full BTFs (EXR folder, EXR zip, JPEG zip);
//! * [`codec`]: JPEG/EXR ↔ linear RGB `f32`;
//! * [`tile`]: pixel rectangles and pixel-major sample buffers;
//! * [`full`]: a whole BTF in memory, for single-process runs and evaluation;
//! * [`slices`]: slice archives (the initial measurement) to slice values;
//! * [`source`]: one source of per-pair images (an archive or a BTF in memory);
//! * [`measured`]: the images measured so far, for adaptive planning;
//! * [`synth`]: the built-in procedural material;
//! * [`ubo2014`]: Bonn UBO2014 `.btf` files (DFMF: per-channel SVD), decoded lazily.

#![warn(missing_docs)]
// Numeric kernels index several arrays in step; index loops read clearer there.
#![allow(clippy::needless_range_loop)]

pub mod archive;
pub mod basis;
pub mod codec;
pub mod error;
pub mod exr_read;
pub mod exr_write;
pub mod full;
pub mod measured;
pub mod naming;
pub mod slices;
pub mod source;
pub mod spill;
pub mod synth;
pub mod tile;
pub mod ubo2014;
pub mod view_bands;
pub mod writer;

pub use archive::{BtfArchive, ImageFormat};
pub use codec::RgbImage;
pub use error::{BtfError, Result};
pub use full::{FullBtf, DEFAULT_MEMORY_LIMIT};
pub use source::PairImages;
pub use spill::{SpillPrecision, SpilledBtf, SpilledSamples};
pub use tile::{Rect, TileSamples};
pub use view_bands::HalfViewSpill;
pub use writer::{write_btf, write_btf_pairs, write_btf_views, write_btf_with, ArchiveForm, WriteStats};
