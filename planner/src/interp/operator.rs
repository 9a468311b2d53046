//! The interpolation operator: all target positions × samples, built once
//! per sample set, applied to every pixel.
//!
//! For linear, natural-neighbour and local-gradient cubic interpolation the
//! operator is one sparse matrix W and a pixel is `W · s`. For the global
//! (scipy) gradients the operator is `W_v · s + W_g · A⁻¹ B s`, with A
//! factorised once (envelope Cholesky): still linear, not one sparse matrix.

use rayon::prelude::*;

use super::clough_tocher::{self, GlobalGradientSystem};
use super::sparse::{reverse_cuthill_mckee, Csr, EnvelopeCholesky};
use super::triangulation::{Location, SampleTriangulation};
use super::{GradientEstimator, Interpolation};
use crate::PlanError;

/// What to do with targets outside the convex hull of the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutsideHull {
    /// Refuse to build the operator, naming the targets (the default: plans
    /// carry border samples so that nothing is extrapolated).
    #[default]
    Error,
    /// Copy the value of the nearest sample.
    Nearest,
}

impl OutsideHull {
    /// The rule names `FromStr` accepts, in `Display` spelling.
    pub const NAMES: &'static [&'static str] = &["error", "nearest"];
}

impl std::fmt::Display for OutsideHull {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OutsideHull::Error => "error",
            OutsideHull::Nearest => "nearest",
        })
    }
}

impl std::str::FromStr for OutsideHull {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        match s {
            "error" => Ok(OutsideHull::Error),
            "nearest" => Ok(OutsideHull::Nearest),
            o => Err(PlanError::InvalidArgument(format!(
                "unknown outside-hull rule {o:?}: choose error or nearest"
            ))),
        }
    }
}

/// Post-processing of reconstructed values, per pixel and channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ValueClamp {
    /// Keep the interpolant's values, overshoot included.
    None,
    /// Clamp into [min(0, min sample), max sample] of the pixel's channel:
    /// removes cubic undershoot below zero and overshoot above the measured
    /// peak; measured values are unchanged.
    SampleRange,
    /// Clamp into the range of the measured samples the target's
    /// triangle-linear interpolation uses (its Delaunay triangle's corners;
    /// a virtual corner stands for the measured samples it is made of): a
    /// shape-preserving bound on the C1 patches, so a cubic next to a
    /// sharp peak cannot overshoot or ring beyond its own triangle's
    /// values. Linear interpolation is unchanged by it; measured values too.
    /// The default.
    #[default]
    Local,
    /// Clamp negative values to zero, nothing else: what a basis
    /// reconstruction uses (it may rightly exceed every measured value
    /// between samples, at an unmeasured highlight peak).
    NonNegative,
}

impl ValueClamp {
    /// The clamp names `FromStr` accepts, in `Display` spelling.
    pub const NAMES: &'static [&'static str] = &["sample-range", "local", "none", "non-negative"];
}

impl std::fmt::Display for ValueClamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ValueClamp::None => "none",
            ValueClamp::SampleRange => "sample-range",
            ValueClamp::Local => "local",
            ValueClamp::NonNegative => "non-negative",
        })
    }
}

impl std::str::FromStr for ValueClamp {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        match s {
            "sample-range" => Ok(ValueClamp::SampleRange),
            "local" => Ok(ValueClamp::Local),
            "none" => Ok(ValueClamp::None),
            "non-negative" => Ok(ValueClamp::NonNegative),
            o => Err(PlanError::InvalidArgument(format!(
                "unknown clamp {o:?}: choose sample-range, local, none or non-negative"
            ))),
        }
    }
}

#[derive(Clone)]
struct GlobalPart {
    /// B (2N × N): right-hand side of the gradient system.
    rhs: Csr,
    factor: EnvelopeCholesky,
    /// Weights of each target on the 2N gradient unknowns.
    gradient_weights: Csr,
}

/// A compiled interpolation operator.
pub struct InterpolationOperator {
    /// The interpolation the operator was compiled for.
    pub interpolation: Interpolation,
    n_samples: usize,
    n_targets: usize,
    /// Direct weights on the samples (targets × samples).
    direct: Csr,
    direct_f32: Vec<f32>,
    global: Option<GlobalPart>,
    /// Per target, the measured samples of its triangle-linear support
    /// (the bounds of [`ValueClamp::Local`]; weights unused).
    support: Csr,
    /// The clamp applied to reconstructed values.
    pub clamp: ValueClamp,
    /// The basis part `U · (V · s)` (basis reconstructions only).
    low_rank: Option<crate::basis::lowrank::LowRank>,
}

impl InterpolationOperator {
    /// Compiles the operator for sample positions and target positions.
    /// A target on a sample gets exactly that sample's value.
    pub fn build(
        samples: &[[f64; 2]],
        targets: &[[f64; 2]],
        interpolation: Interpolation,
        outside: OutsideHull,
    ) -> Result<Self, PlanError> {
        let tri = SampleTriangulation::new(samples)?;
        let n = tri.len();
        let local = match interpolation {
            Interpolation::Cubic(GradientEstimator::Local) => Some(clough_tocher::local_gradients(&tri)),
            _ => None,
        };
        let is_global = interpolation == Interpolation::Cubic(GradientEstimator::Global);
        let g_params: Vec<[f64; 3]> = match interpolation {
            Interpolation::Cubic(_) => (0..tri.triangles.len())
                .map(|t| clough_tocher::cross_direction_parameters(&tri, t))
                .collect(),
            _ => Vec::new(),
        };

        let mut outside_targets = Vec::new();
        let support = Csr::from_rows(
            n,
            targets.iter().map(|&q| match tri.locate(q) {
                Location::Vertex(i) => vec![(i, 1.0)],
                Location::Outside => vec![(tri.nearest_sample(q), 1.0)],
                Location::Triangle(t, _) => tri.triangles[t].iter().map(|&i| (i, 1.0)).collect(),
            }),
        )?;
        let rows: Vec<(SparseRow, SparseRow)> = targets
            .iter()
            .enumerate()
            .map(|(ti, &q)| {
                let mut direct = Vec::new();
                let mut grad = Vec::new();
                match tri.locate(q) {
                    Location::Vertex(i) => direct.push((i, 1.0)),
                    Location::Outside => match outside {
                        OutsideHull::Nearest => direct.push((tri.nearest_sample(q), 1.0)),
                        OutsideHull::Error => outside_targets.push(ti),
                    },
                    Location::Triangle(t, b) => {
                        let v = tri.triangles[t];
                        match interpolation {
                            Interpolation::Linear | Interpolation::BasisResidual => {
                                direct.extend((0..3).map(|k| (v[k], b[k])))
                            }
                            // The basis predicts what is not measured (the low-rank part).
                            Interpolation::Basis => {}
                            Interpolation::Natural => direct.extend(tri.natural_neighbor_weights(q)),
                            Interpolation::Cubic(_) => {
                                let p = v.map(|i| tri.points[i]);
                                let w = clough_tocher::element_weights(p, g_params[t], b);
                                for k in 0..3 {
                                    direct.push((v[k], w[k]));
                                    let (wx, wy) = (w[3 + 2 * k], w[4 + 2 * k]);
                                    if let Some(stencils) = &local {
                                        for &(j, sx, sy) in &stencils[v[k]].terms {
                                            direct.push((j, wx * sx + wy * sy));
                                        }
                                    } else {
                                        grad.push((2 * v[k], wx));
                                        grad.push((2 * v[k] + 1, wy));
                                    }
                                }
                            }
                        }
                    }
                }
                (direct, grad)
            })
            .collect();
        if !outside_targets.is_empty() {
            let first: Vec<String> = outside_targets
                .iter()
                .take(5)
                .map(|&t| format!("({}, {})", targets[t][0], targets[t][1]))
                .collect();
            return Err(PlanError::Interpolation(format!(
                "{} target position(s) lie outside the convex hull of the {} samples, e.g. (x, y) = {}; \
                 add border samples to the plan or allow nearest-sample extrapolation",
                outside_targets.len(),
                n,
                first.join(", ")
            )));
        }
        let (direct_rows, grad_rows): (Vec<_>, Vec<_>) = rows.into_iter().unzip();
        let direct = Csr::from_rows(n, direct_rows)?;
        let global = if is_global {
            let sys = GlobalGradientSystem::new(&tri);
            // Order the 2N unknowns vertex by vertex in RCM order of the triangulation.
            let vertex_order = reverse_cuthill_mckee(&tri.vertex_neighbors);
            let perm: Vec<usize> = vertex_order.iter().flat_map(|&v| [2 * v, 2 * v + 1]).collect();
            let factor = EnvelopeCholesky::factor(2 * n, &sys.a_lower, perm)?;
            Some(GlobalPart {
                rhs: Csr::from_rows(n, sys.b_rows)?,
                factor,
                gradient_weights: Csr::from_rows(2 * n, grad_rows)?,
            })
        } else {
            None
        };
        let direct_f32 = direct.vals.iter().map(|&v| v as f32).collect();
        Ok(Self {
            interpolation,
            n_samples: n,
            n_targets: targets.len(),
            direct,
            direct_f32,
            global,
            support,
            clamp: ValueClamp::default(),
            low_rank: None,
        })
    }

