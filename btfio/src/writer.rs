//! Writing BTFs: the EXR-folder form (one half-float EXR per pair, UBO
//! naming, `layout.json` beside), EXR or JPEG zips (for the synthetic
//! material). Files are written to a temporary name and renamed, so an
//! interrupted write never leaves a torn image under a real name.

use std::io::Write;
use std::path::{Path, PathBuf};

use planner::Layout;
use rayon::prelude::*;

use crate::archive::{ImageFormat, LAYOUT_ENTRY};
use crate::codec::{self, RgbImage};
use crate::error::{BtfError, Result};
use crate::naming::pair_entry_name;

/// What a write did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriteStats {
    /// Number of images written.
    pub images: usize,
    /// Values beyond the half-float range (or NaN) that were clamped.
    pub clamped_values: usize,
}

/// Output forms of a full BTF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArchiveForm {
    /// A folder of half-float EXR images, with `layout.json`.
    ExrFolder,
    /// A zip of half-float EXR images, with `layout.json`.
    ExrZip,
    /// 8-bit sRGB JPEG zip (like UBO2003) at the given exposure.
    JpegZip {
        /// Factor the linear values are scaled by before clipping to [0, 1].
        exposure: f32,
        /// JPEG quality (1–100).
        quality: u8,
    },
}

impl ArchiveForm {
    /// Whether the images are half-float EXRs (the values are stored as
    /// [`crate::codec::as_written_half`] gives them, nothing else).
    pub fn is_half_exr(&self) -> bool {
        matches!(self, Self::ExrFolder | Self::ExrZip)
    }
}

fn write_err(path: &Path, reason: impl std::fmt::Display) -> BtfError {
    BtfError::Write {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
    }
    let tmp: PathBuf = path.with_extension("partial");
    std::fs::write(&tmp, bytes).map_err(|e| write_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| write_err(path, e))
}

/// Removes a temporary file when dropped, unless disarmed.
struct RemoveOnDrop(Option<PathBuf>);

impl RemoveOnDrop {
    fn disarm(mut self) {
        self.0 = None;
    }
}

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn layout_json(layout: &Layout) -> Vec<u8> {
    serde_json::to_vec_pretty(layout).expect("layouts serialise")
}

/// Writes a full BTF with ZIP-compressed EXRs (the archive default; see
/// [`write_btf_with`]). `image(light, view)` produces each pair's image;
/// it is called in parallel for the folder form, view by view for zips.
pub fn write_btf(
    out: &Path,
    layout: &Layout,
    form: ArchiveForm,
    image: impl Fn(usize, usize) -> Result<RgbImage> + Sync,
) -> Result<WriteStats> {
    write_btf_with(out, layout, form, codec::ExrCompression::Zip, image)
}

/// [`write_btf`] with the EXR forms' compression chosen (JPEG zips ignore it).
pub fn write_btf_with(
    out: &Path,
    layout: &Layout,
    form: ArchiveForm,
    compression: codec::ExrCompression,
    image: impl Fn(usize, usize) -> Result<RgbImage> + Sync,
) -> Result<WriteStats> {
    write_impl(out, layout, form, compression, None, &|_, _| true, image)
}

/// [`write_btf_with`] for a subset of the pairs: only those where
/// `keep(light, view)` holds are asked for and written (a simulated
/// measurement of a plan: the archive a rig leaves, which every command
/// that reads planned images accepts).
pub fn write_btf_pairs(
    out: &Path,
    layout: &Layout,
    form: ArchiveForm,
    compression: codec::ExrCompression,
    keep: &(dyn Fn(usize, usize) -> bool + Sync),
    image: impl Fn(usize, usize) -> Result<RgbImage> + Sync,
) -> Result<WriteStats> {
    write_impl(out, layout, form, compression, None, keep, image)
}

/// [`write_btf_with`], view by view: `prepare(view)` is called on the
/// calling thread before that view's images are asked for (in parallel), so
/// that a source can compute a band of views at a time (`btfeval::banded`).
pub fn write_btf_views(
    out: &Path,
    layout: &Layout,
    form: ArchiveForm,
    compression: codec::ExrCompression,
    mut prepare: impl FnMut(usize) -> Result<()>,
    image: impl Fn(usize, usize) -> Result<RgbImage> + Sync,
) -> Result<WriteStats> {
    write_impl(out, layout, form, compression, Some(&mut prepare), &|_, _| true, image)
}

type Prepare<'a> = Option<&'a mut dyn FnMut(usize) -> Result<()>>;

