//! A modulus-field header and data file through `foam::field::ModulusGrid::load`: the
//! input's first byte splits it into the header (before) and the data (after).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&cut, rest)) = data.split_first() else {
        return;
    };
    let cut = (cut as usize).min(rest.len());
    let dir = std::env::temp_dir().join(format!("trabecula-fuzz-field-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let header = dir.join("field.json");
    let _ = std::fs::write(&header, &rest[..cut]);
    let _ = std::fs::write(dir.join("e.f32"), &rest[cut..]);
    let _ = foam::field::ModulusGrid::load(&header).map(|g| g.range());
});
