//! The initial measurement (SPEC §4): axial and diagonal slices at four
//! elevation pairs, 24 azimuth steps (15°) each.
//!
//! Inside the AU block of an elevation pair (a = φi/15°, b = φv/15°):
//! axial `A(k) = R(k, k + 12)` (φv = φi + 180°, light and camera rotate
//! together) and diagonal `D(k) = R(k, 12 − k)` (φi + φv = 180°, across the
//! highlight). They cross at k = 0 and k = 12.

use serde::{Deserialize, Serialize};

use crate::abrdf::AbrdfImage;
use crate::layout::Layout;
use crate::PlanError;

/// Azimuth steps per slice.
pub const STEPS: usize = 24;
/// Degrees per step.
pub const STEP_DEG: f64 = 360.0 / STEPS as f64;
/// The measured elevation pairs (θi, θv), in degrees.
pub const ELEVATIONS: [(f64, f64); 4] = [(30.0, 30.0), (30.0, 75.0), (75.0, 30.0), (75.0, 75.0)];

/// Which slice a direction pair belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SliceKind {
    /// The axial slice, `A(k) = R(k, k + 12)` (φv = φi + 180°).
    Axial,
    /// The diagonal slice, `D(k) = R(k, 12 − k)` (φi + φv = 180°).
    Diagonal,
}

/// One direction pair a rig measures for the slices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SliceDirection {
    /// Which slice the pair belongs to.
    pub kind: SliceKind,
    /// Index into [`ELEVATIONS`].
    pub elevation: usize,
    /// Azimuth step of the slice, 0..24.
    pub k: usize,
    /// Light elevation θi, degrees.
    pub theta_i: f64,
    /// Light azimuth φi, degrees.
    pub phi_i: f64,
    /// View elevation θv, degrees.
    pub theta_v: f64,
    /// View azimuth φv, degrees.
    pub phi_v: f64,
}

/// The AU block position (a, b) of slice sample k.
pub fn block_position(kind: SliceKind, k: usize) -> (usize, usize) {
    match kind {
        SliceKind::Axial => (k % STEPS, (k + STEPS / 2) % STEPS),
        SliceKind::Diagonal => (k % STEPS, (STEPS / 2 + STEPS - k % STEPS) % STEPS),
    }
}

/// All slice directions (4 elevation pairs × 2 slices × 24), in a fixed
/// order: elevation pair, then axial before diagonal, then k. Axial and
/// diagonal share their k = 0 and k = 12 directions (the same image).
pub fn slice_directions() -> Vec<SliceDirection> {
    let mut out = Vec::with_capacity(ELEVATIONS.len() * 2 * STEPS);
    for (e, &(ti, tv)) in ELEVATIONS.iter().enumerate() {
        for kind in [SliceKind::Axial, SliceKind::Diagonal] {
            for k in 0..STEPS {
                let (a, b) = block_position(kind, k);
                out.push(SliceDirection {
                    kind,
                    elevation: e,
                    k,
                    theta_i: ti,
                    phi_i: a as f64 * STEP_DEG,
                    theta_v: tv,
                    phi_v: b as f64 * STEP_DEG,
                });
            }
        }
    }
    out
}

/// Measured slices: `axial[e][k]`, `diagonal[e][k]` for elevation pair e
/// of [`ELEVATIONS`]. Values are linear reflectance (one channel, usually
/// luminance).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SliceSet {
    /// Axial slices, `axial[e][k]`, linear reflectance.
    pub axial: [[f64; STEPS]; 4],
    /// Diagonal slices, `diagonal[e][k]`, linear reflectance.
    pub diagonal: [[f64; STEPS]; 4],
}

impl SliceSet {
    /// Builds from values in [`slice_directions`] order, checking them.
    pub fn from_values(values: &[f64]) -> Result<Self, PlanError> {
        let dirs = slice_directions();
        if values.len() != dirs.len() {
            return Err(PlanError::SizeMismatch(format!(
                "slices need {} values, got {}",
                dirs.len(),
                values.len()
            )));
        }
        let mut s = SliceSet {
            axial: [[0.0; STEPS]; 4],
            diagonal: [[0.0; STEPS]; 4],
        };
        for (d, &v) in dirs.iter().zip(values) {
            match d.kind {
                SliceKind::Axial => s.axial[d.elevation][d.k] = v,
                SliceKind::Diagonal => s.diagonal[d.elevation][d.k] = v,
            }
        }
        s.validate()?;
        Ok(s)
    }

