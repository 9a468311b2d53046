//! Image bytes → the JPEG and EXR decoders (what folder archives hold).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = btfio::codec::decode_jpeg(data);
    let _ = btfio::codec::decode_exr(data);
});
