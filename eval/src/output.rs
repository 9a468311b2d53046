//! How a full BTF is written by `reconstruct` and `export`: the form asked
//! for, or the one its name says (`.zip` → an EXR zip, else an EXR
//! folder), and for a JPEG zip the exposure, given or by the display rule
//! over the data (`planner::color::display_exposure`, as `synth` does).

use std::path::Path;

use btfio::{ArchiveForm, FullBtf};

/// The archive forms a full BTF is written in (all of them are read back
/// by `btfio::BtfArchive`).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum OutputForm {
    /// One half-float EXR per pair in a zip.
    ExrZip,
    /// One half-float EXR per pair in a folder.
    ExrFolder,
    /// 8-bit sRGB JPEGs in a zip, like the UBO2003 archives.
    JpegZip,
}

impl std::str::FromStr for OutputForm {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        Ok(match s {
            "exr-zip" => OutputForm::ExrZip,
            "exr-folder" => OutputForm::ExrFolder,
            "jpeg-zip" => OutputForm::JpegZip,
            other => anyhow::bail!("form {other:?}: one of exr-zip, exr-folder, jpeg-zip"),
        })
    }
}

/// JPEG quality of the JPEG-zip form (the UBO2003 archives' look).
pub const JPEG_QUALITY: u8 = 92;

/// An output form whose JPEG exposure may still depend on the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OutputArchive {
    /// A form fixed in advance.
    Fixed(ArchiveForm),
    /// 8-bit sRGB JPEGs in a zip; `None`: the display rule's exposure.
    JpegZip {
        /// Factor the linear values are scaled by before clipping.
        exposure: Option<f32>,
    },
}

impl From<ArchiveForm> for OutputArchive {
    fn from(f: ArchiveForm) -> Self {
        OutputArchive::Fixed(f)
    }
}

impl OutputArchive {
    /// The form `--form` asks for, else the one `output`'s name says.
    pub fn for_output(asked: Option<OutputForm>, output: &Path, exposure: Option<f32>) -> anyhow::Result<Self> {
        if let Some(e) = exposure {
            anyhow::ensure!(e.is_finite() && e > 0.0, "--exposure must be a positive number");
        }
        let zip = output.extension().is_some_and(|e| e.eq_ignore_ascii_case("zip"));
        let form = asked.unwrap_or(if zip { OutputForm::ExrZip } else { OutputForm::ExrFolder });
        if exposure.is_some() && form != OutputForm::JpegZip {
            anyhow::bail!("--exposure is for --form jpeg-zip (EXR keeps the linear values)");
        }
        Ok(match form {
            OutputForm::ExrFolder => OutputArchive::Fixed(ArchiveForm::ExrFolder),
            OutputForm::ExrZip => OutputArchive::Fixed(ArchiveForm::ExrZip),
            OutputForm::JpegZip => OutputArchive::JpegZip { exposure },
        })
    }

    /// The form to write a BTF that `source` holds (on disk, or too large
    /// to copy): the display rule's exposure comes from two passes over its
    /// images ([`planner::color::display_exposure_in_passes`]), the same
    /// value [`OutputArchive::resolve`] gives in memory.
    pub fn resolve_streamed(self, source: &impl btfio::PairImages) -> btfio::Result<ArchiveForm> {
        use rayon::prelude::*;
        Ok(match self {
            OutputArchive::Fixed(f) => f,
            OutputArchive::JpegZip { exposure: Some(e) } => ArchiveForm::JpegZip {
                exposure: e,
                quality: JPEG_QUALITY,
            },
            OutputArchive::JpegZip { exposure: None } => {
                let n = source.layout().len();
                let exposure = planner::color::display_exposure_in_passes(|h| -> btfio::Result<_> {
                    (0..n * n)
                        .into_par_iter()
                        .map(|p| {
                            let mut part = h.clone();
                            part.add(source.pair_image(p / n, p % n)?.iter().copied());
                            Ok::<_, btfio::BtfError>(part)
                        })
                        .try_reduce(|| h.clone(), |a, b| Ok(a.merge(&b)))
                })?;
                ArchiveForm::JpegZip {
                    exposure: exposure as f32,
                    quality: JPEG_QUALITY,
                }
            }
        })
    }

    /// The form to write `full` in.
    pub fn resolve(self, full: &FullBtf) -> ArchiveForm {
        match self {
            OutputArchive::Fixed(f) => f,
            OutputArchive::JpegZip { exposure } => ArchiveForm::JpegZip {
                exposure: exposure
                    .unwrap_or_else(|| planner::color::display_exposure(full.data.iter().map(|&v| v as f64)) as f32),
                quality: JPEG_QUALITY,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exposure from two passes over the images is the in-memory one.
    #[test]
    fn streamed_exposure_equals_in_memory() {
        let layout = planner::Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6)]).unwrap();
        let mut full = FullBtf::zeros(layout, 4, 3, u64::MAX).unwrap();
        for (i, v) in full.data.iter_mut().enumerate() {
            *v = ((i * 7919) % 1013) as f32 * 0.003 - 0.5;
        }
        let jpeg = OutputArchive::JpegZip { exposure: None };
        let (ArchiveForm::JpegZip { exposure: a, .. }, ArchiveForm::JpegZip { exposure: b, .. }) =
            (jpeg.resolve(&full), jpeg.resolve_streamed(&full).unwrap())
        else {
            panic!("a JPEG form");
        };
        assert_eq!(a, b);
    }
}
