//! Zip archive bytes (UBO2003 naming, JPEG or EXR entries) → open → read
//! the first image present and a tile of it.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::Write;

fuzz_target!(|data: &[u8]| {
    let mut f = tempfile::Builder::new().suffix(".zip").tempfile().unwrap();
    f.write_all(data).unwrap();
    if let Ok(a) = btfio::BtfArchive::open(f.path(), None) {
        let n = a.layout().len();
        if let Some((l, v)) = (0..n * n).map(|p| (p / n, p % n)).find(|&(l, v)| a.has_pair(l, v)) {
            let _ = a.read_image(l, v);
            let (w, h) = a.image_size();
            let rect = btfio::Rect { x: 0, y: 0, width: w.min(3), height: h.min(3) };
            let _ = a.read_tile(&[(l, v)], rect);
        }
    }
});
