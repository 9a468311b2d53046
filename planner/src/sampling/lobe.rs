//! A microfacet lobe fitted to the slices: the greedy's second model of
//! the ABRDF (issue 13).
//!
//! The slices' product model (SPEC §5, [`super::approx`]) is exact on the
//! slice lines and separable off them, so it cannot put a highlight where
//! no slice crosses it: for an anisotropic lobe it smears the narrow axis
//! along the wide one (the synthetic brushed metals: greedy placement on it
//! reached 37–74 % of the attainable gain). A physical model extrapolates
//! by geometry instead. Greedy placement on an analytic anisotropic GGX lobe
//! with the true parameters reached 78–97 % there
//! (docs/results/2026-12-17-lobe-model.md). Where the lobe fitted here
//! explains the slices, the default (`auto`) places on both models at once
//! ([`with_product`]) and reaches 61–85 % on those metals: the lobe alone
//! lost up to 2 dB to the product model on the glazed tile, both together
//! never more than 0.21 dB on any material tried.
//!
//! The model, per direction pair (unit irradiance, so BRDF × cos θi):
//!
//! `f = kd · cos θi + ks · D(h) / (4 cos θv)`,
//!
//! D the anisotropic GGX distribution with roughness αx, αy along axes
//! rotated by ψ from the image's x axis, h the half vector (no Fresnel and
//! no shadowing: the slices cannot separate them from D at 15° steps).
//! The fit is a grid search over (αx, αy, ψ) with (kd, ks) by non-negative
//! least squares on the 184 distinct slice directions, in linear units, as
//! the greedy's own objective is. Its quality is the share of the slices'
//! variance it leaves unexplained; [`LobeFit::explains`] decides whether the
//! planner may use it.

use super::config::GreedyModel;
use super::slices::{slice_directions, SliceKind, SliceSet};
use crate::layout::{Direction, Layout};
use crate::vec3::add;

/// Roughness grid of the fit: 16 values log-spaced over [0.02, 1].
const ALPHAS: usize = 16;
/// Orientations tried: 0°, 15°, …, 75° (the lobe is symmetric under
/// ψ + 180°, and ψ + 90° is the same lobe with αx and αy swapped).
const ORIENTATIONS: usize = 6;

/// The fitted lobe.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LobeFit {
    /// Diffuse albedo term (× cos θi).
    pub kd: f64,
    /// Specular scale.
    pub ks: f64,
    /// GGX roughness along the lobe's first axis.
    pub alpha_x: f64,
    /// GGX roughness along the lobe's second axis.
    pub alpha_y: f64,
    /// Angle of the first axis from the image's x axis, degrees.
    pub orientation_deg: f64,
    /// Unexplained share of the slices' variance, 1 − R² (0 = exact).
    pub unexplained: f64,
}

/// Unexplained variance below which the fitted lobe is trusted as the
/// greedy's model: it then describes the slices almost as well as the
/// product model (which reproduces them exactly) while extrapolating by
/// geometry. Measured on the project's materials (the doc above): the
/// glossy, sharp, broad and brushed ones fit to 0.003–0.07; the weave,
/// whose highlight is off the slice lines, to 0.32 and the deep-shadowed
/// matte ones to 0.29–0.31.
pub const MAX_UNEXPLAINED: f64 = 0.1;

/// Weight of the product model beside the lobe when `auto` places on
/// both (each at unit RMS; the greedy's squared error then weighs the
/// product model 1/16 of the lobe). The greedy then keeps the interpolation error
/// of both models low, so a plan stays good for whichever of the two is
/// wrong. Measured over 39 cells (13 materials × 3 counts) (docs/results/2026-12-17-lobe-model.md):
/// the lobe alone gains most on the brushed metals but loses up to 2.0 dB
/// to the product model on the glazed tile; both models at weights 1, 0.75,
/// 0.5, 0.25 lose at most 0.18–0.30 dB to it, and 0.25 keeps most of the
/// lobe's gain (mean share of the ceiling 79.8 % against the lobe's 78.9 %
/// and the product model's 68.5 %).
pub const PRODUCT_WEIGHT: f64 = 0.25;

