//! `btf slice-directions`: what a rig measures first.

use anyhow::Result;
use planner::sampling::slices::{slice_directions, SliceKind};

use crate::cli::{ListFormat, SliceDirectionsArgs};

pub fn run(args: SliceDirectionsArgs) -> Result<()> {
    let dirs = slice_directions();
    let name = |d: &planner::sampling::slices::SliceDirection| {
        format!(
            "tl{:03} pl{:03} tv{:03} pv{:03}",
            d.theta_i.round() as u32,
            d.phi_i.round() as u32,
            d.theta_v.round() as u32,
            d.phi_v.round() as u32
        )
    };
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
