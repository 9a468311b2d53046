//! Pair-band reconstruction: every pixel's planned samples in memory, the
//! output computed a band of views at a time, as the writer asks for it.
//!
//! The output of a BTF is pair-major (one image per pair) and the operator
//! is pixel-major (all pairs of a pixel at once). An output larger than
//! memory used to be transposed through a file on disk ([`btfio::SpilledBtf`]):
//! twice its f32 size in extra I/O, ~40 % of a 128² reconstruction's time.
//! When the planned samples fit in memory (788 pairs of a 256² UBO2003
//! archive are 620 MB), the operator restricted to a band of views
//! ([`planner::InterpolationOperator::select_targets`]) is applied to every
//! pixel instead, and the band's images are written straight from it. Each
//! value is bit for bit what the whole operator gives, so the files are
//! those of the in-memory and the spilled paths (tested).

use std::sync::RwLock;
use std::time::Instant;

use anyhow::{Context, Result};
use btfio::codec::RgbImage;
use btfio::PairImages;
use planner::{InterpolationOperator, Layout, SamplingPlan};
use rayon::prelude::*;

use crate::reconstruct::{compile, plan_pairs_for, ReconstructOptions, ReconstructTimings};

/// Bytes the writer holds besides the band: two views of encoded images
/// (the one being written, the one being encoded) and a copy of one image
/// per thread, and an eighth of the budget for the rest: the band
/// operator, each thread's chunk scratch (32 px × the band's targets), the
/// encoded images of the folder form, buffers and the allocator's slack.
fn writer_bytes(n: usize, pixels: usize, budget: u64) -> Option<u64> {
    let view = (n as u64).checked_mul(pixels as u64)?.checked_mul(6)?;
    let images = (rayon::current_num_threads() as u64)
        .checked_mul(pixels as u64)?
        .checked_mul(12)?;
    view.checked_mul(2)?.checked_add(images)?.checked_add(budget / 8)
}

/// Views per band within `budget` bytes for a layout of `n` directions,
/// `pixels` pixels and `n_samples` planned pairs, or `None` if not even one
/// view fits beside the samples (then the output goes through a file).
pub fn views_per_band(n: usize, pixels: usize, n_samples: usize, budget: u64) -> Option<usize> {
    let samples = (pixels as u64).checked_mul((n_samples as u64).checked_mul(12)?)?;
    let view = (pixels as u64).checked_mul((n as u64).checked_mul(12)?)?;
    let left = budget
        .checked_sub(samples)?
        .checked_sub(writer_bytes(n, pixels, budget)?)?;
    // Larger bands gain little (each band re-reads the samples once, ~0.1 s
    // at 256²): at most a quarter of the budget, leaving room for the rest.
    let views = (left.min(budget / 4) / view.max(1)) as usize;
    (views >= 1).then(|| views.min(n))
}

fn invalid(reason: String) -> btfio::BtfError {
    btfio::BtfError::Plan(planner::PlanError::InvalidArgument(reason))
}

/// Pixels reconstructed at once within a band (a multiple of the
/// operator's 16-pixel blocks): a chunk's scratch output of a few views
/// stays in L2.
const CHUNK_PX: usize = 32;

/// One band's values: `[chunk of CHUNK_PX pixels][view in band][light][pixel in chunk][rgb]`.
struct Band {
    first_view: usize,
    views: usize,
    values: Vec<f32>,
    /// Seconds spent computing bands so far.
    interpolate_s: f64,
}

/// A reconstruction whose images are computed a band of views at a time.
pub struct BandedBtf {
    layout: Layout,
    width: usize,
    height: usize,
    op: InterpolationOperator,
    /// The planned samples of every pixel, `[pixel][sample][rgb]`.
    samples: Vec<f32>,
    views_per_band: usize,
    band: RwLock<Band>,
}

