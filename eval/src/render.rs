//! Sphere renderings of a BTF (SPEC §9).
//!
//! Scene: a unit sphere seen by an orthographic camera along −z; a point
//! light at distance 4 from the centre on the left, right, top or bottom
//! (tilted 30° towards the camera), with intensity 16 so that the
//! irradiance perpendicular to the light is about 1 at the sphere.
//! Texture: longitude × 8 and latitude × 4 repeats of the (seamless) tile.
//! Per image pixel: the local frame (normal, east tangent, north
//! bitangent), ωi and ωv in it; the BTF value is interpolated
//! barycentrically between layout directions over a Delaunay triangulation
//! of their orthographic projection (x = sin θ cos φ, y = sin θ sin φ) onto
//! the tangent plane — directions beyond the outermost ring are pulled
//! onto it — and bilinearly between the four nearest texels (wrapping
//! around, the tile is seamless). Self-shadowing of the sphere is not
//! modelled; pixels facing away from the light are black.
//!
//! A renderer needs BTF values only at the (pair, texel) combinations the
//! scene touches: [`BtfLookup`] abstracts where they come from — a full
//! BTF in memory, or the sparse samples and the plan's operator, evaluated
//! row by row on demand ("model only what a scene needs").

use std::collections::HashMap;

use anyhow::Result;
use planner::{vec3, InterpolationOperator, Layout};
use spade::{DelaunayTriangulation, FloatTriangulation, Point2};

use btfio::FullBtf;

/// Where BTF values come from.
pub trait BtfLookup {
    /// Linear RGB of pair (light·n + view) at texel (x, y).
    fn value(&mut self, pair: usize, x: usize, y: usize) -> [f64; 3];
    /// The BTF's direction layout (pairs are `light · n + view` over it).
    fn layout(&self) -> &Layout;
    /// Texture size in texels (width, height).
    fn size(&self) -> (usize, usize);
}

impl BtfLookup for &FullBtf {
    fn value(&mut self, pair: usize, x: usize, y: usize) -> [f64; 3] {
        let n = self.layout.len();
        let d = self.pair_slice(pair / n, pair % n);
        let i = (y * self.width + x) * 3;
        [d[i] as f64, d[i + 1] as f64, d[i + 2] as f64]
    }
    fn layout(&self) -> &Layout {
        &self.layout
    }
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

/// Reconstructs only the touched (pair, texel) values from the measured
/// samples through the operator's rows, caching them.
pub struct SparseLookup<'a> {
    /// The compiled operator whose rows give the values.
    pub op: &'a InterpolationOperator,
    /// Measured samples: texel-major, `samples[(texel * n_samples + s) * 3 + c]`.
    pub samples: &'a [f32],
    /// The direction layout of the BTF.
    pub layout: &'a Layout,
    /// Texture width in texels.
    pub width: usize,
    /// Texture height in texels.
    pub height: usize,
    cache: HashMap<(usize, usize), [f64; 3]>,
    /// Per texel and channel: the clamp range of the operator.
    ranges: HashMap<usize, [(f64, f64); 3]>,
    /// Per texel: the basis coefficients (basis reconstructions).
    coefficients: HashMap<usize, Vec<f64>>,
}

impl<'a> SparseLookup<'a> {
    /// A lookup over `samples` for a texture of `size` = (width, height) texels,
    /// with nothing evaluated yet.
    pub fn new(op: &'a InterpolationOperator, samples: &'a [f32], layout: &'a Layout, size: (usize, usize)) -> Self {
        Self {
            op,
            samples,
            layout,
            width: size.0,
            height: size.1,
            cache: HashMap::new(),
            ranges: HashMap::new(),
            coefficients: HashMap::new(),
        }
    }

    /// How many (pair, texel) values were evaluated.
    pub fn evaluated(&self) -> usize {
        self.cache.len()
    }
}

impl BtfLookup for SparseLookup<'_> {
    fn value(&mut self, pair: usize, x: usize, y: usize) -> [f64; 3] {
        let texel = y * self.width + x;
        if let Some(v) = self.cache.get(&(pair, texel)) {
            return *v;
        }
        let ns = self.op.n_samples();
        let s = &self.samples[texel * ns * 3..(texel + 1) * ns * 3];
        let range = *self.ranges.entry(texel).or_insert_with(|| {
            std::array::from_fn(|c| planner::interp::sample_range(s.iter().skip(c).step_by(3).map(|&v| v as f64)))
        });
        let (cols, weights) = self.op.row(pair);
        let mut v = [0.0f64; 3];
        for (&k, &w) in cols.iter().zip(weights) {
            for c in 0..3 {
                v[c] += w * s[k as usize * 3 + c] as f64;
            }
        }
        if let Some(u) = self.op.basis_row(pair) {
            let op = self.op;
            let coef = self
                .coefficients
                .entry(texel)
                .or_insert_with(|| op.basis_coefficients(s, 3).unwrap_or_default());
            for (j, &uj) in u.iter().enumerate() {
                for c in 0..3 {
                    v[c] += uj as f64 * coef[j * 3 + c];
                }
            }
        }
        match self.op.clamp {
            planner::ValueClamp::SampleRange => {
                for c in 0..3 {
                    v[c] = v[c].clamp(range[c].0, range[c].1);
                }
            }
            planner::ValueClamp::Local => {
                for (c, x) in v.iter_mut().enumerate() {
                    if let Some((lo, hi)) = self.op.local_bounds(pair, s, 3, c) {
                        *x = x.clamp(lo as f64, hi as f64);
                    }
                }
            }
            planner::ValueClamp::NonNegative => v.iter_mut().for_each(|x| *x = x.max(0.0)),
            planner::ValueClamp::None => {}
        }
        self.cache.insert((pair, texel), v);
        v
    }
    fn layout(&self) -> &Layout {
        self.layout
    }
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

