//! Slice archive bytes (a zip of slice images) → slice values.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::Write;

fuzz_target!(|data: &[u8]| {
    let mut f = tempfile::Builder::new().suffix(".zip").tempfile().unwrap();
    f.write_all(data).unwrap();
    let _ = btfio::slices::read_slice_archive(f.path());
});