/// Two channels per pair for the greedy: the product model at
/// [`PRODUCT_WEIGHT`] and the lobe, each scaled to unit RMS first.
pub fn with_product(lobe: &[f64], product: &[f64]) -> Vec<f64> {
    let rms = |v: &[f64]| {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64)
            .sqrt()
            .max(1e-30)
    };
    let (rp, rl) = (rms(product), rms(lobe));
    product
        .iter()
        .zip(lobe)
        .flat_map(|(p, l)| [PRODUCT_WEIGHT * p / rp, l / rl])
        .collect()
}

/// D(h) / (4 cos θv) for the lobe (αx, αy, ψ given as cos/sin).
fn specular(wi: [f64; 3], wv: [f64; 3], ax: f64, ay: f64, c: f64, s: f64) -> f64 {
    if wi[2] <= 0.0 || wv[2] <= 0.0 {
        return 0.0;
    }
    // h / |h| by division (the measured plans were made with these exact values).
    let h = add(wi, wv);
    let l = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
    ggx_d([h[0] / l, h[1] / l, h[2] / l], ax, ay, c, s) / (4.0 * wv[2].max(0.05))
}

/// The anisotropic GGX distribution D(h) for a unit half vector `h`, with
/// roughness `ax` along the axis at angle ψ from x (`c`, `s` = cos ψ,
/// sin ψ) and `ay` across it.
fn ggx_d(h: [f64; 3], ax: f64, ay: f64, c: f64, s: f64) -> f64 {
    let (u, v) = (h[0] * c + h[1] * s, -h[0] * s + h[1] * c);
    let q = u * u / (ax * ax) + v * v / (ay * ay) + h[2] * h[2];
    1.0 / (std::f64::consts::PI * ax * ay * q * q)
}

impl LobeFit {
    /// The model's value for light `wi` and view `wv` (unit vectors, z up).
    pub fn value(&self, wi: [f64; 3], wv: [f64; 3]) -> f64 {
        if wi[2] <= 0.0 || wv[2] <= 0.0 {
            return 0.0;
        }
        let (s, c) = self.orientation_deg.to_radians().sin_cos();
        self.kd * wi[2] + self.ks * specular(wi, wv, self.alpha_x, self.alpha_y, c, s)
    }

    /// The model over the layout's HU image (light-major, `n × n`).
    pub fn hu_image(&self, layout: &Layout) -> Vec<f64> {
        let dirs: Vec<[f64; 3]> = layout.directions.iter().map(Direction::unit_vector).collect();
        let n = dirs.len();
        (0..n * n).map(|t| self.value(dirs[t / n], dirs[t % n])).collect()
    }

    /// Whether the fit explains the slices well enough to plan on
    /// ([`MAX_UNEXPLAINED`]) and has a lobe at all.
    pub fn explains(&self) -> bool {
        self.ks > 0.0 && self.unexplained <= MAX_UNEXPLAINED
    }

    /// What a plan records of it.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "kd": self.kd,
            "ks": self.ks,
            "alpha_x": self.alpha_x,
            "alpha_y": self.alpha_y,
            "orientation_deg": self.orientation_deg,
            "unexplained": self.unexplained,
            "trusted": self.explains(),
        })
    }
}

/// What the greedy places on, for a [`GreedyModel`] and the slices: the
/// one rule the one-shot plan and the adaptive planner's round 1 share.
#[derive(Debug, Clone)]
pub struct GreedyModels {
    /// The mode asked for.
    pub mode: GreedyModel,
    /// The lobe fitted to the slices (None with `slices`, or nothing to fit),
    /// recorded whether it is used or not.
    pub fit: Option<LobeFit>,
    /// The lobe over the HU image, where it is used: forced by `lobe`, or
    /// trusted ([`LobeFit::explains`]) with `auto`.
    pub lobe: Option<Vec<f64>>,
}

impl GreedyModels {
    /// Fits the lobe (unless `mode` is `slices`) and decides whether it is used.
    pub fn choose(mode: GreedyModel, slices: &SliceSet, layout: &Layout) -> Self {
        let fit = match mode {
            GreedyModel::Slices => None,
            GreedyModel::Lobe | GreedyModel::Auto => fit_lobe(slices),
        };
        let lobe = fit
            .filter(|f| mode == GreedyModel::Lobe || f.explains())
            .map(|f| f.hu_image(layout));
        Self { mode, fit, lobe }
    }

