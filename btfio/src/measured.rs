//! Measurements for adaptive planning (`planner::sampling::adaptive`): each
//! round's pairs are measured by the images of an archive that holds what a
//! rig has measured so far (any subset of pairs, UBO naming). A pair's
//! value is its image's mean luminance, as for slices. Shared by the CLI
//! (`btf plan --strategy adaptive --measured`) and the coordinator (a job
//! with planner `adaptive`).

use planner::{plan_adaptive, AdaptivePlan, Layout, PlannerConfig, SliceSet};

use crate::error::Result;
use crate::slices::mean_luminance;
use crate::source::PairImages;

/// An adaptive plan measured by `measured` (None: nothing measured yet, so
/// the plan is round 0): an archive of the images a rig has measured so
/// far, or the truth in memory for a simulated measurement. Planning stops
/// at the first round with a pair the source does not hold; an image that
/// does not decode is an error naming its entry.
pub fn plan_adaptive_measured<S: PairImages>(
    slices: &SliceSet,
    layout: &Layout,
    cfg: &PlannerConfig,
    measured: Option<&S>,
) -> Result<AdaptivePlan> {
    let mut failure = None;
    let mut measure = |pairs: &[[usize; 2]]| {
        Ok(pairs
            .iter()
            .map(|p| match measured {
                Some(a) if failure.is_none() && a.has_pair(p[0], p[1]) => match a.pair_image(p[0], p[1]) {
                    Ok(img) => Some(mean_luminance(&img)),
                    Err(e) => {
                        failure = Some(e);
                        None
                    }
                },
                _ => None,
            })
            .collect())
    };
    let planned = plan_adaptive(slices, layout, cfg, &mut measure);
    // A read failure stops planning at its round; it, not the plan, is the answer.
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(planned?)
}
