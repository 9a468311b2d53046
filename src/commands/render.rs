//! `btf render`: sphere renderings from a full BTF or from sparse samples.

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::{BtfArchive, ImageFormat, Rect};

use crate::cli::RenderArgs;
use btfeval::render::{exposure_for, render, to_srgb8, BtfLookup, DirectionInterpolator, SparseLookup, LIGHTS};
use btfio::FullBtf;

pub fn run(args: RenderArgs) -> Result<()> {
    anyhow::ensure!((8..=4096).contains(&args.size), "--size must be 8..4096 px");
    let archive = BtfArchive::open(&args.input, None)?;
    let layout = archive.layout().clone();
    let dirs = DirectionInterpolator::new(&layout)?;
    std::fs::create_dir_all(&args.output).with_context(|| format!("creating {}", args.output.display()))?;
    let t = Instant::now();
    let (renders, what) = match &args.plan {
        None => {
            let full = FullBtf::load(&archive, args.interp.memory_bytes(12.0)?)?;
            let mut lookup: &FullBtf = &full;
            let r: Vec<_> = (0..4)
                .map(|i| render(&mut lookup as &mut dyn BtfLookup, &dirs, args.size, i))
                .collect();
            (r, format!("from the full BTF ({} values)", full.data.len() / 3))
        }
        Some(plan_path) => {
            let plan = super::reconstruct::read_plan(plan_path)?;
            let auto = args.interp.interpolation == "auto";
            let mut opts = if auto {
                args.interp.options_for(planner::Interpolation::CUBIC)?
            } else {
                args.interp.options()?
            };
            if auto {
                // As `reconstruct --interpolation auto`.
                let crop = btfeval::estimate::PlannedCrop::read(&archive, &plan)?;
                let choice = args.interp.apply_auto(&crop, &layout, &plan, &mut opts)?;
                println!("{}", choice.summary());
            } else if opts.interpolation.needs_basis() {
                opts.basis = Some(btfeval::estimate::PlannedCrop::read(&archive, &plan)?.fit(
                    &layout,
                    &plan,
                    args.interp.basis.as_deref(),
                    args.interp.basis_overrides(),
                )?);
            }
            let pairs = btfeval::reconstruct::plan_pairs_for(&plan, &layout)?;
            let op = btfeval::reconstruct::compile(&plan, &layout, &opts)?;
            let (w, h) = archive.image_size();
            let samples = archive.read_tile(&pairs, Rect::full(w, h))?;
            let mut lookup = SparseLookup::new(&op, &samples.data, &layout, (w, h));
            let r: Vec<_> = (0..4).map(|i| render(&mut lookup, &dirs, args.size, i)).collect();
            let total = layout.len() * layout.len() * w * h;
            (
                r,
                format!(
                    "directly from {} measured pairs: {} of {} BTF values evaluated ({:.1} %)",
                    pairs.len(),
                    lookup.evaluated(),
                    total,
                    100.0 * lookup.evaluated() as f64 / total as f64
                ),
            )
        }
    };
    let secs = t.elapsed().as_secs_f64();
    let exposure = args.exposure.unwrap_or_else(|| match archive.format() {
        ImageFormat::Jpeg => 1.0,
        ImageFormat::Exr => exposure_for(&renders),
    });
    for (r, name) in renders.iter().zip(LIGHTS) {
        to_srgb8(r, exposure).write_png(&args.output.join(format!("render-{name}.png")))?;
    }
    println!(
        "rendered 4 × {0}×{0} px {what} in {secs:.2} s at exposure {exposure:.4}; PNGs in {1}",
        args.size,
        args.output.display()
    );
    Ok(())
}