impl BandedBtf {
    /// Compiles the operator and reads every planned image once into
    /// memory (`views_per_band` from [`views_per_band`]); `progress` is
    /// called once per image read.
    pub fn read(
        source: &impl PairImages,
        plan: &SamplingPlan,
        opts: &ReconstructOptions,
        views_per_band: usize,
        progress: impl Fn() + Sync,
    ) -> Result<(Self, ReconstructTimings)> {
        let layout = source.layout().clone();
        let (width, height) = source.image_size();
        let pairs = plan_pairs_for(plan, &layout)?;
        source.require_pairs(&pairs)?;
        let mut timings = ReconstructTimings::default();
        let t = Instant::now();
        let op = compile(plan, &layout, opts)?;
        timings.operator_build_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (px, ns) = (width * height, pairs.len());
        let mut samples = Vec::new();
        samples.try_reserve_exact(px * ns * 3).with_context(|| {
            format!(
                "allocating {:.2} GiB of planned samples",
                (px * ns * 12) as f64 / (1u64 << 30) as f64
            )
        })?;
        samples.resize(px * ns * 3, 0.0f32);
        // A batch of images is decoded in parallel, then scattered into the
        // pixel-major samples by pixel ranges in parallel.
        let batch = (2 * rayon::current_num_threads()).max(4);
        for (b, chunk) in pairs.chunks(batch).enumerate() {
            let images: Vec<_> = chunk
                .par_iter()
                .map(|&(l, v)| {
                    let img = source.pair_image(l, v)?;
                    progress();
                    Ok(img)
                })
                .collect::<Result<_>>()?;
            let s0 = b * batch;
            samples.par_chunks_mut(ns * 3 * 256).enumerate().for_each(|(c, dst)| {
                for (i, pixel) in dst.chunks_exact_mut(ns * 3).enumerate() {
                    let p = c * 256 + i;
                    for (j, img) in images.iter().enumerate() {
                        pixel[(s0 + j) * 3..(s0 + j) * 3 + 3].copy_from_slice(&img[p * 3..p * 3 + 3]);
                    }
                }
            });
        }
        timings.read_s = t.elapsed().as_secs_f64();
        timings.pixels = px;
        let views_per_band = views_per_band.clamp(1, layout.len().max(1));
        Ok((
            Self {
                layout,
                width,
                height,
                op,
                samples,
                views_per_band,
                band: RwLock::new(Band {
                    first_view: usize::MAX,
                    views: 0,
                    values: Vec::new(),
                    interpolate_s: 0.0,
                }),
            },
            timings,
        ))
    }

    /// The directions the pairs index.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Views reconstructed at once.
    pub fn views_per_band(&self) -> usize {
        self.views_per_band
    }

    /// Seconds spent applying the operator so far.
    pub fn interpolate_s(&self) -> f64 {
        self.band.read().unwrap_or_else(|e| e.into_inner()).interpolate_s
    }

