//! `btf demo`: the whole chain on the built-in material, end to end
//! through the real archive reader and writer: synthesise → cut slices →
//! plan → reconstruct from the planned images only → compare.

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::{write_btf, ArchiveForm, BtfArchive};
use planner::{Method, SamplingPlan};

use crate::cli::{DemoArgs, Strategy};
use btfeval::compare;
use btfeval::reconstruct::reconstruct_archive;
use btfio::FullBtf;

pub fn run(args: DemoArgs) -> Result<()> {
    let auto = args.interp.interpolation == "auto";
    let mut opts = if auto {
        args.interp.options_for(planner::Interpolation::CUBIC)?
    } else {
        args.interp.options()?
    };
    std::fs::create_dir_all(&args.workdir).with_context(|| format!("creating {}", args.workdir.display()))?;
    let synth = args.material.spec().synthesise()?;
    let t = Instant::now();
    let truth = FullBtf::from_synth(&synth)?;
    let archive_path = args.workdir.join("synthetic.exr.zip");
    write_btf(&archive_path, &synth.layout, ArchiveForm::ExrZip, |l, v| {
        Ok(truth.image(l, v))
    })?;
    let t_synth = t.elapsed().as_secs_f64();
    eprintln!(
        "1/4 synthesised {0}×{0} px material → {1}",
        synth.size(),
        archive_path.display()
    );

    let t = Instant::now();
    let plan = match args.strategy {
        Strategy::Uniform => SamplingPlan::uniform(&synth.layout, args.samples.unwrap_or(1500)),
        Strategy::All => SamplingPlan::all_pairs(&synth.layout),
        Strategy::Basis => planner::basis::design::plan_for_basis(
            &synth.layout,
            &*btfeval::basis::builtin(&synth.layout)?,
            64,
            args.samples.unwrap_or(328),
        )?,
        Strategy::Hybrid => {
            btfeval::simulate::plan_from_truth(&truth, Method::Hybrid, args.samples, opts.interpolation, None)?
        }
        Strategy::Paper => {
            btfeval::simulate::plan_from_truth(&truth, Method::Paper, args.samples, opts.interpolation, None)?
        }
        Strategy::Adaptive => {
            btfeval::simulate::plan_from_truth(&truth, Method::Adaptive, args.samples, opts.interpolation, None)?
        }
    };
    let t_plan = t.elapsed().as_secs_f64();
    let plan_path = args.workdir.join("plan.json");
    std::fs::write(&plan_path, plan.to_json())?;
    eprintln!(
        "2/4 planned {} of {} pairs from the slices ({:?}) in {:.2} s → {}",
        plan.pairs.len(),
        truth.n_pairs(),
        args.strategy,
        t_plan,
        plan_path.display()
    );

    if auto {
        // As `reconstruct --interpolation auto`: chosen from the planned images of the archive.
        let crop = btfeval::estimate::PlannedCrop::read(&BtfArchive::open(&archive_path, None)?, &plan)?;
        let choice = args.interp.apply_auto(&crop, &synth.layout, &plan, &mut opts)?;
        eprintln!("   {}", choice.summary());
    }
    let out_dir = args.workdir.join("reconstructed");
    let t = Instant::now();
    let (px_s, operator_s, how) = if args.workers > 0 {
        // At least four tiles, so every worker has work on a small patch.
        let mut opts = opts.clone();
        opts.tile = opts.tile.min((synth.size() / 2).max(8));
        // The cluster path: coordinator and workers in this process over
        // loopback gRPC, tiles through an object store in the working folder.
        let store = args.workdir.join("store");
        if store.exists() {
            std::fs::remove_dir_all(&store).with_context(|| format!("clearing {}", store.display()))?;
        }
        let run = crate::cluster::reconstruct_embedded(
            &archive_path,
            &plan,
            &opts,
            &crate::cluster::ClusterOptions {
                workers: args.workers,
                store: Some(store.display().to_string()),
                tile_compression: btfstore::tile_output::TileCompression::Rle,
                output_compression: btfio::codec::ExrCompression::Zip,
                tile_size: Some(opts.tile),
            },
            &out_dir,
            ArchiveForm::ExrFolder,
        )?;
        let t = run.status.timings.unwrap_or_default();
        (
            run.status.pixels_per_s,
            t.operator_s,
            format!(
                "on an embedded cluster of {} gRPC workers ({} tiles, store {})",
                args.workers,
                run.status.tiles_total,
                store.display()
            ),
        )
    } else {
        let archive = BtfArchive::open(&archive_path, None)?;
        let (out, timings) = reconstruct_archive(&archive, &plan, &opts, &super::progress_bar())?;
        write_btf(
            &out_dir,
            &out.layout,
            ArchiveForm::ExrFolder,
            |l, v| Ok(out.image(l, v)),
        )?;
        (
            timings.pixels as f64 / timings.interpolate_s.max(1e-9),
            timings.operator_build_s,
            "in this process".to_string(),
        )
    };
    let t_rec = t.elapsed().as_secs_f64();
    eprintln!(
        "3/4 reconstructed with {} {how} → {}",
        opts.interpolation,
        out_dir.display()
    );

    // Compare what was written (read back through the reader) with the truth,
    // and with a lattice of the same size as the reference a plan must beat.
    let written = FullBtf::load(&BtfArchive::open(&out_dir, None)?, opts.memory_limit)?;
    let e = compare(&truth, &written, &plan.pair_tuples())?;
    // The lattice goes the plan's way: from the archive's half-float
    // images, its output rounded as the EXR writer rounds it, so the two
    // figures differ by the plans alone (with every pair both are the
    // half-float rounding, not 0 against it: no -inf dB).
    let lattice = SamplingPlan::uniform(&synth.layout, plan.pairs.len());
    let (mut lattice_out, _) = reconstruct_archive(
        &BtfArchive::open(&archive_path, None)?,
        &lattice,
        &opts,
        &indicatif::ProgressBar::hidden(),
    )?;
    btfio::codec::round_to_half(&mut lattice_out.data);
    let e_lattice = compare(&truth, &lattice_out, &lattice.pair_tuples())?;
    let gain_db = 20.0 * (e_lattice.rmse / e.rmse).log10();
    eprintln!("4/4 compared with the synthetic truth and with a lattice of the same size");
    let summary = serde_json::json!({
        "material": {"size": synth.size(), "seed": args.material.seed},
        "strategy": format!("{:?}", args.strategy).to_lowercase(),
        "samples": plan.pairs.len(),
        "pairs": truth.n_pairs(),
        "interpolation": opts.interpolation.to_string(),
        "error": e,
        "lattice_error": e_lattice,
        "gain_over_lattice_db": gain_db,
        "timing": {
            "synthesise_s": t_synth,
            "plan_s": t_plan,
            "reconstruct_s": t_rec,
            "operator_build_s": operator_s,
            "pixels_per_s": px_s,
            "workers": args.workers,
        },
        "output": out_dir,
    });
    if args.json {
        println!("{summary}");
    } else {
        println!(
            "demo: {} of {} pairs measured ({:.1} %), {} reconstruction: RMSE {:.5} (relative {:.4}), PSNR {:.2} dB; \
             a lattice of the same size: RMSE {:.5} ({:+.2} dB for the plan); planned in {:.2} s, \
             {:.0} px/s, operator built in {:.3} s; output in {}",
            plan.pairs.len(),
            truth.n_pairs(),
            100.0 * plan.pairs.len() as f64 / truth.n_pairs() as f64,
            opts.interpolation,
            e.rmse,
            e.relative_rmse,
            e.psnr_db,
            e_lattice.rmse,
            gain_db,
            t_plan,
            px_s,
            operator_s,
            out_dir.display()
        );
    }
    Ok(())
}
