//! A plan as the files a rig acts on: the plan JSON with each pair's
//! directions beside the index pairs, and a CSV with one row per pair to
//! measure. Written by `btf plan --format json|csv` and the Python
//! package's `Plan.save`, so both write the same bytes.

use planner::{Layout, SamplingPlan};

use anyhow::Result;

/// The plan's JSON with, beside the pairs, each pair's directions
/// (`pair_directions`: light and view index, θ/φ in degrees), for a rig
/// that drives angles; readers ignore the extra field.
pub fn plan_json_with_directions(plan: &SamplingPlan, layout: &Layout) -> Result<String> {
    let mut v = serde_json::to_value(plan)?;
    v["pair_directions"] = plan
        .pairs
        .iter()
        .map(|&[l, w]| {
            let (a, b) = (&layout.directions[l], &layout.directions[w]);
            serde_json::json!({
                "light_index": l, "view_index": w,
                "theta_i": a.theta_deg, "phi_i": a.phi_deg, "theta_v": b.theta_deg, "phi_v": b.phi_deg,
            })
        })
        .collect();
    Ok(serde_json::to_string_pretty(&v)? + "\n")
}

/// The plan as the list a rig measures: one CSV row per pair
/// (`index,light_index,view_index,theta_i,phi_i,theta_v,phi_v,image_name`,
/// degrees), with the image name an archive of the layout uses for it
/// with extension `ext` (`jpg`, `exr`).
pub fn plan_csv(plan: &SamplingPlan, layout: &Layout, ext: &str) -> Result<String> {
    anyhow::ensure!(
        !ext.is_empty() && ext.chars().all(|c| c.is_ascii_alphanumeric()),
        "--image-ext {ext:?}: an extension such as jpg or exr"
    );
    let mut out = String::from("index,light_index,view_index,theta_i,phi_i,theta_v,phi_v,image_name\n");
    for (k, &[l, v]) in plan.pairs.iter().enumerate() {
        let (a, b) = (&layout.directions[l], &layout.directions[v]);
        out.push_str(&format!(
            "{k},{l},{v},{},{},{},{},{}\n",
            a.theta_deg,
            a.phi_deg,
            b.theta_deg,
            b.phi_deg,
            btfio::naming::pair_entry_name(layout, l, v, ext)
        ));
    }
    Ok(out)
}
