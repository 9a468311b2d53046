//! Ingest: the job's input archive → plan (given, or made here from the
//! slices) → the measured images re-laid tile-major into the object store,
//! one object per tile, so a worker reads its tile's samples with one GET.
//!
//! Memory stays bounded by one *band* of tile rows (as many as fit
//! `ingest_band_bytes`): for each band every planned image is decoded once
//! and cropped to the band's tiles. A band smaller than the image costs a
//! re-decode of each image per band — the price of not holding the
//! archive in memory.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use bytes::Bytes;
use rayon::prelude::*;

use btfio::{BtfArchive, Rect, TileSamples};
use btfstore::manifest::{self, JobManifest, ManifestState, ManifestTile};
use btfstore::{blake3_hex, keys, tile_input, StoreLocation};
use planner::{plan_from_slices, Method, PlannerConfig, SamplingPlan};

use crate::spec::JobSpec;

/// An input archive on local disk: the path given, or a temporary copy of
/// an object-store URL (kept alive with the value).
struct LocalInput {
    path: PathBuf,
    _tmp: Option<tempfile::TempDir>,
}

async fn local_input(input: &str) -> Result<LocalInput> {
    if !(input.starts_with("s3://") || input.starts_with("file://")) {
        return Ok(LocalInput {
            path: PathBuf::from(input),
            _tmp: None,
        });
    }
    // An archive object (zip): open its parent as a store, fetch the object.
    let (parent, name) = input
        .rsplit_once('/')
        .filter(|(p, n)| !n.is_empty() && !p.ends_with('/'))
        .with_context(|| format!("input URL {input:?} does not name an archive object"))?;
    let store = StoreLocation::open(parent)?;
    let bytes = store
        .get(name)
        .await
        .with_context(|| format!("fetching the input archive {input}"))?;
    let tmp = tempfile::tempdir().context("creating a temporary folder for the input archive")?;
    let path = tmp.path().join(name);
    tokio::fs::write(&path, &bytes)
        .await
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(LocalInput { path, _tmp: Some(tmp) })
}

/// The job's plan: given inline, or made from slices (a slice archive, or
/// cut out of the input when it is a full archive).
pub fn make_plan(spec: &JobSpec, archive: &BtfArchive) -> Result<SamplingPlan> {
    let layout = archive.layout();
    if !spec.plan_json.is_empty() {
        return Ok(SamplingPlan::from_json(&spec.plan_json)?);
    }
    let n = layout.len();
    Ok(match spec.planner.as_str() {
        "all" => SamplingPlan::all_pairs(layout),
        "uniform" => SamplingPlan::uniform(layout, spec.target_samples.unwrap_or(n * n / 5)),
        method => {
            let slices = if spec.slices.is_empty() {
                btfio::slices::cut_slices(archive).with_context(|| {
                    format!(
                        "cutting slices from {} (with no plan and no slice archive the input must be a full BTF)",
                        spec.input
                    )
                })?
            } else {
                btfio::slices::read_slice_archive(std::path::Path::new(&spec.slices))?
            };
            let cfg = PlannerConfig {
                method: method.parse::<Method>()?,
                target_samples: spec.target_samples,
                ..PlannerConfig::default()
            };
            if cfg.method == Method::Adaptive {
                // Every round is measured by the input's own images.
                let a = btfio::measured::plan_adaptive_measured(&slices, layout, &cfg, Some(archive))?;
                if let Some(p) = a.next_round.first() {
                    anyhow::bail!(
                        "the adaptive plan's round {} needs {} pairs that {} does not hold (first: light {}, view {}): \
                         measure them and plan with `btf plan --strategy adaptive --measured`, then submit that plan",
                        a.rounds.len() - 1,
                        a.next_round.len(),
                        spec.input,
                        p[0],
                        p[1]
                    );
                }
                a.plan
            } else {
                plan_from_slices(
                    &slices,
                    layout,
                    &btfio::measured::planner_config(&cfg, layout, &slices)?,
                )?
                .0
            }
        }
    })
}

