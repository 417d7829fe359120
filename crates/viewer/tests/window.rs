//! End to end, the real app in a window: under Xvfb (lavapipe in CI) the viewer binary runs a
//! `--script` of actions — open Spot, paint a stroke, run the foam, look at a slice and at a
//! close-up of the structure — and writes screenshots through egui's own screenshot command.
//! The test reads the PNGs: not blank, the painted colour of the colour map present along the
//! stroke (and absent before it), the slice's pixels, the close-up's structure.
//!
//! Without `xvfb-run` the test is skipped with a printed reason, unless `REQUIRE_GPU=1` (CI),
//! where it fails. `UPDATE_SCREENSHOTS=1` copies the pictures to `docs/` for the README.

mod common;

use common::{TempDir, data, repo};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// `xvfb-run`, or why the test cannot run (None: skip).
fn xvfb() -> Option<PathBuf> {
    let require = std::env::var("REQUIRE_GPU").is_ok_and(|v| v == "1");
    let found = std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join("xvfb-run"))
            .find(|f| f.is_file())
    });
    match found {
        Some(f) => Some(f),
        None if require => {
            panic!("REQUIRE_GPU=1 but xvfb-run is not installed (apt-get install xvfb xauth)")
        }
        None => {
            eprintln!("skipped: xvfb-run is not installed and REQUIRE_GPU is not set");
            None
        }
    }
}

/// Runs the viewer on `script` under Xvfb; panics with its output when it fails.
fn run_viewer(xvfb: &Path, dir: &TempDir, script: &str) -> String {
    let s = dir.join("script.txt");
    std::fs::write(&s, script).expect("script");
    let xdg = dir.join("xdg");
    std::fs::create_dir_all(&xdg).expect("xdg");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&xdg, std::fs::Permissions::from_mode(0o700));
    }
    let log = dir.join("log.txt");
    let logf = std::fs::File::create(&log).expect("log");
    let mut child = Command::new(xvfb)
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_viewer"))
        .arg("--script")
        .arg(&s)
        .env("XDG_RUNTIME_DIR", &xdg)
        .stdout(logf.try_clone().expect("log"))
        .stderr(logf)
        .spawn()
        .expect("xvfb-run starts");
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if t0.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "the viewer ran over 240 s:\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.success(), "the viewer failed ({status}):\n{out}");
    out
}

/// A screenshot and the 3D view's rectangle in it.
struct Shot {
    img: image::RgbaImage,
    view: Option<[u32; 4]>,
}

fn shot(p: &Path) -> Shot {
    let img = image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .into_rgba8();
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p.with_extension("json")).expect("sidecar"))
            .expect("sidecar JSON");
    let view = j["viewport_px"].as_array().map(|a| {
        let v: Vec<u32> = a.iter().map(|x| x.as_f64().unwrap_or(0.0) as u32).collect();
        [v[0], v[1], v[2].min(img.width()), v[3].min(img.height())]
    });
    Shot { img, view }
}

/// Is `px` the colour `c` under the shader's shading (c·s, s in 0.3..=1)?
fn shaded(px: [u8; 4], c: [u8; 3]) -> bool {
    let p = [px[0] as f32, px[1] as f32, px[2] as f32];
    let c = [c[0] as f32, c[1] as f32, c[2] as f32];
    let cc: f32 = c.iter().map(|x| x * x).sum();
    let s = (p[0] * c[0] + p[1] * c[1] + p[2] * c[2]) / cc.max(1.0);
    (0.3..=1.02).contains(&s) && (0..3).all(|k| (p[k] - s * c[k]).abs() <= 6.0)
}

/// Pixels of colour `c` (shaded) in the rectangle.
fn count(s: &Shot, r: [u32; 4], c: [u8; 3]) -> usize {
    let mut n = 0;
    for y in r[1]..r[3] {
        for x in r[0]..r[2] {
            if shaded(s.img.get_pixel(x, y).0, c) {
                n += 1;
            }
        }
    }
    n
}

