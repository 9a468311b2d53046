//! `btf info`: what an archive holds.

use anyhow::Result;
use btfio::BtfArchive;

use crate::cli::InfoArgs;

pub fn run(args: InfoArgs) -> Result<()> {
    let a = BtfArchive::open(&args.archive, None)?;
    let layout = a.layout();
    let (w, h) = a.image_size();
    let n = layout.len();
    // Value range of one sample image (the first pair present).
    let first = (0..n * n).map(|p| (p / n, p % n)).find(|&(l, v)| a.has_pair(l, v));
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    if let Some((l, v)) = first {
        for x in a.read_image(l, v)?.data {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    let rings = layout.rings.as_ref().map(|r| {
        r.iter()
            .map(|r| format!("θ={}°×{}", r.theta_deg, r.len))
            .collect::<Vec<_>>()
            .join(", ")
    });
    let format = if a.dfmf().is_some() {
        "ubo2014".to_string()
    } else {
        format!("{:?}", a.format()).to_lowercase()
    };
    let container = a.describe();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "path": args.archive, "format": format, "container": container, "layout": layout.name, "directions": n,
                "rings": rings, "width": w, "height": h, "images": a.image_count(), "pairs": n * n,
                "sample_value_range": [lo, hi],
                "direction_list": layout.directions.iter().enumerate().map(|(i, d)| serde_json::json!({
                    "index": i, "theta": d.theta_deg, "phi": d.phi_deg,
                })).collect::<Vec<_>>(),
            })
        );
    } else {
        println!("archive:     {}", args.archive.display());
        println!("format:      {format} ({container})");
        println!(
            "layout:      {} ({n} directions; rings: {})",
            layout.name,
            rings.unwrap_or_else(|| "none".into())
        );
        println!("image size:  {w}×{h} px");
        println!("images:      {} of {} pairs", a.image_count(), n * n);
        println!("value range: [{lo}, {hi}] (linear, first image)");
    }
    Ok(())
}
