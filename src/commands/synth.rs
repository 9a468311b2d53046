//! `btf synth`: write the procedural BTF.

use anyhow::{Context, Result};
use btfio::codec::ExrCompression;
use btfio::{write_btf_pairs, ArchiveForm, FullBtf};

use crate::cli::{OutputForm, SynthArgs};

pub fn run(args: SynthArgs) -> Result<()> {
    // The plan first (a bad path fails before the synthesis, which takes a
    // minute at 400²); its pairs are checked against the layout.
    let plan = args
        .only_plan
        .as_deref()
        .map(super::reconstruct::read_plan)
        .transpose()?;
    let synth = args.material.spec().synthesise()?;
    let only = match (&plan, &args.only_plan) {
        (Some(plan), Some(p)) => Some(
            plan.pairs_for(&synth.layout)
                .with_context(|| format!("the plan {} against the material's layout", p.display()))?
                .into_iter()
                .collect::<std::collections::HashSet<(usize, usize)>>(),
        ),
        _ => None,
    };
    let form = match args.form {
        OutputForm::ExrZip => ArchiveForm::ExrZip,
        OutputForm::ExrFolder => ArchiveForm::ExrFolder,
        OutputForm::JpegZip => {
            let exposure = match args.exposure {
                Some(e) => {
                    anyhow::ensure!(e.is_finite() && e > 0.0, "--exposure must be a positive number");
                    e
                }
                // The display rule's exposure needs every pair's image: with
                // --only-plan that is the hour-long render it avoids.
                None if args.only_plan.is_some() => anyhow::bail!(
                    "--only-plan with --form jpeg-zip needs --exposure (the default exposure is taken from \
                     every pair's image, which --only-plan does not render)"
                ),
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
    let count = only.as_ref().map_or(n * n, |s| s.len());
    let keep = |l: usize, v: usize| only.as_ref().is_none_or(|s| s.contains(&(l, v)));
    let bar = crate::progress::images_bar(count, "writing");
    let stats = write_btf_pairs(&args.output, &synth.layout, form, ExrCompression::Zip, &keep, |l, v| {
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
