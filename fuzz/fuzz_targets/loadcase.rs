//! A load case's text through `fem::loadcase::LoadCase::from_json`, then applied and solved
//! on a small voxel model, as the methods use it.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(lc) = fem::loadcase::LoadCase::from_json(text, "fuzz.json") {
        let mut m = fem::VoxelModel::solid([4, 4, 4], 2.0, fem::Material::pla());
        if lc.apply(&mut m).is_ok() {
            let _ = fem::solve(&m, &Default::default());
        }
    }
});