/// A basis job's basis, loaded (the built-in one, a file, or an object),
/// its fit chosen on the planned images' central crop unless the submit
/// fixed it, and a copy (the fit's vectors only) put into the run folder,
/// where the workers read it. Returns the settings with the basis filled in
/// and the fit. An unreadable or unfitting basis fails the ingest.
async fn resolve_basis(
    spec: &JobSpec,
    mut settings: btfstore::manifest::Settings,
    archive: &Arc<BtfArchive>,
    plan: &SamplingPlan,
    crop: &Arc<Result<(Rect, TileSamples)>>,
    location: &StoreLocation,
) -> Result<(btfstore::manifest::Settings, Option<planner::basis::BasisFit>)> {
    let Some(b) = settings.basis.clone() else {
        return Ok((settings, None));
    };
    let layout = archive.layout().clone();
    let source = b.source.clone();
    let local = if source == btfio::basis::BUILTIN {
        None
    } else {
        Some(
            local_input(&source)
                .await
                .with_context(|| format!("the basis {source}"))?,
        )
    };
    let (plan, crop) = (plan.clone(), crop.clone());
    let fit = tokio::task::spawn_blocking(move || -> Result<planner::basis::BasisFit> {
        let basis = btfio::basis::load(local.as_ref().map(|l| l.path.as_path()), &layout)?;
        let (samples, pixels): (&[f32], usize) = if b.rank.is_some() && b.ridge.is_some() {
            (&[], 0)
        } else {
            let (rect, samples) = crop.as_ref().as_ref().map_err(|e| anyhow::anyhow!("{e:#}"))?;
            (&samples.data, rect.pixels())
        };
        planner::basis::choose_fit_with(basis, &layout, &plan, samples, pixels, b.rank, b.ridge)
            .context("choosing the basis fit")
    })
    .await??;
    let truncated = fit.basis.truncated(fit.rank);
    let bytes = truncated.to_bytes();
    let key = keys::basis(&spec.job_id);
    let blake3 = blake3_hex(&bytes);
    location.put(&key, Bytes::from(bytes)).await?;
    tracing::info!(job = %spec.job_id, rank = fit.rank, ridge = fit.ridge, source = %source, "basis fit chosen");
    settings.basis = Some(btfstore::manifest::BasisSettings {
        source,
        rank: Some(fit.rank),
        ridge: Some(fit.ridge),
        key,
        blake3,
    });
    let fit = planner::basis::BasisFit {
        basis: Arc::new(truncated),
        ..fit
    };
    Ok((settings, Some(fit)))
}

/// The job's error estimated from its planned images (a central crop),
/// or `None` with a warning when it cannot be made (the job goes on).
fn estimate(
    layout: &planner::Layout,
    plan: &SamplingPlan,
    crop: &Result<(Rect, TileSamples)>,
    settings: &btfstore::manifest::Settings,
    fit: Option<&planner::basis::BasisFit>,
) -> Option<f64> {
    let run = || -> Result<f64> {
        let (interpolation, clamp) = (settings.interpolation, settings.clamp);
        let (rect, samples) = crop.as_ref().map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let e = planner::estimate::estimate_error_with_basis(
            layout,
            plan,
            &samples.data,
            rect.pixels(),
            interpolation,
            clamp,
            planner::estimate::EstimateConfig::default(),
            fit,
        )?;
        Ok(e.estimated_rmse)
    };
    match run() {
        Ok(e) => Some(e),
        Err(e) => {
            tracing::warn!(error = %format!("{e:#}"), "no error estimate for this job");
            None
        }
    }
}

/// Tile rows per band for a memory budget.
fn rows_per_band(width: usize, tile: usize, samples: usize, budget: usize) -> usize {
    let row_bytes = width * tile * samples * 3 * 4;
    (budget / row_bytes.max(1)).max(1)
}

/// What an ingest has checked before it writes anything: the archive
/// opens, the plan is made and fits it, every planned image is there.
struct Prepared {
    archive: std::sync::Arc<BtfArchive>,
    plan: SamplingPlan,
    pairs: std::sync::Arc<Vec<(usize, usize)>>,
}

