//! The materials the estimate tables are measured on (shared by
//! `estimate_table`, `estimate_study` and `target_table`): the shared
//! archives, loaded whole, and procedural materials at 24 px.

use std::path::Path;

use anyhow::Result;
use btfeval::{MaterialSpec, SynthPreset};
use btfio::{BtfArchive, FullBtf, DEFAULT_MEMORY_LIMIT};

/// The shared archives every table reads.
pub const SHARED: [&str; 5] = [
    "glazed-tile-32.ubo2003.zip",
    "glazed-tile-32.exr.zip",
    "leather-dark-32.ubo2003.zip",
    "weave-gold-32.ubo2003.zip",
    "weave-gold-16.exr.zip",
];

/// The procedural materials of the estimate table: label, preset, seed.
pub const SYNTH: [(&str, SynthPreset, u64); 5] = [
    ("synth default s1", SynthPreset::Default, 1),
    ("synth sharp s2", SynthPreset::Sharp, 2),
    ("synth broad s3", SynthPreset::Broad, 3),
    ("synth anisotropic s4", SynthPreset::Anisotropic, 4),
    ("synth diffuse s5", SynthPreset::Diffuse, 5),
];

/// The shared archives from `data`, then `synth` rendered at 24 px.
pub fn load(data: &Path, synth: &[(&str, SynthPreset, u64)]) -> Result<Vec<(String, FullBtf)>> {
    let mut materials = Vec::new();
    for f in SHARED {
        let a = BtfArchive::open(data.join(f), None)?;
        materials.push((f.to_string(), FullBtf::load(&a, DEFAULT_MEMORY_LIMIT)?));
    }
    for &(label, preset, seed) in synth {
        let s = (MaterialSpec {
            size: 24,
            seed,
            material: preset,
            ..MaterialSpec::default()
        })
        .synthesise()?;
        materials.push((label.to_string(), FullBtf::from_synth(&s)?));
    }
    Ok(materials)
}
