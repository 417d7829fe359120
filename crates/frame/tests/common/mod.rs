//! What frame's tests share: the embedded models and the initial frame of spot.

use frame::initial::{FrameModel, InitialOptions, initial_frame};
use geom::bvh::MeshBvh;

/// The embedded model `name` (in `assets/`).
pub fn asset(name: &str) -> geom::Mesh {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(name);
    geom::io::load(&path, &geom::io::LoadOptions::default()).unwrap()
}

/// Spot, its initial frame of `sites` sites and the options it was made with.
#[allow(dead_code)]
pub fn spot_frame(sites: usize) -> (MeshBvh, FrameModel, InitialOptions) {
    let bvh = MeshBvh::new(asset("spot.obj"));
    let o = InitialOptions {
        sites,
        ..InitialOptions::default()
    };
    let (m, _) = initial_frame(&bvh, &o).unwrap();
    (bvh, m, o)
}
