//! ABRDF images: the values of one pixel over all (light, view) pairs.
//!
//! * **HU** (hemispherically uniform): `n_light × n_view`, row = light index,
//!   column = view index, in layout order (SPEC §3). Interpolation runs here.
//! * **AU** (angularly uniform): every elevation ring resampled to the same
//!   number of azimuths, so each (θi, θv) block is an `n_az × n_az` square.

use crate::layout::Layout;
use crate::PlanError;

/// A single-channel ABRDF image in HU form.
#[derive(Debug, Clone, PartialEq)]
pub struct AbrdfImage {
    /// Number of light directions (rows).
    pub n_light: usize,
    /// Number of view directions (columns).
    pub n_view: usize,
    /// Row-major, `values[light * n_view + view]`.
    pub values: Vec<f64>,
}

impl AbrdfImage {
    /// An image from row-major values; fails unless there are
    /// `n_light × n_view` of them.
    pub fn new(n_light: usize, n_view: usize, values: Vec<f64>) -> Result<Self, PlanError> {
        if values.len() != n_light * n_view {
            return Err(PlanError::SizeMismatch(format!(
                "ABRDF image of {n_light}×{n_view} needs {} values, got {}",
                n_light * n_view,
                values.len()
            )));
        }
        Ok(Self {
            n_light,
            n_view,
            values,
        })
    }

    /// An image whose value at (light, view) is `f(light, view)`.
    pub fn from_fn(n_light: usize, n_view: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let mut values = Vec::with_capacity(n_light * n_view);
        for l in 0..n_light {
            for v in 0..n_view {
                values.push(f(l, v));
            }
        }
        Self {
            n_light,
            n_view,
            values,
        }
    }

    /// The value at (light index, view index).
    pub fn get(&self, light: usize, view: usize) -> f64 {
        self.values[light * self.n_view + view]
    }
}

/// One linear-interpolation weight pair: value = w0·x[i0] + w1·x[i1].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lerp {
    i0: usize,
    i1: usize,
    w1: f64,
}

impl Lerp {
    fn eval(&self, x: impl Fn(usize) -> f64) -> f64 {
        (1.0 - self.w1) * x(self.i0) + self.w1 * x(self.i1)
    }
}

/// The AU resampling of a ring layout: which HU indices each AU direction
/// is interpolated from, and which HU direction it snaps back to.
#[derive(Debug, Clone)]
pub struct AuGrid {
    /// Azimuths per ring in AU (the largest ring size of the layout; 24 for UBO2003).
    pub n_az: usize,
    /// Elevations of the rings, pole first.
    pub thetas: Vec<f64>,
    /// For each AU direction (ring-major), its HU interpolation.
    from_hu: Vec<Lerp>,
    /// For each AU direction, the nearest HU direction of its ring.
    snap: Vec<usize>,
    /// For each HU direction, its interpolation from the AU directions of its ring.
    to_hu: Vec<Lerp>,
}

impl AuGrid {
    /// Builds the AU grid of a layout organised in elevation rings, with as
    /// many azimuths per ring as the layout's largest ring.
    pub fn new(layout: &Layout) -> Result<Self, PlanError> {
        let n_az = layout
            .rings
            .as_ref()
            .and_then(|r| r.iter().map(|r| r.len).max())
            .unwrap_or(1);
        Self::with_azimuths(layout, n_az)
    }

