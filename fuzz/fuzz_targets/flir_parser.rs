//! cargo-fuzz target: any byte string through the FLIR/FFF and DJI parsers and, when a frame
//! parses, through the radiometric chain. Errors are fine; panics, hangs and huge allocations
//! are the bugs.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(f) = irfuse::io::flir::parse_flir_jpeg(data) {
        let p = irfuse::radiometry::RadiometricParams::from_camera(&f.camera);
        let _ = irfuse::radiometry::raw_to_celsius(&f.raw, &p);
        let _ = f.alignment_homography((f.raw.width, f.raw.height), (640, 480));
    }
    // The SEQ frame walker has its own header reads.
    let _ = irfuse::io::flir::parse_flir_frame(data, 1);
    let _ = irfuse::io::dji::parse_dji_rjpeg(data);
});