    /// The operator for a full `n_light × n_view` HU image from samples at
    /// HU positions `(light, view)`; targets in row-major HU order. The image
    /// coordinates are x = view index, y = light index (SPEC §7).
    pub fn for_hu_grid(
        n_light: usize,
        n_view: usize,
        pairs: &[(usize, usize)],
        interpolation: Interpolation,
        outside: OutsideHull,
    ) -> Result<Self, PlanError> {
        for (k, &(l, v)) in pairs.iter().enumerate() {
            if l >= n_light || v >= n_view {
                return Err(PlanError::InvalidPlan(format!(
                    "sample {k} is pair (light {l}, view {v}), outside the {n_light}×{n_view} HU image"
                )));
            }
        }
        let samples: Vec<[f64; 2]> = pairs.iter().map(|&(l, v)| [v as f64, l as f64]).collect();
        let targets: Vec<[f64; 2]> = (0..n_light)
            .flat_map(|l| (0..n_view).map(move |v| [v as f64, l as f64]))
            .collect();
        Self::build(&samples, &targets, interpolation, outside)
    }

    /// Like [`Self::for_hu_grid`], with extra *virtual* samples at HU pairs
    /// whose values are fixed linear combinations of the measured samples
    /// (`(pair, [(measured index, weight)])`, e.g. the specular
    /// pre-interpolation). The operator is compiled on the enlarged set and
    /// the virtual columns folded back, so it still takes only the measured
    /// samples.
    pub fn for_hu_grid_with_virtual(
        n_light: usize,
        n_view: usize,
        pairs: &[(usize, usize)],
        virtuals: &[VirtualPair],
        interpolation: Interpolation,
        outside: OutsideHull,
    ) -> Result<Self, PlanError> {
        if virtuals.is_empty() {
            return Self::for_hu_grid(n_light, n_view, pairs, interpolation, outside);
        }
        for (k, (_, w)) in virtuals.iter().enumerate() {
            if let Some(&(j, _)) = w.iter().find(|&&(j, _)| j >= pairs.len()) {
                return Err(PlanError::InvalidArgument(format!(
                    "virtual sample {k} refers to measured sample {j} of {}",
                    pairs.len()
                )));
            }
        }
        let mut all: Vec<(usize, usize)> = pairs.to_vec();
        all.extend(virtuals.iter().map(|(p, _)| *p));
        let op = Self::for_hu_grid(n_light, n_view, &all, interpolation, outside)?;
        let weights: Vec<&[(usize, f64)]> = virtuals.iter().map(|(_, w)| w.as_slice()).collect();
        op.fold_virtual(pairs.len(), &weights)
    }

    fn fold_virtual(mut self, n_real: usize, virtuals: &[&[(usize, f64)]]) -> Result<Self, PlanError> {
        let fold = |m: &Csr| {
            Csr::from_rows(
                n_real,
                (0..m.n_rows()).map(|r| {
                    let (cols, vals) = m.row(r);
                    let mut row = Vec::with_capacity(cols.len() + 2);
                    for (&c, &w) in cols.iter().zip(vals) {
                        let c = c as usize;
                        if c < n_real {
                            row.push((c, w));
                        } else {
                            row.extend(virtuals[c - n_real].iter().map(|&(j, wj)| (j, w * wj)));
                        }
                    }
                    row
                }),
            )
        };
        self.direct = fold(&self.direct)?;
        self.support = fold(&self.support)?;
        if let Some(g) = &mut self.global {
            g.rhs = fold(&g.rhs)?;
        }
        self.direct_f32 = self.direct.vals.iter().map(|&v| v as f32).collect();
        self.n_samples = n_real;
        Ok(self)
    }

    /// The operator on the targets `targets` only, in that order: output
    /// target `j` of the result is target `targets[j]` of `self`, computed
    /// from the same rows, so its values are bit for bit those of the whole
    /// operator (tested). A band of pairs can then be reconstructed for
    /// every pixel without holding the whole output (issue 15 §1, §2).
    pub fn select_targets(&self, targets: &[usize]) -> Result<Self, PlanError> {
        let out_of_range = || {
            let bad = targets
                .iter()
                .find(|&&t| t >= self.n_targets)
                .copied()
                .unwrap_or_default();
            PlanError::InvalidArgument(format!(
                "selecting targets of an operator with {} targets: target {bad} is out of range",
                self.n_targets
            ))
        };
        let direct = self.direct.select_rows(targets).ok_or_else(out_of_range)?;
        let support = self.support.select_rows(targets).ok_or_else(out_of_range)?;
        let global = match &self.global {
            None => None,
            Some(g) => Some(GlobalPart {
                rhs: g.rhs.clone(),
                factor: g.factor.clone(),
                gradient_weights: g.gradient_weights.select_rows(targets).ok_or_else(out_of_range)?,
            }),
        };
        let low_rank = self.low_rank.as_ref().map(|lr| {
            crate::basis::lowrank::LowRank::new(
                lr.rank,
                targets
                    .iter()
                    .flat_map(|&t| lr.u[t * lr.rank..(t + 1) * lr.rank].iter().copied())
                    .collect(),
                lr.v.clone(),
            )
        });
        Ok(Self {
            interpolation: self.interpolation,
            n_samples: self.n_samples,
            n_targets: targets.len(),
            direct_f32: direct.vals.iter().map(|&v| v as f32).collect(),
            direct,
            global,
            support,
            clamp: self.clamp,
            low_rank,
        })
    }

    /// The same operator with clamp `clamp`.
    pub fn with_clamp(mut self, clamp: ValueClamp) -> Self {
        self.clamp = clamp;
        self
    }

    /// Adds the low-rank part of a basis reconstruction (see
    /// [`crate::basis::lowrank`]): `pairs` are the measured pairs' indices
    /// (`light · n + view`) in sample order, the operator's sparse part the
    /// selection of measured pairs ([`Interpolation::Basis`]) or the
    /// residual interpolation ([`Interpolation::BasisResidual`]).
    pub fn with_basis(mut self, fit: &crate::basis::BasisFit, pairs: &[usize]) -> Result<Self, PlanError> {
        if self.global.is_some() || !self.interpolation.needs_basis() {
            return Err(PlanError::InvalidArgument(format!(
                "a basis part belongs to a basis reconstruction, not to {}",
                self.interpolation
            )));
        }
        if pairs.len() != self.n_samples {
            return Err(PlanError::SizeMismatch(format!(
                "{} pair indices for an operator on {} samples",
                pairs.len(),
                self.n_samples
            )));
        }
        let direct = &self.direct;
        let lr = crate::basis::lowrank::compile(fit, pairs, self.n_targets, |t| direct.row(t))?;
        self.low_rank = Some(lr);
        Ok(self)
    }

    /// The basis coefficients `V · s` of one pixel (`samples`: n_samples × ch),
    /// rank × ch; None for interpolations.
    pub fn basis_coefficients(&self, samples: &[f32], ch: usize) -> Option<Vec<f64>> {
        let lr = self.low_rank.as_ref()?;
        let ns = self.n_samples;
        let mut coef = vec![0f64; lr.rank * ch];
        for j in 0..lr.rank {
            for i in 0..ns {
                let w = lr.v[j * ns + i] as f64;
                for c in 0..ch {
                    coef[j * ch + c] += w * samples[i * ch + c] as f64;
                }
            }
        }
        Some(coef)
    }

