//! The Prusa SL1/SL1S archive, read back as its readers read it: PrusaSlicer's importer
//! (its inverse raster transform, reimplemented here from its source), the firmware's
//! config keys, UVtools' keys. Sources are PrusaSlicer at 69c8e56 and the SLA firmware
//! (prusa3d sla-fw, as in Jajasek/sla-fw at e8ac8dc); file names below are theirs.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trabecula-sl1-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A prism over a polygon (counter-clockwise, star-shaped from its first vertex), from z0
/// up h mm, saved as STL.
fn prism(path: &Path, poly: &[(f32, f32)], z0: f32, h: f32) {
    let n = poly.len() as u32;
    let mut positions = Vec::new();
    for z in [z0, z0 + h] {
        positions.extend(poly.iter().map(|&(x, y)| geom::glam::Vec3::new(x, y, z)));
    }
    let mut triangles = Vec::new();
    for k in 1..n - 1 {
        triangles.push([0, k + 1, k]); // bottom, facing down
        triangles.push([n, n + k, n + k + 1]); // top
    }
    for k in 0..n {
        let k1 = (k + 1) % n;
        triangles.push([k, k1, n + k1]);
        triangles.push([k, n + k1, n + k]);
    }
    geom::io::save(
        &geom::Mesh {
            positions,
            triangles,
        },
        path,
    )
    .unwrap();
}

/// What an archive holds: its two ini files and its layer PNGs in name order.
struct Archive {
    config: HashMap<String, String>,
    profile: HashMap<String, String>,
    layers: Vec<(String, image::DynamicImage)>,
}

fn read_archive(path: &Path) -> Archive {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    let mut text = |name: &str| {
        let mut s = String::new();
        zip.by_name(name).unwrap().read_to_string(&mut s).unwrap();
        s.lines()
            .filter_map(|l| l.split_once(" = "))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect::<HashMap<_, _>>()
    };
    let (config, profile) = (text("config.ini"), text("prusaslicer.ini"));
    let mut names: Vec<String> = zip
        .file_names()
        .filter(|n| n.ends_with(".png") && !n.contains("thumbnail"))
        .map(String::from)
        .collect();
    names.sort();
    let layers = names
        .into_iter()
        .map(|n| {
            let mut b = Vec::new();
            zip.by_name(&n).unwrap().read_to_end(&mut b).unwrap();
            (n, image::load_from_memory(&b).unwrap())
        })
        .collect();
    Archive {
        config,
        profile,
        layers,
    }
}

fn num(m: &HashMap<String, String>, k: &str) -> f64 {
    m.get(k)
        .unwrap_or_else(|| panic!("{k} missing"))
        .parse()
        .unwrap_or_else(|_| panic!("{k} = {:?} is not a number", m[k]))
}

/// Slices `model` (solid) to `<dir>/part.sl1` for `printer`; returns the archive's path.
fn slice(dir: &Path, model: &Path, printer: &str, layer_height: &str) -> PathBuf {
    let sl1 = dir.join(format!("part.{printer}"));
    let args = slicer::Args::from_args([
        model.to_str().unwrap(),
        "--infill",
        "solid",
        "--layer-height",
        layer_height,
        "--supersample",
        "2",
        "--sl1",
        sl1.to_str().unwrap(),
        "--printer",
        printer,
        "-q",
        "-o",
        dir.join("s").to_str().unwrap(),
    ])
    .unwrap();
    slicer::run(&args).unwrap();
    sl1
}