async fn prepare(spec: &JobSpec) -> Result<(Prepared, LocalInput)> {
    let input = local_input(&spec.input).await?;
    let path = input.path.clone();
    let archive = tokio::task::spawn_blocking(move || BtfArchive::open(&path, None))
        .await?
        .with_context(|| format!("opening the input archive {}", spec.input))?;
    let archive = std::sync::Arc::new(archive);
    let (plan, archive) = {
        let spec = spec.clone();
        tokio::task::spawn_blocking(move || make_plan(&spec, &archive).map(|p| (p, archive))).await??
    };
    let pairs = plan
        .pairs_for(archive.layout())
        .with_context(|| format!("the plan and {}", spec.input))?;
    archive.require_pairs(&pairs)?;
    Ok((
        Prepared {
            archive,
            plan,
            pairs: std::sync::Arc::new(pairs),
        },
        input,
    ))
}

/// What an output holds before a job writes to it.
#[derive(Debug, Default)]
pub struct OutputContents {
    /// The manifest of the job that owns the output, if any.
    pub owner: Option<JobManifest>,
    /// Objects the tool did not write (the user's files), a few of them.
    pub foreign: Vec<String>,
    /// How many objects the tool did not write (all of them, not only the
    /// few in `foreign`).
    pub foreign_count: usize,
}

/// Lists an output and reads its manifest: who owns it, and whether it
/// holds anything this tool did not write.
pub async fn inspect_output(location: &StoreLocation) -> Result<OutputContents> {
    let mut out = OutputContents::default();
    for (key, _) in location.list_all().await? {
        if !keys::is_tool_key(&key) {
            out.foreign_count += 1;
            if out.foreign.len() < 3 {
                out.foreign.push(key);
            }
        }
    }
    if let Some(bytes) = location.get_opt(keys::MANIFEST).await? {
        let m = JobManifest::from_json(&bytes, keys::MANIFEST).with_context(|| {
            format!(
                "{} holds a {} this tool cannot read; choose another output (nothing was changed)",
                location.url(),
                keys::MANIFEST
            )
        })?;
        out.owner = Some(m);
    }
    Ok(out)
}

/// Checks, before a job writes anything, that it may write to its output:
/// the output holds nothing of the user's and no other job's
/// reconstruction (unless `overwrite`; even then the user's files are left
/// alone), and the store takes a write. Returns the job it replaces.
pub async fn check_output(spec: &JobSpec, location: &StoreLocation) -> Result<Option<JobManifest>> {
    let contents = inspect_output(location).await?;
    if contents.foreign_count > 0 && !spec.overwrite {
        anyhow::bail!(
            "output {} already holds {} file{} this tool did not write ({}{}); choose an empty output, \
             or pass --overwrite to write beside them (they are never removed)",
            location.url(),
            contents.foreign_count,
            if contents.foreign_count == 1 { "" } else { "s" },
            contents.foreign.join(", "),
            if contents.foreign_count > contents.foreign.len() {
                ", …"
            } else {
                ""
            }
        );
    }
    let replaces = contents.owner.filter(|m| m.job_id != spec.job_id);
    if let Some(m) = &replaces {
        if !spec.overwrite {
            anyhow::bail!(
                "output {} holds job {}'s reconstruction ({:?}, {} of {} tiles); choose another output, \
                 or pass --overwrite to replace it (nothing was changed)",
                location.url(),
                m.job_id,
                m.state,
                m.tiles_done(),
                m.tiles.len()
            );
        }
    }
    // The store takes a write now, or the job fails at once with the cause.
    let probe = format!("{}/.probe", keys::run_prefix(&spec.job_id));
    location
        .put(&probe, Bytes::from_static(b"probe"))
        .await
        .with_context(|| format!("output {} does not take a write", location.url()))?;
    location.delete(&probe).await?;
    Ok(replaces)
}

/// Removes what a replaced job owned: its run folder, and the keys its
/// manifest lists (outputs of versions before run folders). Nothing else.
pub async fn remove_replaced(location: &StoreLocation, replaced: &JobManifest) -> Result<usize> {
    let mut keys_owned = location.list(&keys::run_prefix(&replaced.job_id)).await?;
    let legacy = keys::run_of(&replaced.plan_key).is_none();
    if legacy {
        keys_owned.push(replaced.plan_key.clone());
        for t in &replaced.tiles {
            keys_owned.push(t.input_key.clone());
            keys_owned.push(t.output_key.clone());
            keys_owned.push(format!("done/r{}_c{}.json", t.row, t.col));
        }
    }
    for k in &keys_owned {
        location.delete(k).await?;
    }
    Ok(keys_owned.len())
}