    /// Row `t` of the basis part's U (rank values); None for interpolations.
    pub fn basis_row(&self, t: usize) -> Option<&[f32]> {
        let lr = self.low_rank.as_ref()?;
        Some(&lr.u[t * lr.rank..(t + 1) * lr.rank])
    }

    /// The squared norm of target `t`'s whole row (sparse part plus the
    /// basis part `U[t] · V`): how much the samples' own deviations from
    /// the model are amplified at `t`.
    pub fn row_norm2(&self, t: usize) -> f64 {
        let (cols, weights) = self.direct.row(t);
        let Some(lr) = &self.low_rank else {
            return weights.iter().map(|w| w * w).sum();
        };
        let ns = self.n_samples;
        let mut row = vec![0f64; ns];
        for (j, &u) in lr.u[t * lr.rank..(t + 1) * lr.rank].iter().enumerate() {
            if u != 0.0 {
                for (r, &v) in row.iter_mut().zip(&lr.v[j * ns..(j + 1) * ns]) {
                    *r += u as f64 * v as f64;
                }
            }
        }
        for (&c, &w) in cols.iter().zip(weights) {
            row[c as usize] += w;
        }
        row.iter().map(|x| x * x).sum()
    }

    /// The rank of the basis part (0 for interpolations).
    pub fn basis_rank(&self) -> usize {
        self.low_rank.as_ref().map_or(0, |l| l.rank)
    }

    /// Number of input samples per pixel and channel (the measured ones;
    /// virtual samples are folded in).
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// Number of target positions the operator produces.
    pub fn n_targets(&self) -> usize {
        self.n_targets
    }

    /// Non-zeros of the direct sparse part (targets × samples).
    pub fn nnz(&self) -> usize {
        self.direct.nnz()
    }

    /// Whether the operator is one sparse matrix (no gradient solve).
    pub fn is_single_sparse_matrix(&self) -> bool {
        self.global.is_none()
    }

    /// The direct sparse part's row `t`: (sample indices, weights). For the
    /// single-matrix schemes this is the whole operator row.
    pub fn row(&self, t: usize) -> (&[u32], &[f64]) {
        self.direct.row(t)
    }

    /// Reconstructs one pixel in double precision: `samples` holds
    /// n_samples × ch interleaved values, `out` n_targets × ch.
    pub fn apply_f64(&self, samples: &[f64], ch: usize, out: &mut [f64]) {
        assert_eq!(samples.len(), self.n_samples * ch, "sample vector length");
        assert_eq!(out.len(), self.n_targets * ch, "output vector length");
        self.direct.mul_interleaved(samples, ch, out);
        if let Some(g) = &self.global {
            let mut grads = vec![0.0; g.rhs.n_rows() * ch];
            let mut scratch = vec![0.0; grads.len()];
            g.rhs.mul_interleaved(samples, ch, &mut grads);
            g.factor.solve_interleaved(&mut grads, ch, &mut scratch);
            let mut extra = vec![0.0; out.len()];
            g.gradient_weights.mul_interleaved(&grads, ch, &mut extra);
            for (o, e) in out.iter_mut().zip(extra) {
                *o += e;
            }
        }
        if let Some(lr) = &self.low_rank {
            let (r, ns) = (lr.rank, self.n_samples);
            for c in 0..ch {
                let coef: Vec<f64> = (0..r)
                    .map(|j| (0..ns).map(|i| lr.v[j * ns + i] as f64 * samples[i * ch + c]).sum())
                    .collect();
                for t in 0..self.n_targets {
                    out[t * ch + c] += (0..r).map(|j| lr.u[t * r + j] as f64 * coef[j]).sum::<f64>();
                }
            }
        }
        self.clamp_pixel_f64(samples, ch, out);
    }

    fn clamp_pixel_f64(&self, samples: &[f64], ch: usize, out: &mut [f64]) {
        if self.clamp == ValueClamp::None {
            return;
        }
        if self.clamp == ValueClamp::Local {
            self.clamp_local(samples, ch, out);
            return;
        }
        if self.clamp == ValueClamp::NonNegative {
            out.iter_mut().for_each(|o| *o = o.max(0.0));
            return;
        }
        for c in 0..ch {
            let (lo, hi) = sample_range(samples.iter().skip(c).step_by(ch).copied());
            for o in out.iter_mut().skip(c).step_by(ch) {
                *o = o.clamp(lo, hi);
            }
        }
    }

    /// Reconstructs a tile: `input` is pixels × n_samples × ch (pixel-major,
    /// channels interleaved), `output` pixels × n_targets × ch. Pixels run
    /// in parallel on the current rayon pool.
    pub fn apply_tile(&self, input: &[f32], ch: usize, output: &mut [f32]) -> Result<(), PlanError> {
        let (ins, outs) = (self.n_samples * ch, self.n_targets * ch);
        if ins == 0 || !input.len().is_multiple_of(ins) || output.len() != input.len() / ins * outs {
            return Err(PlanError::SizeMismatch(format!(
                "tile of {} input values with {} samples × {ch} channels and {} output values for {} targets",
                input.len(),
                self.n_samples,
                output.len(),
                self.n_targets
            )));
        }
        if let Some(lr) = &self.low_rank {
            self.apply_tile_low_rank(lr, input, ch, output);
            return Ok(());
        }
        let block_in = ins * PIXEL_BLOCK;
        let block_out = outs * PIXEL_BLOCK;
        output
            .par_chunks_mut(block_out)
            .zip(input.par_chunks(block_in))
            .for_each_init(Vec::new, |scratch, (out, inp)| {
                let nb = inp.len() / ins;
                if self.global.is_some() {
                    self.apply_block_global(inp, nb, ch, out);
                } else if ch == 3 && nb == PIXEL_BLOCK {
                    self.apply_block_rgb(inp, out, scratch);
                } else if ch == 3 {
                    self.apply_partial_block_rgb(inp, nb, out, scratch);
                } else {
                    for (o, i) in out.chunks_mut(outs).zip(inp.chunks(ins)) {
                        self.apply_pixel_f32(i, ch, o);
                    }
                }
                match self.clamp {
                    ValueClamp::SampleRange => {
                        for (o, i) in out.chunks_mut(outs).zip(inp.chunks(ins)) {
                            clamp_pixel(i, ch, o);
                        }
                    }
                    // The blocked RGB kernel clamps as it goes.
                    ValueClamp::Local if self.global.is_none() && ch == 3 => {}
                    ValueClamp::Local => {
                        for (o, i) in out.chunks_mut(outs).zip(inp.chunks(ins)) {
                            self.clamp_local(i, ch, o);
                        }
                    }
                    ValueClamp::NonNegative => out.iter_mut().for_each(|o| *o = o.max(0.0)),
                    ValueClamp::None => {}
                }
            });
        Ok(())
    }

