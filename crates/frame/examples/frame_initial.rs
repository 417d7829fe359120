//! Times the initial frame's stages on a model: the constrained CVT and the cut Delaunay
//! (`initial_frame`), then the stiffness and its smallest positive eigenpair.
//!
//! `cargo run --release -p frame --example frame_initial -- assets/spot.obj 1000 5000`

use fem::beam::BeamMaterial;
use frame::initial::{InitialOptions, initial_frame};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let model = args.next().unwrap_or_else(|| "assets/spot.obj".into());
    let mesh = geom::io::load(
        std::path::Path::new(&model),
        &geom::io::LoadOptions::default(),
    )
    .expect("a closed mesh");
    let bvh = geom::bvh::MeshBvh::new(mesh);
    let sizes: Vec<usize> = args
        .map(|a| a.parse().expect("a number of sites"))
        .collect();
    for sites in if sizes.is_empty() { vec![1000] } else { sizes } {
        let o = InitialOptions {
            sites,
            ..InitialOptions::default()
        };
        let t = Instant::now();
        let (m, r) = initial_frame(&bvh, &o).expect("an initial frame");
        let init = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (lambda, _) =
            frame::stiffness::smallest_mode(&m, BeamMaterial::isotropic(2000.0, 0.35)).expect("λ");
        let eig = t.elapsed().as_secs_f64();
        println!(
            "{model}, {sites} sites ({} on the surface): {} nodes, {} beams ({} on the surface), {}/{} tetrahedra kept ({} unsound nodes dropped with {} tetrahedra; worst valence {}, spread {:.3}, tet quality {:.3}); CVT energy {:.3} → {:.3} mm²; initial frame {init:.2} s, λ*_min = {lambda:.4e} N/mm in {eig:.2} s",
            r.surface_sites,
            m.nodes.len(),
            m.beams.len(),
            m.beam_on_surface.iter().filter(|&&s| s).count(),
            r.tets_kept,
            r.tets,
            r.unsound_nodes,
            r.unsound_tets,
            r.worst_valence,
            r.worst_spread,
            r.worst_tet_quality,
            r.energy[0],
            r.energy.last().unwrap(),
        );
    }
}
