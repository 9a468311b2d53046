//! Robinson–Ren refinement (SPEC §5.6) with local updates.
//!
//! For each non-mandatory sample in turn: remove it and rank the error of
//! the reconstruction from the others at every HU position; try it at the
//! m positions of largest error; move it to the best one if that beats its
//! original place. The error is the summed squared difference to the
//! approximate ABRDF.
//!
//! Speed: the interpolant used inside the loop is the triangle-linear one
//! on an incrementally updated Delaunay triangulation (spade insert and
//! remove). Inserting or removing a sample changes only the triangles of
//! its star, so only the HU positions inside the bounding box of its
//! neighbours are re-evaluated: each trial costs tens of evaluations
//! instead of a full 6561-position reconstruction. (The paper recomputed
//! the full cubic interpolation each time: 5 minutes in Matlab.) The final
//! plan is re-checked with a full reconstruction and refinement is
//! reverted should it ever not lower the error (it cannot by construction,
//! except through ties between co-circular triangulations).

use std::collections::BTreeSet;

use spade::{DelaunayTriangulation, FloatTriangulation, HasPosition, Point2, Triangulation};

use crate::abrdf::AbrdfImage;
use crate::PlanError;

struct Sample {
    p: Point2<f64>,
    value: f64,
}

impl HasPosition for Sample {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.p
    }
}

struct ErrorField<'a> {
    tri: DelaunayTriangulation<Sample>,
    target: &'a AbrdfImage,
    err: Vec<f64>,
    total: f64,
}

impl<'a> ErrorField<'a> {
    fn point(pair: [usize; 2]) -> Point2<f64> {
        Point2::new(pair[1] as f64, pair[0] as f64)
    }

    fn value_at(&self, l: usize, v: usize) -> f64 {
        let q = Point2::new(v as f64, l as f64);
        self.tri.barycentric().interpolate(|s| s.data().value, q).unwrap_or(0.0)
    }

    fn recompute(&mut self, bbox: (f64, f64, f64, f64)) {
        let (n_l, n_v) = (self.target.n_light, self.target.n_view);
        let (x0, x1, y0, y1) = bbox;
        let (v0, v1) = (x0.floor().max(0.0) as usize, (x1.ceil() as usize).min(n_v - 1));
        let (l0, l1) = (y0.floor().max(0.0) as usize, (y1.ceil() as usize).min(n_l - 1));
        for l in l0..=l1 {
            for v in v0..=v1 {
                let t = l * n_v + v;
                let d = self.value_at(l, v) - self.target.values[t];
                self.total += d * d - self.err[t];
                self.err[t] = d * d;
            }
        }
    }

    fn star_bbox(&self, p: Point2<f64>) -> (f64, f64, f64, f64) {
        let mut b = (p.x, p.x, p.y, p.y);
        if let Some(h) = self.tri.locate_vertex(p) {
            for e in h.out_edges() {
                let q = e.to().position();
                b = (b.0.min(q.x), b.1.max(q.x), b.2.min(q.y), b.3.max(q.y));
            }
        }
        b
    }

    fn union(a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)) -> (f64, f64, f64, f64) {
        (a.0.min(b.0), a.1.max(b.1), a.2.min(b.2), a.3.max(b.3))
    }

    fn remove(&mut self, pair: [usize; 2]) {
        let p = Self::point(pair);
        let bbox = self.star_bbox(p);
        if let Some(h) = self.tri.locate_vertex(p).map(|h| h.fix()) {
            self.tri.remove(h);
        }
        self.recompute(bbox);
    }

    fn insert(&mut self, pair: [usize; 2]) -> Result<(), PlanError> {
        let p = Self::point(pair);
        let before = self.star_bbox(p); // empty star; the cavity lies within the new star
        self.tri
            .insert(Sample {
                p,
                value: self.target.get(pair[0], pair[1]),
            })
            .map_err(|e| PlanError::Interpolation(format!("refinement insert failed: {e:?}")))?;
        let bbox = Self::union(before, self.star_bbox(p));
        self.recompute(bbox);
        Ok(())
    }
}

/// The result of a refinement.
#[derive(Debug, Clone)]
pub struct Refinement {
    /// The refined pairs, sorted.
    pub pairs: Vec<[usize; 2]>,
    /// Summed squared error against the target before and after (linear interpolation).
    pub error_before: f64,
    /// Summed squared error after refinement.
    pub error_after: f64,
    /// Samples moved to a better position.
    pub moved: usize,
}

