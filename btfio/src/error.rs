//! Errors of BTF input and output. Every message names the archive entry,
//! direction pair or file it is about, so that a lab can find the image.

use std::path::PathBuf;

/// An error reading, checking or writing a BTF.
#[derive(Debug, thiserror::Error)]
pub enum BtfError {
    /// A file or folder could not be opened or listed.
    #[error("cannot open {path}: {source}")]
    Open {
        /// The file's or folder's path.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The path is not a usable BTF archive (zip, folder or UBO2014 file).
    #[error("{path}: not a BTF archive: {reason}")]
    NotAnArchive {
        /// The archive's path.
        path: PathBuf,
        /// Why it was refused.
        reason: String,
    },
    /// An image entry's name is not a UBO direction-pair name.
    #[error("{archive}: entry {entry:?}: file name does not parse as a UBO direction pair ({reason})")]
    BadName {
        /// The archive's path.
        archive: PathBuf,
        /// The entry's name inside the archive.
        entry: String,
        /// Why the name does not parse.
        reason: String,
    },
    /// An entry names a direction that is not in the archive's layout.
    #[error("{archive}: entry {entry:?}: direction (θ={theta}°, φ={phi}°) is not in layout {layout:?}")]
    LayoutMismatch {
        /// The archive's path.
        archive: PathBuf,
        /// The entry's name inside the archive.
        entry: String,
        /// The direction's polar angle, in degrees.
        theta: f64,
        /// The direction's azimuth, in degrees.
        phi: f64,
        /// The layout's name.
        layout: String,
    },
    /// Two entries are the image of the same (light, view) pair.
    #[error("{archive}: entries {first:?} and {second:?} are both the image of pair (light {light}, view {view})")]
    Duplicate {
        /// The archive's path.
        archive: PathBuf,
        /// The first entry's name.
        first: String,
        /// The second entry's name.
        second: String,
        /// The light direction's index in the layout.
        light: usize,
        /// The view direction's index in the layout.
        view: usize,
    },
    /// The archive has no image for a requested pair.
    #[error("{archive}: missing image for pair (light {light}, view {view}), expected entry {expected:?}")]
    Missing {
        /// The archive's path.
        archive: PathBuf,
        /// The light direction's index in the layout.
        light: usize,
        /// The view direction's index in the layout.
        view: usize,
        /// The entry name the pair's image would have.
        expected: String,
    },
    /// A slice archive lacks an image its slices need.
    #[error("{archive}: missing image {entry:?}, needed for slice direction {direction}{}", if *more > 0 { format!(" (and {more} more images are missing)") } else { String::new() })]
    SliceImageMissing {
        /// The archive's path.
        archive: PathBuf,
        /// The missing image's name (UBO naming, without folder and extension).
        entry: String,
        /// The slice direction it is needed for (as `btf slice-directions` names it).
        direction: String,
        /// How many other needed images are missing.
        more: usize,
    },
    /// An entry could not be read or decoded.
    #[error("{archive}: entry {entry:?}: cannot read: {reason}")]
    Unreadable {
        /// The archive's path.
        archive: PathBuf,
        /// The entry's name inside the archive (for a UBO2014 file, the part read).
        entry: String,
        /// Why it could not be read.
        reason: String,
    },
    /// An image's size differs from that of the archive's first image.
    #[error("{archive}: entry {entry:?}: image is {got_w}×{got_h} px, expected {want_w}×{want_h} px like the archive's other images")]
    WrongSize {
        /// The archive's path.
        archive: PathBuf,
        /// The entry's name inside the archive.
        entry: String,
        /// The image's width, in pixels.
        got_w: usize,
        /// The image's height, in pixels.
        got_h: usize,
        /// The archive's image width, in pixels.
        want_w: usize,
        /// The archive's image height, in pixels.
        want_h: usize,
    },
    /// An image holds a NaN or infinite value.
    #[error("{archive}: entry {entry:?}: pixel (x {x}, y {y}) channel {channel} is {value} (NaN and infinite values are not measurements)")]
    NonFinite {
        /// The archive's path.
        archive: PathBuf,
        /// The entry's name inside the archive.
        entry: String,
        /// The pixel's column.
        x: usize,
        /// The pixel's row.
        y: usize,
        /// The channel (0 = R, 1 = G, 2 = B).
        channel: usize,
        /// The offending value.
        value: f32,
    },
    /// A tile is empty or extends beyond the image.
    #[error("tile {rect} does not fit the {width}×{height} px image")]
    TileOutOfBounds {
        /// The tile, as text.
        rect: String,
        /// The image's width, in pixels.
        width: usize,
        /// The image's height, in pixels.
        height: usize,
    },
    /// A file or folder could not be written.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The path being written.
        path: PathBuf,
        /// Why the write failed.
        reason: String,
    },
    /// A whole BTF in memory would exceed the memory limit.
    #[error("a {width}×{height} px BTF with {directions}×{directions} pairs needs {need_gib:.1} GiB in memory, over the {limit_gib:.1} GiB limit; raise --max-memory-gib or reconstruct tile by tile on a cluster")]
    OverMemoryLimit {
        /// The images' width, in pixels.
        width: usize,
        /// The images' height, in pixels.
        height: usize,
        /// The number of directions in the layout.
        directions: usize,
        /// The memory needed, in GiB.
        need_gib: f64,
        /// The memory limit, in GiB.
        limit_gib: f64,
    },
    /// An error of the planner's numeric core.
    #[error(transparent)]
    Plan(#[from] planner::PlanError),
}

/// A result whose error is a [`BtfError`] by default.
pub type Result<T, E = BtfError> = std::result::Result<T, E>;