/// Distinct colours in the image (not blank).
fn colours(s: &Shot) -> usize {
    let mut set = std::collections::HashSet::new();
    for p in s.img.pixels() {
        set.insert([p.0[0] >> 3, p.0[1] >> 3, p.0[2] >> 3]);
    }
    set.len()
}

fn update_docs(from: &Path, name: &str) {
    if std::env::var("UPDATE_SCREENSHOTS").is_ok_and(|v| v == "1") {
        let to = repo("docs").join(name);
        std::fs::copy(from, &to).expect("copy to docs/");
        eprintln!("wrote {}", to.display());
    }
}

#[test]
fn the_real_app_paints_runs_the_foam_and_shows_slices_and_structure() {
    let Some(xvfb) = xvfb() else { return };
    let dir = TempDir::new("window");
    let shots = |n: &str| dir.join(n).display().to_string();
    let script = format!(
        "load {spot}\nwait 5\nscreenshot {before}\n\
         brush radius=7 value=0.2 mode=set falloff=constant\n\
         stroke 0.3 0.5 0.7 0.5 16\nwait 5\nscreenshot {painted}\nexpect no-error\n\
         set pixel_size 0.4\nset layer_height 2\nset supersample 2\nfoam\nexpect no-error\n\
         slice 30\nwait 5\nscreenshot {slice}\n\
         view 3d\nclip -y 0\nwait 5\nscreenshot {cut}\nclip off\n\
         closeup 12\nexpect no-error\nwait 5\nscreenshot {closeup}\nquit\n",
        spot = repo("assets/spot.obj").display(),
        before = shots("before.png"),
        painted = shots("painted.png"),
        slice = shots("slice.png"),
        cut = shots("cut.png"),
        closeup = shots("closeup.png"),
    );
    let log = run_viewer(&xvfb, &dir, &script);
    eprintln!("{log}");
    let map = viewer::colormap::ColourMap::foam();
    let (base, paint) = (map.colour(0.01), map.colour(0.2));

    let before = shot(&dir.join("before.png"));
    let painted = shot(&dir.join("painted.png"));
    let v = painted.view.expect("the 3D view's rectangle");
    assert!(colours(&painted) > 50, "the painted screenshot is blank");
    // The stroke ran across the middle of the view: a band around its height.
    let (w, h) = (v[2] - v[0], v[3] - v[1]);
    let band = [
        v[0] + w * 3 / 10,
        v[1] + h * 2 / 5,
        v[0] + w * 7 / 10,
        v[1] + h * 3 / 5,
    ];
    let (p_before, p_after) = (count(&before, band, paint), count(&painted, band, paint));
    let b_after = count(&painted, v, base);
    eprintln!(
        "painted colour in the stroke's band: {p_before} px before, {p_after} after; base colour {b_after} px"
    );
    assert!(
        p_before < 20,
        "the painted colour is there before the stroke: {p_before} px"
    );
    assert!(
        p_after > 1500,
        "the stroke's colour is missing: {p_after} px"
    );
    assert!(
        b_after > 1500,
        "the unpainted model is missing: {b_after} px"
    );
    // Away from the band (top fifth of the view) there is no painted colour.
    let top = [v[0], v[1], v[2], v[1] + h / 5];
    assert!(count(&painted, top, paint) < 20, "paint outside the stroke");

    // The slice preview: the slicer's grey pixels (white beams on black) and the outline.
    let slice = shot(&dir.join("slice.png"));
    let sv = slice.view.expect("view");
    let (mut white, mut outline) = (0, 0);
    for y in sv[1]..sv[3] {
        for x in sv[0]..sv[2] {
            let [r, g, b, _] = slice.img.get_pixel(x, y).0;
            if r > 200 && r == g && g == b {
                white += 1;
            }
            if r > 220 && (90..=150).contains(&g) && b < 90 {
                outline += 1;
            }
        }
    }
    eprintln!("slice: {white} white px, {outline} outline px");
    assert!(
        white > 500,
        "the slice preview is not shown: {white} white px"
    );
    assert!(
        outline > 50,
        "the model's outline is not drawn: {outline} px"
    );

    // The cut: the cap's colour in the view.
    let cut = shot(&dir.join("cut.png"));
    let cap = count(&cut, cut.view.expect("view"), [70, 110, 160]);
    eprintln!("cut: {cap} px of the cap");
    assert!(cap > 1000, "the clipping plane's cap is missing: {cap} px");

    // The close-up: the structure's colour fills a good part of the view.
    let close = shot(&dir.join("closeup.png"));
    let cv = close.view.expect("view");
    let foam = count(&close, cv, [225, 190, 120]);
    eprintln!("close-up: {foam} px of structure");
    assert!(foam > 5000, "the close-up shows no structure: {foam} px");
    update_docs(&dir.join("painted.png"), "viewer_painted.png");
    update_docs(&dir.join("closeup.png"), "viewer_closeup.png");
    update_docs(&dir.join("slice.png"), "viewer_slice.png");
}

