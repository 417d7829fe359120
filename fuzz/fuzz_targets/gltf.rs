//! A gltf file's bytes read as `slicer` reads a model (`trabecula_fuzz::read_mesh`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    trabecula_fuzz::read_mesh(data, geom::io::Format::Gltf, "fuzz.gltf");
});
