//! `btf synth`: write the procedural BTF.

use anyhow::{Context, Result};
use btfio::synth::{SynthParams, SyntheticBtf};
use btfio::{write_btf, ArchiveForm};
use planner::Layout;

use crate::cli::{MaterialArgs, OutputForm, SynthArgs, SynthPreset};

pub fn material(args: &MaterialArgs) -> Result<SyntheticBtf> {
    anyhow::ensure!(
        (2..=4096).contains(&args.size),
        "--size {} is out of range (2..4096 px)",
        args.size
    );
    let layout = match &args.rings {
        None => Layout::ubo2003(),
        Some(spec) => Layout::from_ring_spec("rings", &parse_rings(spec)?)?,
    };
    Ok(SyntheticBtf::new(params(args)?, layout))
}

/// The synthetic material's parameters: the preset, then any override.
pub fn params(args: &MaterialArgs) -> Result<SynthParams> {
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

pub fn run(args: SynthArgs) -> Result<()> {
    let synth = material(&args.material)?;
    let form = match args.form {
        OutputForm::ExrZip => ArchiveForm::ExrZip,
        OutputForm::ExrFolder => ArchiveForm::ExrFolder,
        OutputForm::JpegZip => {
            let exposure = match args.exposure {
                Some(e) => {
                    anyhow::ensure!(e.is_finite() && e > 0.0, "--exposure must be a positive number");
                    e
                }
                None => {
                    let full = crate::full_btf::FullBtf::from_synth(&synth)?;
                    let values: Vec<f64> = full.data.iter().map(|&v| v as f64).collect();
                    crate::render::exposure_of_values(values) as f32
                }
            };
            ArchiveForm::JpegZip { exposure, quality: 92 }
        }
    };
    let stats = write_btf(&args.output, &synth.layout, form, |l, v| Ok(synth.image(l, v)))
        .with_context(|| format!("writing {}", args.output.display()))?;
    println!(
        "wrote {} images ({}×{} px, layout {}) to {}",
        stats.images,
        synth.size(),
        synth.size(),
        synth.layout.name,
        args.output.display()
    );
    Ok(())
}
