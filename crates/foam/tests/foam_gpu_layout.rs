//! The Rust parameter blocks of foam's kernels match their WGSL structs (naga's reflection,
//! through geom's check), and foam owns its WGSL files.

use foam::gpu::{SHADER, SHADERS, SliceParams, TILES_SHADER, TilesParams};
use geom::assert_wgsl_layout;

#[test]
fn slice_params_match_the_wgsl() {
    assert_wgsl_layout!(
        SHADER,
        "Params",
        SliceParams {
            cell,
            radius,
            density,
            z,
            seed,
            nx,
            ny,
            max_seeds
        }
    );
}

#[test]
fn tiles_params_match_the_wgsl() {
    assert_wgsl_layout!(
        TILES_SHADER,
        "Params",
        TilesParams {
            ox,
            oy,
            sub,
            z,
            tau,
            s,
            n_tiles,
            wg_x,
            off_cands,
            off_edges,
            off_masks,
            pad
        }
    );
}

#[test]
fn foam_lists_its_own_shaders() {
    let names: Vec<&str> = SHADERS.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["foam.wgsl", "foam_tiles.wgsl"]);
    assert!(
        geom::gpu::SHADERS
            .iter()
            .all(|(n, _)| !n.starts_with("foam"))
    );
}
