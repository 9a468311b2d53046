//! UBO2014 `.btf` bytes → open → decode an image and a tile.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::Write;

fuzz_target!(|data: &[u8]| {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(data).unwrap();
    if let Ok(a) = btfio::BtfArchive::open(f.path(), None) {
        let _ = a.read_image(0, 0);
        let (w, h) = a.image_size();
        let rect = btfio::Rect { x: 0, y: 0, width: w.min(4), height: h.min(4) };
        let _ = a.read_tile(&[(0, 0)], rect);
    }
});
