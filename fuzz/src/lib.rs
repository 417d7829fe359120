//! What the mesh targets share: a file's bytes read as the slicer reads a model.

/// `data` as a mesh file of `format` through `geom::io::load_bytes`, then
/// `geom::validate` with `--repair`: any input must end in a mesh or an error, never a panic
/// or a hang.
pub fn read_mesh(data: &[u8], format: geom::io::Format, name: &str) {
    let path = std::path::Path::new(name);
    if let Ok(mut mesh) = geom::io::load_bytes(data, format, path, &Default::default()) {
        let repair = geom::validate::ValidateOptions {
            repair: true,
            ..Default::default()
        };
        let _ = geom::validate::validate(&mut mesh, path, &repair);
    }
}