    /// Rejects NaN, infinite and negative values, naming the slice sample.
    pub fn validate(&self) -> Result<(), PlanError> {
        for (kind, arr) in [("axial", &self.axial), ("diagonal", &self.diagonal)] {
            for (e, row) in arr.iter().enumerate() {
                for (k, &v) in row.iter().enumerate() {
                    if !v.is_finite() || v < 0.0 {
                        let (ti, tv) = ELEVATIONS[e];
                        return Err(PlanError::InvalidArgument(format!(
                            "{kind} slice at (θi {ti}°, θv {tv}°), step {k} (φi {}°) is {v}: slice values must be finite and non-negative",
                            k as f64 * STEP_DEG
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Per slice direction (in [`slice_directions`] order), the HU pairs
    /// and weights [`Self::cut_from_hu`] combines: the slice direction's
    /// value is the weighted sum of those pairs' values (periodic linear
    /// interpolation in azimuth on both rings). The same weights make a
    /// slice *image* out of a full archive's images.
    pub fn cut_weights(layout: &Layout) -> Result<Vec<CutWeights>, PlanError> {
        let sampler = RingSampler::new(layout)?;
        Ok(slice_directions()
            .iter()
            .map(|d| {
                let (wl, wv) = (sampler.weights(d.theta_i, d.phi_i), sampler.weights(d.theta_v, d.phi_v));
                wl.iter()
                    .flat_map(|&(l, a)| wv.iter().map(move |&(v, b)| ((l, v), a * b)))
                    .collect()
            })
            .collect())
    }

    /// The HU pairs (light, view) that [`Self::cut_from_hu`] reads: the
    /// ring directions bracketing each slice direction, sorted, each once.
    /// An HU image that holds these pairs (any values elsewhere) cuts the
    /// same slices, so an archive needs only these images decoded.
    pub fn pairs_to_cut(layout: &Layout) -> Result<Vec<(usize, usize)>, PlanError> {
        let sampler = RingSampler::new(layout)?;
        let mut pairs = std::collections::BTreeSet::new();
        for d in slice_directions() {
            for (l, _) in sampler.weights(d.theta_i, d.phi_i) {
                for (v, _) in sampler.weights(d.theta_v, d.phi_v) {
                    pairs.insert((l, v));
                }
            }
        }
        Ok(pairs.into_iter().collect())
    }

    /// Cuts the slices out of an HU ABRDF image (simulated measurement), by
    /// the same periodic linear interpolation in azimuth as HU→AU. Errors
    /// when the layout lacks a 30° or 75° ring.
    pub fn cut_from_hu(hu: &AbrdfImage, layout: &Layout) -> Result<Self, PlanError> {
        let sampler = RingSampler::new(layout)?;
        let mut values = Vec::new();
        for d in slice_directions() {
            values.push(sampler.sample(hu, d.theta_i, d.phi_i, d.theta_v, d.phi_v));
        }
        Self::from_values(&values)
    }
}

/// One slice direction's HU pairs `(light, view)` and their weights.
pub type CutWeights = Vec<((usize, usize), f64)>;

/// Errors unless the layout has elevation rings at 30° and 75°, where the
/// slices are measured.
pub fn check_slice_rings(layout: &Layout) -> Result<(), PlanError> {
    RingSampler::new(layout).map(|_| ())
}

/// Periodic linear interpolation of an HU image at ring directions.
struct RingSampler<'a> {
    layout: &'a Layout,
}

impl<'a> RingSampler<'a> {
    fn new(layout: &'a Layout) -> Result<Self, PlanError> {
        let rings = layout.rings.as_ref().ok_or_else(|| {
            PlanError::InvalidLayout(format!(
                "the slice planner needs a layout of elevation rings; {:?} has none",
                layout.name
            ))
        })?;
        for t in [30.0, 75.0] {
            if !rings.iter().any(|r| (r.theta_deg - t).abs() < 1e-6) {
                let have: Vec<String> = rings.iter().map(|r| format!("{}°", r.theta_deg)).collect();
                return Err(PlanError::InvalidLayout(format!(
                    "the slice planner measures slices at θ = 30° and 75°, but layout {:?} has rings at {} only",
                    layout.name,
                    have.join(", ")
                )));
            }
        }
        Ok(Self { layout })
    }

    /// Weights of the two ring directions bracketing azimuth φ in the ring at θ.
    fn weights(&self, theta: f64, phi: f64) -> [(usize, f64); 2] {
        let ring = self
            .layout
            .rings
            .as_ref()
            .and_then(|r| r.iter().find(|r| (r.theta_deg - theta).abs() < 1e-6))
            .expect("checked in new");
        let az: Vec<f64> = ring.indices().map(|i| self.layout.directions[i].phi_deg).collect();
        let (j0, j1, w) = crate::abrdf::periodic_bracket(&az, phi);
        [(ring.start + j0, 1.0 - w), (ring.start + j1, w)]
    }

    fn sample(&self, hu: &AbrdfImage, ti: f64, pi: f64, tv: f64, pv: f64) -> f64 {
        let (wl, wv) = (self.weights(ti, pi), self.weights(tv, pv));
        let mut s = 0.0;
        for &(l, a) in &wl {
            for &(v, b) in &wv {
                s += a * b * hu.get(l, v);
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn there_are_192_slice_directions_sharing_the_crossings() {
        let d = slice_directions();
        assert_eq!(d.len(), 192);
        let axial0 = d.iter().find(|x| x.kind == SliceKind::Axial && x.k == 0).unwrap();
        let diag0 = d.iter().find(|x| x.kind == SliceKind::Diagonal && x.k == 0).unwrap();
        assert_eq!((axial0.phi_i, axial0.phi_v), (0.0, 180.0));
        assert_eq!((diag0.phi_i, diag0.phi_v), (0.0, 180.0));
        let diag3 = d.iter().find(|x| x.kind == SliceKind::Diagonal && x.k == 3).unwrap();
        assert_eq!((diag3.phi_i, diag3.phi_v), (45.0, 135.0));
    }

    #[test]
    fn an_isotropic_material_has_flat_axial_slices() {
        // Reflectance depending only on the azimuth difference: isotropic.
        let layout = Layout::ubo2003();
        let d = &layout.directions;
        let hu = AbrdfImage::from_fn(81, 81, |l, v| {
            let dphi = (d[l].phi_deg - d[v].phi_deg).to_radians();
            1.0 + (d[l].theta_deg * 0.01) + 0.5 * dphi.cos()
        });
        let s = SliceSet::cut_from_hu(&hu, &layout).unwrap();
        for e in 0..4 {
            let (lo, hi) = s.axial[e]
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            // Rings at 30° (30° steps) interpolate azimuths, so "flat" within interpolation error.
            assert!(hi - lo < 0.05, "axial slice {e} spans {lo}..{hi}");
            let (dlo, dhi) = s.diagonal[e]
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            assert!(dhi - dlo > 0.5, "the diagonal slice sees the azimuth difference");
        }
    }

    #[test]
    fn slices_reject_bad_values_and_layouts() {
        let mut v = vec![1.0; 192];
        v[30] = f64::NAN;
        let e = SliceSet::from_values(&v).unwrap_err().to_string();
        assert!(e.contains("diagonal slice at (θi 30°, θv 30°), step 6"), "{e}");
        v[30] = -1.0;
        assert!(SliceSet::from_values(&v).is_err());
        assert!(SliceSet::from_values(&v[..10]).is_err());
        let small = Layout::from_ring_spec("s", &[(0.0, 1), (40.0, 8), (70.0, 12)]).unwrap();
        let hu = AbrdfImage::from_fn(21, 21, |_, _| 1.0);
        let e = SliceSet::cut_from_hu(&hu, &small).unwrap_err().to_string();
        assert!(e.contains("θ = 30° and 75°"), "{e}");
    }
}