/// Barycentric interpolation between layout directions.
pub struct DirectionInterpolator {
    tri: DelaunayTriangulation<Point2<f64>>,
    max_radius: f64,
}

impl DirectionInterpolator {
    /// Triangulates the layout's directions by their orthographic projection
    /// (x = sin θ cos φ, y = sin θ sin φ).
    pub fn new(layout: &Layout) -> Result<Self> {
        let pts: Vec<Point2<f64>> = layout
            .directions
            .iter()
            .map(|d| {
                let u = d.unit_vector();
                Point2::new(u[0], u[1])
            })
            .collect();
        let max_radius = pts.iter().map(|p| p.x.hypot(p.y)).fold(0.0, f64::max);
        let tri = DelaunayTriangulation::bulk_load_stable(pts)
            .map_err(|e| anyhow::anyhow!("triangulating the layout directions: {e:?}"))?;
        Ok(Self { tri, max_radius })
    }

    /// Weights on layout directions for a local direction (z up), or None below the horizon.
    pub fn weights(&self, local: [f64; 3]) -> Option<Vec<(usize, f64)>> {
        if local[2] <= 0.0 {
            return None;
        }
        let (mut x, mut y) = (local[0], local[1]);
        let r = x.hypot(y);
        let limit = self.max_radius * (1.0 - 1e-9);
        if r > limit {
            x *= limit / r;
            y *= limit / r;
        }
        let mut out = Vec::new();
        self.tri.barycentric().get_weights(Point2::new(x, y), &mut out);
        if out.is_empty() {
            let v = self.tri.nearest_neighbor(Point2::new(x, y))?;
            return Some(vec![(v.fix().index(), 1.0)]);
        }
        Some(out.into_iter().map(|(v, w)| (v.index(), w)).collect())
    }
}

/// The four lights, in order left, right, top, bottom.
pub const LIGHTS: [&str; 4] = ["left", "right", "top", "bottom"];

fn light_position(which: usize) -> [f64; 3] {
    let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
    let d = 4.0;
    match which {
        0 => [-d * c, 0.0, d * s],
        1 => [d * c, 0.0, d * s],
        2 => [0.0, d * c, d * s],
        _ => [0.0, -d * c, d * s],
    }
}

/// The geometry of one render pixel: the sphere point, ωi and ωv in its
/// local frame (normal, east tangent, north bitangent) and the squared
/// distance to the light.
struct SpherePixel {
    p: [f64; 3],
    wi: [f64; 3],
    wv: [f64; 3],
    dist2: f64,
}

fn sphere_pixel(px: usize, py: usize, size: usize, lp: [f64; 3]) -> Option<SpherePixel> {
    let x = (px as f64 + 0.5) / size as f64 * 2.0 - 1.0;
    let y = 1.0 - (py as f64 + 0.5) / size as f64 * 2.0;
    let r2 = x * x + y * y;
    if r2 >= 1.0 {
        return None;
    }
    let p = [x, y, (1.0 - r2).sqrt()];
    let nrm = p;
    // East tangent (around the y axis as the sphere's pole axis), then north.
    let mut t = [nrm[2], 0.0, -nrm[0]];
    let tl = (t[0] * t[0] + t[2] * t[2]).sqrt();
    if tl < 1e-9 {
        t = [1.0, 0.0, 0.0];
    } else {
        t = [t[0] / tl, 0.0, t[2] / tl];
    }
    let b = vec3::cross(nrm, t);
    let to_local = |w: [f64; 3]| [vec3::dot(w, t), vec3::dot(w, b), vec3::dot(w, nrm)];
    let l = vec3::sub(lp, p);
    let dist2 = vec3::dot(l, l);
    let dl = dist2.sqrt();
    Some(SpherePixel {
        p,
        wi: to_local([l[0] / dl, l[1] / dl, l[2] / dl]),
        wv: to_local([0.0, 0.0, 1.0]),
        dist2,
    })
}

