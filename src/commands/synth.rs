//! `btf synth`: write the procedural BTF.

use anyhow::{Context, Result};
use btfio::{write_btf, ArchiveForm, FullBtf};

use crate::cli::{OutputForm, SynthArgs};

pub fn run(args: SynthArgs) -> Result<()> {
    let synth = args.material.spec().synthesise()?;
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
                    let full = FullBtf::from_synth(&synth)?;
                    let values: Vec<f64> = full.data.iter().map(|&v| v as f64).collect();
                    btfeval::render::exposure_of_values(values) as f32
                }
            };
            ArchiveForm::JpegZip { exposure, quality: 92 }
        }
    };
    let n = synth.layout.len();
    let bar = crate::progress::images_bar(n * n, "writing");
    let stats = write_btf(&args.output, &synth.layout, form, |l, v| {
        bar.inc(1);
        Ok(synth.image(l, v))
    })
    .with_context(|| format!("writing {}", args.output.display()))?;
    bar.finish_and_clear();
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
