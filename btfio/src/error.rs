//! Errors of BTF input and output. Every message names the archive entry,
//! direction pair or file it is about, so that a lab can find the image.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum BtfError {
    #[error("cannot open {path}: {source}")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a BTF archive: {reason}")]
    NotAnArchive { path: PathBuf, reason: String },
    #[error("{archive}: entry {entry:?}: file name does not parse as a UBO direction pair ({reason})")]
    BadName {
        archive: PathBuf,
        entry: String,
        reason: String,
    },
    #[error("{archive}: entry {entry:?}: direction (θ={theta}°, φ={phi}°) is not in layout {layout:?}")]
    LayoutMismatch {
        archive: PathBuf,
        entry: String,
        theta: f64,
        phi: f64,
        layout: String,
    },
    #[error("{archive}: entries {first:?} and {second:?} are both the image of pair (light {light}, view {view})")]
    Duplicate {
        archive: PathBuf,
        first: String,
        second: String,
        light: usize,
        view: usize,
    },
    #[error("{archive}: missing image for pair (light {light}, view {view}), expected entry {expected:?}")]
    Missing {
        archive: PathBuf,
        light: usize,
        view: usize,
        expected: String,
    },
    #[error("{archive}: entry {entry:?}: cannot read: {reason}")]
    Unreadable {
        archive: PathBuf,
        entry: String,
        reason: String,
    },
    #[error("{archive}: entry {entry:?}: image is {got_w}×{got_h} px, expected {want_w}×{want_h} px like the archive's other images")]
    WrongSize {
        archive: PathBuf,
        entry: String,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
    #[error("{archive}: entry {entry:?}: pixel (x {x}, y {y}) channel {channel} is {value} (NaN and infinite values are not measurements)")]
    NonFinite {
        archive: PathBuf,
        entry: String,
        x: usize,
        y: usize,
        channel: usize,
        value: f32,
    },
    #[error("tile {rect} does not fit the {width}×{height} px image")]
    TileOutOfBounds { rect: String, width: usize, height: usize },
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
    #[error("a {width}×{height} px BTF with {directions}×{directions} pairs needs {need_gib:.1} GiB in memory, over the {limit_gib:.1} GiB limit; raise --max-memory-gib or reconstruct tile by tile on a cluster")]
    OverMemoryLimit {
        width: usize,
        height: usize,
        directions: usize,
        need_gib: f64,
        limit_gib: f64,
    },
    #[error(transparent)]
    Plan(#[from] planner::PlanError),
}

pub type Result<T, E = BtfError> = std::result::Result<T, E>;
