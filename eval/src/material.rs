//! The built-in synthetic materials as a specification (preset, size,
//! seed, overrides, layout), the input of `btf synth` and of every
//! simulation without an archive.

use anyhow::{Context, Result};
use btfio::synth::{SynthParams, SyntheticBtf};
use planner::Layout;

/// The built-in synthetic materials (`btfio::synth::SynthMaterial`).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SynthPreset {
    /// Glossy metal on the raised parts, rough dielectric between.
    #[default]
    Default,
    /// Lacquer-like: a very sharp clear coat over a rough coloured base on a
    /// shallow relief.
    Sharp,
    /// Broad highlights everywhere.
    Broad,
    /// Brushed metal: an anisotropic highlight.
    Anisotropic,
    /// A deep-relief matte fabric: no glossy part, cast shadows dominate.
    Diffuse,
}

/// A synthetic material: what `btf synth --material … --size … --seed …`
/// makes. The defaults are the command line's: the default material,
/// 32 px, seed 1, UBO2003.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialSpec {
    /// Image size in pixels (one seamless period).
    pub size: usize,
    /// Seed of the procedural relief and colours.
    pub seed: u64,
    /// The built-in material (preset) to start from.
    pub material: SynthPreset,
    /// GGX roughness of the glossy part (or of the coat, for `sharp`).
    pub roughness: Option<f64>,
    /// Relief height (peak to peak, in periods).
    pub relief: Option<f64>,
    /// Roughness across x / along x of the glossy highlight (1 = isotropic).
    pub anisotropy: Option<f64>,
    /// Direction layout as elevation rings "θ:count,…" (None: UBO2003).
    pub rings: Option<String>,
}

impl Default for MaterialSpec {
    fn default() -> Self {
        Self {
            size: 32,
            seed: 1,
            material: SynthPreset::Default,
            roughness: None,
            relief: None,
            anisotropy: None,
            rings: None,
        }
    }
}

impl MaterialSpec {
    /// The synthetic material; sizes and overrides out of range are errors
    /// naming the option.
    pub fn synthesise(&self) -> Result<SyntheticBtf> {
        let args = self;
        anyhow::ensure!(
            (2..=4096).contains(&args.size),
            "--size {} is out of range (2..4096 px)",
            args.size
        );
        let layout = match &args.rings {
            None => Layout::ubo2003(),
            Some(spec) => Layout::from_ring_spec("rings", &parse_rings(spec)?)?,
        };
        Ok(SyntheticBtf::new(args.params()?, layout))
    }

    /// The synthetic material's parameters: the preset, then any override.
    pub fn params(&self) -> Result<SynthParams> {
        let args = self;
        use btfio::synth::SynthMaterial;
        let preset = match args.material {
            SynthPreset::Default => SynthMaterial::Default,
            SynthPreset::Sharp => SynthMaterial::Sharp,
            SynthPreset::Broad => SynthMaterial::Broad,
            SynthPreset::Anisotropic => SynthMaterial::Anisotropic,
            SynthPreset::Diffuse => SynthMaterial::Diffuse,
        };
        let mut p = preset.params(args.size, args.seed);
        if let Some(a) = args.roughness {
            anyhow::ensure!(
                a.is_finite() && (0.001..=1.0).contains(&a),
                "--roughness {a} is out of range (0.001..1)"
            );
            match &mut p.coat_roughness {
                Some(coat) => *coat = a,
                None => p.glossy_roughness = a,
            }
        }
        if let Some(r) = args.relief {
            anyhow::ensure!(
                r.is_finite() && (0.0..=1.0).contains(&r),
                "--relief {r} is out of range (0..1)"
            );
            p.relief = r;
        }
        if let Some(k) = args.anisotropy {
            anyhow::ensure!(
                k.is_finite() && (1.0..=100.0).contains(&k),
                "--anisotropy {k} is out of range (1..100)"
            );
            p.anisotropy = k;
        }
        Ok(p)
    }
}

/// Parses "θ:count,θ:count,…".
pub fn parse_rings(spec: &str) -> Result<Vec<(f64, usize)>> {
    spec.split(',')
        .map(|ring| {
            let (t, n) = ring
                .trim()
                .split_once(':')
                .with_context(|| format!("--rings: {ring:?} is not θ:count"))?;
            let theta: f64 = t.trim().parse().with_context(|| format!("--rings: θ {t:?}"))?;
            let count: usize = n.trim().parse().with_context(|| format!("--rings: count {n:?}"))?;
            anyhow::ensure!(
                (1..=720).contains(&count),
                "--rings: a ring has 1…720 directions, not {count}"
            );
            Ok((theta, count))
        })
        .collect()
}