/// What `auto_interpolation` chose at ingest.
struct AutoChoice {
    interpolation: planner::Interpolation,
    estimated_rmse: f64,
    /// Every candidate's estimate, by name (the manifest's `auto_estimates`).
    estimates: std::collections::BTreeMap<String, f64>,
}

/// `auto_interpolation`: estimates every candidate on the crop and takes
/// `planner::estimate::auto_choice`'s, as `btf reconstruct --interpolation
/// auto` does.
async fn choose_interpolation(
    layout: &planner::Layout,
    plan: &SamplingPlan,
    crop: &Arc<Result<(Rect, TileSamples)>>,
    clamp: planner::ValueClamp,
    fit: Option<planner::basis::BasisFit>,
    candidates: Vec<planner::Interpolation>,
) -> Result<AutoChoice> {
    let (layout, plan, crop) = (layout.clone(), plan.clone(), crop.clone());
    tokio::task::spawn_blocking(move || -> Result<AutoChoice> {
        let (rect, samples) = crop.as_ref().as_ref().map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let cfg = planner::estimate::EstimateConfig::default();
        if let Some(why) = planner::estimate::not_cross_validated(&layout, &plan, cfg) {
            // As `btf reconstruct`: the plan's own interpolation, no estimate.
            tracing::warn!("auto: no estimate ({why}); the plan's own interpolation");
            return Ok(AutoChoice {
                interpolation: planner::estimate::unestimated_choice(&plan),
                estimated_rmse: f64::NAN,
                estimates: Default::default(),
            });
        }
        let estimates = candidates
            .iter()
            .map(|&i| {
                planner::estimate::estimate_error_with_basis(
                    &layout,
                    &plan,
                    &samples.data,
                    rect.pixels(),
                    i,
                    clamp,
                    planner::estimate::EstimateConfig::default(),
                    fit.as_ref().filter(|_| i.needs_basis()),
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let best = planner::estimate::auto_choice(&estimates, planner::estimate::placed_for(&plan));
        Ok(AutoChoice {
            interpolation: best.interpolation.parse().map_err(|e| anyhow::anyhow!("{e}"))?,
            estimated_rmse: best.estimated_rmse,
            estimates: estimates
                .iter()
                .map(|e| (e.interpolation.clone(), e.estimated_rmse))
                .collect(),
        })
    })
    .await?
    .context("choosing the interpolation (auto) from the planned images")
}

/// Runs the ingest of one job into `location`; `progress` gets the
/// fraction of tiles written. Everything is validated (archive, plan,
/// images) before the first write, and the job writes only below its own
/// run folder until its manifest replaces the output's. Returns the
/// manifest (state `running`, no tile done), already written to the store.
pub async fn ingest(
    spec: &JobSpec,
    location: &StoreLocation,
    band_bytes: usize,
    progress: impl Fn(f64) + Send + Sync,
) -> Result<JobManifest> {
    let t0 = Instant::now();
    let (prepared, _input) = prepare(spec).await?;
    let Prepared { archive, plan, pairs } = prepared;
    let layout = archive.layout().clone();
    let job = spec.job_id.as_str();
    // The planned images of the estimate's central crop, decoded once for
    // the basis fit, auto's choice and the error estimate; not at all when
    // none of them is wanted.
    // (A basis with rank and ridge fixed is not fitted: resolve_basis.)
    let crop_needed = !spec.skip_estimate
        || spec.auto_interpolation
        || spec
            .settings
            .basis
            .as_ref()
            .is_some_and(|b| b.rank.is_none() || b.ridge.is_none());
    let crop = if crop_needed {
        let (archive, pairs) = (archive.clone(), pairs.clone());
        Arc::new(
            tokio::task::spawn_blocking(move || -> Result<(Rect, TileSamples)> {
                let (w, h) = archive.image_size();
                let rect = Rect::centred(w, h, planner::estimate::ESTIMATE_EDGE);
                Ok((rect, archive.read_tile(&pairs, rect)?))
            })
            .await?,
        )
    } else {
        Arc::new(Err(anyhow::anyhow!("the job asked for no error estimate")))
    };
    let mut settings = spec.settings.clone();
    let offer_basis = spec.auto_basis.offers(&plan);
    let candidates = planner::estimate::auto_candidates(offer_basis);
    if spec.auto_interpolation && !offer_basis {
        // No basis candidate: a basis named for auto is not read at all
        // (as in a single process).
        settings.basis = None;
    }
    if spec.auto_interpolation && settings.basis.is_none() && offer_basis {
        // auto weighs the basis reconstructions too: the built-in basis
        // unless the submission named one.
        settings.basis = Some(btfstore::manifest::BasisSettings {
            source: btfio::basis::BUILTIN.into(),
            rank: None,
            ridge: None,
            key: String::new(),
            blake3: String::new(),
        });
    }
    let (mut settings, mut fit) = resolve_basis(spec, settings, &archive, &plan, &crop, location).await?;
    let auto = match spec.auto_interpolation {
        true => Some(choose_interpolation(&layout, &plan, &crop, settings.clamp, fit.clone(), candidates).await?),
        false => None,
    };
    if let Some(a) = &auto {
        settings.interpolation = a.interpolation;
        tracing::info!(job = %spec.job_id, interpolation = %a.interpolation, estimated_rmse = a.estimated_rmse, "auto: interpolation chosen");
        if !a.interpolation.needs_basis() {
            settings.basis = None;
            fit = None;
        }
    }
    let estimated_rmse = match &auto {
        // auto has estimated its choice already (or found the plan unestimable).
        Some(a) => a.estimated_rmse.is_finite().then_some(a.estimated_rmse),
        None if spec.skip_estimate => None,
        None => {
            let (layout, plan, settings) = (layout.clone(), plan.clone(), settings.clone());
            tokio::task::spawn_blocking(move || estimate(&layout, &plan, &crop, &settings, fit.as_ref())).await?
        }
    };
    let auto_estimates = auto.map(|a| a.estimates);
    let plan_text = plan.to_json();
    let plan_blake3 = blake3_hex(plan_text.as_bytes());
    location.put(&keys::plan(job), Bytes::from(plan_text)).await?;

    let (width, height) = archive.image_size();
    let tile = match spec.tile_size {
        0 => btfstore::default_tile_edge(archive.layout().len() * archive.layout().len()),
        t => t,
    };
    let grid_cols = width.div_ceil(tile);
    let grid_rows = height.div_ceil(tile);
    let band = rows_per_band(width, tile, pairs.len(), band_bytes);
    let mut tiles = Vec::with_capacity(grid_rows * grid_cols);
    let total = (grid_rows * grid_cols) as f64;
    for band_start in (0..grid_rows).step_by(band) {
        let band_rows = band.min(grid_rows - band_start);
        let rects: Vec<(usize, usize, Rect)> = (band_start..band_start + band_rows)
            .flat_map(|row| {
                (0..grid_cols).map(move |col| {
                    let (x, y) = (col * tile, row * tile);
                    (
                        row,
                        col,
                        Rect {
                            x,
                            y,
                            width: tile.min(width - x),
                            height: tile.min(height - y),
                        },
                    )
                })
            })
            .collect();
        let blobs = {
            let (archive, pairs, rects) = (archive.clone(), pairs.clone(), rects.clone());
            tokio::task::spawn_blocking(move || -> Result<Vec<Vec<u8>>> {
                // crops[pair][tile]: each image decoded once per band.
                let crops: Vec<Vec<Vec<f32>>> = pairs
                    .par_iter()
                    .map(|&(l, v)| {
                        let img = archive.read_image(l, v)?;
                        Ok(rects.iter().map(|(_, _, r)| r.crop(&img)).collect())
                    })
                    .collect::<Result<_, btfio::BtfError>>()?;
                Ok((0..rects.len())
                    .into_par_iter()
                    .map(|t| {
                        let per_pair: Vec<Vec<f32>> = crops.iter().map(|c| c[t].clone()).collect();
                        tile_input::encode(&TileSamples::from_pair_crops(rects[t].2, &per_pair))
                    })
                    .collect())
            })
            .await??
        };
        for ((row, col, rect), blob) in rects.into_iter().zip(blobs) {
            let input_key = keys::tile_input(job, row, col);
            let input_blake3 = blake3_hex(&blob);
            location.put(&input_key, Bytes::from(blob)).await?;
            tiles.push(ManifestTile {
                row,
                col,
                x: rect.x,
                y: rect.y,
                width: rect.width,
                height: rect.height,
                input_key,
                input_blake3,
                output_key: keys::tile_output(job, row, col),
                output_blake3: None,
                output_bytes: 0,
            });
            progress(tiles.len() as f64 / total);
        }
    }
    let manifest = JobManifest {
        format: manifest::FORMAT.into(),
        format_version: manifest::FORMAT_VERSION,
        software_version: env!("CARGO_PKG_VERSION").into(),
        job_id: spec.job_id.clone(),
        state: ManifestState::Running,
        message: String::new(),
        layout: planner::LayoutSpec::of(&layout),
        directions: layout.len(),
        image_width: width,
        image_height: height,
        tile_size: tile,
        grid_rows,
        grid_cols,
        plan_key: keys::plan(job),
        plan_blake3,
        pairs_planned: pairs.len(),
        settings,
        max_attempts: spec.max_attempts,
        tile_encoding: manifest::TILE_ENCODING.into(),
        input: spec.input.clone(),
        ingest_s: t0.elapsed().as_secs_f64(),
        estimated_rmse,
        auto_estimates,
        tiles,
    };
    location.put(keys::MANIFEST, Bytes::from(manifest.to_json())).await?;
    tracing::info!(
        job = %spec.job_id,
        tiles = manifest.tiles.len(),
        pairs = pairs.len(),
        seconds = manifest.ingest_s,
        "ingest finished"
    );
    Ok(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes the synthetic material's images of `pairs` as an EXR folder archive.
    fn write_images(dir: &std::path::Path, layout: &planner::Layout, pairs: &[(usize, usize)]) {
        let params = btfio::synth::SynthParams {
            size: 4,
            ..Default::default()
        };
        let material = btfio::synth::SyntheticBtf::new(params, layout.clone());
        for &(l, v) in pairs {
            let path = dir.join(btfio::naming::pair_entry_name(layout, l, v, "exr"));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, btfio::codec::encode_exr_half(&material.image(l, v)).unwrap().0).unwrap();
        }
    }

    #[test]
    fn an_adaptive_job_on_an_input_without_its_rounds_names_the_round_and_a_pair() {
        let dir = tempfile::tempdir().unwrap();
        let slice_layout = btfio::slices::slice_layout();
        let slice_pairs: Vec<(usize, usize)> = planner::sampling::slices::slice_directions()
            .iter()
            .map(|d| {
                let l = slice_layout.find(d.theta_i, d.phi_i).unwrap();
                (l, slice_layout.find(d.theta_v, d.phi_v).unwrap())
            })
            .collect();
        let slices = dir.path().join("slices");
        write_images(&slices, &slice_layout, &slice_pairs);
        // A rig's archive holding two images: round 0 is not measured yet.
        let input = dir.path().join("measured");
        write_images(&input, &planner::Layout::ubo2003(), &[(0, 0), (0, 1)]);
        let archive = BtfArchive::open(&input, None).unwrap();
        let spec = JobSpec {
            job_id: "t".into(),
            input: input.display().to_string(),
            plan_json: String::new(),
            slices: slices.display().to_string(),
            planner: "adaptive".into(),
            target_samples: None,
            output: "unused".into(),
            tile_size: 8,
            settings: crate::spec::settings_from_wire(None).unwrap(),
            max_attempts: 3,
            overwrite: false,
            auto_interpolation: false,
            auto_basis: Default::default(),
            skip_estimate: false,
            submitted_unix_ms: 0,
        };
        let e = make_plan(&spec, &archive).unwrap_err().to_string();
        assert!(
            e.contains("round 0") && e.contains(&spec.input) && e.contains("first: light"),
            "{e}"
        );
    }

    #[test]
    fn band_rows_fit_the_budget() {
        // 400 px wide, 64 px tiles, 1000 samples: 307 MB per tile row.
        assert_eq!(rows_per_band(400, 64, 1000, 512 << 20), 1);
        assert_eq!(rows_per_band(32, 16, 1000, 512 << 20), 87);
        assert_eq!(rows_per_band(32, 16, 1000, 1), 1);
    }
}
