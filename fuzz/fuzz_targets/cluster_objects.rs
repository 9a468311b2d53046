//! What the cluster reads back from object storage: tile inputs, tile EXRs,
//! manifests and basis files (a corrupt or hostile store must give errors,
//! not crashes).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let rect = btfio::Rect { x: 0, y: 0, width: 2, height: 2 };
    let _ = btfstore::tile_input::decode(data, "k", rect, 3);
    let _ = btfstore::tile_output::decode(data, "k", 2, 2, 4);
    let _ = btfstore::JobManifest::from_json(data, "k");
    if let Ok(b) = planner::basis::Basis::from_bytes(data) {
        let _ = b.truncated(3).to_bytes();
    }
});