    /// Builds the AU grid with `n_az` azimuths per ring (the slice planner
    /// always works on 24, i.e. 15° steps).
    pub fn with_azimuths(layout: &Layout, n_az: usize) -> Result<Self, PlanError> {
        let rings = layout.rings.as_ref().ok_or_else(|| {
            PlanError::InvalidLayout(format!(
                "layout {:?} is not organised in elevation rings with ascending azimuths, so it has no AU form",
                layout.name
            ))
        })?;
        if n_az == 0 {
            return Err(PlanError::InvalidArgument(
                "an AU grid needs at least one azimuth".into(),
            ));
        }
        let mut from_hu = Vec::with_capacity(rings.len() * n_az);
        let mut snap = Vec::with_capacity(rings.len() * n_az);
        for ring in rings {
            let az: Vec<f64> = ring.indices().map(|i| layout.directions[i].phi_deg).collect();
            for k in 0..n_az {
                let phi = 360.0 * k as f64 / n_az as f64;
                let (j0, j1, w1) = periodic_bracket(&az, phi);
                from_hu.push(Lerp {
                    i0: ring.start + j0,
                    i1: ring.start + j1,
                    w1,
                });
                snap.push(ring.start + nearest_azimuth(&az, phi));
            }
        }
        let au_az: Vec<f64> = (0..n_az).map(|k| 360.0 * k as f64 / n_az as f64).collect();
        let mut to_hu = vec![Lerp { i0: 0, i1: 0, w1: 0.0 }; layout.len()];
        for (r, ring) in rings.iter().enumerate() {
            for i in ring.indices() {
                let (k0, k1, w1) = periodic_bracket(&au_az, layout.directions[i].phi_deg);
                to_hu[i] = Lerp {
                    i0: r * n_az + k0,
                    i1: r * n_az + k1,
                    w1,
                };
            }
        }
        Ok(Self {
            n_az,
            thetas: rings.iter().map(|r| r.theta_deg).collect(),
            from_hu,
            snap,
            to_hu,
        })
    }

    /// Number of AU directions per axis (rings × n_az).
    pub fn len(&self) -> usize {
        self.from_hu.len()
    }

    /// Whether the grid has no AU directions.
    pub fn is_empty(&self) -> bool {
        self.from_hu.is_empty()
    }

    /// AU index of (ring, azimuth step k); k is taken modulo n_az.
    pub fn index(&self, ring: usize, k: i64) -> usize {
        ring * self.n_az + k.rem_euclid(self.n_az as i64) as usize
    }

    /// The HU direction an AU direction snaps to (nearest azimuth of its ring).
    pub fn snap_to_hu(&self, au: usize) -> usize {
        self.snap[au]
    }

    /// Resamples an HU ABRDF image to AU (periodic linear interpolation in
    /// azimuth inside each ring, separably on the light and view axes).
    pub fn hu_to_au(&self, hu: &AbrdfImage) -> AbrdfImage {
        let n = self.len();
        AbrdfImage::from_fn(n, n, |a, b| {
            let (la, vb) = (self.from_hu[a], self.from_hu[b]);
            la.eval(|l| vb.eval(|v| hu.get(l, v)))
        })
    }

    /// The ring index of an elevation, if the layout has that ring.
    pub fn ring_of(&self, theta_deg: f64) -> Option<usize> {
        self.thetas.iter().position(|t| (t - theta_deg).abs() < 1e-6)
    }

    /// Resamples an AU image back onto the `n_hu` HU directions (periodic
    /// linear interpolation in azimuth from the AU ring).
    pub fn au_to_hu(&self, au: &AbrdfImage, n_hu: usize) -> AbrdfImage {
        AbrdfImage::from_fn(n_hu, n_hu, |l, v| {
            let (ll, lv) = (self.to_hu[l], self.to_hu[v]);
            ll.eval(|a| lv.eval(|b| au.get(a, b)))
        })
    }
}

/// For sorted azimuths `az` on a circle, the two neighbours bracketing `phi`
/// and the weight of the second.
pub(crate) fn periodic_bracket(az: &[f64], phi: f64) -> (usize, usize, f64) {
    let n = az.len();
    if n == 1 {
        return (0, 0, 0.0);
    }
    let phi = phi.rem_euclid(360.0);
    for j in 0..n {
        let a0 = az[j];
        let a1 = if j + 1 < n { az[j + 1] } else { az[0] + 360.0 };
        let p = if phi < a0 { phi + 360.0 } else { phi };
        if p >= a0 && p <= a1 {
            let w = if a1 > a0 { (p - a0) / (a1 - a0) } else { 0.0 };
            return (j, (j + 1) % n, w);
        }
    }
    (n - 1, 0, 0.0) // unreachable for sorted azimuths in [0, 360)
}