/// PrusaSlicer's reading of a layer PNG (src/libslic3r/Format/SL1.cpp): `get_raster_params`
/// takes px_w = display_width / (display_pixels_x − 1), px_h = display_height /
/// (display_pixels_y − 1), the trafo `RasterBase::Trafo{orientation, {mirror_x, mirror_y}}`
/// (RasterBase.hpp: mirror_x = portrait ? !mirror_x : mirror_x, mirror_y = !mirror_y,
/// flipXY = portrait), width/height = display_width/height; `rings_to_expolygons` puts a
/// contour point at (column · px_w, row · px_h); `invert_raster_trafo` swaps width and height
/// if flipXY, then y → height − y if mirror_y, x → width − x if mirror_x, then swaps x and y
/// if flipXY. Here every lit pixel is read at its centre: (x, y) mm in PrusaSlicer's bed
/// coordinates, and the pixel's grey (its importer's iso-value is 128).
fn prusaslicer_points(
    profile: &HashMap<String, String>,
    img: &image::GrayImage,
) -> Vec<(f64, f64, u8)> {
    let (dw, dh) = (
        num(profile, "display_width"),
        num(profile, "display_height"),
    );
    let (px, py) = (
        num(profile, "display_pixels_x"),
        num(profile, "display_pixels_y"),
    );
    let portrait = profile["display_orientation"] == "portrait";
    let (mx, my) = (
        profile["display_mirror_x"] == "1",
        profile["display_mirror_y"] == "1",
    );
    let (px_w, px_h) = (dw / (px - 1.0), dh / (py - 1.0));
    let (flip, mirror_x, mirror_y) = (portrait, if portrait { !mx } else { mx }, !my);
    let (mut width, mut height) = (dw, dh);
    if flip {
        std::mem::swap(&mut width, &mut height);
    }
    img.enumerate_pixels()
        .filter(|(_, _, p)| p.0[0] > 0)
        .map(|(c, r, p)| {
            let (mut x, mut y) = ((c as f64 + 0.5) * px_w, (r as f64 + 0.5) * px_h);
            if mirror_y {
                y = height - y;
            }
            if mirror_x {
                x = width - x;
            }
            if flip {
                std::mem::swap(&mut x, &mut y);
            }
            (x, y, p.0[0])
        })
        .collect()
}

/// The extent of lit points along one coordinate, to a fraction of a pixel: the points
/// projected onto that axis, each position's brightest grey counted as its share of a
/// pixel step (an axis-aligned edge pixel's grey is its coverage).
fn extent(points: impl Iterator<Item = (f64, u8)>) -> f64 {
    let mut best: std::collections::BTreeMap<i64, u8> = Default::default();
    for (v, g) in points {
        let k = (v * 1e6).round() as i64;
        let e = best.entry(k).or_insert(0);
        *e = (*e).max(g);
    }
    let keys: Vec<i64> = best.keys().copied().collect();
    let step = keys.windows(2).map(|w| w[1] - w[0]).min().unwrap() as f64 * 1e-6;
    best.values().map(|&g| g as f64 / 255.0).sum::<f64>() * step
}

