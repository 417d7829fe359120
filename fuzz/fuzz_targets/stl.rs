//! A mesh file's bytes through `geom::io::load_bytes` and `geom::validate`, as `slicer`
//! reads a model: any input must end in a mesh or an error, never a panic or a hang.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.stl");
    if let Ok(mut mesh) =
        geom::io::load_bytes(data, geom::io::Format::Stl, path, &Default::default())
    {
        let repair = geom::validate::ValidateOptions {
            repair: true,
            ..Default::default()
        };
        let _ = geom::validate::validate(&mut mesh, path, &repair);
    }
});
