//! The TPMS field: uniform-period volume fractions against the reference integrals, the
//! kernel's parameter block as the WGSL declares it, and the kernel's values those of the CPU
//! twin (on lavapipe in CI; REQUIRE_GPU=1 makes a missing device a failure).

use geom::assert_wgsl_layout;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;
use geom::infill::GpuField;
use tpms::field::{Design, Form, Hole, SHADER, Surface, TpmsField, TpmsParams};

/// The reference (copied from `../shared/reference/tpms_numeric.json`; see tests/data/README.md).
fn reference() -> serde_json::Value {
    let text = include_str!("data/tpms_numeric.json");
    serde_json::from_str(text).unwrap()
}

fn unit_field(surface: Surface, form: Form) -> TpmsField {
    let d = Design::uniform(Vec3::ZERO, Vec3::ONE, 1.0, 0.2);
    let sdf = Grid3::filled(Vec3::ZERO, 1.0, [2, 2, 2], -1.0f32);
    TpmsField::new(surface, &d, form, &sdf)
}

/// The share of the unit cell where the field is negative: midpoints of an n³ grid shifted by
/// an irrational offset (so the grid does not align with the surface's symmetry planes).
fn fraction(f: &TpmsField, n: usize) -> f64 {
    use rayon::prelude::*;
    let off = [
        std::f32::consts::FRAC_1_PI,
        std::f32::consts::FRAC_1_SQRT_2,
        std::f32::consts::PI - 3.0,
    ];
    let inside: usize = (0..n * n)
        .into_par_iter()
        .map(|r| {
            let (j, k) = (r % n, r / n);
            let y = (j as f32 + off[1]) / n as f32;
            let z = (k as f32 + off[2]) / n as f32;
            (0..n)
                .filter(|&i| f.eval(Vec3::new((i as f32 + off[0]) / n as f32, y, z)) < 0.0)
                .count()
        })
        .sum();
    inside as f64 / (n * n * n) as f64
}

/// Schwarz P at a uniform period: the volume fractions of {F > t} and of the sheet |F| < t are
/// the reference integrals within 0.5 % for every tabulated level with a fraction above 1 %.
#[test]
fn uniform_schwarz_p_volume_fractions_match_the_reference_integrals() {
    let r = reference();
    for (key, form) in [("P_solid_gt_t", false), ("P_sheet_abs_lt_t", true)] {
        let table = r[key].as_object().unwrap();
        let mut checked = 0;
        for (t, want) in table {
            let (t, want): (f32, f64) = (t.parse().unwrap(), want.as_f64().unwrap());
            if want < 0.01 {
                continue;
            }
            let f = unit_field(
                Surface::SchwarzP,
                if form {
                    Form::Sheet { level: t }
                } else {
                    Form::Solid { level: t }
                },
            );
            let got = fraction(&f, 100);
            assert!(
                (got - want).abs() <= 0.005 * want,
                "{key} t = {t}: {got} vs {want}"
            );
            checked += 1;
        }
        assert!(checked >= 14, "{key}: {checked} levels");
    }
}

/// The gyroid's fractions against the reference's 320³ grid counts, within 0.5 %.
#[test]
fn uniform_gyroid_volume_fractions_match_the_reference_grid_counts() {
    let r = reference();
    let table = r["G_solid_gt_t_grid320"].as_object().unwrap();
    for (t, want) in table {
        let (t, want): (f32, f64) = (t.parse().unwrap(), want.as_f64().unwrap());
        if want < 0.05 {
            continue;
        }
        let got = fraction(&unit_field(Surface::Gyroid, Form::Solid { level: t }), 100);
        assert!(
            (got - want).abs() <= 0.005 * want,
            "gyroid t = {t}: {got} vs {want}"
        );
    }
}

#[test]
fn tpms_params_match_the_wgsl() {
    assert_wgsl_layout!(
        SHADER,
        "Params",
        TpmsParams {
            design_lo,
            design_h,
            design_dims,
            surface,
            sdf_lo,
            sdf_h,
            sdf_dims,
            form,
            level,
            shell,
            wall,
            count,
            holes
        }
    );
}