    /// [`Self::apply_tile`] for a basis reconstruction, 16 pixels at a time:
    /// the sparse part `W s` and `U · (V · s)` (the coefficients by a
    /// blocked matrix product per channel, the targets by the
    /// register-tiled kernel of [`crate::basis::kernel`]), then the clamp.
    /// With basis+residual W is an interpolation, applied first by the
    /// blocked sparse kernel; for the basis alone it only puts the measured
    /// values back, added after the low-rank product has written the block.
    fn apply_tile_low_rank(&self, lr: &crate::basis::lowrank::LowRank, input: &[f32], ch: usize, output: &mut [f32]) {
        // 16 pixels × 6561 pairs × 3 channels of output (1.3 MB) stay in
        // cache between the sparse and the low-rank pass.
        const LR_BLOCK: usize = 16;
        let (ins, outs, ns, r) = (self.n_samples * ch, self.n_targets * ch, self.n_samples, lr.rank);
        // W a selection of the measured pairs (the basis alone: at most one
        // term per row, so adding it after the low-rank product gives the same
        // bits as before it, also on a band of targets from
        // `select_targets`), or an interpolation of the residual.
        let selection = self.direct.row_ptr.windows(2).all(|w| w[1] - w[0] <= 1);
        // The selection's (target, sample, weight) terms, gathered once for every block.
        let selected: Vec<(usize, usize, f32)> = if selection {
            (0..self.n_targets)
                .flat_map(|t| {
                    let (cols, weights) = self.direct.row(t);
                    cols.iter().zip(weights).map(move |(&s, &w)| (t, s as usize, w as f32))
                })
                .collect()
        } else {
            Vec::new()
        };
        output
            .par_chunks_mut(outs * LR_BLOCK)
            .zip(input.par_chunks(ins * LR_BLOCK))
            .for_each_init(
                || (Vec::new(), Vec::new()),
                |(scratch, coef), (out, inp)| {
                    let nb = inp.len() / ins;
                    if !selection {
                        // The residual's interpolation first, by the blocked sparse kernel.
                        for (o, i) in out.chunks_mut(outs * PIXEL_BLOCK).zip(inp.chunks(ins * PIXEL_BLOCK)) {
                            if ch == 3 && i.len() == ins * PIXEL_BLOCK && self.clamp != ValueClamp::Local {
                                self.apply_block_rgb(i, o, scratch);
                            } else if ch == 3 && self.clamp != ValueClamp::Local {
                                self.apply_partial_block_rgb(i, i.len() / ins, o, scratch);
                            } else {
                                for (o, i) in o.chunks_mut(outs).zip(i.chunks(ins)) {
                                    self.apply_pixel_f32(i, ch, o);
                                }
                            }
                        }
                    }
                    // Columns (pixel channels) padded to whole kernel tiles with zeros.
                    let cols = (nb * ch).div_ceil(crate::basis::kernel::COLS) * crate::basis::kernel::COLS;
                    coef.resize(cols * r, 0f32);
                    coef[nb * r * ch..].fill(0.0);
                    for c in 0..ch {
                        // coef_c (nb × r) = samples_c (nb × ns) · Vᵀ (ns × r)
                        crate::dense::gemm(
                            nb,
                            ns,
                            r,
                            &inp[c..],
                            (ins, ch),
                            &lr.v,
                            (1, ns),
                            &mut coef[c * r..],
                            (ch * r, 1),
                        );
                    }
                    // out (+)= coef · Uᵀ: row p · ch + c of coef is pixel p's channel c.
                    lr.product(coef, ch, out, !selection);
                    // The basis alone: W only puts the measured values back, added
                    // into the block while it is in cache (no pass that writes zeros).
                    for (o, i) in out.chunks_exact_mut(outs).zip(inp.chunks_exact(ins)) {
                        for &(t, s, w) in &selected {
                            let x = &i[s * ch..(s + 1) * ch];
                            for (oc, &xc) in o[t * ch..(t + 1) * ch].iter_mut().zip(x) {
                                *oc += w * xc;
                            }
                        }
                    }
                    match self.clamp {
                        ValueClamp::None => {}
                        ValueClamp::Local => {
                            for (o, i) in out.chunks_mut(outs).zip(inp.chunks(ins)) {
                                self.clamp_local(i, ch, o);
                            }
                        }
                        ValueClamp::SampleRange => {
                            for (o, i) in out.chunks_mut(outs).zip(inp.chunks(ins)) {
                                clamp_pixel(i, ch, o);
                            }
                        }
                        ValueClamp::NonNegative => out.iter_mut().for_each(|o| *o = o.max(0.0)),
                    }
                },
            );
    }

    /// [`ValueClamp::Local`] on one pixel (`samples`: n_samples × ch,
    /// `out`: n_targets × ch); the blocked RGB kernel does the same inline.
    fn clamp_local<T: Copy + PartialOrd>(&self, samples: &[T], ch: usize, out: &mut [T]) {
        for (t, o) in out.chunks_exact_mut(ch).enumerate() {
            for (c, oc) in o.iter_mut().enumerate() {
                if let Some((lo, hi)) = self.local_bounds(t, samples, ch, c) {
                    *oc = if *oc < lo {
                        lo
                    } else if *oc > hi {
                        hi
                    } else {
                        *oc
                    };
                }
            }
        }
    }

    /// The measured samples bounding target `t` under [`ValueClamp::Local`].
    pub fn support(&self, t: usize) -> &[u32] {
        self.support.row(t).0
    }

    /// The [`ValueClamp::Local`] bounds of target `t` in channel `c`: the
    /// smallest and largest of its support's values in `samples`
    /// (n_samples × ch, interleaved); None for an empty support.
    pub fn local_bounds<T: Copy + PartialOrd>(&self, t: usize, samples: &[T], ch: usize, c: usize) -> Option<(T, T)> {
        let mut values = self.support(t).iter().map(|&k| samples[k as usize * ch + c]);
        let first = values.next()?;
        Some(values.fold((first, first), |(lo, hi), v| {
            (if v < lo { v } else { lo }, if v > hi { v } else { hi })
        }))
    }

    /// [`Self::apply_block_rgb`] on the last `nb < PIXEL_BLOCK` pixels of a
    /// tile, padded with copies of its last pixel: every pixel takes the
    /// blocked kernel's arithmetic (its rounding differs from the per-pixel
    /// path's), so values do not depend on how an image is cut into tiles
    /// or chunks.
    fn apply_partial_block_rgb(&self, inp: &[f32], nb: usize, out: &mut [f32], xs: &mut Vec<[f32; RGB_LANES]>) {
        let (ins, outs) = (self.n_samples * 3, self.n_targets * 3);
        let mut padded = Vec::with_capacity(ins * PIXEL_BLOCK);
        padded.extend_from_slice(&inp[..nb * ins]);
        for _ in nb..PIXEL_BLOCK {
            padded.extend_from_slice(&inp[(nb - 1) * ins..nb * ins]);
        }
        let mut block_out = vec![0f32; outs * PIXEL_BLOCK];
        self.apply_block_rgb(&padded, &mut block_out, xs);
        out[..nb * outs].copy_from_slice(&block_out[..nb * outs]);
    }

    /// Eight RGB pixels at once: their samples transposed to 24 lanes
    /// (8 pixels × 3 channels), then every target through the row kernel
    /// (AVX2 where the processor has it) and, for the local clamp, its
    /// support's bounds.
    fn apply_block_rgb(&self, inp: &[f32], out: &mut [f32], xs: &mut Vec<[f32; RGB_LANES]>) {
        let ns = self.n_samples;
        xs.resize(ns, [0f32; RGB_LANES]);
        // Sample-major: each sample's 24 lanes are written together (one
        // cache line and a half), reading the eight pixels' rows in step.
        let rows: [&[f32]; PIXEL_BLOCK] = std::array::from_fn(|b| &inp[b * ns * 3..(b + 1) * ns * 3]);
        for (s, x) in xs.iter_mut().enumerate() {
            for (b, row) in rows.iter().enumerate() {
                x[b * 3..b * 3 + 3].copy_from_slice(&row[s * 3..s * 3 + 3]);
            }
        }
        let d = &self.direct;
        let nt = self.n_targets;
        let local = self.clamp == ValueClamp::Local;
        // The kernel's contract (see `target_rgb_avx2`): the operator's columns
        // index `xs`. `Csr::from_rows` checked them against n_cols.
        assert_eq!(d.n_cols(), xs.len(), "operator columns against samples");
        assert!(
            !local || self.support.n_cols() == xs.len(),
            "clamp support against samples"
        );
        #[cfg(target_arch = "x86_64")]
        let avx = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
        // Targets go through an L1-resident buffer of TARGET_CHUNK targets per
        // pixel, then each pixel's run is copied out whole: wide, sequential
        // stores instead of eight interleaved 12-byte streams per target.
        let mut buf = [[0f32; 3 * TARGET_CHUNK]; PIXEL_BLOCK];
        let rows = RgbRows {
            direct: d,
            weights: &self.direct_f32,
            support: local.then_some(&self.support),
        };
        for t0 in (0..nt).step_by(TARGET_CHUNK) {
            let tn = TARGET_CHUNK.min(nt - t0);
            #[cfg(target_arch = "x86_64")]
            if avx {
                // SAFETY: AVX2 and FMA are present (checked above); every column
                // index is < d.n_cols (checked by Csr::from_rows) = xs.len()
                // (asserted above), and so is every support index (the
                // support's n_cols, asserted above, checked by Csr::from_rows).
                unsafe { chunk_rgb_avx2(&rows, t0, tn, xs, &mut buf) };
            } else {
                chunk_rgb_body(&rows, t0, tn, xs, &mut buf, target_rgb_generic);
            }
            #[cfg(not(target_arch = "x86_64"))]
            chunk_rgb_body(&rows, t0, tn, xs, &mut buf, target_rgb_generic);
            for (b, row) in buf.iter().enumerate() {
                let o = (b * nt + t0) * 3;
                out[o..o + tn * 3].copy_from_slice(&row[..tn * 3]);
            }
        }
    }