#[test]
fn a_malformed_model_or_an_unprintable_value_shows_an_error_and_leaves_the_app_usable() {
    let Some(xvfb) = xvfb() else { return };
    let dir = TempDir::new("broken");
    // Then octet on the cube: its face x = −10 held (a file), a load picked on the surface
    // under the view's centre, a coarse run (a few seconds).
    let wall = dir.join("wall.json");
    std::fs::write(
        &wall,
        r#"{ "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.7, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x", "y", "z"] }] }"#,
    )
    .expect("the load case");
    let script = format!(
        "load {open}\nexpect error the surface is open\nwait 3\nscreenshot {err}\n\
         load {junk}\nexpect error not a valid OBJ\nload /no/such/model.stl\nexpect error cannot read\n\
         dismiss\nexpect no-error\n\
         load {spot}\nexpect model\nexpect no-error\n\
         grading constant\nset pixel_size 0.5\nset layer_height 2\nset extra --foam-crust 5\nfoam\nexpect error printable range\ndismiss\n\
         stroke 0.4 0.5 0.6 0.5 8\nwait 5\nscreenshot {ok}\n\
         load {cube}\nmethod octet\nset loads {wall}\nset cell 4,8\nset pixel_size 0.5\n\
         set layer_height 1\nset supports none\nset pick load\nset pick_side 10\n\
         pick 0.5 0.5\nfoam\nexpect no-error\nwait 5\nscreenshot {octet}\nquit\n",
        cube = repo("assets/cube20.stl").display(),
        wall = wall.display(),
        octet = dir.join("octet.png").display(),
        open = data("cube_no_bottom.obj").display(),
        junk = data("not_a_mesh.obj").display(),
        spot = repo("assets/spot.obj").display(),
        err = dir.join("error.png").display(),
        ok = dir.join("usable.png").display(),
    );
    let log = run_viewer(&xvfb, &dir, &script);
    assert!(log.contains("the surface is open"), "{log}");
    let err = shot(&dir.join("error.png"));
    // The error bar's red text is on screen.
    let red = err
        .img
        .pixels()
        .filter(|p| p.0[0] > 200 && p.0[1] < 140 && p.0[2] < 130)
        .count();
    assert!(red > 100, "no error text shown: {red} red px");
    let ok = shot(&dir.join("usable.png"));
    assert!(colours(&ok) > 50, "the app is blank after the errors");
    let map = viewer::colormap::ColourMap::foam();
    let v = ok.view.expect("view");
    assert!(
        count(&ok, v, map.colour(0.01)) > 1500,
        "the model is not shown after the errors"
    );
    // The octet tab: the picked load's red box on the cube, the run without an error.
    let octet = shot(&dir.join("octet.png"));
    let red = count(
        &octet,
        octet.view.expect("view"),
        viewer::loads::LOAD_COLOUR,
    );
    eprintln!("octet: {red} px of the picked load's box");
    assert!(red > 500, "the picked load is not drawn: {red} px");
    assert!(
        log.contains("sliced:"),
        "the octet run did not finish: {log}"
    );
}
