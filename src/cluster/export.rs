//! `btf export`: a finished job's tile EXRs (checksums verified against
//! the manifest) → the full BTF as an EXR folder or zip, or a JPEG zip,
//! in UBO naming.

use std::path::Path;

use anyhow::{bail, Context, Result};
use btfio::Rect;
use btfstore::manifest::ManifestState;
use btfstore::{keys, sha256_hex, tile_output, JobManifest, StoreLocation};
use futures::StreamExt;

use btfio::spill::HeldBtf;
use btfio::FullBtf;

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
        HeldBtf::Spilled(btfio::SpilledBtf::create_in(&dir, layout.clone(), w, h, rects)?)
    } else {
        HeldBtf::Memory(FullBtf::zeros(layout.clone(), w, h, memory_limit)?)
    };
    let np = manifest.n_pairs();
    // Decoded tiles in flight: 4, or fewer when they would not fit in a
    // quarter of the budget.
    let largest_tile = manifest.tiles.iter().map(|t| t.width * t.height).max().unwrap_or(0) as u64 * np as u64 * 12;
    let in_flight = (memory_limit / 4 / largest_tile.max(1)).clamp(1, 4) as usize;
    let mut bytes_read = 0u64;
    let mut reads = futures::stream::iter(manifest.tiles.iter().map(|t| async move {
        let sha = t
            .output_sha256
            .as_deref()
            .with_context(|| format!("tile r{} c{} has no committed output", t.row, t.col))?;
        let bytes = location.get(&t.output_key).await?;
        let found = sha256_hex(&bytes);
        if found != sha {
            bail!(
                "tile {} in {}: checksum {found} differs from the manifest's {sha}",
                t.output_key,
                location.url()
            );
        }
        let (key, w, h) = (t.output_key.clone(), t.width, t.height);
        let len = bytes.len() as u64;
        let values = tokio::task::spawn_blocking(move || tile_output::decode(&bytes, &key, w, h, np)).await??;
        Ok::<_, anyhow::Error>((t, values, len))
    }))
    .buffer_unordered(in_flight);
    let mut tiles = 0;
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
            HeldBtf::Memory(m) => m.scatter_pair_major_tile(rect, &values),
            HeldBtf::Spilled(s) => s.write_pair_major_tile(rect, &values)?,
        }
        tiles += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let out = out.to_path_buf();
    let stats = tokio::task::spawn_blocking(move || {
        let form = match &full {
            HeldBtf::Memory(m) => form.resolve(m),
            HeldBtf::Spilled(s) => form.resolve_streamed(s)?,
        };
        let bar = crate::progress::images_bar(full.n_pairs(), "writing");
        let stats = btfio::write_btf_with(&out, full.layout(), form, compression, |l, v| {
            bar.inc(1);
            full.image(l, v)
        });
        bar.finish_and_clear();
        stats
    })
    .await??;
    Ok(ExportStats {
        tiles,
        images: stats.images,
        bytes_read,
        clamped_values: stats.clamped_values,
        streamed,
    })
}
