//! The painted surface field extended into the volume: **harmonic interpolation**, saved as
//! the `foam::field` grid that `slicer --foam-field` reads (the one format; no second one).
//!
//! Why harmonic: the painted values are Dirichlet data on the surface and the inside solves
//! Laplace's equation Δu = 0, so (maximum principle) the volume never asks for a stiffness
//! outside what was painted — every value stays printable when the paint is — it is smooth
//! everywhere inside, and a field linear in space (which is harmonic) is reproduced exactly.
//! Diffusion to a steady state is the same equation solved more slowly; distance-weighted
//! averaging of the surface values is neither exact for linear fields nor free of the
//! flattening ("bull's eyes") near its data.
//!
//! Discretisation: the cell centres of a regular grid covering the part (cell-centred, as
//! `foam::field` stores them); a centre is inside when `geom::grid::voxelize` says so. Each
//! inside centre takes the 7-point Laplacian, except that along an axis whose neighbour lies
//! outside, the neighbour is replaced by the point where that grid edge crosses the surface,
//! at its fraction θ of the spacing, with the value the painted vertices interpolate there
//! (Shortley–Weller). That stencil is exact for linear (and quadratic) functions, so painted
//! values linear in space give the linear field on every inside centre, up to the solver's
//! tolerance. The system is solved by successive over-relaxation. Outside centres (which the
//! grid's trilinear read blends in near the surface) take the value at their closest surface
//! point.

use foam::field::ModulusGrid;
use geom::bvh::MeshBvh;
use geom::glam::{IVec3, Vec3};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why no grid came out.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExtendError {
    /// One value per vertex is needed.
    #[error("{values} painted values for {vertices} vertices")]
    Values {
        /// Values given.
        values: usize,
        /// Vertices of the mesh.
        vertices: usize,
    },
    /// The spacing is not a positive number or gives too many cells.
    #[error(
        "a grid spacing of {0} mm is not usable for this part (0 < spacing, at most 8 M cells)"
    )]
    Spacing(f32),
    /// No cell centre lies inside the part.
    #[error("no grid cell centre lies inside the part: use a finer spacing")]
    Empty,
    /// Cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// Options of the extension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtendOptions {
    /// The grid's cell, mm. Default value: 1.
    pub spacing_mm: f32,
    /// Stop when no value moves by more than this in a sweep (relative to the data's
    /// span). Default value: 1e-7.
    pub tolerance: f32,
    /// At most this many sweeps. Default value: 20 000.
    pub max_sweeps: usize,
}

impl Default for ExtendOptions {
    fn default() -> Self {
        ExtendOptions {
            spacing_mm: 1.0,
            tolerance: 1e-7,
            max_sweeps: 20_000,
        }
    }
}

/// The value the painted vertices interpolate at barycentric (u, v) of triangle `t`.
fn interpolate(mesh: &geom::Mesh, values: &[f32], t: usize, u: f32, v: f32) -> f32 {
    let [a, b, c] = mesh.triangles[t].map(|i| values[i as usize]);
    (1.0 - u - v) * a + u * b + v * c
}

/// Barycentric (u, v) of p (on or near triangle t's plane).
fn barycentric(mesh: &geom::Mesh, t: usize, p: Vec3) -> (f32, f32) {
    let [a, b, c] = mesh.corners(t);
    let (e1, e2, w) = (b - a, c - a, p - a);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (w1, w2) = (w.dot(e1), w.dot(e2));
    let det = d11 * d22 - d12 * d12;
    if det.abs() < 1e-20 {
        return (0.0, 0.0);
    }
    ((d22 * w1 - d12 * w2) / det, (d11 * w2 - d12 * w1) / det)
}

