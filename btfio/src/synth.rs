//! A procedural BTF, so that the main command, tests and benchmarks run
//! with nothing downloaded.
//!
//! The material is a periodic height field (sum of integer-frequency
//! sinusoids, so images tile seamlessly) carrying two materials: a glossy
//! metal-like one (GGX, low roughness, coloured Fresnel) in the raised
//! parts and a rough coloured dielectric (Lambert + weak GGX) in the rest.
//! Per pixel: the facet normal from the analytic height gradient; cast
//! shadows towards the light and masking towards the camera by marching
//! the periodic height field. Values are radiance under unit irradiance,
//! cos θ of the facet included (as in measured BTFs).

use planner::vec3::{add, dot, norm};
use planner::{Direction, Layout};

use crate::codec::RgbImage;

/// Parameters of the synthetic material.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthParams {
    /// Image width and height in pixels (one period of the pattern).
    pub size: usize,
    /// Seed of the pseudo-random relief and colours.
    pub seed: u64,
    /// GGX roughness of the glossy material (along the surface's x axis
    /// when anisotropic).
    pub glossy_roughness: f64,
    /// Roughness across / along x of the glossy material's highlight: 1 is
    /// isotropic; above 1 the highlight is stretched (brushed metal).
    pub anisotropy: f64,
    /// GGX roughness of the rough material.
    pub rough_roughness: f64,
    /// Peak-to-peak height of the relief, in units of the period.
    pub relief: f64,
    /// Share of the surface covered by the glossy material (0: none, 1: all;
    /// 0.5 puts it on the upper half of the relief).
    pub glossy_coverage: f64,
    /// A clear dielectric coat (F0 = 0.04) of this GGX roughness over the
    /// whole surface (lacquer, glaze); None: no coat.
    pub coat_roughness: Option<f64>,
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            size: 32,
            seed: 1,
            glossy_roughness: 0.12,
            anisotropy: 1.0,
            rough_roughness: 0.45,
            relief: 0.08,
            glossy_coverage: 0.5,
            coat_roughness: None,
        }
    }
}

/// Built-in materials spanning what a planner must handle (`btf synth
/// --material`): each is [`SynthParams::default`] with a few fields changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SynthMaterial {
    /// Glossy metal on the raised parts, rough dielectric between.
    Default,
    /// Lacquer-like: a very sharp clear coat (GGX α 0.03) over a rough
    /// coloured base on a shallow relief.
    Sharp,
    /// Broad highlights everywhere (α 0.35 glossy, 0.7 rough).
    Broad,
    /// Brushed metal: an anisotropic highlight (α 0.05 along x, 0.30 across).
    Anisotropic,
    /// A deep-relief matte fabric: no glossy part, cast shadows dominate.
    Diffuse,
}

impl SynthMaterial {
    /// The material names [`Self::parse`] accepts, in variant order.
    pub const NAMES: &'static [&'static str] = &["default", "sharp", "broad", "anisotropic", "diffuse"];

    /// The material of a name in [`Self::NAMES`]; None for any other name.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "default" => Self::Default,
            "sharp" => Self::Sharp,
            "broad" => Self::Broad,
            "anisotropic" => Self::Anisotropic,
            "diffuse" => Self::Diffuse,
            _ => return None,
        })
    }

    /// The material's parameters at a size and seed.
    pub fn params(self, size: usize, seed: u64) -> SynthParams {
        let base = SynthParams {
            size,
            seed,
            ..SynthParams::default()
        };
        match self {
            Self::Default => base,
            Self::Sharp => SynthParams {
                relief: 0.03,
                glossy_coverage: 0.0,
                coat_roughness: Some(0.03),
                ..base
            },
            Self::Broad => SynthParams {
                glossy_roughness: 0.35,
                rough_roughness: 0.7,
                ..base
            },
            Self::Anisotropic => SynthParams {
                glossy_roughness: 0.05,
                anisotropy: 6.0,
                glossy_coverage: 1.0,
                relief: 0.03,
                ..base
            },
            Self::Diffuse => SynthParams {
                glossy_coverage: 0.0,
                rough_roughness: 0.9,
                relief: 0.3,
                ..base
            },
        }
    }
}

struct Wave {
    kx: f64,
    ky: f64,
    amp: f64,
    phase: f64,
}