    /// A block of pixels through the global-gradient operator in double
    /// precision: one gradient solve for all of the block's channels.
    fn apply_block_global(&self, inp: &[f32], nb: usize, ch: usize, out: &mut [f32]) {
        let g = self.global.as_ref().expect("global operator");
        let (ns, nt, lanes) = (self.n_samples, self.n_targets, nb * ch);
        let mut xs = vec![0f64; ns * lanes];
        for b in 0..nb {
            for s in 0..ns {
                for c in 0..ch {
                    xs[s * lanes + b * ch + c] = inp[(b * ns + s) * ch + c] as f64;
                }
            }
        }
        let mut grads = vec![0.0; g.rhs.n_rows() * lanes];
        let mut scratch = vec![0.0; grads.len()];
        g.rhs.mul_interleaved(&xs, lanes, &mut grads);
        g.factor.solve_interleaved(&mut grads, lanes, &mut scratch);
        let mut direct = vec![0.0; nt * lanes];
        let mut extra = vec![0.0; nt * lanes];
        self.direct.mul_interleaved(&xs, lanes, &mut direct);
        g.gradient_weights.mul_interleaved(&grads, lanes, &mut extra);
        for t in 0..nt {
            for b in 0..nb {
                for c in 0..ch {
                    let i = t * lanes + b * ch + c;
                    out[(b * nt + t) * ch + c] = (direct[i] + extra[i]) as f32;
                }
            }
        }
    }

    fn apply_pixel_f32(&self, inp: &[f32], ch: usize, out: &mut [f32]) {
        let d = &self.direct;
        for t in 0..self.n_targets {
            let o = &mut out[t * ch..(t + 1) * ch];
            o.fill(0.0);
            for k in d.row_ptr[t]..d.row_ptr[t + 1] {
                let s = d.cols[k] as usize * ch;
                let w = self.direct_f32[k];
                for c in 0..ch {
                    o[c] += w * inp[s + c];
                }
            }
        }
    }
}

/// A virtual sample: its HU pair `(light, view)` and its weights on the
/// measured samples (by index).
pub type VirtualPair = ((usize, usize), Vec<(usize, f64)>);

/// One operator row under construction: (column, weight) terms.
type SparseRow = Vec<(usize, f64)>;

/// Pixels per block in the tile kernels.
const PIXEL_BLOCK: usize = 8;
const RGB_LANES: usize = 3 * PIXEL_BLOCK;
/// Targets per output chunk of the blocked RGB kernel (8 × 3 × 64 floats: 6 KiB).
const TARGET_CHUNK: usize = 64;

/// What the blocked RGB kernel reads of an operator: its rows, their f32
/// weights, and the clamp support's rows when the clamp is local.
struct RgbRows<'a> {
    direct: &'a Csr,
    weights: &'a [f32],
    support: Option<&'a Csr>,
}

/// Targets `t0..t0 + tn` of a block into `buf` (per pixel, 3 × tn values),
/// each through `target`. Inlined into its callers so that the AVX2 one
/// inlines the AVX2 target kernel (a call per target costs as much as a
/// linear row).
#[inline(always)]
fn chunk_rgb_body(
    r: &RgbRows,
    t0: usize,
    tn: usize,
    xs: &[[f32; RGB_LANES]],
    buf: &mut [[f32; 3 * TARGET_CHUNK]; PIXEL_BLOCK],
    target: impl Fn(&[u32], &[f32], &[u32], &[[f32; RGB_LANES]], &mut [f32; RGB_LANES]),
) {
    let mut acc = [0f32; RGB_LANES];
    for tt in 0..tn {
        let t = t0 + tt;
        let (a, b) = (r.direct.row_ptr[t], r.direct.row_ptr[t + 1]);
        // ValueClamp::Local in the kernel: the support's samples are already
        // transposed to 24 lanes, so the bounds cost a few vector min/max per
        // target instead of a second pass.
        let sup = r.support.map_or(&[][..], |s| s.row(t).0);
        target(&r.direct.cols[a..b], &r.weights[a..b], sup, xs, &mut acc);
        for (p, row) in buf.iter_mut().enumerate() {
            row[tt * 3..tt * 3 + 3].copy_from_slice(&acc[p * 3..p * 3 + 3]);
        }
    }
}

/// [`chunk_rgb_body`] with [`target_rgb_avx2`].
///
/// # Safety
///
/// As [`target_rgb_avx2`], for every row of `r` in the chunk.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn chunk_rgb_avx2(
    r: &RgbRows,
    t0: usize,
    tn: usize,
    xs: &[[f32; RGB_LANES]],
    buf: &mut [[f32; 3 * TARGET_CHUNK]; PIXEL_BLOCK],
) {
    // SAFETY: the caller's contract.
    chunk_rgb_body(r, t0, tn, xs, buf, |c, w, s, x, a| unsafe {
        target_rgb_avx2(c, w, s, x, a)
    });
}

/// One target of a block: the operator row (`acc = Σ w · xs[col]`), then,
/// for a non-empty `sup`, the local clamp to the range of those samples.
fn target_rgb_generic(cols: &[u32], weights: &[f32], sup: &[u32], xs: &[[f32; RGB_LANES]], acc: &mut [f32; RGB_LANES]) {
    row_rgb_generic(cols, weights, xs, acc);
    if let Some((&first, rest)) = sup.split_first() {
        let (mut lo, mut hi) = (xs[first as usize], xs[first as usize]);
        for &k in rest {
            let x = &xs[k as usize];
            for l in 0..RGB_LANES {
                lo[l] = lo[l].min(x[l]);
                hi[l] = hi[l].max(x[l]);
            }
        }
        for l in 0..RGB_LANES {
            acc[l] = acc[l].max(lo[l]).min(hi[l]);
        }
    }
}