/// Harmonic extension of the per-vertex `values` of `bvh`'s mesh into the cell-centred grid
/// covering the part (one cell of margin). `cancel` stops it between sweeps.
pub fn extend(
    bvh: &MeshBvh,
    values: &[f32],
    opts: &ExtendOptions,
    cancel: &AtomicBool,
) -> Result<ModulusGrid, ExtendError> {
    let mesh = bvh.mesh();
    if values.len() != mesh.positions.len() {
        return Err(ExtendError::Values {
            values: values.len(),
            vertices: mesh.positions.len(),
        });
    }
    let h = opts.spacing_mm;
    let b = mesh.bounds();
    let size = b.size();
    if !(h > 0.0 && h.is_finite()) {
        return Err(ExtendError::Spacing(h));
    }
    let n = |s: f32| (s / h).ceil() as usize + 3;
    let dims = [n(size.x), n(size.y), n(size.z)];
    let cells = dims.iter().product::<usize>();
    if cells > 8_000_000 {
        return Err(ExtendError::Spacing(h));
    }
    let corner = b.min - Vec3::splat(h);
    let centre0 = corner + Vec3::splat(0.5 * h);
    let inside = geom::grid::voxelize(bvh, centre0, h, dims).data;
    let [nx, ny, nz] = dims;
    let idx = |c: IVec3| (c.z as usize * ny + c.y as usize) * nx + c.x as usize;
    let in_grid =
        |c: IVec3| c.min_element() >= 0 && c.x < nx as i32 && c.y < ny as i32 && c.z < nz as i32;
    let centre = |c: IVec3| centre0 + c.as_vec3() * h;

    // Triangles binned by the cells their boxes meet.
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); cells];
    for t in 0..mesh.triangles.len() {
        let p = mesh.corners(t);
        let lo = p[0].min(p[1]).min(p[2]);
        let hi = p[0].max(p[1]).max(p[2]);
        let cell = |q: Vec3| {
            ((q - corner) / h).floor().as_ivec3().clamp(
                IVec3::ZERO,
                IVec3::new(nx as i32 - 1, ny as i32 - 1, nz as i32 - 1),
            )
        };
        let (c0, c1) = (cell(lo), cell(hi));
        for z in c0.z..=c1.z {
            for y in c0.y..=c1.y {
                for x in c0.x..=c1.x {
                    bins[idx(IVec3::new(x, y, z))].push(t as u32);
                }
            }
        }
    }
    let closest_value = |p: Vec3| -> f32 {
        match bvh.closest(p, f32::INFINITY) {
            Some(c) => {
                let (u, v) = barycentric(mesh, c.triangle as usize, c.point);
                interpolate(mesh, values, c.triangle as usize, u, v)
            }
            None => values.first().copied().unwrap_or(0.0),
        }
    };

    // The stencil of every inside centre: per axis (θ−, θ+) and the neighbours (cell index,
    // or a fixed surface value).
    #[derive(Clone, Copy)]
    enum Nb {
        Cell(usize),
        Fixed(f32),
    }
    struct Row {
        cell: usize,
        nb: [(f32, Nb); 6],
    }
    let dirs = [
        IVec3::X,
        IVec3::NEG_X,
        IVec3::Y,
        IVec3::NEG_Y,
        IVec3::Z,
        IVec3::NEG_Z,
    ];
    let mut rows = Vec::new();
    for z in 0..nz as i32 {
        for y in 0..ny as i32 {
            for x in 0..nx as i32 {
                let c = IVec3::new(x, y, z);
                let i = idx(c);
                if !inside[i] {
                    continue;
                }
                let nb = dirs.map(|d| {
                    let m = c + d;
                    if in_grid(m) && inside[idx(m)] {
                        return (1.0, Nb::Cell(idx(m)));
                    }
                    // The first surface crossing on the edge from c to m.
                    let (o, dir) = (centre(c), d.as_vec3() * h);
                    let mut best: Option<(f32, f32)> = None;
                    let mut look = |cell: usize| {
                        for &t in &bins[cell] {
                            if let Some((s, u, v)) =
                                crate::pick::ray_triangle(o, dir, mesh.corners(t as usize))
                                && (0.0..=1.0).contains(&s)
                                && best.is_none_or(|(bs, _)| s < bs)
                            {
                                best = Some((s, interpolate(mesh, values, t as usize, u, v)));
                            }
                        }
                    };
                    look(i);
                    if in_grid(m) {
                        look(idx(m));
                    }
                    match best {
                        Some((s, val)) => (s.max(1e-3), Nb::Fixed(val)),
                        None => (1.0, Nb::Fixed(closest_value(centre(m)))),
                    }
                });
                rows.push(Row { cell: i, nb });
            }
        }
    }
    if rows.is_empty() {
        return Err(ExtendError::Empty);
    }

    // Initial guess: the mean of the boundary data; then SOR.
    let fixed: Vec<f32> = rows
        .iter()
        .flat_map(|r| r.nb.iter())
        .filter_map(|(_, n)| match n {
            Nb::Fixed(v) => Some(*v),
            Nb::Cell(_) => None,
        })
        .collect();
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let mean = if fixed.is_empty() {
        0.5 * (lo + hi)
    } else {
        (fixed.iter().map(|&v| v as f64).sum::<f64>() / fixed.len() as f64) as f32
    };
    let mut u = vec![mean; cells];
    let longest = dims.iter().copied().max().unwrap_or(1) as f64;
    let omega = (2.0 / (1.0 + (std::f64::consts::PI / longest).sin())) as f32;
    let tol = opts.tolerance * (hi - lo).abs().max(lo.abs()).max(1e-12);
    // Per row: weights a±/(θ±) of the Shortley–Weller Laplacian along each axis.
    let coef: Vec<([f32; 6], f32)> = rows
        .iter()
        .map(|r| {
            let mut w = [0.0f32; 6];
            for a in 0..3 {
                let (tp, tm) = (r.nb[2 * a].0, r.nb[2 * a + 1].0);
                let s = 2.0 / (tp + tm);
                w[2 * a] = s / tp;
                w[2 * a + 1] = s / tm;
            }
            (w, w.iter().sum())
        })
        .collect();
    for sweep in 0..opts.max_sweeps {
        if sweep % 64 == 0 && cancel.load(Ordering::Relaxed) {
            return Err(ExtendError::Cancelled);
        }
        let mut change = 0.0f32;
        for (r, (w, sum)) in rows.iter().zip(&coef) {
            let mut acc = 0.0f32;
            for k in 0..6 {
                let v = match r.nb[k].1 {
                    Nb::Cell(j) => u[j],
                    Nb::Fixed(v) => v,
                };
                acc += w[k] * v;
            }
            let gs = acc / sum;
            let new = u[r.cell] + omega * (gs - u[r.cell]);
            change = change.max((new - u[r.cell]).abs());
            u[r.cell] = new;
        }
        if change <= tol {
            break;
        }
    }
    // Outside centres: the value of their closest surface point.
    for z in 0..nz as i32 {
        for y in 0..ny as i32 {
            for x in 0..nx as i32 {
                let c = IVec3::new(x, y, z);
                if !inside[idx(c)] {
                    u[idx(c)] = closest_value(centre(c));
                }
            }
        }
    }
    // Keep the grid within the painted span (SOR's overshoot before convergence).
    for v in &mut u {
        *v = v.clamp(lo, hi);
    }
    Ok(ModulusGrid {
        dims,
        origin: corner,
        spacing: Vec3::splat(h),
        values: u,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_bvh() -> MeshBvh {
        let mut m = geom::Mesh::cube(12.0);
        for p in &mut m.positions {
            *p += Vec3::new(-3.0, 1.0, 0.5);
        }
        MeshBvh::new(m)
    }

    #[test]
    fn the_extension_reproduces_a_field_linear_in_space() {
        let bvh = cube_bvh();
        let f = |p: Vec3| 0.05 + 0.002 * p.x - 0.001 * p.y + 0.0015 * p.z;
        let values: Vec<f32> = bvh.mesh().positions.iter().map(|&p| f(p)).collect();
        let opts = ExtendOptions {
            spacing_mm: 0.7,
            ..ExtendOptions::default()
        };
        let g = extend(&bvh, &values, &opts, &AtomicBool::new(false)).expect("extends");
        let mut checked = 0;
        let mut worst = 0.0f32;
        for k in 0..g.dims[2] {
            for j in 0..g.dims[1] {
                for i in 0..g.dims[0] {
                    let p = g.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * g.spacing;
                    if bvh.inside(p) {
                        let v = g.values[(k * g.dims[1] + j) * g.dims[0] + i];
                        worst = worst.max((v - f(p)).abs());
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 3000, "{checked} inside cells");
        // The field spans 0.05 ± 0.03: exact up to f32 rounding and the solver's tolerance.
        assert!(worst < 2e-5, "worst error {worst}");
    }

    #[test]
    fn a_painted_spot_stays_within_the_painted_values() {
        let bvh = cube_bvh();
        let values: Vec<f32> = bvh
            .mesh()
            .positions
            .iter()
            .enumerate()
            .map(|(i, _)| if i == 0 { 0.2 } else { 0.01 })
            .collect();
        let g = extend(
            &bvh,
            &values,
            &ExtendOptions::default(),
            &AtomicBool::new(false),
        )
        .expect("extends");
        let (lo, hi) = g.range();
        assert!(lo >= 0.01 - 1e-7 && hi <= 0.2 + 1e-7, "{lo}–{hi}");
        assert!(hi > 0.05, "the spot reaches inside: {hi}");
    }

    #[test]
    fn bad_inputs_are_refused_not_panicked_on() {
        let bvh = cube_bvh();
        let cancel = AtomicBool::new(false);
        let v = vec![0.1; bvh.mesh().positions.len()];
        assert!(matches!(
            extend(&bvh, &v[1..], &ExtendOptions::default(), &cancel),
            Err(ExtendError::Values { .. })
        ));
        for s in [0.0, -1.0, f32::NAN, 1e-3] {
            let o = ExtendOptions {
                spacing_mm: s,
                ..ExtendOptions::default()
            };
            assert!(matches!(
                extend(&bvh, &v, &o, &cancel),
                Err(ExtendError::Spacing(_))
            ));
        }
        let c = AtomicBool::new(true);
        assert_eq!(
            extend(&bvh, &v, &ExtendOptions::default(), &c),
            Err(ExtendError::Cancelled)
        );
    }
}
