//! Plan JSON → parse, validate, compile the operator it describes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(plan) = planner::SamplingPlan::from_json(text) else { return };
    let Ok(layout) = plan.validate() else { return };
    let _ = plan.compile_operator(
        &layout,
        planner::Interpolation::Linear,
        planner::OutsideHull::Nearest,
        planner::ValueClamp::SampleRange,
    );
});