/// [`target_rgb_generic`] in AVX2: the row in two interleaved chains of
/// fused multiply-adds (one chain is bound by the FMA latency, not its
/// throughput: a cubic row has ~19 weights) and the clamp in vector
/// min/max. The sum's order differs from the scalar kernel's by rounding
/// only.
///
/// # Safety
///
/// The processor must have AVX2 and FMA, and every index in `cols` and
/// `sup` must be `< xs.len()`: `xs` is read without bounds checks (extra
/// entries of the longer of `cols` and `weights` are ignored). Operator
/// rows satisfy it because [`Csr::from_rows`] refuses any column `>= n_cols`,
/// and the block kernel asserts both matrices' `n_cols == xs.len()` before
/// calling.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn target_rgb_avx2(
    cols: &[u32],
    weights: &[f32],
    sup: &[u32],
    xs: &[[f32; RGB_LANES]],
    acc: &mut [f32; RGB_LANES],
) {
    use std::arch::x86_64::*;
    let z = _mm256_setzero_ps();
    let (mut a0, mut a1, mut a2, mut b0, mut b1, mut b2) = (z, z, z, z, z, z);
    let len = cols.len().min(weights.len());
    let mut i = 0;
    while i + 1 < len {
        let x = xs.get_unchecked(*cols.get_unchecked(i) as usize).as_ptr();
        let y = xs.get_unchecked(*cols.get_unchecked(i + 1) as usize).as_ptr();
        let (wx, wy) = (
            _mm256_set1_ps(*weights.get_unchecked(i)),
            _mm256_set1_ps(*weights.get_unchecked(i + 1)),
        );
        a0 = _mm256_fmadd_ps(wx, _mm256_loadu_ps(x), a0);
        a1 = _mm256_fmadd_ps(wx, _mm256_loadu_ps(x.add(8)), a1);
        a2 = _mm256_fmadd_ps(wx, _mm256_loadu_ps(x.add(16)), a2);
        b0 = _mm256_fmadd_ps(wy, _mm256_loadu_ps(y), b0);
        b1 = _mm256_fmadd_ps(wy, _mm256_loadu_ps(y.add(8)), b1);
        b2 = _mm256_fmadd_ps(wy, _mm256_loadu_ps(y.add(16)), b2);
        i += 2;
    }
    if i < len {
        let x = xs.get_unchecked(*cols.get_unchecked(i) as usize).as_ptr();
        let wx = _mm256_set1_ps(*weights.get_unchecked(i));
        a0 = _mm256_fmadd_ps(wx, _mm256_loadu_ps(x), a0);
        a1 = _mm256_fmadd_ps(wx, _mm256_loadu_ps(x.add(8)), a1);
        a2 = _mm256_fmadd_ps(wx, _mm256_loadu_ps(x.add(16)), a2);
    }
    let (mut a0, mut a1, mut a2) = (_mm256_add_ps(a0, b0), _mm256_add_ps(a1, b1), _mm256_add_ps(a2, b2));
    if let Some((&first, rest)) = sup.split_first() {
        let x = xs.get_unchecked(first as usize).as_ptr();
        let (mut l0, mut l1, mut l2) = (
            _mm256_loadu_ps(x),
            _mm256_loadu_ps(x.add(8)),
            _mm256_loadu_ps(x.add(16)),
        );
        let (mut h0, mut h1, mut h2) = (l0, l1, l2);
        for &k in rest {
            let x = xs.get_unchecked(k as usize).as_ptr();
            let (v0, v1, v2) = (
                _mm256_loadu_ps(x),
                _mm256_loadu_ps(x.add(8)),
                _mm256_loadu_ps(x.add(16)),
            );
            (l0, l1, l2) = (_mm256_min_ps(v0, l0), _mm256_min_ps(v1, l1), _mm256_min_ps(v2, l2));
            (h0, h1, h2) = (_mm256_max_ps(v0, h0), _mm256_max_ps(v1, h1), _mm256_max_ps(v2, h2));
        }
        // max(acc, lo) then min(·, hi). Equal to the scalar f32::max/min for
        // finite samples (readers refuse NaN and infinities). With a NaN the
        // vector min/max return their second operand: the order above skips
        // a NaN after the first support sample, as f32::min does, and a NaN
        // `acc` becomes `lo`, as `acc.max(lo)` does; only a NaN first
        // support sample differs (the scalar kernel skips it too).
        a0 = _mm256_min_ps(_mm256_max_ps(a0, l0), h0);
        a1 = _mm256_min_ps(_mm256_max_ps(a1, l1), h1);
        a2 = _mm256_min_ps(_mm256_max_ps(a2, l2), h2);
    }
    let p = acc.as_mut_ptr();
    _mm256_storeu_ps(p, a0);
    _mm256_storeu_ps(p.add(8), a1);
    _mm256_storeu_ps(p.add(16), a2);
}

/// One operator row applied to a block: acc = Σ w · xs[col].
fn row_rgb_generic(cols: &[u32], weights: &[f32], xs: &[[f32; RGB_LANES]], acc: &mut [f32; RGB_LANES]) {
    *acc = [0.0; RGB_LANES];
    for (&c, &w) in cols.iter().zip(weights) {
        for (a, x) in acc.iter_mut().zip(&xs[c as usize]) {
            *a += w * x;
        }
    }
}

fn clamp_pixel(inp: &[f32], ch: usize, out: &mut [f32]) {
    if ch == 3 {
        let (mut lo, mut hi) = ([0f32; 3], [f32::NEG_INFINITY; 3]);
        for x in inp.chunks_exact(3) {
            for c in 0..3 {
                lo[c] = lo[c].min(x[c]);
                hi[c] = hi[c].max(x[c]);
            }
        }
        for c in 0..3 {
            hi[c] = hi[c].max(lo[c]);
        }
        for o in out.chunks_exact_mut(3) {
            for c in 0..3 {
                o[c] = o[c].clamp(lo[c], hi[c]);
            }
        }
        return;
    }
    for c in 0..ch {
        let (lo, hi) = sample_range(inp.iter().skip(c).step_by(ch).map(|&v| v as f64));
        let (lo, hi) = (lo as f32, hi as f32);
        for o in out.iter_mut().skip(c).step_by(ch) {
            *o = o.clamp(lo, hi);
        }
    }
}