    /// The product model alone, no fit (plans for a scene).
    pub fn product_only() -> Self {
        Self {
            mode: GreedyModel::Slices,
            fit: None,
            lobe: None,
        }
    }

    /// What the greedy places on: `slices`, `lobe` or `slices+lobe`.
    pub fn label(&self) -> &'static str {
        match (&self.lobe, self.mode) {
            (None, _) => "slices",
            (Some(_), GreedyModel::Lobe) => "lobe",
            (Some(_), _) => "slices+lobe",
        }
    }

    /// The greedy's reference values over the HU image, interleaved per pair
    /// ([`Self::channels`] of them): the product model, the lobe, or both
    /// ([`with_product`]).
    pub fn reference_values<'a>(&self, product: &'a [f64]) -> std::borrow::Cow<'a, [f64]> {
        match (&self.lobe, self.mode) {
            (None, _) => std::borrow::Cow::Borrowed(product),
            (Some(l), GreedyModel::Lobe) => std::borrow::Cow::Owned(l.clone()),
            (Some(l), _) => std::borrow::Cow::Owned(with_product(l, product)),
        }
    }

    /// Channels per pair of [`Self::reference_values`].
    pub fn channels(&self) -> usize {
        if self.label() == "slices+lobe" {
            2
        } else {
            1
        }
    }

    /// The single models the reference is made of (the product model
    /// unless `lobe` forces the lobe alone, then the lobe where used): the
    /// candidates whose correlation with measurements sets the adaptive
    /// planner's trust.
    /// Each with its label, `slices` or `lobe`.
    pub fn candidates<'a>(&'a self, product: &'a [f64]) -> Vec<(&'static str, &'a [f64])> {
        let mut out: Vec<(&'static str, &[f64])> = Vec::new();
        if self.label() != "lobe" {
            out.push(("slices", product));
        }
        out.extend(self.lobe.as_deref().map(|l| ("lobe", l)));
        out
    }
}

/// Non-negative least squares of `y ≈ a·p + b·q` (two columns).
fn nnls2(p: &[f64], q: &[f64], y: &[f64]) -> (f64, f64) {
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (pp, qq, pq, py, qy) = (dot(p, p), dot(q, q), dot(p, q), dot(p, y), dot(q, y));
    let det = pp * qq - pq * pq;
    if det > 1e-12 * pp * qq {
        let a = (py * qq - qy * pq) / det;
        let b = (qy * pp - py * pq) / det;
        if a >= 0.0 && b >= 0.0 {
            return (a, b);
        }
    }
    // One column only: the better of the two (each clamped at 0).
    let a = if pp > 0.0 { (py / pp).max(0.0) } else { 0.0 };
    let b = if qq > 0.0 { (qy / qq).max(0.0) } else { 0.0 };
    let ea = dot(y, y) - 2.0 * a * py + a * a * pp;
    let eb = dot(y, y) - 2.0 * b * qy + b * b * qq;
    if ea <= eb {
        (a, 0.0)
    } else {
        (0.0, b)
    }
}

/// Fits the lobe to the slices; `None` when the slices carry no variation
/// to fit (a constant or zero material).
pub fn fit_lobe(slices: &SliceSet) -> Option<LobeFit> {
    // Distinct slice directions (axial and diagonal share k = 0 and 12).
    let mut wi = Vec::new();
    let mut wv = Vec::new();
    let mut y = Vec::new();
    for d in slice_directions() {
        if d.kind == SliceKind::Diagonal && d.k % 12 == 0 {
            continue;
        }
        let value = match d.kind {
            SliceKind::Axial => slices.axial[d.elevation][d.k],
            SliceKind::Diagonal => slices.diagonal[d.elevation][d.k],
        };
        wi.push(Direction::unit_vector(&Direction::new(d.theta_i, d.phi_i)));
        wv.push(Direction::unit_vector(&Direction::new(d.theta_v, d.phi_v)));
        y.push(value);
    }
    fit_lobe_to(&wi, &wv, &y)
}

