//! The job on its background thread, without a window: its progress reaches the slice count,
//! a cancelled job stops and writes nothing, and a value the slicer refuses comes back as the
//! slicer's message (which the app shows in its window).

mod common;

use common::{TempDir, repo};
use viewer::job::{FoamSettings, Grading, Job, Outputs};
use viewer::panel::{FoamPanel, MethodPanel};

fn panel(modulus: f64) -> FoamPanel {
    FoamPanel {
        settings: FoamSettings {
            grading: Grading::Constant,
            modulus,
            pixel_size: 0.5,
            layer_height: 1.0,
            supersample: 1,
            ..FoamSettings::default()
        },
    }
}

fn wait(job: &mut Job) -> Result<viewer::job::Finished, String> {
    loop {
        if let Some(r) = job.poll() {
            return r;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn the_job_reports_its_progress_up_to_every_slice() {
    let dir = TempDir::new("job-progress");
    let out = Outputs {
        dir: dir.join("slices"),
        ..Outputs::default()
    };
    let spec = panel(0.01).job(&repo("assets/cube20.stl"), None, &dir.0, &out);
    let mut job = Job::start(spec, || {});
    let done = wait(&mut job).expect("the job runs");
    let (stage, f) = job.progress();
    assert_eq!(stage, "done");
    assert_eq!(f, 1.0);
    assert_eq!(
        job.control.total.load(std::sync::atomic::Ordering::SeqCst),
        done.summary.manifest.slices
    );
    assert_eq!(done.e_range, (0.01, 0.01));
}

#[test]
fn a_cancelled_job_stops_and_writes_nothing() {
    let dir = TempDir::new("job-cancel");
    let out = Outputs {
        dir: dir.join("slices"),
        ..Outputs::default()
    };
    let spec = panel(0.01).job(&repo("assets/spot.obj"), None, &dir.0, &out);
    let control = slicer::Control::default();
    control
        .cancel
        .store(true, std::sync::atomic::Ordering::SeqCst);
    let r = viewer::job::run_job(spec, &control, &|_| {});
    let e = r.expect_err("cancelled");
    assert!(e.contains("interrupted"), "{e}");
    assert!(!out.dir.exists(), "a cancelled job wrote its slices");
}

#[test]
fn an_unprintable_value_comes_back_as_the_slicers_message() {
    let dir = TempDir::new("job-refused");
    let out = Outputs {
        dir: dir.join("slices"),
        ..Outputs::default()
    };
    let spec = panel(5.0).job(&repo("assets/cube20.stl"), None, &dir.0, &out);
    let mut job = Job::start(spec, || {});
    let e = wait(&mut job).expect_err("refused");
    assert!(
        e.contains("--foam-modulus") || e.contains("printable"),
        "{e}"
    );
    assert!(!out.dir.exists());
}

#[test]
fn the_export_writes_the_stack_the_sl1_archive_and_the_mesh() {
    let dir = TempDir::new("job-export");
    let out = Outputs {
        dir: dir.join("stack"),
        sl1: Some(dir.join("cube.sl1")),
        mesh: Some(dir.join("cube.stl")),
    };
    let spec = panel(0.01).job(&repo("assets/cube20.stl"), None, &dir.0, &out);
    let done = viewer::job::run_job(spec, &slicer::Control::default(), &|_| {}).expect("exports");
    assert!(out.dir.join("manifest.json").is_file());
    assert!(out.dir.join("slice_00000.png").is_file());
    let sl1 = std::fs::metadata(dir.join("cube.sl1")).expect("the SL1 archive");
    assert!(sl1.len() > 1000);
    let mesh = done.summary.mesh.expect("the mesh report");
    assert!(mesh.triangles > 100, "{mesh:?}");
    geom::io::load(&dir.join("cube.stl"), &Default::default()).expect("the mesh reads back");
}
