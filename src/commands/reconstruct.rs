//! `btf reconstruct`: planned images + plan → full BTF (EXR folder).

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::BtfArchive;
use planner::SamplingPlan;

use crate::cli::{ReconstructArgs, StreamVia};
use btfeval::compare;
use btfeval::reconstruct::reconstruct_archive;
use btfio::spill::HeldBtf;
use btfio::FullBtf;

/// What `reconstruct` says: its lines (on stdout, or on stderr with
/// `--json`, whose one JSON object is then the last line of stdout) and
/// that object's fields.
struct Report {
    json: bool,
    summary: serde_json::Map<String, serde_json::Value>,
}

impl Report {
    fn say(&self, line: impl std::fmt::Display) {
        if self.json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    }
    fn set(&mut self, key: &str, value: impl serde::Serialize) -> Result<()> {
        self.summary.insert(key.into(), serde_json::to_value(value)?);
        Ok(())
    }
    fn finish(self) {
        if self.json {
            println!("{}", serde_json::Value::Object(self.summary));
        }
    }
}

pub fn read_plan(path: &std::path::Path) -> Result<SamplingPlan> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading plan {}", path.display()))?;
    SamplingPlan::from_json(&text).with_context(|| format!("plan {}", path.display()))
}

pub fn run(args: ReconstructArgs) -> Result<()> {
    use btfeval::estimate::PlannedCrop;
    let plan = read_plan(&args.plan)?;
    let mut report = Report {
        json: args.json,
        summary: Default::default(),
    };
    let auto = args.interp.interpolation == "auto";
    let mut opts = if auto {
        args.interp.options_for(planner::Interpolation::CUBIC)?
    } else {
        args.interp.options()?
    };
    // reconstruct's own default: 1 GiB, above which outputs stream (never refused).
    opts.memory_limit = args.interp.memory_bytes(1.0)?;
    let archive = BtfArchive::open(&args.input, None)?;
    if let Some(r) = &args.reference {
        // Before anything is computed or written: a reference that cannot
        // be compared would otherwise fail only after the whole output.
        check_reference(r, &archive)?;
    }
    let cfg = planner::estimate::EstimateConfig::default();
    // The planned images of the estimate's crop: read once for the choice
    // of auto, the basis fit and the estimate. When only the (best-effort)
    // estimate wants them, a failure leaves the reconstruction to name what
    // is missing.
    let needs_crop = auto || opts.interpolation.needs_basis();
    let crop = match (needs_crop || !args.no_estimate).then(|| PlannedCrop::read(&archive, &plan)) {
        None => None,
        Some(Ok(c)) => Some(c),
        Some(Err(e)) if needs_crop => {
            return Err(if auto {
                e.context("choosing the interpolation (--interpolation auto)")
            } else {
                e
            })
        }
        Some(Err(e)) => {
            eprintln!("no error estimate for this plan: {e:#}");
            None
        }
    };
    let mut estimated: Option<f64> = None;
    // auto found the plan impossible to cross-validate (and said why).
    let mut unestimable = false;
    // The basis fit, chosen on the crop unless --basis-rank/--basis-ridge fix it.
    let fit = |crop: &PlannedCrop| {
        crop.fit(
            archive.layout(),
            &plan,
            args.interp.basis.as_deref(),
            args.interp.basis_overrides(),
        )
    };
    if let (true, Some(crop)) = (auto, &crop) {
        // auto's choice from the errors estimated on the planned images
        // themselves (planner::estimate::auto_choice).
        let choice = args.interp.apply_auto(crop, archive.layout(), &plan, &mut opts)?;
        estimated = choice.estimated_rmse.is_finite().then_some(choice.estimated_rmse);
        let mut sorted: Vec<_> = choice.estimates.iter().collect();
        sorted.sort_by(|a, b| a.estimated_rmse.total_cmp(&b.estimated_rmse));
        report.set(
            "auto_estimates",
            choice
                .estimates
                .iter()
                .map(|e| (e.interpolation.clone(), e.estimated_rmse))
                .collect::<std::collections::BTreeMap<_, _>>(),
        )?;
        // Why a lower estimate was not taken, when that is what happened.
        let kept = choice.kept_over.as_ref().map_or(String::new(), |(p, lower)| {
            format!(
                "; kept {p}, which the plan was placed for: {} lower in under {:.0} % of the resamples",
                lower
                    .iter()
                    .map(|(k, s)| format!("{k} ({:.1} %)", 100.0 * s.unwrap_or(1.0)))
                    .collect::<Vec<_>>()
                    .join(", "),
                100.0 * planner::estimate::AUTO_CONFIDENCE
            )
        });
        if choice.unestimated.is_some() {
            unestimable = true;
            report.say(choice.summary());
        } else {
            report.say(format!(
                "auto: {} (estimated RMSE of the unmeasured pairs {}, from the planned images{kept})",
                opts.interpolation,
                sorted
                    .iter()
                    .map(|e| format!("{} {:.5}", e.interpolation, e.estimated_rmse))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    } else if let (true, Some(crop)) = (opts.interpolation.needs_basis(), &crop) {
        opts.basis = Some(fit(crop)?);
    }
    if let Some(f) = opts.basis.as_ref().filter(|_| opts.interpolation.needs_basis()) {
        report.say(btfeval::basis::describe(f));
    }
    if let (None, false, false, Some(crop)) = (estimated, args.no_estimate, unestimable, &crop) {
        // Best effort: a plan the estimate cannot judge (every pair, or
        // too few to hold out) is still reconstructed.
        match crop.estimate(
            archive.layout(),
            &plan,
            &[opts.interpolation],
            opts.clamp,
            cfg,
            opts.basis.as_ref(),
        ) {
            Ok(e) => estimated = Some(e[0].estimated_rmse),
            Err(e) => eprintln!("no error estimate for this plan: {:#}", e),
        }
    }
    if let Some(e) = estimated {
        report.say(format!(
            "estimated RMSE of the unmeasured pairs with {}: {e:.5} (cross-validated from the planned images; \
             within 0.67–1.5× of the truth in 88 % of the tested cases, docs/results/2026-12-15-error-estimate.md)",
            opts.interpolation
        ));
    }
    report.set("interpolation", opts.interpolation.to_string())?;
    report.set("estimated_rmse", estimated)?;
    report.set("measured_pairs", plan.pairs.len())?;
    report.set("output", args.output.display().to_string())?;
    report.set("workers", args.workers)?;
    if args.workers > 0 {
        run_on_cluster(&args, &plan, &opts, estimated, &mut report)?;
        report.finish();
        return Ok(());
    }
    let (w, h) = archive.image_size();
    let streamed = btfio::spill::must_spill(archive.layout(), w, h, opts.memory_limit);
    let archive_form = btfeval::output::OutputArchive::for_output(args.form, &args.output, args.exposure)?;
    if streamed && args.stream_via != StreamVia::File {
        let bands = btfeval::banded::views_per_band(archive.layout().len(), w * h, plan.pairs.len(), opts.memory_limit);
        // Bands write as they compute: nothing is left to compare with a
        // reference, or to take a JPEG exposure from, before writing.
        let fixed_form = !matches!(archive_form, btfeval::output::OutputArchive::JpegZip { exposure: None });
        // cubic-global solves each pixel's gradients once per band.
        let solve_per_band = opts.interpolation == planner::Interpolation::Cubic(planner::GradientEstimator::Global)
            && bands.is_some_and(|v| v < archive.layout().len());
        let why_not = match (bands, fixed_form, args.reference.is_some()) {
            _ if solve_per_band && args.stream_via == StreamVia::Auto => {
                Some("cubic-global would solve every pixel's gradients once per band (the file is faster)".into())
            }
            (None, _, _) => Some(format!(
                "the planned samples ({:.2} GiB) and one view of output do not fit in --max-memory-gib",
                (w * h * plan.pairs.len() * 12) as f64 / (1u64 << 30) as f64
            )),
            (_, false, _) => Some("the JPEG form takes its exposure from the whole output first".into()),
            (_, _, true) => Some("--reference compares the whole output after it is written".into()),
            (Some(_), true, false) => None,
        };
        match (why_not, bands) {
            (None, Some(views)) => {
                let form = archive_form.resolve_streamed(&archive)?;
                return write_banded(&args, &archive, &plan, &opts, views, form, report);
            }
            (Some(why), _) if args.stream_via == StreamVia::Bands => {
                anyhow::bail!("--stream-via bands: {why}")
            }
            _ => {}
        }
    }
    let output = if streamed {
        let dir = btfio::spill::spill_dir_for(&args.output);
        report.say(format!(
            "the output ({:.2} GiB) is over half of --max-memory-gib ({:.2} GiB): streaming it through a file in {}",
            FullBtf::bytes_for(archive.layout(), w, h) as f64 / (1u64 << 30) as f64,
            opts.memory_limit as f64 / (1u64 << 30) as f64,
            dir.display()
        ));
        // Half EXRs are all that is made of the values unless a reference
        // compares them or a JPEG form takes its exposure and pixels from
        // them: then they are kept as computed.
        let precision = match (&archive_form, &args.reference) {
            (btfeval::output::OutputArchive::Fixed(f), None) if f.is_half_exr() => btfio::SpillPrecision::HalfForExr,
            _ => btfio::SpillPrecision::F32,
        };
        tracing::info!("spill precision {precision:?}");
        report.set("spill_precision", precision.name())?;
        let t = Instant::now();
        let (out, timings) = btfeval::reconstruct::reconstruct_spilled(
            &archive,
            &plan,
            &opts,
            &dir,
            opts.memory_limit,
            precision,
            &super::progress_bar(),
        )?;
        (HeldBtf::Spilled(out), timings, t.elapsed().as_secs_f64())
    } else {
        let t = Instant::now();
        let (out, timings) = reconstruct_archive(&archive, &plan, &opts, &super::progress_bar())?;
        (HeldBtf::Memory(out), timings, t.elapsed().as_secs_f64())
    };
    let (out, timings, t_rec) = output;
    let t = Instant::now();
    let form = match &out {
        HeldBtf::Memory(m) => archive_form.resolve(m),
        HeldBtf::Spilled(s) => archive_form.resolve_streamed(s)?,
    };
    let bar = crate::progress::images_bar(out.n_pairs(), "writing");
    let compression = args.compression.unwrap_or(btfio::codec::ExrCompression::Zip);
    let stats = btfio::write_btf_with(&args.output, out.layout(), form, compression, |l, v| {
        bar.inc(1);
        out.image(l, v)
    })?;
    bar.finish_and_clear();
    let t_write = t.elapsed().as_secs_f64();
    report.set("streamed", streamed)?;
    report.set("stream_via", if streamed { Some("file") } else { None })?;
    report.set("pairs", out.n_pairs())?;
    report.set("pixels", out.pixels())?;
    report.set("images", stats.images)?;
    report.set("clamped_values", stats.clamped_values)?;
    report.set(
        "seconds",
        serde_json::json!({
            "reconstruct": t_rec, "operator": timings.operator_build_s, "read": timings.read_s,
            "interpolate": timings.interpolate_s, "write": t_write,
        }),
    )?;
    report.set("pixels_per_s", timings.pixels as f64 / timings.interpolate_s.max(1e-9))?;
    let bytes = path_bytes(&args.output);
    let total_s = t_rec + t_write;
    report.set("output_bytes", bytes)?;
    report.set("end_to_end_pixels_per_s", timings.pixels as f64 / total_s.max(1e-9))?;
    report.set("write_mb_per_s", bytes as f64 / 1e6 / t_write.max(1e-9))?;
    report.say(format!(
        "reconstructed {} pairs × {} px from {} measured pairs with {} in {:.2} s \
         (operator {:.3} s, reading {:.2} s, interpolation {:.2} s = {:.0} px/s); wrote {} EXR images to {} in {:.2} s \
         ({:.0} MB at {:.0} MB/s; end to end {:.0} px/s)",
        out.n_pairs(),
        out.pixels(),
        plan.pairs.len(),
        opts.interpolation,
        t_rec,
        timings.operator_build_s,
        timings.read_s,
        timings.interpolate_s,
        timings.pixels as f64 / timings.interpolate_s.max(1e-9),
        stats.images,
        args.output.display(),
        t_write,
        bytes as f64 / 1e6,
        bytes as f64 / 1e6 / t_write.max(1e-9),
        timings.pixels as f64 / total_s.max(1e-9)
    ));
    if stats.clamped_values > 0 {
        report.say(format!(
            "warning: {} values beyond the half-float range were clamped",
            stats.clamped_values
        ));
    }
    if let Some(r) = &args.reference {
        let e = match &out {
            HeldBtf::Memory(m) => compare(
                &FullBtf::load(&BtfArchive::open(r, None)?, opts.memory_limit)?,
                m,
                &plan.pair_tuples(),
            )?,
            HeldBtf::Spilled(s) => btfeval::compare_streamed(&BtfArchive::open(r, None)?, s, &plan.pair_tuples())?,
        };
        print_error_against(r, e, estimated, &mut report)?;
    }
    report.finish();
    Ok(())
}

/// An output larger than memory, computed and written a band of views at a
/// time from every pixel's planned samples in memory (`--stream-via bands`).
fn write_banded(
    args: &ReconstructArgs,
    archive: &BtfArchive,
    plan: &SamplingPlan,
    opts: &btfeval::reconstruct::ReconstructOptions,
    views: usize,
    form: btfio::ArchiveForm,
    mut report: Report,
) -> Result<()> {
    let t = Instant::now();
    let bar = crate::progress::images_bar(plan.pairs.len(), "reading the planned images");
    let (banded, timings) = btfeval::banded::BandedBtf::read(archive, plan, opts, views, || bar.inc(1))?;
    bar.finish_and_clear();
    let t_read = t.elapsed().as_secs_f64();
    report.say(format!(
        "the output ({:.2} GiB) is over half of --max-memory-gib: computing and writing it {views} view(s) at a time \
         from the planned samples in memory",
        FullBtf::bytes_for(archive.layout(), archive.image_size().0, archive.image_size().1) as f64
            / (1u64 << 30) as f64
    ));
    let n = banded.layout().len();
    let t = Instant::now();
    let bar = crate::progress::images_bar(n * n, "reconstructing and writing");
    let compression = args.compression.unwrap_or(btfio::codec::ExrCompression::Zip);
    let stats = btfio::write_btf_views(
        &args.output,
        banded.layout(),
        form,
        compression,
        |v| banded.prepare_view(v),
        |l, v| {
            bar.inc(1);
            banded.image(l, v)
        },
    )?;
    bar.finish_and_clear();
    let t_all = t.elapsed().as_secs_f64();
    let t_interp = banded.interpolate_s();
    let t_write = (t_all - t_interp).max(0.0);
    let px = timings.pixels;
    report.set("streamed", true)?;
    report.set("stream_via", "bands")?;
    report.set("views_per_band", banded.views_per_band())?;
    report.set("pairs", n * n)?;
    report.set("pixels", px)?;
    report.set("images", stats.images)?;
    report.set("clamped_values", stats.clamped_values)?;
    report.set(
        "seconds",
        serde_json::json!({
            "reconstruct": t_read + t_interp, "operator": timings.operator_build_s, "read": timings.read_s,
            "interpolate": t_interp, "write": t_write,
        }),
    )?;
    report.set("pixels_per_s", px as f64 / t_interp.max(1e-9))?;
    let bytes = path_bytes(&args.output);
    let total_s = t_read + t_all;
    report.set("output_bytes", bytes)?;
    report.set("end_to_end_pixels_per_s", px as f64 / total_s.max(1e-9))?;
    report.set("write_mb_per_s", bytes as f64 / 1e6 / t_write.max(1e-9))?;
    report.say(format!(
        "reconstructed {} pairs × {px} px from {} measured pairs with {} in bands of {views} view(s) \
         (operator {:.3} s, reading {:.2} s, interpolation {:.2} s = {:.0} px/s); wrote {} EXR images to {} \
         ({:.0} MB; {:.2} s besides the interpolation; end to end {:.2} s = {:.0} px/s)",
        n * n,
        plan.pairs.len(),
        opts.interpolation,
        timings.operator_build_s,
        timings.read_s,
        t_interp,
        px as f64 / t_interp.max(1e-9),
        stats.images,
        args.output.display(),
        bytes as f64 / 1e6,
        t_write,
        total_s,
        px as f64 / total_s.max(1e-9)
    ));
    if stats.clamped_values > 0 {
        report.say(format!(
            "warning: {} values beyond the half-float range were clamped",
            stats.clamped_values
        ));
    }
    report.finish();
    Ok(())
}

/// Bytes of a file, or of every file below a folder (0 if unreadable).
pub fn path_bytes(path: &std::path::Path) -> u64 {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => m.len(),
        Ok(m) if m.is_dir() => std::fs::read_dir(path)
            .map(|rd| rd.flatten().map(|e| path_bytes(&e.path())).sum())
            .unwrap_or(0),
        _ => 0,
    }
}

/// `--workers N`: the same job on an embedded cluster (coordinator and N
/// workers in this process, tiles through the object store).
fn run_on_cluster(
    args: &ReconstructArgs,
    plan: &SamplingPlan,
    opts: &btfeval::reconstruct::ReconstructOptions,
    estimated: Option<f64>,
    report: &mut Report,
) -> Result<()> {
    let run = crate::cluster::reconstruct_embedded(
        &args.input,
        plan,
        opts,
        &crate::cluster::ClusterOptions {
            workers: args.workers,
            store: args.store.clone(),
            tile_compression: args.compression.unwrap_or(args.tile_compression),
            output_compression: args.compression.unwrap_or(btfio::codec::ExrCompression::Zip),
            tile_size: args.interp.tile,
        },
        &args.output,
        btfeval::output::OutputArchive::for_output(args.form, &args.output, args.exposure)?,
    )?;
    let s = &run.status;
    let t = s.timings.unwrap_or_default();
    report.set("tiles", s.tiles_total)?;
    report.set("streamed", run.export.streamed)?;
    report.set("images", run.export.images)?;
    report.set("clamped_values", run.export.clamped_values)?;
    report.set(
        "seconds",
        serde_json::json!({
            "job": run.job_s, "ingest": s.ingest_s, "export": run.export_s,
            "worker_read": t.read_s, "worker_operator": t.operator_s, "worker_interpolate": t.interpolate_s,
            "worker_encode": t.encode_s, "worker_write": t.write_s,
        }),
    )?;
    report.set("pixels_per_s", s.pixels_per_s)?;
    let bytes = path_bytes(&args.output);
    report.set("output_bytes", bytes)?;
    report.set("export_mb_per_s", bytes as f64 / 1e6 / run.export_s.max(1e-9))?;
    report.say(format!(
        "reconstructed {} tiles on {} workers in {:.2} s (ingest {:.2} s, {:.0} px/s; worker time: read {:.2} s, \
         operator {:.2} s, interpolation {:.2} s, EXR encoding {:.2} s, store writes {:.2} s); exported {} images \
         to {} in {:.2} s ({:.0} MB at {:.0} MB/s)",
        s.tiles_total,
        args.workers,
        run.job_s,
        s.ingest_s,
        s.pixels_per_s,
        t.read_s,
        t.operator_s,
        t.interpolate_s,
        t.encode_s,
        t.write_s,
        run.export.images,
        args.output.display(),
        run.export_s,
        bytes as f64 / 1e6,
        bytes as f64 / 1e6 / run.export_s.max(1e-9)
    ));
    if let Some(r) = &args.reference {
        // Read image by image: the output may be larger than memory.
        let e = btfeval::compare_streamed(
            &BtfArchive::open(r, None)?,
            &BtfArchive::open(&args.output, None)?,
            &plan.pair_tuples(),
        )?;
        print_error_against(r, e, estimated, report)?;
    }
    Ok(())
}

/// `--reference` must be a BTF of the input's layout and image size.
fn check_reference(r: &std::path::Path, input: &BtfArchive) -> Result<()> {
    let reference = BtfArchive::open(r, None).with_context(|| format!("--reference {}", r.display()))?;
    let (a, b) = (reference.layout(), input.layout());
    anyhow::ensure!(
        a.directions == b.directions,
        "--reference {}: its layout ({:?}, {} directions) is not the input's ({:?}, {} directions)",
        r.display(),
        a.name,
        a.len(),
        b.name,
        b.len()
    );
    let ((rw, rh), (iw, ih)) = (reference.image_size(), input.image_size());
    anyhow::ensure!(
        (rw, rh) == (iw, ih),
        "--reference {}: its images are {rw}×{rh} px, the input's {iw}×{ih} px",
        r.display()
    );
    Ok(())
}

/// `--reference`: RMSE and PSNR of a reconstruction against a full archive.
fn print_error_against(
    r: &std::path::Path,
    e: btfeval::difference::BtfDifference,
    estimated: Option<f64>,
    report: &mut Report,
) -> Result<()> {
    let mut against = serde_json::to_value(e)?;
    against["reference"] = r.display().to_string().into();
    against["estimate_over_truth"] = serde_json::to_value(
        estimated
            .filter(|_| e.rmse_unmeasured > 0.0)
            .map(|est| est / e.rmse_unmeasured),
    )?;
    report.set("error", against)?;
    report.say(format!(
        "error against {}: RMSE {:.5} (unmeasured pairs {:.5}{}), relative {:.4}, PSNR {:.2} dB",
        r.display(),
        e.rmse,
        e.rmse_unmeasured,
        match estimated {
            Some(est) if e.rmse_unmeasured > 0.0 =>
                format!("; estimated {est:.5}, {:.2}× the truth", est / e.rmse_unmeasured),
            _ => String::new(),
        },
        e.relative_rmse,
        e.psnr_db
    ));
    Ok(())
}