/// Fits the lobe to values `y` measured at light directions `wi` and view
/// directions `wv` (unit vectors); `None` without variation to fit (or
/// with lists of different lengths).
fn fit_lobe_to(wi: &[[f64; 3]], wv: &[[f64; 3]], y: &[f64]) -> Option<LobeFit> {
    if wi.len() != y.len() || wv.len() != y.len() || y.is_empty() {
        return None;
    }
    let m = y.len() as f64;
    let mean = y.iter().sum::<f64>() / m;
    let variance: f64 = y.iter().map(|v| (v - mean) * (v - mean)).sum();
    // Rounding leaves a constant's variance at ~1e-30, not 0.
    if !variance.is_finite() || variance <= 1e-12 * mean * mean * m {
        return None;
    }
    let diffuse: Vec<f64> = wi.iter().map(|w| w[2]).collect();
    let alpha = |i: usize| 0.02 * (1.0f64 / 0.02).powf(i as f64 / (ALPHAS - 1) as f64);
    let mut best: Option<(f64, LobeFit)> = None;
    let mut spec = vec![0.0; y.len()];
    for o in 0..ORIENTATIONS {
        let psi = o as f64 * 90.0 / ORIENTATIONS as f64;
        let (s, c) = psi.to_radians().sin_cos();
        for ix in 0..ALPHAS {
            for iy in 0..ALPHAS {
                let (ax, ay) = (alpha(ix), alpha(iy));
                for (j, out) in spec.iter_mut().enumerate() {
                    *out = specular(wi[j], wv[j], ax, ay, c, s);
                }
                let (kd, ks) = nnls2(&diffuse, &spec, y);
                let sse: f64 = (0..y.len())
                    .map(|j| (y[j] - kd * diffuse[j] - ks * spec[j]).powi(2))
                    .sum();
                // Ties (an isotropic lobe fits equally at every ψ): the first.
                if best.as_ref().is_none_or(|b| sse < b.0 * (1.0 - 1e-9)) {
                    best = Some((
                        sse,
                        LobeFit {
                            kd,
                            ks,
                            alpha_x: ax,
                            alpha_y: ay,
                            orientation_deg: psi,
                            unexplained: sse / variance,
                        },
                    ));
                }
            }
        }
    }
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slices of a given lobe, sampled at the slice directions.
    fn slices_of(truth: &LobeFit) -> SliceSet {
        let v: Vec<f64> = slice_directions()
            .iter()
            .map(|d| {
                truth.value(
                    Direction::unit_vector(&Direction::new(d.theta_i, d.phi_i)),
                    Direction::unit_vector(&Direction::new(d.theta_v, d.phi_v)),
                )
            })
            .collect();
        SliceSet::from_values(&v).unwrap()
    }

    fn lobe(ax: f64, ay: f64, psi: f64) -> LobeFit {
        LobeFit {
            kd: 0.1,
            ks: 0.5,
            alpha_x: ax,
            alpha_y: ay,
            orientation_deg: psi,
            unexplained: 0.0,
        }
    }

    #[test]
    fn a_lobe_on_the_grid_is_recovered_with_its_anisotropy() {
        let a = |i: usize| 0.02 * 50f64.powf(i as f64 / 15.0);
        for truth in [lobe(a(7), a(7), 0.0), lobe(a(3), a(9), 0.0), lobe(a(9), a(4), 30.0)] {
            let fit = fit_lobe(&slices_of(&truth)).unwrap();
            assert!(fit.unexplained < 1e-9, "{fit:?} for {truth:?}");
            assert!(fit.explains());
            // The same lobe: either the same axes or ψ + 90° with swapped roughness.
            let img = |f: &LobeFit| f.hu_image(&Layout::ubo2003());
            let (x, y) = (img(&fit), img(&truth));
            let err = x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            let top = y.iter().copied().fold(0.0, f64::max);
            assert!(err < 1e-6 * top, "{fit:?} for {truth:?}: {err}");
        }
    }

    #[test]
    fn the_distribution_is_normalised_and_narrow_along_its_first_axis() {
        // ∫ D(h) cos θh dω = 1 over the hemisphere (the defining identity of a
        // microfacet distribution), checked by midpoint quadrature in
        // (θ, φ) for a rotated anisotropic lobe and an isotropic one.
        for (ax, ay, psi) in [(0.3, 0.3, 0.0), (0.2, 0.5, 30.0), (0.6, 0.25, 70.0)] {
            let (s, c) = f64::to_radians(psi).sin_cos();
            let (nt, np) = (2000, 360);
            let (dt, dp) = (
                std::f64::consts::FRAC_PI_2 / nt as f64,
                std::f64::consts::TAU / np as f64,
            );
            let mut total = 0.0;
            for i in 0..nt {
                let t = (i as f64 + 0.5) * dt;
                for j in 0..np {
                    let p = (j as f64 + 0.5) * dp;
                    let h = [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()];
                    total += ggx_d(h, ax, ay, c, s) * t.cos() * t.sin() * dt * dp;
                }
            }
            assert!((total - 1.0).abs() < 1e-3, "({ax}, {ay}, {psi}°): {total}");
        }
        // The first axis is the one at ψ: a half vector tilted along it by
        // 10° falls off faster (αx small) than one tilted across it.
        let (s, c) = 30f64.to_radians().sin_cos();
        let tilt = |phi: f64| {
            let (t, p) = (10f64.to_radians(), phi.to_radians());
            [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
        };
        assert!(ggx_d(tilt(30.0), 0.05, 0.3, c, s) < 0.1 * ggx_d(tilt(120.0), 0.05, 0.3, c, s));
    }

    #[test]
    fn both_models_go_to_the_greedy_interleaved_at_unit_rms() {
        let lobe = [2.0, 0.0, 2.0, 0.0];
        let product = [1.0, 1.0, 1.0, 1.0];
        let both = with_product(&lobe, &product);
        // Per position: [product × weight, lobe], each scaled to unit RMS.
        let rms_lobe = 2f64.sqrt();
        let want = [
            PRODUCT_WEIGHT,
            2.0 / rms_lobe,
            PRODUCT_WEIGHT,
            0.0,
            PRODUCT_WEIGHT,
            2.0 / rms_lobe,
            PRODUCT_WEIGHT,
            0.0,
        ];
        for (a, b) in both.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{both:?}");
        }
    }

    #[test]
    fn non_negative_least_squares_clamps_a_negative_coefficient() {
        // y = 2p − q has a negative q coefficient; the best non-negative fit
        // drops q and fits p alone.
        let p = [1.0, 2.0, 3.0, 4.0];
        let q = [1.0, 0.0, 1.0, 0.0];
        let y: Vec<f64> = p.iter().zip(&q).map(|(a, b)| 2.0 * a - b).collect();
        let (a, b) = nnls2(&p, &q, &y);
        assert_eq!(b, 0.0);
        let dot = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(x, y)| x * y).sum::<f64>();
        assert!((a - dot(&p, &y) / dot(&p, &p)).abs() < 1e-12, "{a}");
        // An exact non-negative combination is found exactly.
        let y: Vec<f64> = p.iter().zip(&q).map(|(a, b)| 0.5 * a + 3.0 * b).collect();
        let (a, b) = nnls2(&p, &q, &y);
        assert!((a - 0.5).abs() < 1e-12 && (b - 3.0).abs() < 1e-12, "{a} {b}");
    }

    #[test]
    fn an_anisotropic_lobe_is_told_from_an_isotropic_one() {
        let a = |i: usize| 0.02 * 50f64.powf(i as f64 / 15.0);
        let fit = fit_lobe(&slices_of(&lobe(a(2), a(10), 0.0))).unwrap();
        let ratio = fit.alpha_x.max(fit.alpha_y) / fit.alpha_x.min(fit.alpha_y);
        assert!(ratio > 4.0, "{fit:?}");
    }

    #[test]
    fn a_constant_material_has_nothing_to_fit_and_noise_is_not_trusted() {
        let flat = SliceSet::from_values(&vec![0.3; slice_directions().len()]).unwrap();
        assert!(fit_lobe(&flat).is_none());
        // A pattern no single lobe makes: alternating steps.
        let v: Vec<f64> = slice_directions()
            .iter()
            .map(|d| if (d.k / 3) % 2 == 0 { 1.0 } else { 0.2 })
            .collect();
        let fit = fit_lobe(&SliceSet::from_values(&v).unwrap()).unwrap();
        assert!(!fit.explains(), "{fit:?}");
    }
}
