//! `btf slice-directions`: what a rig measures first; `btf slice-archive`:
//! those images cut out of a full archive.

use anyhow::Result;
use planner::sampling::slices::{slice_directions, SliceKind};

use crate::cli::{ListFormat, SliceArchiveArgs, SliceDirectionsArgs};

/// `btf slice-archive`: the slices of a full archive, as a rig would have
/// measured them.
pub fn slice_archive(args: SliceArchiveArgs) -> Result<()> {
    use anyhow::Context;
    let archive = btfio::BtfArchive::open(&args.input, None)?;
    let t = std::time::Instant::now();
    let images = btfio::slices::write_slice_archive(&archive, &args.output)
        .with_context(|| format!("cutting the slices of {}", args.input.display()))?;
    println!(
        "wrote {images} slice images to {} in {:.2} s (plan from them with `btf plan --slices {}`)",
        args.output.display(),
        t.elapsed().as_secs_f64(),
        args.output.display()
    );
    Ok(())
}

pub fn run(args: SliceDirectionsArgs) -> Result<()> {
    let dirs = slice_directions();
    let name = btfio::slices::slice_image_name;
    match args.format {
        ListFormat::Csv => {
            println!("slice,elevation_pair,k,theta_i,phi_i,theta_v,phi_v,image_name");
            for d in &dirs {
                let kind = match d.kind {
                    SliceKind::Axial => "axial",
                    SliceKind::Diagonal => "diagonal",
                };
                println!(
                    "{kind},{},{},{},{},{},{},{}",
                    d.elevation,
                    d.k,
                    d.theta_i,
                    d.phi_i,
                    d.theta_v,
                    d.phi_v,
                    name(d)
                );
            }
        }
        ListFormat::Json => {
            let v: Vec<serde_json::Value> = dirs
                .iter()
                .map(|d| {
                    let mut j = serde_json::to_value(d).expect("serialisable");
                    j["image_name"] = serde_json::json!(name(d));
                    j
                })
                .collect();
            println!("{}", serde_json::to_string_pretty(&v)?);
        }
    }
    Ok(())
}
