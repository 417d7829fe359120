//! The slice preview is the slicer's own PNG: the viewer's job (built from its panel as the
//! command line builds its flags) and `slicer` run with the same flags write the same bytes,
//! and the preview reads those bytes back unchanged.

mod common;

use common::{TempDir, repo};
use geom::bvh::MeshBvh;
use std::sync::Arc;
use viewer::job::{FoamSettings, Outputs, PaintedInput, run_job};
use viewer::panel::{FoamPanel, MethodPanel};

#[test]
fn the_preview_is_the_slicers_png_byte_for_byte() {
    let dir = TempDir::new("preview");
    let model = repo("assets/spot.obj");
    let (mesh, _) = geom::validate::load_valid(&model, &Default::default(), &Default::default())
        .expect("spot loads");
    let map = viewer::colormap::ColourMap::foam();
    let mut painting = viewer::paint::Painting::new(&mesh, 0.01, (map.lo, map.hi));
    let c = mesh.bounds().center();
    let surface = mesh
        .positions
        .iter()
        .copied()
        .min_by(|a, b| a.distance(c).total_cmp(&b.distance(c)))
        .expect("vertices");
    painting.dab(
        &mesh.positions,
        surface,
        &viewer::paint::Brush {
            radius_mm: 10.0,
            value: 0.1,
            ..Default::default()
        },
    );
    let panel = FoamPanel {
        settings: FoamSettings {
            pixel_size: 0.5,
            layer_height: 2.0,
            supersample: 2,
            ..FoamSettings::default()
        },
    };
    let painted = PaintedInput {
        bvh: Arc::new(MeshBvh::new(mesh)),
        values: painting.values.clone(),
    };
    let out = Outputs {
        dir: dir.join("viewer"),
        ..Outputs::default()
    };
    let spec = panel.job(&model, Some(painted), &dir.0, &out);
    let done = run_job(spec, &slicer::Control::default(), &|_| {}).expect("the job runs");
    assert!(done.field.is_some(), "the painted field was written");
    let n = done.summary.manifest.slices;
    assert!(n > 10, "{n} slices");

    // The same flags on the command line, into another directory.
    let mut argv = done.argv.clone();
    let o = argv.iter().position(|a| a == "-o").expect("-o");
    argv[o + 1] = dir.join("cli").into_os_string();
    common::slicer(&argv).expect("the slicer runs the same flags");
    for i in 0..n {
        let name = format!("slice_{i:05}.png");
        let cli = std::fs::read(dir.join("cli").join(&name)).expect("the CLI's slice");
        let shown = viewer::preview::load(&done.summary.output, i).expect("the preview's slice");
        assert_eq!(
            shown.png, cli,
            "{name}: the preview's bytes differ from the slicer's"
        );
        assert_eq!(
            shown.size,
            [
                done.summary.manifest.width_px,
                done.summary.manifest.height_px
            ]
        );
    }
}
