//! The voxel cantilever of `../shared/peers/README.md` (problem 1), solved matrix-free with
//! multigrid PCG; prints and optionally writes the peer script's JSON fields.
//!
//! ```sh
//! cargo run --release -p fem --example cantilever -- --nx 64 --ny 64 --nz 64 [--tol 1e-6] [--json out.json]
//! ```

use fem::{Material, Preconditioner, SolveOptions, VoxelModel, solve};
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    let i = args.iter().position(|a| a == name)?;
    Some(
        args.get(i + 1)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| {
                eprintln!("{name} needs a value");
                std::process::exit(2)
            }),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!(
            "cantilever --nx NX --ny NY --nz NZ [--tol T] [--jacobi|--plain] [--json FILE] [--vtk FILE]\n\
                  Beam along x (1 mm voxels), x = 0 clamped, 1 N in -z spread over x = NX (peers/README.md)."
        );
        return;
    }
    let (nx, ny, nz): (usize, usize, usize) = (
        arg(&args, "--nx").unwrap_or(32),
        arg(&args, "--ny").unwrap_or(32),
        arg(&args, "--nz").unwrap_or(32),
    );
    if nx == 0 || ny == 0 || nz == 0 {
        eprintln!("error: --nx, --ny and --nz must be at least 1");
        std::process::exit(2);
    }
    let tol: f64 = arg(&args, "--tol").unwrap_or(1e-6);
    let pre = if args.iter().any(|a| a == "--jacobi") {
        Preconditioner::Jacobi
    } else if args.iter().any(|a| a == "--plain") {
        Preconditioner::Identity
    } else {
        Preconditioner::Multigrid
    };

    let t = Instant::now();
    let m = VoxelModel::peer_cantilever([nx, ny, nz], Material::new("peer", 1000.0, 0.3));
    let assembly = t.elapsed().as_secs_f64();
    let sol = solve(
        &m,
        &SolveOptions {
            tol,
            preconditioner: pre,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(1)
    });
    let tip = m.mean_end_deflection(&sol.u);
    let dofs = 3 * nx * (ny + 1) * (nz + 1);
    let out = format!(
        "{{\n  \"problem\": \"cantilever_hex8\", \"solver\": \"trabecula matrix-free PCG + geometric multigrid\",\n  \"nx\": {nx}, \"ny\": {ny}, \"nz\": {nz}, \"dofs\": {dofs}, \"tol\": {tol:e},\n  \"assembly_time_s\": {assembly:.4}, \"setup_time_s\": {:.4}, \"solve_time_s\": {:.4},\n  \"iterations\": {}, \"rel_residual\": {:.3e}, \"levels\": {},\n  \"tip_deflection\": {:.10e}, \"compliance\": {:.10e},\n  \"threads\": {}, \"peak_rss_mb\": {:.1}\n}}",
        sol.stats.setup_s,
        sol.stats.solve_s,
        sol.stats.iterations,
        sol.stats.rel_residual,
        sol.stats.levels,
        tip,
        sol.compliance,
        rayon::current_num_threads(),
        geom::process::peak_rss_mb()
    );
    println!("{out}");
    if let Some(p) = arg::<String>(&args, "--json") {
        std::fs::write(&p, out + "\n").expect("write --json");
    }
    if let Some(p) = arg::<String>(&args, "--vtk") {
        sol.write_vtk(&m, p.as_ref()).expect("write --vtk");
    }
}
