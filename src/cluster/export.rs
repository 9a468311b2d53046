//! `btf export`: a finished job's tile EXRs (checksums verified against
//! the manifest) → the full BTF as an EXR folder or zip, or a JPEG zip,
//! in UBO naming.

use std::path::Path;

use anyhow::{bail, Context, Result};
use btfio::Rect;
use btfstore::manifest::ManifestState;
use btfstore::{keys, tile_output, JobManifest, StoreLocation};
use futures::StreamExt;

use btfio::{FullBtf, HalfViewSpill};
use half::slice::HalfFloatSliceExt;

/// Where the tiles are assembled: in memory, or (over half the memory
/// budget) as halves on disk, read back a band of views at a time.
enum Assembly {
    Memory(FullBtf),
    OnDisk(HalfViewSpill),
}

#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct ExportStats {
    pub tiles: usize,
    pub images: usize,
    pub bytes_read: u64,
    pub clamped_values: usize,
    /// Whether the BTF went through a file on disk (larger than half the memory budget).
    pub streamed: bool,
}

/// Reads a job's manifest, its tiles, and writes the full BTF to `out`.
pub async fn export_job(
    location: &StoreLocation,
    out: &Path,
    form: impl Into<btfeval::output::OutputArchive>,
    compression: btfio::codec::ExrCompression,
    memory_limit: u64,
) -> Result<ExportStats> {
    let form = form.into();
    let bytes = location.get(keys::MANIFEST).await?;
    let manifest = JobManifest::from_json(&bytes, keys::MANIFEST).with_context(|| format!("in {}", location.url()))?;
    if manifest.state != ManifestState::Succeeded {
        bail!(
            "job {} in {} is {:?}, not succeeded{}; nothing exported",
            manifest.job_id,
            location.url(),
            manifest.state,
            if manifest.message.is_empty() {
                String::new()
            } else {
                format!(" ({})", manifest.message)
            }
        );
    }
    let layout = manifest.layout.resolve()?;
    if layout.len() != manifest.directions {
        bail!(
            "manifest layout has {} directions, the manifest says {}",
            layout.len(),
            manifest.directions
        );
    }
    let (w, h) = (manifest.image_width, manifest.image_height);
    // Up to half the budget the BTF is assembled in memory; a larger one
    // goes through a file on disk beside the output.
    let streamed = btfio::spill::must_spill(&layout, w, h, memory_limit);
    let mut full = if streamed {
        let rects = manifest
            .tiles
            .iter()
            .map(|t| Rect {
                x: t.x,
                y: t.y,
                width: t.width,
                height: t.height,
            })
            .collect();
        let dir = btfio::spill::spill_dir_for(out);
        tracing::info!(dir = %dir.display(), "the BTF is over half of --max-memory-gib: exporting through a file on disk");
        Assembly::OnDisk(HalfViewSpill::create_in(&dir, layout.clone(), w, h, rects)?)
    } else {
        Assembly::Memory(FullBtf::zeros(layout.clone(), w, h, memory_limit)?)
    };
    let np = manifest.n_pairs();
    // Decoded tiles in flight: 4, or fewer when they would not fit in a
    // quarter of the budget.
    let largest_tile = manifest.tiles.iter().map(|t| t.width * t.height).max().unwrap_or(0) as u64 * np as u64 * 12;
    let in_flight = (memory_limit / 4 / largest_tile.max(1)).clamp(1, 4) as usize;
    let mut bytes_read = 0u64;
    let manifest_ref = &manifest;
    let mut reads = futures::stream::iter(manifest.tiles.iter().map(|t| async move {
        let sha = t
            .output_blake3
            .as_deref()
            .with_context(|| format!("tile r{} c{} has no committed output", t.row, t.col))?;
        let bytes = location.get(&t.output_key).await?;
        let found = manifest_ref.object_digest(&bytes);
        if found != sha {
            bail!(
                "tile {} in {}: {} {found} differs from the manifest's {sha}",
                t.output_key,
                location.url(),
                manifest_ref.digest_name()
            );
        }
        let (key, w, h) = (t.output_key.clone(), t.width, t.height);
        let len = bytes.len() as u64;
        let values = tokio::task::spawn_blocking(move || tile_output::decode_halves(&bytes, &key, w, h, np)).await??;
        Ok::<_, anyhow::Error>((t, values, len))
    }))
    .buffer_unordered(in_flight);
    let mut tiles = 0;
    let started = std::time::Instant::now();
    let bar = crate::progress::counting_bar(manifest.tiles.len(), "reading", "tiles");
    while let Some(r) = reads.next().await {
        let (t, values, len) = r?;
        bytes_read += len;
        let rect = Rect {
            x: t.x,
            y: t.y,
            width: t.width,
            height: t.height,
        };
        match &mut full {
            Assembly::Memory(m) => {
                let mut f32s = vec![0f32; values.len()];
                values.convert_to_f32_slice(&mut f32s);
                m.scatter_pair_major_tile(rect, &f32s)
            }
            Assembly::OnDisk(s) => s.write_pair_major_tile(rect, &values)?,
        }
        tiles += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    tracing::info!(
        tiles,
        seconds = started.elapsed().as_secs_f64(),
        "tiles read, verified and assembled"
    );
    let started = std::time::Instant::now();
    let out = out.to_path_buf();
    let stats = tokio::task::spawn_blocking(move || {
        let bar = crate::progress::images_bar(np, "writing");
        let stats = match &full {
            Assembly::Memory(m) => btfio::write_btf_with(&out, &m.layout, form.resolve(m), compression, |l, v| {
                bar.inc(1);
                Ok(m.image(l, v))
            }),
            Assembly::OnDisk(s) => {
                // A band of views at a time, a quarter of the budget, read
                // from every tile at once just before the writer needs it.
                let form = form.resolve_streamed(s)?;
                let per_band = s.views_per_band(memory_limit / 4);
                btfio::write_btf_views(
                    &out,
                    &s.layout,
                    form,
                    compression,
                    |v| s.ensure_view(v, per_band),
                    |l, v| {
                        bar.inc(1);
                        s.image(l, v)
                    },
                )
            }
        };
        bar.finish_and_clear();
        stats
    })
    .await??;
    tracing::info!(
        images = stats.images,
        seconds = started.elapsed().as_secs_f64(),
        "images written"
    );
    Ok(ExportStats {
        tiles,
        images: stats.images,
        bytes_read,
        clamped_values: stats.clamped_values,
        streamed,
    })
}