/// Per-pixel surface data.
struct Texel {
    normal: [f64; 3],
    glossy: f64,
    diffuse: [f64; 3],
    f0: [f64; 3],
}

/// The synthetic BTF, evaluated on demand.
pub struct SyntheticBtf {
    /// The material's parameters.
    pub params: SynthParams,
    /// The direction layout that the (light, view) indices refer to.
    pub layout: Layout,
    texels: Vec<Texel>,
    /// visibility[dir][pixel] ∈ [0, 1]: not shadowed (for lights) / not masked (for views).
    visibility: Vec<Vec<f64>>,
}

fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as f64 / u64::MAX as f64
}

impl SyntheticBtf {
    /// Builds the material: the per-pixel surface and, for each direction of
    /// `layout`, the shadowing and masking by the relief.
    pub fn new(params: SynthParams, layout: Layout) -> Self {
        let mut rng = params.seed ^ 0x5DEE_CE66_D1CE_4E5B;
        let waves: Vec<Wave> = (0..6)
            .map(|i| {
                let f = 1 + i / 2;
                let kx = (f as f64) * if splitmix(&mut rng) < 0.5 { 1.0 } else { -1.0 };
                let ky = (1 + (splitmix(&mut rng) * 3.0) as i32 - i % 2) as f64;
                Wave {
                    kx,
                    ky,
                    amp: (0.5 + splitmix(&mut rng)) / (1.0 + i as f64 * 0.5),
                    phase: splitmix(&mut rng) * std::f64::consts::TAU,
                }
            })
            .collect();
        let norm: f64 = waves.iter().map(|w| w.amp).sum::<f64>() * 2.0;
        let scale = params.relief / norm;
        let height = |x: f64, y: f64| -> f64 {
            waves
                .iter()
                .map(|w| w.amp * (std::f64::consts::TAU * (w.kx * x + w.ky * y) + w.phase).sin())
                .sum::<f64>()
                * scale
        };
        let grad = |x: f64, y: f64| -> (f64, f64) {
            let mut g = (0.0, 0.0);
            for w in &waves {
                let c = (std::f64::consts::TAU * (w.kx * x + w.ky * y) + w.phase).cos()
                    * w.amp
                    * scale
                    * std::f64::consts::TAU;
                g.0 += c * w.kx;
                g.1 += c * w.ky;
            }
            g
        };
        let hue = splitmix(&mut rng);
        let n = params.size;
        let pos = |p: usize| -> (f64, f64) {
            let (r, c) = (p / n, p % n);
            (-0.5 + (c as f64 + 0.5) / n as f64, 0.5 - (r as f64 + 0.5) / n as f64)
        };
        let texels: Vec<Texel> = (0..n * n)
            .map(|p| {
                let (x, y) = pos(p);
                let (gx, gy) = grad(x, y);
                let len = (gx * gx + gy * gy + 1.0).sqrt();
                let h = height(x, y) / params.relief.max(1e-12);
                // Smooth material mask: glossy on the upper part of the relief
                // (all of it at coverage 1, none at 0).
                let glossy = match params.glossy_coverage {
                    c if c <= 0.0 => 0.0,
                    c if c >= 1.0 => 1.0,
                    c => (4.0 * h + 2.0 * c - 0.5).clamp(0.0, 1.0),
                };
                let stripe = 0.5 + 0.5 * (std::f64::consts::TAU * 4.0 * (x + y)).sin();
                let base = [0.25 + 0.35 * hue, 0.12 + 0.1 * stripe, 0.08 + 0.25 * (1.0 - hue)];
                Texel {
                    normal: [-gx / len, -gy / len, 1.0 / len],
                    glossy,
                    diffuse: base,
                    f0: [0.95, 0.72 + 0.1 * hue, 0.35],
                }
            })
            .collect();
        // Visibility by marching the periodic height field towards each direction.
        let visibility = layout
            .directions
            .iter()
            .map(|d| {
                (0..n * n)
                    .map(|p| {
                        let (x, y) = pos(p);
                        march_visibility(&height, x, y, d)
                    })
                    .collect()
            })
            .collect();
        Self {
            params,
            layout,
            texels,
            visibility,
        }
    }

    /// Image width and height in pixels.
    pub fn size(&self) -> usize {
        self.params.size
    }