fn nearest_azimuth(az: &[f64], phi: f64) -> usize {
    let mut best = 0;
    for j in 1..az.len() {
        if crate::layout::azimuth_difference_deg(az[j], phi)
            < crate::layout::azimuth_difference_deg(az[best], phi) - 1e-9
        {
            best = j;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ubo_function(layout: &Layout, f: impl Fn(f64, f64, f64, f64) -> f64) -> AbrdfImage {
        let d = &layout.directions;
        AbrdfImage::from_fn(d.len(), d.len(), |l, v| {
            f(d[l].theta_deg, d[l].phi_deg, d[v].theta_deg, d[v].phi_deg)
        })
    }

    #[test]
    fn au_grid_of_ubo2003_is_6_by_24() {
        let g = AuGrid::new(&Layout::ubo2003()).unwrap();
        assert_eq!(g.n_az, 24);
        assert_eq!(g.len(), 144);
        assert_eq!(g.thetas, vec![0.0, 15.0, 30.0, 45.0, 60.0, 75.0]);
    }

    #[test]
    fn hu_to_au_is_exact_on_shared_azimuths_and_linear_between() {
        let layout = Layout::ubo2003();
        let g = AuGrid::new(&layout).unwrap();
        // A function linear in azimuth on [0, 60] within the 15° ring: φi/60 for light, constant view.
        let hu = ubo_function(&layout, |ti, pi, _, _| ti + pi.to_radians().cos());
        let au = g.hu_to_au(&hu);
        // 75° ring has 24 azimuths = AU azimuths: exact.
        for k in 0..24 {
            let a = g.index(5, k);
            let expect = 75.0 + (15.0 * k as f64).to_radians().cos();
            assert!((au.get(a, 0) - expect).abs() < 1e-12);
        }
        // 15° ring (60° steps): AU φ = 30° lies halfway between 0° and 60°.
        let a = g.index(1, 2);
        let expect = 15.0 + 0.5 * (1.0 + 60f64.to_radians().cos());
        assert!((au.get(a, 0) - expect).abs() < 1e-12);
        // The pole is constant across its AU row.
        for k in 0..24 {
            assert_eq!(au.get(g.index(0, k), 0), hu.get(0, 0));
        }
    }

    #[test]
    fn au_round_trip_is_exact_where_rings_are_subsets_of_au() {
        let layout = Layout::ubo2003();
        let g = AuGrid::new(&layout).unwrap();
        let hu = ubo_function(&layout, |ti, pi, tv, pv| ti * 0.1 + pi.sin() + tv * pv.cos());
        let back = g.au_to_hu(&g.hu_to_au(&hu), 81);
        // Every UBO2003 azimuth except the 45° ring (20° steps) and 60° ring (18°) is on the 15° AU grid.
        let on_grid = |i: usize| {
            let d = layout.directions[i];
            (d.phi_deg / 15.0 - (d.phi_deg / 15.0).round()).abs() < 1e-9
        };
        for l in 0..81 {
            for v in 0..81 {
                if on_grid(l) && on_grid(v) {
                    assert!((back.get(l, v) - hu.get(l, v)).abs() < 1e-9, "({l},{v})");
                }
            }
        }
    }

    #[test]
    fn snapping_picks_the_nearest_ring_azimuth() {
        let layout = Layout::ubo2003();
        let g = AuGrid::new(&layout).unwrap();
        // AU φ = 45° in the 15° ring (0, 60, ...) snaps to 60° (index 2); φ = 15° snaps to 0° (index 1).
        assert_eq!(g.snap_to_hu(g.index(1, 3)), 2);
        assert_eq!(g.snap_to_hu(g.index(1, 1)), 1);
        // AU φ = 345° snaps to 0° in the 30° ring (index 7).
        assert_eq!(g.snap_to_hu(g.index(2, 23)), 7);
    }

    #[test]
    fn au_needs_rings() {
        let l = Layout::from_directions(
            "x",
            vec![
                crate::layout::Direction::new(30.0, 90.0),
                crate::layout::Direction::new(30.0, 0.0),
            ],
        )
        .unwrap();
        assert!(AuGrid::new(&l).is_err());
    }
}
