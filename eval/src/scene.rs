//! Scenes a plan can be made for (`--scene`): which (light, view) pairs
//! of the layout the reconstruction will be looked at in, and how much.
//!
//! * `none` — every pair alike (the plan serves any use);
//! * `sphere` — the SPEC §9 evaluation scene (`btf simulate`/`render`):
//!   the sphere under the four point lights, seen from the front;
//! * a CSV file — one configuration per line, `theta_i,phi_i,theta_v,phi_v`
//!   in degrees in the surface's local frame, optionally `,weight`
//!   (default 1); `#` comments and a header line are allowed. A renderer
//!   can dump the configurations it evaluates; each is spread over the
//!   layout's directions with the same barycentric weights `btf render`
//!   uses.

use std::path::Path;

use anyhow::{bail, Context, Result};
use planner::{Layout, SceneWeights};

use crate::render::{sphere_pair_usage, DirectionInterpolator};

/// Resolution of the sphere renders the `sphere` scene's use is counted on.
const SPHERE_USAGE_SIZE: usize = 128;

/// `none` → no scene; `sphere` → the §9 renders; anything else → a CSV file.
pub fn resolve(spec: &str, layout: &Layout) -> Result<Option<SceneWeights>> {
    let n = layout.len();
    match spec {
        "none" => Ok(None),
        "sphere" => Ok(Some(SceneWeights::new(
            "sphere",
            n,
            sphere_pair_usage(layout, SPHERE_USAGE_SIZE)?,
        )?)),
        path => Ok(Some(from_csv(Path::new(path), layout)?)),
    }
}

fn local(theta_deg: f64, phi_deg: f64) -> [f64; 3] {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
}

/// Reads a configuration list (see the module documentation).
pub fn from_csv(path: &Path, layout: &Layout) -> Result<SceneWeights> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading scene file {}", path.display()))?;
    parse_csv(&text, &path.display().to_string(), layout)
}

/// Parses a configuration list from `text` (see the module documentation);
/// `name` names the scene and its errors.
pub fn parse_csv(text: &str, name: &str, layout: &Layout) -> Result<SceneWeights> {
    let dirs = DirectionInterpolator::new(layout)?;
    let n = layout.len();
    let mut usage = vec![0.0; n * n];
    let mut count = 0usize;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let nums: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        let Ok(nums) = nums else {
            if count == 0 && i == 0 {
                continue; // a header line
            }
            bail!(
                "{name}, line {}: expected numbers theta_i,phi_i,theta_v,phi_v[,weight], got {line:?}",
                i + 1
            );
        };
        if !(4..=5).contains(&nums.len()) {
            bail!(
                "{name}, line {}: {} fields; expected theta_i,phi_i,theta_v,phi_v[,weight]",
                i + 1,
                nums.len()
            );
        }
        if let Some(bad) = nums.iter().find(|v| !v.is_finite()) {
            bail!("{name}, line {}: {bad} is not a finite number", i + 1);
        }
        let weight = nums.get(4).copied().unwrap_or(1.0);
        if weight < 0.0 {
            bail!("{name}, line {}: negative weight {weight}", i + 1);
        }
        for (k, what) in [(0, "theta_i"), (2, "theta_v")] {
            if !(0.0..=90.0).contains(&nums[k]) {
                bail!("{name}, line {}: {what} = {}° is not in [0°, 90°]", i + 1, nums[k]);
            }
        }
        // A grazing direction (θ = 90°) is pulled onto the outermost ring, as in the renders.
        let (Some(li), Some(vi)) = (
            dirs.weights(local(nums[0], nums[1])),
            dirs.weights(local(nums[2], nums[3])),
        ) else {
            bail!("{name}, line {}: direction below the horizon", i + 1);
        };
        for &(a, wa) in &li {
            for &(b, wb) in &vi {
                usage[a * n + b] += weight * wa * wb;
            }
        }
        count += 1;
    }
    if count == 0 {
        bail!("{name}: no configurations");
    }
    Ok(SceneWeights::new(name, n, usage)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_layout_direction_pair_maps_onto_itself() {
        let layout = Layout::ubo2003();
        let (l, v) = (layout.directions[20], layout.directions[60]);
        let text = format!(
            "theta_i,phi_i,theta_v,phi_v\n{},{},{},{},2 # one pair\n",
            l.theta_deg, l.phi_deg, v.theta_deg, v.phi_deg
        );
        let s = parse_csv(&text, "t", &layout).unwrap();
        // Barycentric weights at a vertex: (all but) everything on that pair.
        let n = layout.len();
        let total: f64 = s.weights.iter().sum();
        assert!(
            s.weights[20 * n + 60] > 0.999 * total,
            "{}",
            s.weights[20 * n + 60] / total
        );
    }

    #[test]
    fn bad_lines_are_named() {
        let layout = Layout::ubo2003();
        for (text, want) in [
            ("10,0,10\n", "line 1: 3 fields"),
            ("10,0,10,0\n10,0,x,0\n", "line 2"),
            ("10,0,95,0\n", "theta_v = 95°"),
            ("10,0,10,0,-1\n", "negative weight"),
            ("10,0,NaN,0\n", "not a finite"),
            ("# nothing\n", "no configurations"),
        ] {
            let e = parse_csv(text, "scene.csv", &layout).unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: {e}");
            assert!(e.contains("scene.csv"), "{e}");
        }
    }

    #[test]
    fn the_sphere_uses_moderate_separations_only() {
        let layout = Layout::ubo2003();
        let s = resolve("sphere", &layout).unwrap().unwrap();
        let n = layout.len();
        let used = s.used() as f64 / (n * n) as f64;
        assert!((0.15..0.5).contains(&used), "{used}");
        // The lights are 60° from the view: no retro-reflection, no grazing mirror pairs.
        let sep = |t: usize| {
            let (a, b) = (
                layout.directions[t / n].unit_vector(),
                layout.directions[t % n].unit_vector(),
            );
            planner::vec3::dot(a, b).clamp(-1.0, 1.0).acos().to_degrees()
        };
        let (lo, hi) = (0..n * n)
            .filter(|&t| s.weights[t] > 0.0)
            .fold((180.0f64, 0.0f64), |(lo, hi), t| (lo.min(sep(t)), hi.max(sep(t))));
        assert!(lo > 10.0 && hi < 130.0, "used separations {lo:.1}°–{hi:.1}°");
        let total: f64 = s.weights.iter().sum();
        let mid: f64 = (0..n * n)
            .filter(|&t| (40.0..90.0).contains(&sep(t)))
            .map(|t| s.weights[t])
            .sum();
        assert!(mid > 0.8 * total, "{}", mid / total);
        assert!(resolve("none", &layout).unwrap().is_none());
    }
}
