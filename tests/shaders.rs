//! Every WGSL file in `shaders/` parses, validates, and is owned by exactly one crate.

#[test]
fn every_shader_parses_and_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let owned = [
        ("geom", geom::gpu::SHADERS),
        ("foam", foam::gpu::SHADERS),
        ("frame", frame::solid::SHADERS),
        ("octet", octet::solid::SHADERS),
        ("tpms", tpms::field::SHADERS),
        ("viewer", viewer::render::SHADERS),
    ];
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "wgsl") {
            let src = std::fs::read_to_string(&p).unwrap();
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("{}: {}", p.display(), e.emit_to_string(&src)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::all(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {e:?}", p.display()));
            // Every file is compiled into the binary too, by the crate that owns it.
            let name = p.file_name().unwrap().to_str().unwrap();
            let owners: Vec<&str> = owned
                .iter()
                .filter(|(_, list)| list.iter().any(|(n, s)| *n == name && *s == src))
                .map(|(c, _)| *c)
                .collect();
            assert_eq!(
                owners.len(),
                1,
                "{name} is listed by {owners:?}, not by one crate's SHADERS"
            );
            n += 1;
        }
    }
    assert_eq!(n, owned.iter().map(|(_, l)| l.len()).sum::<usize>());
}
