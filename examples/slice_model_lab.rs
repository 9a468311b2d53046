//! The experiments behind docs/results/2026-12-14-adaptive-planning.md:
//! why a plan from slices cannot place samples on the weave, and which
//! score the adaptive rounds use.
//!
//!     cargo run --release --example slice_model_lab -- models <full archive> [count]
//!     cargo run --release --example slice_model_lab -- scores <full archive> [count,count,…]
//!
//! `models`: greedy placement (border + a lattice of half the budget, then
//! the positions where the target is reconstructed worst) against the true
//! mean luminance and against models of it built from the slices; each
//! model's correlation with the truth and the plan's share of the ceiling's
//! gain over the lattice floor (per-pixel RMSE, cubic and linear).
//!
//! `scores`: placement in 10 measured rounds from the hybrid seed (border,
//! specular neighbourhoods, lattice to half the budget), each round where a
//! score of the measured mean luminance is largest, with at most one pair
//! per 3×3 index neighbourhood: the disagreement of cubic and linear, and
//! of cubic, linear and natural neighbour (what `--strategy adaptive` uses).

use std::collections::BTreeMap;

use anyhow::{bail, Context, Result};
use btfeval::evaluate::{ceiling_plan, plan_error};
use btfeval::reconstruct::ReconstructOptions;
use btfio::slices::cut_slices;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::sampling::adaptive::{correlation, disagreement_round, COMMITTEE};
use planner::sampling::approx::approximate;
use planner::sampling::greedy::{greedy_fill, Reference};
use planner::sampling::lattice;
use planner::{plan_from_slices, Interpolation, PlannerConfig, SamplingPlan};

struct HV {
    p: spade::Point2<f64>,
    v: f64,
}

impl spade::HasPosition for HV {
    type Scalar = f64;
    fn position(&self) -> spade::Point2<f64> {
        self.p
    }
}