fn write_impl(
    out: &Path,
    layout: &Layout,
    form: ArchiveForm,
    compression: codec::ExrCompression,
    mut prepare: Prepare<'_>,
    keep: &(dyn Fn(usize, usize) -> bool + Sync),
    image: impl Fn(usize, usize) -> Result<RgbImage> + Sync,
) -> Result<WriteStats> {
    let n = layout.len();
    crate::naming::check_unique_names(layout).map_err(|reason| write_err(out, reason))?;
    let encode = |l: usize, v: usize| -> Result<(String, Vec<u8>, usize)> {
        let img = image(l, v)?;
        let (ext, bytes, clamped) = match form {
            ArchiveForm::ExrFolder | ArchiveForm::ExrZip => {
                let (b, c) = codec::encode_exr_half_with(&img, compression).map_err(|e| write_err(out, e))?;
                (ImageFormat::Exr.extension(), b, c)
            }
            ArchiveForm::JpegZip { exposure, quality } => {
                let b = codec::encode_jpeg(&img, exposure, quality).map_err(|e| write_err(out, e))?;
                (ImageFormat::Jpeg.extension(), b, 0)
            }
        };
        Ok((pair_entry_name(layout, l, v, ext), bytes, clamped))
    };
    let mut stats = WriteStats::default();
    match form {
        ArchiveForm::ExrFolder => {
            std::fs::create_dir_all(out).map_err(|e| write_err(out, e))?;
            atomic_write(&out.join(LAYOUT_ENTRY), &layout_json(layout))?;
            let write_pair = |l: usize, v: usize| -> Result<usize> {
                let (name, bytes, c) = encode(l, v)?;
                atomic_write(&out.join(name), &bytes)?;
                Ok(c)
            };
            let sum = |r: Result<Vec<usize>>| r.map(|v| v.into_iter().sum::<usize>());
            let clamped = match prepare.as_mut() {
                // Every pair in parallel.
                None => sum((0..n * n)
                    .into_par_iter()
                    .filter(|i| keep(i % n, i / n))
                    .map(|i| write_pair(i % n, i / n))
                    .collect())?,
                // View by view, each view prepared first.
                Some(prepare) => {
                    let mut clamped = 0usize;
                    for v in 0..n {
                        prepare(v)?;
                        clamped += sum((0..n)
                            .into_par_iter()
                            .filter(|&l| keep(l, v))
                            .map(|l| write_pair(l, v))
                            .collect())?;
                    }
                    clamped
                }
            };
            stats.images = (0..n * n).filter(|i| keep(i % n, i / n)).count();
            stats.clamped_values = clamped;
        }
        ArchiveForm::ExrZip | ArchiveForm::JpegZip { .. } => {
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
            }
            let tmp = out.with_extension("partial");
            // Whatever fails below (or panics), no torn file stays behind.
            let guard = RemoveOnDrop(Some(tmp.clone()));
            let file = std::fs::File::create(&tmp).map_err(|e| write_err(&tmp, e))?;
            let mut zip = zip::ZipWriter::new(std::io::BufWriter::with_capacity(1 << 20, file));
            // Images are already compressed: store them.
            let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
            zip.start_file(LAYOUT_ENTRY, opts).map_err(|e| write_err(&tmp, e))?;
            zip.write_all(&layout_json(layout)).map_err(|e| write_err(&tmp, e))?;
            // One view's images are encoded in parallel while a writer
            // thread stores the previous view's: the write overlaps the
            // encoding instead of following it.
            type Batch = Vec<(String, Vec<u8>, usize)>;
            // A rendezvous channel: at most the batch being written and the one
            // being encoded are held.
            let (send, receive) = std::sync::mpsc::sync_channel::<Batch>(0);
            let written = std::thread::scope(|scope| -> Result<WriteStats> {
                let tmp_path: &Path = &tmp;
                let writer = scope.spawn(move || -> Result<(zip::ZipWriter<_>, WriteStats)> {
                    let mut stats = WriteStats::default();
                    for batch in receive {
                        for (name, bytes, c) in batch {
                            zip.start_file(name, opts).map_err(|e| write_err(tmp_path, e))?;
                            zip.write_all(&bytes).map_err(|e| write_err(tmp_path, e))?;
                            stats.images += 1;
                            stats.clamped_values += c;
                        }
                    }
                    Ok((zip, stats))
                });
                let mut produced = Ok(());
                for v in 0..n {
                    if let Some(Err(e)) = prepare.as_mut().map(|p| p(v)) {
                        produced = Err(e);
                        break;
                    }
                    match (0..n)
                        .into_par_iter()
                        .filter(|&l| keep(l, v))
                        .map(|l| encode(l, v))
                        .collect::<Result<Batch>>()
                    {
                        Ok(batch) => {
                            if send.send(batch).is_err() {
                                break; // the writer failed: its error is returned below
                            }
                        }
                        Err(e) => {
                            produced = Err(e);
                            break;
                        }
                    }
                }
                drop(send);
                let (zip, stats) = writer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
                produced?;
                zip.finish().map_err(|e| write_err(&tmp, e))?;
                Ok(stats)
            });
            let written = written?;
            stats.images = written.images;
            stats.clamped_values = written.clamped_values;
            std::fs::rename(&tmp, out).map_err(|e| write_err(out, e))?;
            guard.disarm();
        }
    }
    if stats.clamped_values > 0 {
        tracing::warn!(
            clamped = stats.clamped_values,
            path = %out.display(),
            "values beyond the half-float range (±65504) or NaN were clamped when writing EXR"
        );
    }
    Ok(stats)
}