/// An L (20 × 12 mm, arms 4 mm wide, the long arm along +x at low y, the short along +y at
/// low x) comes back from PrusaSlicer's importer as the same L — not its mirror image — at
/// its size within a pixel, centred on the display, for both printers.
#[test]
fn an_l_reads_back_in_prusaslicer_as_itself() {
    let out = tmp("l");
    let model = out.join("l.stl");
    let l = [
        (0., 0.),
        (20., 0.),
        (20., 4.),
        (4., 4.),
        (4., 12.),
        (0., 12.),
    ];
    let l: Vec<(f32, f32)> = l.iter().map(|&(x, y)| (x + 30.0, y - 7.0)).collect();
    prism(&model, &l, 5.0, 3.0);
    for (printer, png, pixel, model_name) in [
        ("sl1", (1440, 2560), 0.04725, "SL1"),
        ("sl1s", (1620, 2560), 0.05, "SL1S"),
    ] {
        let a = read_archive(&slice(&out, &model, printer, "1"));
        assert_eq!(a.config["printerModel"], model_name);
        assert_eq!(a.profile["printer_model"], model_name);
        assert_eq!(a.layers.len(), 3, "{printer}");
        let (name, img) = &a.layers[1];
        assert!(name.starts_with(&a.config["jobDir"]), "{name}");
        // The firmware shows only 8-bit grey images of the panel's size
        // (slafw/hardware/exposure_screen.py `show`: apparent_size_px, mode "L").
        assert_eq!(img.color(), image::ColorType::L8, "{printer}");
        let img = img.to_luma8();
        assert_eq!((img.width(), img.height()), png, "{printer}");
        // The pixel is the firmware's (SL1 pixel_size_nm 47250, SL1S 50000).
        assert!(
            (num(&a.profile, "display_width") / num(&a.profile, "display_pixels_x") - pixel).abs()
                < 1e-12
        );
        let lit = prusaslicer_points(&a.profile, &img);
        let (sx, sy) = (
            extent(lit.iter().map(|p| (p.0, p.2))),
            extent(lit.iter().map(|p| (p.1, p.2))),
        );
        assert!(
            (sx - 20.0).abs() <= pixel && (sy - 12.0).abs() <= pixel,
            "{printer}: {sx} × {sy}"
        );
        // What PrusaSlicer's contour (iso-value 128) encloses: the centres of those pixels.
        let pts: Vec<(f64, f64)> = lit
            .iter()
            .filter(|p| p.2 >= 128)
            .map(|p| (p.0, p.1))
            .collect();
        let (x0, x1) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let (dw, dh) = (
            num(&a.profile, "display_width"),
            num(&a.profile, "display_height"),
        );
        assert!(
            (cx - dw / 2.0).abs() < 2.0 * pixel && (cy - dh / 2.0).abs() < 2.0 * pixel,
            "{printer}: centre {cx}, {cy}"
        );
        // Handedness: filled at (2, 10) and (16, 2) from the corner, empty at (16, 10); a
        // mirror in x or y, or a half turn, fills (16, 10) (and a quarter turn or a
        // transposition would have made it 12 × 20).
        let filled = |x: f64, y: f64| {
            pts.iter()
                .any(|p| (p.0 - x0 - x).abs() < pixel && (p.1 - y0 - y).abs() < pixel)
        };
        assert!(
            filled(2.0, 10.0) && filled(16.0, 2.0),
            "{printer}: arms missing"
        );
        assert!(!filled(16.0, 10.0), "{printer}: the L came back mirrored");
        // Its area: 112 mm².
        let area = pts.len() as f64 * pixel * pixel;
        assert!(
            (area - 112.0).abs() < 0.02 * 112.0,
            "{printer}: area {area}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Per-layer time besides the exposure, s, as PrusaSlicer estimates it for Prusa printers
/// (src/libslic3r/SLAPrintSteps.cpp `merge_slices_and_eval_stats`, `layer_peel_move_time`,
/// `count_move_time` with delay 0.121 s, tilt factor 0.1, tiltHeight 4959, tower factor 20000,
/// 250000 nm a tower µstep), worked by hand from the materials' profiles
/// (resources/profiles/PrusaResearchSLA.ini `*sl1_fast*`, `*sl1s_fast*`); a tilt move of L
/// µsteps at rate v takes (⌊L / (0.121 v) + 0.1⌋ + 1) · 121 ms. SL1, below area_fill: 20 +
/// 121 (0 steps down at layer400) + 2 + 20 + 2904 (4959 at layer1750) + 2 + 20 + 968 (4559 at
/// move5120) + 2 + 20 + 1089 (400 at layer400) + 2 = 5170 ms of tilt, 121 + 20 of tower, 124
/// ms: 5.435 s; above: 3388 ms for 4959 at layer1500 and a delay before exposure of 1 s:
/// 6.919 s. SL1S below: 121 (layer1750) + 726 (4959 at move8000) + 605 (4359 at move8000) +
/// 363 (600 at layer1750) + 88 of changes and sleeps + 141 + 124 = 2.168 s; above: 2904 for
/// 4959 at layer1750, + 1 s: 5.346 s.
const OVERHEAD: [(&str, f64, f64); 2] = [("sl1", 5.435, 6.919), ("sl1s", 2.168, 5.346)];

/// PrusaSlicer's print time: Σ overhead + max(exp, initial − i (initial − exp) / (fade + 1)),
/// the below profile for the first fade + 3 layers (`first_slow_layers`) and small layers.
fn print_time(
    n: usize,
    slow: impl Fn(usize) -> bool,
    (below, above): (f64, f64),
    exp: f64,
    first: f64,
    fade: usize,
) -> f64 {
    (0..n)
        .map(|i| {
            let o = if i >= fade + 3 && slow(i) {
                above
            } else {
                below
            };
            o + exp.max(first - i as f64 * (first - exp) / (fade as f64 + 1.0))
        })
        .sum()
}

/// The keys each reader needs, with the values it would compute: a slab over most of the
/// display has every layer slow (area above area_fill = 35 % of the display), the print time
/// counts the initial exposure and the fade, the material is the slab's volume.
#[test]
fn the_keys_are_what_the_readers_compute() {
    let out = tmp("keys");
    let model = out.join("slab.stl");
    // 100 × 60 mm: 73 % of the SL1's display, 58 % of the SL1S's; 16 layers of 0.25 mm.
    prism(
        &model,
        &[(0., 0.), (100., 0.), (100., 60.), (0., 60.)],
        0.0,
        4.0,
    );
    for (printer, below, above) in OVERHEAD {
        let a = read_archive(&slice(&out, &model, printer, "0.25"));
        let (c, p) = (&a.config, &a.profile);
        // The firmware's config.ini (slafw/configs/project.py) and PrusaSlicer's
        // fill_iniconf keys; UVtools (UVtools.Core/FileFormats/SL1File.cs) reads the same.
        for k in [
            "action",
            "expTime",
            "expTimeFirst",
            "expUserProfile",
            "fileCreationTimestamp",
            "hollow",
            "jobDir",
            "layerHeight",
            "materialName",
            "numFade",
            "numFast",
            "numSlow",
            "printProfile",
            "printTime",
            "printerModel",
            "printerProfile",
            "printerVariant",
            "prusaSlicerVersion",
            "usedMaterial",
        ] {
            assert!(c.contains_key(k), "{printer}: config.ini lacks {k}");
        }
        // PrusaSlicer's importer: get_raster_params (SL1.cpp) and get_slice_params
        // (SLAArchiveReader.cpp) throw "Invalid SL1 / SL1S file" without these.
        for k in [
            "display_pixels_x",
            "display_pixels_y",
            "display_width",
            "display_height",
            "display_mirror_x",
            "display_mirror_y",
            "display_orientation",
            "layer_height",
            "initial_layer_height",
            "printer_technology",
            "printer_model",
        ] {
            assert!(p.contains_key(k), "{printer}: prusaslicer.ini lacks {k}");
        }
        assert_eq!(p["display_orientation"], "portrait");
        assert_eq!(p["display_mirror_x"], "1");
        assert_eq!(p["printer_technology"], "SLA");
        assert_eq!(num(p, "initial_layer_height"), 0.25);
        assert_eq!(num(p, "layer_height"), 0.25);
        assert_eq!(num(c, "layerHeight"), 0.25);
        assert_eq!(
            c["printerModel"],
            if printer == "sl1" { "SL1" } else { "SL1S" }
        );
        // The firmware: fileCreationTimestamp as '%Y-%m-%d at %H:%M:%S %Z'.
        assert!(
            c["fileCreationTimestamp"].contains(" at ")
                && c["fileCreationTimestamp"].ends_with(" UTC")
        );
        // numFade within the firmware's 2–200 (configs/project.py) and PrusaSlicer's 3–20
        // (PrintConfig.cpp faded_layers), the same as faded_layers.
        let fade = num(c, "numFade") as usize;
        assert!((3..=20).contains(&fade), "numFade {fade}");
        assert_eq!(num(p, "faded_layers") as usize, fade);
        // UVtools takes numSlow + numFast as the layer count; all 16 are slow.
        assert_eq!(a.layers.len(), 16);
        assert_eq!(
            (num(c, "numSlow"), num(c, "numFast")),
            (16.0, 0.0),
            "{printer}"
        );
        let (exp, first) = (num(c, "expTime"), num(c, "expTimeFirst"));
        assert_eq!(
            (num(p, "exposure_time"), num(p, "initial_exposure_time")),
            (exp, first)
        );
        assert!(first > exp);
        let want = print_time(16, |_| true, (below, above), exp, first, fade);
        let got = num(c, "printTime");
        assert!(
            (got - want).abs() < 1e-3,
            "{printer}: printTime {got}, want {want}"
        );
        // More than the layers' plain exposures: the initial exposure and the fade count.
        assert!(got > 16.0 * (exp + below) + (first - exp));
        // usedMaterial: Σ area × layer height, ml = 100 × 60 × 4 mm³.
        let ml = num(c, "usedMaterial");
        assert!(
            (ml - 24.0).abs() < 0.002 * 24.0,
            "{printer}: usedMaterial {ml}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// A small part: every layer fast, and the print time still has the initial exposure and
/// the fade; numFade stays in range however few the layers.
#[test]
fn a_small_part_is_fast_and_keeps_its_fade() {
    let out = tmp("small");
    let model = out.join("square.stl");
    prism(
        &model,
        &[(0., 0.), (10., 0.), (10., 10.), (0., 10.)],
        0.0,
        1.0,
    );
    let a = read_archive(&slice(&out, &model, "sl1", "0.5"));
    let c = &a.config;
    assert_eq!(a.layers.len(), 2);
    assert_eq!((num(c, "numSlow"), num(c, "numFast")), (0.0, 2.0));
    let fade = num(c, "numFade") as usize;
    assert!(
        fade >= 3,
        "numFade {fade} below PrusaSlicer's minimum (the firmware's is 2)"
    );
    let (exp, first) = (num(c, "expTime"), num(c, "expTimeFirst"));
    let want = print_time(
        2,
        |_| false,
        (OVERHEAD[0].1, OVERHEAD[0].2),
        exp,
        first,
        fade,
    );
    assert!(
        (num(c, "printTime") - want).abs() < 1e-3,
        "printTime {} vs {want}",
        c["printTime"]
    );
    // 100 mm³, to the coverage of 2 × 2 samples a pixel at its edges.
    assert!(
        (num(c, "usedMaterial") - 0.1).abs() < 0.01 * 0.1,
        "{}",
        c["usedMaterial"]
    );
    let _ = std::fs::remove_dir_all(&out);
}