fn unit(theta: f64, phi: f64) -> [f64; 3] {
    let (t, p) = (theta.to_radians(), phi.to_radians());
    [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
}

/// Projected half vector of a direction pair.
fn half(ti: f64, pi: f64, tv: f64, pv: f64) -> [f64; 2] {
    let (a, b) = (unit(ti, pi), unit(tv, pv));
    let h = planner::vec3::add(a, b);
    let l = planner::vec3::norm(h);
    [h[0] / l, h[1] / l]
}

/// Half-vector approximation: per measured elevation pair, natural-neighbour
/// interpolation of its slice samples over the projected half vector;
/// blocks blended with the bilinear elevation weights.
fn half_vector_approx(layout: &planner::Layout, slices: &planner::SliceSet) -> Vec<f64> {
    use planner::sampling::slices::{slice_directions, SliceKind};
    use spade::Triangulation;
    let dirs = slice_directions();
    let mut tris = Vec::new();
    for e in 0..4 {
        let mut pts: Vec<([f64; 2], f64, usize)> = Vec::new();
        for d in dirs.iter().filter(|d| d.elevation == e) {
            let v = match d.kind {
                SliceKind::Axial => slices.axial[e][d.k],
                SliceKind::Diagonal => slices.diagonal[e][d.k],
            };
            let h = half(d.theta_i, d.phi_i, d.theta_v, d.phi_v);
            if let Some(q) = pts.iter_mut().find(|q| (q.0[0] - h[0]).hypot(q.0[1] - h[1]) < 1e-6) {
                q.1 += v;
                q.2 += 1;
            } else {
                pts.push((h, v, 1));
            }
        }
        let mut t: spade::DelaunayTriangulation<HV> = spade::DelaunayTriangulation::new();
        for (h, v, c) in pts {
            t.insert(HV {
                p: spade::Point2::new(h[0], h[1]),
                v: v / c as f64,
            })
            .unwrap();
        }
        tris.push(t);
    }
    let n = layout.len();
    let mut out = vec![0.0; n * n];
    for l in 0..n {
        for v in 0..n {
            let (di, dv) = (layout.directions[l], layout.directions[v]);
            let h = half(di.theta_deg, di.phi_deg, dv.theta_deg, dv.phi_deg);
            let w = planner::sampling::approx::elevation_weights(di.theta_deg, dv.theta_deg);
            let p = spade::Point2::new(h[0], h[1]);
            let mut x = 0.0;
            for e in 0..4 {
                if w[e] == 0.0 {
                    continue;
                }
                let t = &tris[e];
                let nn = t.natural_neighbor();
                let near = t.nearest_neighbor(p).unwrap();
                let val = if near.position().distance_2(p) < 1e-18 {
                    near.data().v
                } else {
                    nn.interpolate(|vh| vh.data().v, p)
                        .filter(|x| x.is_finite())
                        .unwrap_or(near.data().v)
                };
                x += w[e] * val;
            }
            out[l * n + v] = x;
        }
    }
    out
}

fn approx_with(layout: &planner::Layout, slices: &planner::SliceSet, model: usize) -> Vec<f64> {
    use planner::sampling::approx::{axial_coordinates, profile_at, slices_at};
    let grid = planner::abrdf::AuGrid::with_azimuths(layout, 24).unwrap();
    let nr = grid.thetas.len();
    let na = grid.len();
    let mut au = planner::AbrdfImage::from_fn(na, na, |_, _| 0.0);
    for r in 0..nr {
        for q in 0..nr {
            let (ax, d) = slices_at(slices, grid.thetas[r], grid.thetas[q]);
            let (d0, d12) = (d[0].max(1e-12), d[12].max(1e-12));
            let lo = ax.iter().chain(d.iter()).fold(f64::MAX, |m, &x| m.min(x));
            let hi = ax.iter().chain(d.iter()).fold(f64::MIN, |m, &x| m.max(x));
            for a in 0..24 {
                for b in 0..24 {
                    let (u, s) = axial_coordinates(a, b);
                    let du = u.min(24.0 - u);
                    let beta = du / 12.0;
                    let au_v = profile_at(&ax, u);
                    let v = match model {
                        0 => au_v * ((1.0 - beta) * profile_at(&d, s) / d0 + beta * profile_at(&d, 12.0 + s) / d12),
                        1 => au_v + (1.0 - beta) * (profile_at(&d, s) - d0) + beta * (profile_at(&d, 12.0 + s) - d12),
                        _ => (au_v * ((1.0 - beta) * profile_at(&d, s) / d0 + beta * profile_at(&d, 12.0 + s) / d12))
                            .min(hi),
                    };
                    au.values[(r * 24 + a) * na + q * 24 + b] = v.max(lo.max(0.0));
                }
            }
        }
    }
    grid.au_to_hu(&au, layout.len()).values
}

/// The approximation with each elevation block mapped affinely (least squares) onto the measured values.
fn correct_per_block(layout: &planner::Layout, approx: &[f64], truth: &[f64], measured: &[[usize; 2]]) -> Vec<f64> {
    let n = layout.len();
    let rings = layout.rings.as_ref().unwrap();
    let ring_of: Vec<usize> = (0..n)
        .map(|i| rings.iter().position(|r| r.indices().contains(&i)).unwrap())
        .collect();
    let nr = rings.len();
    let block = |t: usize| ring_of[t / n] * nr + ring_of[t % n];
    let mut out = approx.to_vec();
    for b in 0..nr * nr {
        let pts: Vec<usize> = measured
            .iter()
            .map(|p| p[0] * n + p[1])
            .filter(|&t| block(t) == b)
            .collect();
        if pts.is_empty() {
            continue;
        }
        let m = pts.len() as f64;
        let mx = pts.iter().map(|&t| approx[t]).sum::<f64>() / m;
        let my = pts.iter().map(|&t| truth[t]).sum::<f64>() / m;
        let sxy: f64 = pts.iter().map(|&t| (approx[t] - mx) * (truth[t] - my)).sum();
        let sxx: f64 = pts.iter().map(|&t| (approx[t] - mx).powi(2)).sum();
        let g = if sxx > 0.0 && pts.len() >= 3 {
            (sxy / sxx).max(0.0)
        } else {
            0.0
        };
        for t in (0..n * n).filter(|&t| block(t) == b) {
            out[t] = (my + g * (approx[t] - mx)).max(0.0);
        }
    }
    out
}

/// Rounds of measurement from `seed` to `count` pairs, each placed by the
/// planner's disagreement round with `committee` (mean luminance measured
/// from the truth).
fn sequential(
    n: usize,
    seed: &[[usize; 2]],
    count: usize,
    truth: &[f64],
    committee: &[Interpolation],
) -> Result<Vec<[usize; 2]>> {
    let mut known: BTreeMap<[usize; 2], f64> = seed.iter().map(|p| (*p, truth[p[0] * n + p[1]])).collect();
    let batch = (count.saturating_sub(known.len()) / 10).max(1);
    while known.len() < count {
        for p in disagreement_round(n, &known, batch.min(count - known.len()), committee)? {
            known.insert(p, truth[p[0] * n + p[1]]);
        }
    }
    Ok(known.into_keys().collect())
}

/// Floor and ceiling RMSE at `count` pairs for one interpolation.
struct Judge<'a> {
    truth: &'a FullBtf,
    opts: ReconstructOptions,
    floor: f64,
    ceiling_db: f64,
}

impl<'a> Judge<'a> {
    fn new(truth: &'a FullBtf, count: usize, interp: Interpolation) -> Result<Self> {
        let opts = ReconstructOptions {
            interpolation: interp,
            ..ReconstructOptions::default()
        };
        let floor = plan_error(truth, &SamplingPlan::uniform(&truth.layout, count), &opts)?.rmse;
        let ceiling = plan_error(truth, &ceiling_plan(truth, count, interp)?, &opts)?.rmse;
        Ok(Self {
            truth,
            opts,
            floor,
            ceiling_db: 20.0 * (floor / ceiling).log10(),
        })
    }