/// A graded design in a 20 mm box: period 6–14 mm, γ 0.6–1, width 1.5–3 mm.
fn graded(surface: Surface, form: Form) -> TpmsField {
    let dims = [6, 5, 7];
    let h = 4.0;
    let lo = Vec3::splat(-2.0);
    let period = Grid3::from_fn(lo, h, dims, |p: Vec3| 6.0 + 0.4 * (p.x + 2.0) + 0.1 * p.z);
    let n = period.data.len();
    let gamma = (0..n)
        .map(|i| 0.6 + 0.4 * ((i * 7) % 11) as f32 / 10.0)
        .collect();
    let width = (0..n)
        .map(|i| 1.5 + 1.5 * ((i * 5) % 13) as f32 / 12.0)
        .collect();
    let design = Design {
        period,
        gamma,
        width,
    };
    // The box's signed distance (negative inside), on its own grid.
    let sdf = Grid3::from_fn(Vec3::splat(-1.0), 0.5, [45, 45, 45], |p: Vec3| {
        let q = (p - Vec3::splat(10.0)).abs() - Vec3::splat(10.0);
        q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
    });
    // Two bores: one through the box's top face (an entry hole), one slanted (a vent).
    TpmsField::new(surface, &design, form, &sdf).with_holes(&[
        Hole {
            a: Vec3::new(10.0, 10.0, 21.0),
            b: Vec3::new(10.0, 10.0, 16.0),
            radius: 2.5,
        },
        Hole {
            a: Vec3::new(4.0, 15.0, 12.0),
            b: Vec3::new(-1.0, 17.0, 14.0),
            radius: 0.5,
        },
    ])
}

/// On 30 000 points through a graded design with two bores, for each surface and form, the
/// kernel gives the twin's values within float rounding, and the same sign wherever the value
/// is not within 1e-5 of zero (the infill decides those in f64 on the CPU).
#[test]
fn the_kernel_gives_the_cpu_twins_values() {
    let gpu = match geom::gpu::Gpu::get() {
        Ok(g) => g,
        Err(e) if std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") => {
            panic!("REQUIRE_GPU is set: {e}")
        }
        Err(e) => {
            eprintln!("note: {e}; the tpms kernel is not compared");
            return;
        }
    };
    let points: Vec<Vec3> = (0..30_000)
        .map(|k| {
            let (x, y, z) = (k % 30, k / 30 % 30, k / 900);
            Vec3::new(-1.0, -1.0, -1.0) + Vec3::new(x as f32, y as f32, z as f32) * (22.0 / 29.3)
        })
        .collect();
    for surface in [Surface::SchwarzP, Surface::Gyroid, Surface::Diamond] {
        for form in [
            Form::Solid { level: 0.3 },
            Form::Sheet { level: 0.4 },
            Form::Channel { shell_mm: 0.8 },
            Form::Print {
                shell_mm: 0.8,
                wall_mm: 0.8,
            },
        ] {
            let f = graded(surface, form);
            let on_gpu = f.eval_points_gpu(gpu, &points).unwrap();
            let (mut inside, mut differ) = (0, 0);
            for (p, g) in points.iter().zip(&on_gpu) {
                let c = f.eval(*p);
                assert!(
                    (c - g).abs() <= 1e-4 * c.abs().max(1.0),
                    "{surface:?} {form:?} {p}: CPU {c}, GPU {g}"
                );
                if c.abs() >= 1e-5 && (c < 0.0) != (*g < 0.0) {
                    differ += 1;
                }
                inside += (c < 0.0) as usize;
                let e = f.eval_precise(p.as_dvec3());
                assert!(
                    (e - c as f64).abs() <= 1e-4 * e.abs().max(1.0),
                    "{p}: f64 {e}"
                );
            }
            assert_eq!(differ, 0, "{surface:?} {form:?}: signs differ");
            assert!(
                inside > 1000 && inside < points.len() - 1000,
                "{surface:?} {form:?}: {inside} points inside"
            );
        }
    }
}