    /// The image of pair (light, view), linear RGB.
    pub fn image(&self, light: usize, view: usize) -> RgbImage {
        let wi = self.layout.directions[light].unit_vector();
        let wo = self.layout.directions[view].unit_vector();
        let (vis_l, vis_v) = (&self.visibility[light], &self.visibility[view]);
        let mut data = Vec::with_capacity(self.texels.len() * 3);
        for (p, t) in self.texels.iter().enumerate() {
            let rgb = shade(t, wi, wo, &self.params);
            let vis = vis_l[p] * (0.35 + 0.65 * vis_v[p]);
            data.extend(rgb.iter().map(|&c| (c * vis) as f32));
        }
        RgbImage {
            width: self.params.size,
            height: self.params.size,
            data,
        }
    }
}

fn ggx(n: [f64; 3], wi: [f64; 3], wo: [f64; 3], alpha: f64) -> f64 {
    let (ni, no) = (dot(n, wi), dot(n, wo));
    if ni <= 0.0 || no <= 0.0 {
        return 0.0;
    }
    let h = add(wi, wo);
    let hl = norm(h);
    let h = [h[0] / hl, h[1] / hl, h[2] / hl];
    let nh = dot(n, h).max(0.0);
    let a2 = alpha * alpha;
    let d = a2 / (std::f64::consts::PI * (nh * nh * (a2 - 1.0) + 1.0).powi(2));
    let g1 = |c: f64| 2.0 * c / (c + (a2 + (1.0 - a2) * c * c).sqrt());
    d * g1(ni) * g1(no) / (4.0 * ni * no)
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let l = norm(v);
    [v[0] / l, v[1] / l, v[2] / l]
}

/// Anisotropic GGX (Heitz 2014: D and the height-correlated-free Smith G1
/// with the projected roughness) with roughness `ax` along the surface's x
/// axis (projected into the facet's tangent plane) and `ay` across it.
fn ggx_aniso(n: [f64; 3], wi: [f64; 3], wo: [f64; 3], ax: f64, ay: f64) -> f64 {
    let (ni, no) = (dot(n, wi), dot(n, wo));
    if ni <= 0.0 || no <= 0.0 {
        return 0.0;
    }
    // Tangent frame of the facet: t from the x axis, b = n × t.
    let t = normalize([1.0 - n[0] * n[0], -n[0] * n[1], -n[0] * n[2]]);
    let b = [
        n[1] * t[2] - n[2] * t[1],
        n[2] * t[0] - n[0] * t[2],
        n[0] * t[1] - n[1] * t[0],
    ];
    let h = normalize([wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]]);
    let (hx, hy, hz) = (dot(h, t), dot(h, b), dot(h, n).max(0.0));
    let q = hx * hx / (ax * ax) + hy * hy / (ay * ay) + hz * hz;
    let d = 1.0 / (std::f64::consts::PI * ax * ay * q * q);
    let g1 = |w: [f64; 3], c: f64| {
        let (wx, wy) = (dot(w, t), dot(w, b));
        let s2 = (wx * wx + wy * wy).max(0.0);
        if s2 <= 0.0 {
            return 1.0;
        }
        let a2 = (wx * wx * ax * ax + wy * wy * ay * ay) / s2;
        2.0 * c / (c + (a2 * s2 + c * c).sqrt())
    };
    d * g1(wi, ni) * g1(wo, no) / (4.0 * ni * no)
}

/// Radiance under unit irradiance: BRDF × cos of the facet.
fn shade(t: &Texel, wi: [f64; 3], wo: [f64; 3], p: &SynthParams) -> [f64; 3] {
    let cos_i = dot(t.normal, wi);
    if cos_i <= 0.0 || dot(t.normal, wo) <= 0.0 {
        return [0.0; 3];
    }
    let h = add(wi, wo);
    let hl = norm(h);
    let cos_d = (dot(wi, h) / hl).clamp(0.0, 1.0);
    let schlick = (1.0 - cos_d).powi(5);
    // The isotropic form for isotropic materials keeps their values bit for
    // bit what they were before the anisotropic lobe existed.
    let spec_g = if p.anisotropy == 1.0 {
        ggx(t.normal, wi, wo, p.glossy_roughness)
    } else {
        ggx_aniso(
            t.normal,
            wi,
            wo,
            p.glossy_roughness,
            p.glossy_roughness * p.anisotropy.max(1e-3),
        )
    };
    let spec_r = ggx(t.normal, wi, wo, p.rough_roughness);
    let coat = p
        .coat_roughness
        .map_or(0.0, |a| (0.04 + 0.96 * schlick) * ggx(t.normal, wi, wo, a));
    let mut out = [0.0; 3];
    for c in 0..3 {
        let f_metal = t.f0[c] + (1.0 - t.f0[c]) * schlick;
        let f_diel = 0.04 + 0.96 * schlick;
        let glossy = f_metal * spec_g;
        let rough = t.diffuse[c] / std::f64::consts::PI + f_diel * spec_r;
        out[c] = (t.glossy * glossy + (1.0 - t.glossy) * rough + coat) * cos_i;
    }
    out
}