    /// The plan's share of the ceiling's gain, in percent.
    fn share(&self, template: &SamplingPlan, pairs: Vec<[usize; 2]>) -> Result<f64> {
        let mut p = template.clone();
        p.pairs = pairs;
        p.mandatory.retain(|m| p.pairs.binary_search(m).is_ok());
        let rmse = plan_error(self.truth, &p, &self.opts)?.rmse;
        Ok(100.0 * 20.0 * (self.floor / rmse).log10() / self.ceiling_db)
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: slice_model_lab models|scores <full archive> [count[,count…]]";
    let (mode, input) = (args.get(1).context(usage)?, args.get(2).context(usage)?);
    let truth = FullBtf::load(&btfio::BtfArchive::open(input, None)?, DEFAULT_MEMORY_LIMIT)?;
    let layout = &truth.layout;
    let n = layout.len();
    let slices = cut_slices(&truth)?;
    // The plan's other settings (specular pre-interpolation) as the hybrid planner sets them.
    let (hybrid, _) = plan_from_slices(&slices, layout, &PlannerConfig::default())?;
    let mean = truth.mean_luminance();
    let border = planner::plan::border_samples(n, n, 40);
    match mode.as_str() {
        "models" => {
            let count = args.get(3).map_or(Ok(hybrid.pairs.len()), |s| s.parse())?;
            let mut seed = border.clone();
            seed.extend(lattice(n, count / 2));
            seed.sort_unstable();
            seed.dedup();
            let product = approximate(&slices, layout)?.hu.values;
            let models = [
                ("the true mean luminance", mean.clone()),
                ("slice product model (the planner's)", product.clone()),
                ("additive slice model", approx_with(layout, &slices, 1)),
                ("product capped at the slices' maximum", approx_with(layout, &slices, 2)),
                ("half-vector model", half_vector_approx(layout, &slices)),
                (
                    "product fitted per block to the measured seed",
                    correct_per_block(layout, &product, &mean, &seed),
                ),
            ];
            let judges = [
                Judge::new(&truth, count, Interpolation::CUBIC)?,
                Judge::new(&truth, count, Interpolation::Linear)?,
            ];
            println!(
                "{input}, {count} pairs; ceiling {:+.2} dB cubic, {:+.2} dB linear",
                judges[0].ceiling_db, judges[1].ceiling_db
            );
            // The measured elevation pair (75°, 30°): block means of the product model and the truth.
            let in_ring = |i: usize, theta: f64| (layout.directions[i].theta_deg - theta).abs() < 1e-9;
            let block: Vec<usize> = (0..n * n)
                .filter(|&t| in_ring(t / n, 75.0) && in_ring(t % n, 30.0))
                .collect();
            if !block.is_empty() {
                let avg = |v: &[f64]| block.iter().map(|&t| v[t]).sum::<f64>() / block.len() as f64;
                println!(
                    "block (θi, θv) = (75°, 30°): mean of the product model {:.3}, of the truth {:.3}",
                    avg(&product),
                    avg(&mean)
                );
            }
            println!("| target of the greedy | corr. with true mean L | cubic share | linear share |");
            for (name, values) in &models {
                let reference = Reference {
                    n,
                    ch: 1,
                    values,
                    weights: None,
                };
                let mut line = format!("| {name} | {:.2} |", correlation(values, &mean));
                for (j, interp) in judges.iter().zip([Interpolation::CUBIC, Interpolation::Linear]) {
                    let pairs = greedy_fill(&seed, count, &reference, interp)?;
                    line += &format!(" {:.0} % |", j.share(&hybrid, pairs)?);
                }
                println!("{line}");
            }
        }
        "scores" => {
            let counts: Vec<usize> = args
                .get(3)
                .map_or("700,960,1160,1500", String::as_str)
                .split(',')
                .map(str::parse)
                .collect::<Result<_, _>>()?;
            let hood = planner::sampling::specular::specular_neighbourhoods(layout, &hybrid.specular_rings);
            println!("{input}: share of the ceiling, cubic / linear");
            println!("| pairs | ceiling dB (cubic / linear) | (cubic − linear)² | committee variance |");
            for count in counts {
                let mut seed = border.clone();
                seed.extend(hood.iter().copied());
                let k = (count / 2).saturating_sub(seed.len());
                seed.extend(lattice(n, k));
                seed.sort_unstable();
                seed.dedup();
                let judges = [
                    Judge::new(&truth, count, Interpolation::CUBIC)?,
                    Judge::new(&truth, count, Interpolation::Linear)?,
                ];
                let mut cells = Vec::new();
                for committee in [&COMMITTEE[..2], &COMMITTEE[..]] {
                    let pairs = sequential(n, &seed, count, &mean, committee)?;
                    cells.push(format!(
                        "{:.0} / {:.0} %",
                        judges[0].share(&hybrid, pairs.clone())?,
                        judges[1].share(&hybrid, pairs)?
                    ));
                }
                println!(
                    "| {count} | {:+.2} / {:+.2} | {} | {} |",
                    judges[0].ceiling_db, judges[1].ceiling_db, cells[0], cells[1]
                );
            }
        }
        other => bail!("unknown mode {other:?}; {usage}"),
    }
    Ok(())
}