/// Summed squared error of the linear reconstruction of `target` from `pairs`.
pub fn linear_error(pairs: &[[usize; 2]], target: &AbrdfImage) -> Result<f64, PlanError> {
    Ok(field(pairs, target)?.total)
}

fn field<'a>(pairs: &[[usize; 2]], target: &'a AbrdfImage) -> Result<ErrorField<'a>, PlanError> {
    let samples = pairs
        .iter()
        .map(|&p| Sample {
            p: ErrorField::point(p),
            value: target.get(p[0], p[1]),
        })
        .collect();
    let tri = DelaunayTriangulation::<Sample>::bulk_load_stable(samples)
        .map_err(|e| PlanError::Interpolation(format!("refinement triangulation failed: {e:?}")))?;
    let n = target.values.len();
    let mut f = ErrorField {
        tri,
        target,
        err: vec![0.0; n],
        total: 0.0,
    };
    f.recompute((0.0, (target.n_view - 1) as f64, 0.0, (target.n_light - 1) as f64));
    Ok(f)
}

/// Refines `pairs` against `target` with m trial positions per sample.
pub fn robinson_ren(
    pairs: &[[usize; 2]],
    mandatory: &BTreeSet<[usize; 2]>,
    target: &AbrdfImage,
    m: usize,
) -> Result<Refinement, PlanError> {
    let mut f = field(pairs, target)?;
    let error_before = f.total;
    let mut current: Vec<[usize; 2]> = pairs.to_vec();
    let n_v = target.n_view;
    // Which HU positions hold a sample (a bitmap: asked for every position, every sample).
    let mut taken = vec![false; target.values.len()];
    for p in pairs {
        taken[p[0] * n_v + p[1]] = true;
    }
    let mut moved = 0;
    let mut order: Vec<(f64, usize)> = Vec::with_capacity(target.values.len());
    if m > 0 && pairs.len() > 3 {
        for k in 0..current.len() {
            let orig = current[k];
            if mandatory.contains(&orig) {
                continue;
            }
            let e_orig = f.total;
            f.remove(orig);
            taken[orig[0] * n_v + orig[1]] = false;
            order.clear();
            order.extend(
                f.err
                    .iter()
                    .enumerate()
                    .filter(|&(t, &e)| e > 0.0 && !taken[t])
                    .map(|(t, &e)| (e, t)),
            );
            let mm = m.min(order.len());
            if mm > 0 {
                order.select_nth_unstable_by(mm - 1, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                order[..mm].sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            }
            let mut best = (e_orig, orig);
            for &(_, t) in &order[..mm] {
                let cand = [t / n_v, t % n_v];
                f.insert(cand)?;
                if f.total < best.0 * (1.0 - 1e-12) {
                    best = (f.total, cand);
                }
                f.remove(cand);
            }
            f.insert(best.1)?;
            taken[best.1[0] * n_v + best.1[1]] = true;
            if best.1 != orig {
                moved += 1;
                current[k] = best.1;
            }
        }
    }
    let error_after = linear_error(&current, target)?;
    if error_after > error_before {
        // Only co-circular ties can get here; keep the unrefined plan.
        return Ok(Refinement {
            pairs: pairs.to_vec(),
            error_before,
            error_after: error_before,
            moved: 0,
        });
    }
    current.sort_unstable();
    Ok(Refinement {
        pairs: current,
        error_before,
        error_after,
        moved,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::border_samples;

    #[test]
    fn refinement_moves_samples_towards_a_peak_and_never_increases_the_error() {
        let n = 41;
        let target = AbrdfImage::from_fn(n, n, |l, v| {
            let d2 = (l as f64 - 20.0).powi(2) + (v as f64 - 23.0).powi(2);
            0.1 + 10.0 * (-d2 / 6.0).exp()
        });
        let border = border_samples(n, n, 40);
        let mandatory: BTreeSet<[usize; 2]> = border.iter().copied().collect();
        let mut pairs = border.clone();
        for l in (4..n - 1).step_by(8) {
            for v in (4..n - 1).step_by(8) {
                pairs.push([l, v]);
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        let r = robinson_ren(&pairs, &mandatory, &target, 10).unwrap();
        assert!(
            r.error_after < 0.5 * r.error_before,
            "{} → {}",
            r.error_before,
            r.error_after
        );
        assert!(r.moved > 0);
        assert_eq!(r.pairs.len(), pairs.len());
        for b in &border {
            assert!(r.pairs.contains(b), "mandatory samples stay");
        }
        // A fresh evaluation agrees with the incremental bookkeeping.
        assert!((linear_error(&r.pairs, &target).unwrap() - r.error_after).abs() < 1e-9 * r.error_before);
    }
}