/// How much the four sphere renders use each (light, view) pair of the
/// layout: the sum over lit pixels of the barycentric direction weights
/// (HU order). This is the scene the §9 evaluation looks at.
pub fn sphere_pair_usage(layout: &Layout, size: usize) -> Result<Vec<f64>> {
    let dirs = DirectionInterpolator::new(layout)?;
    let n = layout.len();
    let mut usage = vec![0.0; n * n];
    for which in 0..LIGHTS.len() {
        let lp = light_position(which);
        for py in 0..size {
            for px in 0..size {
                let Some(g) = sphere_pixel(px, py, size, lp) else {
                    continue;
                };
                let (Some(li), Some(vi)) = (dirs.weights(g.wi), dirs.weights(g.wv)) else {
                    continue;
                };
                for &(a, wa) in &li {
                    for &(b, wb) in &vi {
                        usage[a * n + b] += wa * wb;
                    }
                }
            }
        }
    }
    Ok(usage)
}

/// A linear RGB rendering.
#[derive(Debug, Clone)]
pub struct Rendering {
    /// Image edge in pixels (the image is `size × size`).
    pub size: usize,
    /// Linear RGB values, `size × size × 3`, row-major.
    pub data: Vec<f64>,
}

/// Renders the sphere under light `which` (see [`LIGHTS`]).
pub fn render(btf: &mut dyn BtfLookup, dirs: &DirectionInterpolator, size: usize, which: usize) -> Rendering {
    let n = btf.layout().len();
    let (tw, th) = btf.size();
    let lp = light_position(which);
    let mut data = vec![0.0; size * size * 3];
    for py in 0..size {
        for px in 0..size {
            let Some(SpherePixel { p, wi, wv, dist2 }) = sphere_pixel(px, py, size, lp) else {
                continue;
            };
            let (Some(li), Some(vi)) = (dirs.weights(wi), dirs.weights(wv)) else {
                continue;
            };
            let irradiance = 16.0 / dist2;
            // Texture coordinates: longitude around y, latitude from the pole.
            let lon = p[0].atan2(p[2]) / std::f64::consts::TAU + 0.5;
            let lat = p[1].clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
            let (u, v) = (lon * 8.0 * tw as f64 - 0.5, lat * 4.0 * th as f64 - 0.5);
            let (x0, y0) = (u.floor(), v.floor());
            let (fx, fy) = (u - x0, v - y0);
            let wrap = |a: f64, m: usize| (a as i64).rem_euclid(m as i64) as usize;
            let texels = [
                (wrap(x0, tw), wrap(y0, th), (1.0 - fx) * (1.0 - fy)),
                (wrap(x0 + 1.0, tw), wrap(y0, th), fx * (1.0 - fy)),
                (wrap(x0, tw), wrap(y0 + 1.0, th), (1.0 - fx) * fy),
                (wrap(x0 + 1.0, tw), wrap(y0 + 1.0, th), fx * fy),
            ];
            let mut rgb = [0.0; 3];
            for &(a, wa) in &li {
                for &(bv, wb) in &vi {
                    let pair = a * n + bv;
                    for &(tx, ty, wt) in &texels {
                        let w = wa * wb * wt;
                        if w == 0.0 {
                            continue;
                        }
                        let val = btf.value(pair, tx, ty);
                        for c in 0..3 {
                            rgb[c] += w * val[c];
                        }
                    }
                }
            }
            let o = (py * size + px) * 3;
            for c in 0..3 {
                data[o + c] = rgb[c] * irradiance;
            }
        }
    }
    Rendering { size, data }
}

/// The exposure that maps the 99.5th percentile of the (lit) values of
/// reference renderings to 0.92 (the shared data's rule).
pub fn exposure_for(renders: &[Rendering]) -> f64 {
    exposure_of_values(renders.iter().flat_map(|r| r.data.iter().copied()).collect())
}

/// 0.92 / (99.5th percentile of the positive values); 1 when there are
/// none: [`planner::color::display_exposure`].
pub fn exposure_of_values(values: Vec<f64>) -> f64 {
    planner::color::display_exposure(values)
}

/// A linear value exposed, clipped to [0, 1] and sRGB-encoded to 8 bits,
/// as every PNG this tool writes from linear values encodes it.
pub fn linear_to_srgb8(v: f64, exposure: f64) -> u8 {
    (255.0 * btfio::codec::linear_to_srgb(((v * exposure) as f32).clamp(0.0, 1.0))).round() as u8
}

/// Exposes, clips and sRGB-encodes a rendering.
pub fn to_srgb8(r: &Rendering, exposure: f64) -> crate::metrics::Rgb8Image {
    let data = r.data.iter().map(|&v| linear_to_srgb8(v, exposure)).collect();
    crate::metrics::Rgb8Image {
        width: r.size,
        height: r.size,
        data,
    }
}

/// |a − b| × 10, as an 8-bit difference map.
pub fn difference_map(a: &crate::metrics::Rgb8Image, b: &crate::metrics::Rgb8Image) -> crate::metrics::Rgb8Image {
    crate::metrics::Rgb8Image {
        width: a.width,
        height: a.height,
        data: a
            .data
            .iter()
            .zip(&b.data)
            .map(|(&x, &y)| ((x as i32 - y as i32).unsigned_abs() * 10).min(255) as u8)
            .collect(),
    }
}