/// Fraction of a soft cast shadow: marches from (x, y, h) towards the
/// direction over two periods and returns 1 when unoccluded, fading to 0
/// for rays that dip under the surface.
fn march_visibility(height: &impl Fn(f64, f64) -> f64, x: f64, y: f64, d: &Direction) -> f64 {
    let u = d.unit_vector();
    if u[2] >= 0.9999 {
        return 1.0;
    }
    let horiz = (u[0] * u[0] + u[1] * u[1]).sqrt();
    let (dx, dy) = (u[0] / horiz, u[1] / horiz);
    let slope = u[2] / horiz; // rise per unit horizontal distance
    let h0 = height(x, y);
    let mut worst: f64 = 0.0;
    let steps = 48;
    for s in 1..=steps {
        let t = 2.0 * s as f64 / steps as f64 * 0.5;
        let ray = h0 + slope * t + 1e-4;
        let surf = height(x + dx * t, y + dy * t);
        worst = worst.max(surf - ray);
    }
    (1.0 - worst / 0.01).clamp(0.0, 1.0)
}

/// The family of procedural materials the built-in basis is learned from
/// (`btf basis builtin`): sharp and broad, isotropic and anisotropic,
/// metal-like and dielectric, coated and bare, shallow and deep relief.
/// Seeds 101–112 are reserved for it, so tests and benchmarks that use
/// other seeds score the basis on materials it has not seen.
pub fn basis_library(size: usize) -> Vec<(&'static str, SynthParams)> {
    let base = |seed: u64| SynthParams {
        size,
        seed,
        ..SynthParams::default()
    };
    vec![
        (
            "metal-sharp",
            SynthParams {
                glossy_roughness: 0.05,
                glossy_coverage: 1.0,
                relief: 0.05,
                ..base(101)
            },
        ),
        (
            "metal-mixed",
            SynthParams {
                glossy_roughness: 0.15,
                relief: 0.1,
                ..base(102)
            },
        ),
        (
            "metal-broad",
            SynthParams {
                glossy_roughness: 0.3,
                glossy_coverage: 1.0,
                relief: 0.02,
                ..base(103)
            },
        ),
        (
            "lacquer-sharp",
            SynthParams {
                glossy_coverage: 0.0,
                coat_roughness: Some(0.02),
                relief: 0.03,
                ..base(104)
            },
        ),
        (
            "glaze-glossy",
            SynthParams {
                glossy_coverage: 0.0,
                coat_roughness: Some(0.08),
                relief: 0.1,
                ..base(105)
            },
        ),
        (
            "brushed-fine",
            SynthParams {
                glossy_roughness: 0.04,
                anisotropy: 4.0,
                glossy_coverage: 1.0,
                relief: 0.03,
                ..base(106)
            },
        ),
        (
            "brushed-coarse",
            SynthParams {
                glossy_roughness: 0.1,
                anisotropy: 8.0,
                glossy_coverage: 0.7,
                relief: 0.06,
                ..base(107)
            },
        ),
        (
            "fabric-deep",
            SynthParams {
                glossy_coverage: 0.0,
                rough_roughness: 0.6,
                relief: 0.3,
                ..base(108)
            },
        ),
        (
            "matte-medium",
            SynthParams {
                glossy_coverage: 0.0,
                rough_roughness: 0.9,
                relief: 0.15,
                ..base(109)
            },
        ),
        ("default-like", base(110)),
        (
            "broad-all",
            SynthParams {
                glossy_roughness: 0.35,
                rough_roughness: 0.7,
                ..base(111)
            },
        ),
        (
            "coated-brushed",
            SynthParams {
                coat_roughness: Some(0.04),
                glossy_roughness: 0.2,
                anisotropy: 3.0,
                ..base(112)
            },
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_images_are_finite_nonnegative_and_deterministic() {
        let p = SynthParams {
            size: 8,
            ..Default::default()
        };
        let a = SyntheticBtf::new(p.clone(), Layout::ubo2003());
        let b = SyntheticBtf::new(p, Layout::ubo2003());
        for (l, v) in [(0, 0), (40, 70), (80, 57)] {
            let img = a.image(l, v);
            assert!(img.data.iter().all(|x| x.is_finite() && *x >= 0.0));
            assert_eq!(img, b.image(l, v));
        }
    }

    #[test]
    fn specular_configuration_is_brighter_than_off_specular() {
        let s = SyntheticBtf::new(
            SynthParams {
                size: 8,
                ..Default::default()
            },
            Layout::ubo2003(),
        );
        let l = Layout::ubo2003();
        // Light at (45°, 0°), view at the mirror direction (45°, 180°) vs (45°, 0°) (retro).
        let light = l.find(45.0, 0.0).unwrap();
        let mirror = l.find(45.0, 180.0).unwrap();
        let retro = l.find(45.0, 0.0).unwrap();
        let mean = |img: RgbImage| img.data.iter().sum::<f32>() / img.data.len() as f32;
        assert!(mean(s.image(light, mirror)) > 2.0 * mean(s.image(light, retro)));
    }

    #[test]
    fn anisotropic_ggx_reduces_to_isotropic_and_stretches_across_x() {
        let n = normalize([0.1, -0.2, 1.0]);
        let wi = Layout::ubo2003().directions[30].unit_vector();
        for wo in [[0.3, 0.1, 0.95], [-0.5, 0.2, 0.84], [0.0, 0.0, 1.0]] {
            let wo = normalize(wo);
            let (a, b) = (ggx(n, wi, wo, 0.2), ggx_aniso(n, wi, wo, 0.2, 0.2));
            assert!((a - b).abs() <= 1e-9 * a.max(1e-12), "{a} vs {b}");
        }
        // A flat facet lit from +x: moving the view off the mirror direction
        // along y falls off more slowly when the roughness across x is larger.
        let flat = [0.0, 0.0, 1.0];
        let wi = normalize([0.5, 0.0, 0.866]);
        let off_y = normalize([-0.5, 0.15, 0.866]);
        let iso = ggx_aniso(flat, wi, off_y, 0.05, 0.05);
        let aniso = ggx_aniso(flat, wi, off_y, 0.05, 0.3);
        assert!(aniso > 1.5 * iso, "{aniso} vs {iso}");
        // … and peaks lower at the mirror direction (D(h = n) = 1 / (π αx αy)).
        let mirror = normalize([-0.5, 0.0, 0.866]);
        assert!(ggx_aniso(flat, wi, mirror, 0.05, 0.3) < 0.5 * ggx_aniso(flat, wi, mirror, 0.05, 0.05));
    }

    #[test]
    fn every_built_in_material_is_finite_and_distinct() {
        let l = Layout::ubo2003();
        let (light, mirror) = (l.find(45.0, 0.0).unwrap(), l.find(45.0, 180.0).unwrap());
        let mut seen = Vec::new();
        for name in SynthMaterial::NAMES {
            let m = SynthMaterial::parse(name).unwrap();
            let s = SyntheticBtf::new(m.params(8, 3), l.clone());
            let img = s.image(light, mirror);
            assert!(img.data.iter().all(|x| x.is_finite() && *x >= 0.0), "{name}");
            assert!(!seen.contains(&img.data), "{name} repeats another material");
            seen.push(img.data);
        }
        assert_eq!(SynthMaterial::parse("velvet"), None);
    }

    #[test]
    fn low_light_casts_shadows() {
        let s = SyntheticBtf::new(
            SynthParams {
                size: 16,
                relief: 0.2,
                ..Default::default()
            },
            Layout::ubo2003(),
        );
        let low = s.layout.find(75.0, 0.0).unwrap();
        assert!(
            s.visibility[low].iter().any(|&v| v < 0.5),
            "some texels are shadowed at θ = 75°"
        );
        assert!(s.visibility[0].iter().all(|&v| v == 1.0), "none from the pole");
    }
}