/// The [`ValueClamp::SampleRange`] bounds of one channel of a pixel:
/// [min(0, min sample), max sample].
pub fn sample_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, f64::NEG_INFINITY);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi.max(lo))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize, step: usize) -> Vec<(usize, usize)> {
        let mut pairs = vec![];
        for l in 0..n {
            for v in 0..n {
                let border = l == 0 || v == 0 || l == n - 1 || v == n - 1;
                if border || (l.is_multiple_of(step) && v.is_multiple_of(step)) {
                    pairs.push((l, v));
                }
            }
        }
        pairs
    }

    fn all_schemes() -> [Interpolation; 4] {
        [
            Interpolation::Linear,
            Interpolation::Natural,
            Interpolation::Cubic(GradientEstimator::Local),
            Interpolation::Cubic(GradientEstimator::Global),
        ]
    }

    #[test]
    fn every_pair_reproduces_the_input_exactly() {
        let n = 9;
        let pairs: Vec<_> = (0..n).flat_map(|l| (0..n).map(move |v| (l, v))).collect();
        let vals: Vec<f32> = (0..n * n * 3).map(|i| ((i * 7919) % 101) as f32 * 0.37 - 3.0).collect();
        for m in all_schemes() {
            let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error).unwrap();
            let mut out = vec![0.0; vals.len()];
            op.apply_tile(&vals, 3, &mut out).unwrap();
            assert_eq!(out, vals, "{m}");
        }
    }

    #[test]
    fn measured_samples_are_returned_exactly_and_linear_data_is_reproduced() {
        let n = 17;
        let pairs = lattice(n, 4);
        let f = |l: usize, v: usize| 0.25 + 0.125 * l as f64 - 0.0625 * v as f64;
        let s: Vec<f64> = pairs.iter().map(|&(l, v)| f(l, v)).collect();
        for m in all_schemes() {
            let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
                .unwrap()
                .with_clamp(ValueClamp::None);
            let mut out = vec![0.0; n * n];
            op.apply_f64(&s, 1, &mut out);
            for &(l, v) in &pairs {
                assert_eq!(out[l * n + v], f(l, v), "{m} sample ({l},{v})");
            }
            for l in 0..n {
                for v in 0..n {
                    assert!(
                        (out[l * n + v] - f(l, v)).abs() < 1e-9,
                        "{m} reproduces planes at ({l},{v})"
                    );
                }
            }
        }
    }

    #[test]
    fn f32_tile_path_matches_f64_path() {
        let n = 21;
        let pairs = lattice(n, 3);
        let s64: Vec<f64> = (0..pairs.len() * 3).map(|i| ((i * 37) % 17) as f64 / 7.0).collect();
        let s32: Vec<f32> = s64.iter().map(|&v| v as f32).collect();
        for m in all_schemes() {
            let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error).unwrap();
            let mut o64 = vec![0.0; n * n * 3];
            let mut o32 = vec![0.0f32; n * n * 3];
            op.apply_f64(&s64, 3, &mut o64);
            op.apply_tile(&s32, 3, &mut o32).unwrap();
            for (a, b) in o64.iter().zip(&o32) {
                assert!((a - *b as f64).abs() < 1e-5, "{m}");
            }
        }
    }

    #[test]
    fn blocked_tile_kernel_matches_per_pixel_reference() {
        let n = 15;
        let pairs = lattice(n, 3);
        let pixels = 19; // two full blocks of 8 and a remainder of 3
        let ns = pairs.len();
        let input: Vec<f32> = (0..pixels * ns * 3)
            .map(|i| ((i * 7919) % 1009) as f32 / 97.0)
            .collect();
        for m in all_schemes() {
            let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error).unwrap();
            let mut out = vec![0.0f32; pixels * n * n * 3];
            op.apply_tile(&input, 3, &mut out).unwrap();
            for p in 0..pixels {
                let s: Vec<f64> = input[p * ns * 3..(p + 1) * ns * 3].iter().map(|&v| v as f64).collect();
                let mut o = vec![0.0; n * n * 3];
                op.apply_f64(&s, 3, &mut o);
                for (a, b) in o.iter().zip(&out[p * n * n * 3..(p + 1) * n * n * 3]) {
                    assert!((a - *b as f64).abs() < 1e-4, "{m} pixel {p}: {a} vs {b}");
                }
            }
        }
    }

    /// A pixel's values do not depend on how an image is cut into tiles:
    /// the tile as a whole equals the tile in pieces of 5, 3 and 11 pixels
    /// (partial blocks take the blocked kernel, padded), bit for bit, with
    /// every clamp.
    /// 19 pixels of samples on a 15-direction lattice: (n, pairs, pixels,
    /// samples, targets, input).
    #[allow(clippy::type_complexity)]
    fn nineteen_pixels() -> (usize, Vec<(usize, usize)>, usize, usize, usize, Vec<f32>) {
        let n = 15;
        let pairs = lattice(n, 3);
        let (pixels, ns, nt) = (19, pairs.len(), n * n);
        let input: Vec<f32> = (0..pixels * ns * 3)
            .map(|i| ((i * 7919) % 1009) as f32 / 97.0 - 1.0)
            .collect();
        (n, pairs, pixels, ns, nt, input)
    }

    #[test]
    fn values_do_not_depend_on_the_tiling() {
        let (n, pairs, pixels, ns, nt, input) = nineteen_pixels();
        for m in all_schemes() {
            for clamp in [
                ValueClamp::Local,
                ValueClamp::SampleRange,
                ValueClamp::None,
                ValueClamp::NonNegative,
            ] {
                let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
                    .unwrap()
                    .with_clamp(clamp);
                let mut whole = vec![0.0f32; pixels * nt * 3];
                op.apply_tile(&input, 3, &mut whole).unwrap();
                let mut pieces = vec![0.0f32; pixels * nt * 3];
                let mut first = 0;
                for len in [5, 3, 11] {
                    op.apply_tile(
                        &input[first * ns * 3..(first + len) * ns * 3],
                        3,
                        &mut pieces[first * nt * 3..(first + len) * nt * 3],
                    )
                    .unwrap();
                    first += len;
                }
                assert!(whole == pieces, "{m}, clamp {clamp:?}");
            }
        }
    }

    /// `part` (pixels × targets.len() × 3, from an operator of `targets`)
    /// holds bit for bit the values of `whole` (pixels × nt × 3) at `targets`.
    fn assert_same_bits(part: &[f32], whole: &[f32], targets: &[usize], pixels: usize, nt: usize, what: &str) {
        let k = targets.len();
        for p in 0..pixels {
            for (j, &t) in targets.iter().enumerate() {
                let a = &part[(p * k + j) * 3..(p * k + j) * 3 + 3];
                let b = &whole[(p * nt + t) * 3..(p * nt + t) * 3 + 3];
                assert!(
                    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{what}, pixel {p}, target {t}: {a:?} against {b:?}"
                );
            }
        }
    }

    #[test]
    fn selected_targets_equal_the_whole_operators_bit_for_bit() {
        let (n, pairs, pixels, _, nt, input) = nineteen_pixels();
        // A band of two views (targets light · n + view), and an unordered
        // pick with a repeat.
        let band: Vec<usize> = (3..5).flat_map(|v| (0..n).map(move |l| l * n + v)).collect();
        let pick = vec![200, 0, 17, 17, 224, 96];
        for m in all_schemes() {
            for clamp in [ValueClamp::Local, ValueClamp::SampleRange, ValueClamp::None] {
                let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
                    .unwrap()
                    .with_clamp(clamp);
                let mut whole = vec![0.0f32; pixels * nt * 3];
                op.apply_tile(&input, 3, &mut whole).unwrap();
                for targets in [&band, &pick] {
                    let sub = op.select_targets(targets).unwrap();
                    assert_eq!(sub.n_targets(), targets.len());
                    let mut part = vec![0.0f32; pixels * targets.len() * 3];
                    sub.apply_tile(&input, 3, &mut part).unwrap();
                    assert_same_bits(&part, &whole, targets, pixels, nt, &format!("{m}, clamp {clamp:?}"));
                }
            }
        }
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::Linear, OutsideHull::Error).unwrap();
        assert!(op.select_targets(&[nt]).is_err());
    }

    #[test]
    fn selected_targets_of_a_basis_reconstruction_equal_the_whole_operators_bit_for_bit() {
        // A band of a basis+residual operator has few terms per row, as few as
        // the basis alone's selection: it must still add them as the whole does.
        let (n, pairs, pixels, _, nt, input) = nineteen_pixels();
        let layout = crate::Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)]).unwrap();
        assert_eq!(layout.len(), n);
        let k = 5;
        let basis = crate::basis::Basis {
            layout: crate::plan::LayoutSpec::of(&layout),
            n_pairs: nt,
            k,
            vectors: (0..nt * k).map(|i| ((i * 7919) % 613) as f32 / 613.0 - 0.3).collect(),
            singular_values: vec![1.0; k],
            provenance: serde_json::json!({"test": true}),
        };
        let fit = crate::basis::BasisFit {
            basis: std::sync::Arc::new(basis),
            rank: k,
            ridge: 0.01,
        };
        let indices: Vec<usize> = pairs.iter().map(|&(l, v)| l * n + v).collect();
        let band: Vec<usize> = (3..5).flat_map(|v| (0..n).map(move |l| l * n + v)).collect();
        // Three targets off the samples: at most 9 terms, the number of samples.
        let pick = vec![17, 100, 201];
        for m in [Interpolation::Basis, Interpolation::BasisResidual] {
            for clamp in [ValueClamp::NonNegative, ValueClamp::None] {
                let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
                    .unwrap()
                    .with_clamp(clamp)
                    .with_basis(&fit, &indices)
                    .unwrap();
                let mut whole = vec![0.0f32; pixels * nt * 3];
                op.apply_tile(&input, 3, &mut whole).unwrap();
                for targets in [&band, &pick] {
                    let sub = op.select_targets(targets).unwrap();
                    let mut part = vec![0.0f32; pixels * targets.len() * 3];
                    sub.apply_tile(&input, 3, &mut part).unwrap();
                    assert_same_bits(&part, &whole, targets, pixels, nt, &format!("{m}, clamp {clamp:?}"));
                }
            }
        }
    }

    #[test]
    fn targets_outside_the_hull_are_an_error_or_nearest() {
        let n = 9;
        let pairs: Vec<_> = lattice(n, 2).into_iter().filter(|&(l, _)| l > 0).collect();
        let e = InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::CUBIC, OutsideHull::Error)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("9 target position(s) lie outside"), "{e}");
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::CUBIC, OutsideHull::Nearest).unwrap();
        let s: Vec<f64> = pairs.iter().map(|&(l, v)| (l * 10 + v) as f64).collect();
        let mut out = vec![0.0; n * n];
        op.apply_f64(&s, 1, &mut out);
        assert_eq!(out[8], 18.0, "(light 0, view 8) copies (light 1, view 8)");
    }

    #[test]
    fn local_clamp_bounds_each_target_by_its_own_triangle() {
        // A spike among zeros: the raw cubic rings below zero and the local
        // clamp keeps every target inside its triangle's corner values.
        let n = 9;
        let mut pairs = Vec::new();
        for l in (0..n).step_by(2) {
            for v in (0..n).step_by(2) {
                pairs.push((l, v));
            }
        }
        pairs.push((4, 5));
        let spike = pairs.iter().position(|&p| p == (4, 4)).unwrap();
        let mut s = vec![0.1; pairs.len()];
        s[spike] = 10.0;
        let raw = InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::CUBIC, OutsideHull::Error)
            .unwrap()
            .with_clamp(ValueClamp::None);
        let mut out = vec![0.0; n * n];
        raw.apply_f64(&s, 1, &mut out);
        assert!(out.iter().any(|&v| v < 0.1 - 1e-6), "the raw cubic undershoots");
        let local = raw.with_clamp(ValueClamp::Local);
        local.apply_f64(&s, 1, &mut out);
        for t in 0..n * n {
            let sup = local.support(t);
            let lo = sup.iter().map(|&k| s[k as usize]).fold(f64::INFINITY, f64::min);
            let hi = sup.iter().map(|&k| s[k as usize]).fold(f64::NEG_INFINITY, f64::max);
            assert!(
                out[t] >= lo - 1e-12 && out[t] <= hi + 1e-12,
                "target {t}: {} not in [{lo}, {hi}]",
                out[t]
            );
        }
        for (k, &(l, v)) in pairs.iter().enumerate() {
            assert_eq!(out[l * n + v], s[k], "measured values are kept");
        }
        // Linear interpolation never leaves its triangle's range: unchanged.
        let lin = InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::Linear, OutsideHull::Error).unwrap();
        let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * n]);
        lin.with_clamp(ValueClamp::Local).apply_f64(&s, 1, &mut a);
        InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::Linear, OutsideHull::Error)
            .unwrap()
            .with_clamp(ValueClamp::None)
            .apply_f64(&s, 1, &mut b);
        assert_eq!(a, b);
    }

    #[test]
    fn local_clamp_in_the_blocked_kernel_equals_the_per_pixel_path() {
        // 8-pixel RGB blocks clamp inside the kernel, the rest in a pass after
        // it; both must give the double-precision reference's values.
        let n = 12;
        let pairs: Vec<(usize, usize)> = (0..n * n)
            .filter(|&t: &usize| {
                t.is_multiple_of(5) || t.is_multiple_of(n) || t % n == n - 1 || t / n == 0 || t / n == n - 1
            })
            .map(|t| (t / n, t % n))
            .collect();
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, Interpolation::CUBIC, OutsideHull::Error)
            .unwrap()
            .with_clamp(ValueClamp::Local);
        let ns = pairs.len();
        let pixels = 11; // one full block of 8 and a remainder of 3
        let mut state = 7u64;
        let input: Vec<f32> = (0..pixels * ns * 3)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (state >> 40) as f32 / (1u64 << 24) as f32;
                if u > 0.97 {
                    20.0 * u
                } else {
                    u * 0.2
                }
            })
            .collect();
        let mut out = vec![0f32; pixels * n * n * 3];
        op.apply_tile(&input, 3, &mut out).unwrap();
        for p in 0..pixels {
            let s: Vec<f64> = input[p * ns * 3..(p + 1) * ns * 3].iter().map(|&v| v as f64).collect();
            let mut want = vec![0.0; n * n * 3];
            op.apply_f64(&s, 3, &mut want);
            for (i, (&got, &w)) in out[p * n * n * 3..(p + 1) * n * n * 3].iter().zip(&want).enumerate() {
                assert!(
                    (got as f64 - w).abs() <= 1e-4 * (1.0 + w.abs()),
                    "pixel {p}, value {i}: {got} vs {w}"
                );
            }
        }
    }

    #[test]
    fn sample_range_clamp_bounds_overshoot_next_to_a_spike() {
        let n = 21;
        let pairs = lattice(n, 2);
        // A single sharp spike among zeros: cubic rings around it.
        let s: Vec<f64> = pairs
            .iter()
            .map(|&(l, v)| if (l, v) == (10, 10) { 1e4 } else { 0.0 })
            .collect();
        for m in all_schemes() {
            let raw = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
                .unwrap()
                .with_clamp(ValueClamp::None);
            let mut out = vec![0.0; n * n];
            raw.apply_f64(&s, 1, &mut out);
            assert!(out.iter().all(|v| v.is_finite()));
            let clamped = raw.with_clamp(ValueClamp::SampleRange);
            clamped.apply_f64(&s, 1, &mut out);
            assert!(out.iter().all(|&v| (0.0..=1e4).contains(&v)), "{m}");
            assert_eq!(out[10 * n + 10], 1e4);
        }
    }

    #[test]
    fn virtual_samples_fold_into_the_measured_ones() {
        let n = 9;
        let pairs = lattice(n, 4);
        // A virtual sample at (2, 2) = mean of samples at (0, 0) and (4, 4).
        let i00 = pairs.iter().position(|&p| p == (0, 0)).unwrap();
        let i44 = pairs.iter().position(|&p| p == (4, 4)).unwrap();
        let virtuals = vec![((2, 2), vec![(i00, 0.5), (i44, 0.5)])];
        let s: Vec<f64> = pairs.iter().map(|&(l, v)| (l * 10 + v) as f64).collect();
        for m in all_schemes() {
            let op = InterpolationOperator::for_hu_grid_with_virtual(n, n, &pairs, &virtuals, m, OutsideHull::Error)
                .unwrap()
                .with_clamp(ValueClamp::None);
            assert_eq!(op.n_samples(), pairs.len());
            let mut out = vec![0.0; n * n];
            op.apply_f64(&s, 1, &mut out);
            assert!(
                (out[2 * n + 2] - 22.0).abs() < 1e-12,
                "{m}: virtual value {}",
                out[2 * n + 2]
            );
            assert_eq!(out[4 * n + 4], 44.0);
        }
        let bad = vec![((2, 2), vec![(999, 1.0)])];
        assert!(InterpolationOperator::for_hu_grid_with_virtual(
            n,
            n,
            &pairs,
            &bad,
            Interpolation::Linear,
            OutsideHull::Error
        )
        .is_err());
    }

    #[test]
    fn wrong_tile_sizes_are_errors() {
        let op = InterpolationOperator::for_hu_grid(5, 5, &lattice(5, 2), Interpolation::Linear, OutsideHull::Error)
            .unwrap();
        let mut out = vec![0.0; 25 * 3];
        assert!(op.apply_tile(&[0.0; 10], 3, &mut out).is_err());
    }

    #[test]
    fn pairs_outside_the_image_are_errors() {
        let e = InterpolationOperator::for_hu_grid(
            5,
            5,
            &[(0, 0), (5, 0), (0, 4)],
            Interpolation::Linear,
            OutsideHull::Error,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("sample 1 is pair (light 5, view 0)"), "{e}");
    }

    /// The scalar target kernel is what every non-AVX2 machine runs; on an
    /// AVX2 machine the block kernel never calls it, so compare the two
    /// directly (random columns with repeats, weights and values), without
    /// and with a clamp support, and the scalar one against an f64 sum.
    #[test]
    fn scalar_and_avx2_target_kernels_agree() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let ns = 37;
        let xs: Vec<[f32; RGB_LANES]> = (0..ns)
            .map(|_| std::array::from_fn(|_| (next() % 10_000) as f32 / 997.0 - 3.0))
            .collect();
        for len in [0usize, 1, 2, 3, 16, 19, 64] {
            let mut cols: Vec<u32> = (0..len).map(|_| (next() % ns as u64) as u32).collect();
            if len > 2 {
                cols[1] = cols[0]; // a repeated column
            }
            let weights: Vec<f32> = (0..len).map(|_| (next() % 2000) as f32 / 1000.0 - 1.0).collect();
            let sup: Vec<u32> = (0..3).map(|_| (next() % ns as u64) as u32).collect();
            for support in [&[][..], &sup[..1], &sup[..]] {
                let mut scalar = [f32::NAN; RGB_LANES];
                target_rgb_generic(&cols, &weights, support, &xs, &mut scalar);
                // An independent sum in f64, clamped to the support's range.
                for l in 0..RGB_LANES {
                    let mut want: f64 = cols
                        .iter()
                        .zip(&weights)
                        .map(|(&c, &w)| w as f64 * xs[c as usize][l] as f64)
                        .sum();
                    if !support.is_empty() {
                        let v = support.iter().map(|&k| xs[k as usize][l] as f64);
                        let (lo, hi) = (v.clone().fold(f64::MAX, f64::min), v.fold(f64::MIN, f64::max));
                        want = want.clamp(lo, hi);
                    }
                    assert!(
                        (scalar[l] as f64 - want).abs() < 1e-4,
                        "scalar len {len} lane {l}: {} vs {want}",
                        scalar[l]
                    );
                }
                #[cfg(target_arch = "x86_64")]
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    let mut avx = [f32::NAN; RGB_LANES];
                    // SAFETY: the features are present and every column and
                    // support index is < xs.len().
                    unsafe { target_rgb_avx2(&cols, &weights, support, &xs, &mut avx) };
                    for l in 0..RGB_LANES {
                        assert!(
                            (avx[l] - scalar[l]).abs() < 1e-4,
                            "len {len} support {} lane {l}: {} vs {}",
                            support.len(),
                            avx[l],
                            scalar[l]
                        );
                    }
                }
            }
        }
    }
}