    /// Makes view `view`'s band the current one (computing it if it is not):
    /// called before the images of a view are asked for, on a thread that
    /// is not inside the rayon pool's work (the operator runs on the pool),
    /// and never while [`Self::image`] calls are running: it takes the
    /// band's write lock, they take its read lock.
    pub fn prepare_view(&self, view: usize) -> btfio::Result<()> {
        let n = self.layout.len();
        if view >= n {
            return Err(invalid(format!("view {view} outside the layout's {n} directions")));
        }
        let mut band = self.band.write().unwrap_or_else(|e| e.into_inner());
        if (band.first_view..band.first_view.saturating_add(band.views)).contains(&view) {
            return Ok(());
        }
        let t = Instant::now();
        // Until the new band is complete, no image is served from it (an
        // error below leaves no band, not a mislabelled one).
        band.first_view = usize::MAX;
        band.views = 0;
        let first_view = view / self.views_per_band * self.views_per_band;
        let views = self.views_per_band.min(n - first_view);
        let context = |e: &dyn std::fmt::Display| {
            invalid(format!(
                "computing views {first_view}..{} of the output: {e}",
                first_view + views
            ))
        };
        let targets: Vec<usize> = (first_view..first_view + views)
            .flat_map(|v| (0..n).map(move |l| l * n + v))
            .collect();
        let sub = self.op.select_targets(&targets).map_err(|e| context(&e))?;
        let (px, k) = (self.width * self.height, targets.len());
        let ns = self.op.n_samples();
        // Every value is overwritten: only a first (or larger) band is
        // zero-filled.
        let len = px * k * 3;
        let have = band.values.len();
        if len > have {
            band.values.try_reserve_exact(len - have).map_err(|e| context(&e))?;
        }
        band.values.resize(len, 0.0);
        // Each chunk of pixels is reconstructed into a scratch buffer and
        // stored pair-major within the chunk, so that an image is a run of
        // CHUNK_PX pixels per chunk (not one strided read per pixel).
        band.values
            .par_chunks_mut(CHUNK_PX * k * 3)
            .zip(self.samples.par_chunks(CHUNK_PX * ns * 3))
            .try_for_each_init(Vec::new, |scratch: &mut Vec<f32>, (dst, inp)| {
                let c = inp.len() / (ns * 3);
                // The operator writes every value of its output.
                scratch.resize(c * k * 3, 0.0);
                let scratch = &mut scratch[..c * k * 3];
                sub.apply_tile(inp, 3, scratch)?;
                // Target by target: the reads of a target's c pixels stay in
                // the same c cache lines for the next targets, the writes run
                // contiguously.
                for (j, run) in dst.chunks_exact_mut(c * 3).enumerate() {
                    for (p, d) in run.chunks_exact_mut(3).enumerate() {
                        let at = (p * k + j) * 3;
                        d.copy_from_slice(&scratch[at..at + 3]);
                    }
                }
                Ok::<_, planner::PlanError>(())
            })
            .map_err(|e| context(&e))?;
        band.first_view = first_view;
        band.views = views;
        band.interpolate_s += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// The image of one pair, from the current band ([`Self::prepare_view`]
    /// must have been called for its view).
    pub fn image(&self, light: usize, view: usize) -> btfio::Result<RgbImage> {
        let n = self.layout.len();
        let band = self.band.read().unwrap_or_else(|e| e.into_inner());
        if light >= n || !(band.first_view..band.first_view.saturating_add(band.views)).contains(&view) {
            return Err(invalid(format!(
                "pair (light {light}, view {view}) is not in the band being written"
            )));
        }
        let k = band.views * n;
        let j = (view - band.first_view) * n + light;
        let px = self.width * self.height;
        let mut data = Vec::with_capacity(px * 3);
        for chunk in band.values.chunks(CHUNK_PX * k * 3) {
            let c = chunk.len() / (k * 3);
            data.extend_from_slice(&chunk[j * c * 3..(j + 1) * c * 3]);
        }
        Ok(RgbImage {
            width: self.width,
            height: self.height,
            data,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use btfio::FullBtf;

    #[test]
    fn bands_equal_the_in_memory_reconstruction_bit_for_bit() {
        let layout = planner::Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)]).unwrap();
        let n = layout.len();
        // 9 × 7 px: two chunks of pixels, the second one partial.
        let mut truth = FullBtf::zeros(layout.clone(), 9, 7, u64::MAX).unwrap();
        for (i, v) in truth.data.iter_mut().enumerate() {
            *v = ((i * 7919) % 1009) as f32 / 997.0 + 0.1;
        }
        let plan = SamplingPlan::uniform(&layout, 60);
        let pairs = plan.pairs_for(&layout).unwrap();
        for name in ["linear", "natural", "cubic-local", "cubic-global"] {
            for views in [1, 4, n] {
                let opts = ReconstructOptions {
                    interpolation: name.parse().unwrap(),
                    ..Default::default()
                };
                let (whole, _) = crate::reconstruct::reconstruct_with(
                    &layout,
                    (9, 7),
                    &plan,
                    &opts,
                    &indicatif::ProgressBar::hidden(),
                    |rect| Ok(truth.tile_samples(&pairs, rect)),
                )
                .unwrap();
                let (banded, _) = BandedBtf::read(&truth, &plan, &opts, views, || {}).unwrap();
                // The writer's order: view by view, every light of a view.
                for v in 0..n {
                    banded.prepare_view(v).unwrap();
                    for l in 0..n {
                        let a = banded.image(l, v).unwrap().data;
                        let b = whole.pair_slice(l, v);
                        assert!(
                            a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()) && a.len() == b.len(),
                            "{name}, {views} views per band, pair ({l}, {v})"
                        );
                    }
                }
                // Outside the current band is an error, not a wrong image.
                let last = n - 1;
                banded.prepare_view(last).unwrap();
                if views < n {
                    assert!(banded.image(0, 0).is_err());
                }
            }
        }
    }

    #[test]
    fn bands_fit_the_budget_or_are_refused() {
        // 256² UBO2003 with 788 planned pairs: 620 MB of samples.
        let (n, px, ns) = (81, 65536, 788);
        let views = views_per_band(n, px, ns, 1 << 30).unwrap();
        assert!((1..=n).contains(&views));
        assert!((px * ns * 12 + views * n * px * 12) as u64 <= 1 << 30);
        // The samples alone are over the budget: the output goes through a file.
        assert_eq!(views_per_band(n, px, ns, 512 << 20), None);
        assert_eq!(views_per_band(n, usize::MAX / 2, ns, u64::MAX), None, "overflow");
    }
}
