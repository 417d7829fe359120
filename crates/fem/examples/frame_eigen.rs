//! Smallest positive eigenvalue of a free-floating beam frame written by
//! `../shared/peers/frame_eigsh.py --dump` (format `trabecula-peer-frame/1`): the six rigid
//! modes are built from the node positions and deflated, then shift-invert Lanczos on faer's
//! sparse Cholesky. JSON fields follow the peer's.
//!
//! ```sh
//! cargo run --release -p fem --example frame_eigen -- --load ../shared/peers/frames/frame_1000_seed0.json [--json out.json]
//! ```

use fem::beam::{BeamMaterial, Frame};
use fem::eigen::{EigenOptions, rigid_modes, smallest_positive};
use std::time::Instant;

fn fail(m: &str) -> ! {
    eprintln!("error: {m}\nusage: frame_eigen --load FRAME.json [--count K] [--json FILE]");
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let val = |name: &str| {
        args.iter().position(|a| a == name).map(|i| {
            args.get(i + 1)
                .cloned()
                .unwrap_or_else(|| fail(&format!("{name} needs a value")))
        })
    };
    let path = val("--load").unwrap_or_else(|| fail("--load is required"));
    let count: usize = val("--count").map_or(1, |v| {
        v.parse().unwrap_or_else(|_| fail("--count: not a number"))
    });
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| fail(&format!("{path}: {e}")));
    let v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| fail(&format!("{path}: {e}")));
    let num = |x: &serde_json::Value| {
        x.as_f64()
            .unwrap_or_else(|| fail(&format!("{path}: a number was expected")))
    };
    let list = |k: &str| {
        v[k].as_array()
            .unwrap_or_else(|| fail(&format!("{path}: no \"{k}\" list")))
    };
    let nodes: Vec<[f64; 3]> = list("nodes")
        .iter()
        .map(|p| {
            let p = p
                .as_array()
                .filter(|p| p.len() == 3)
                .unwrap_or_else(|| fail("a node needs 3 coordinates"));
            [num(&p[0]), num(&p[1]), num(&p[2])]
        })
        .collect();
    let radii: Vec<f64> = list("radii").iter().map(num).collect();
    let beams: Vec<(usize, usize, f64)> = list("beams")
        .iter()
        .zip(&radii)
        .map(|(b, &r)| {
            let b = b
                .as_array()
                .filter(|b| b.len() == 2)
                .unwrap_or_else(|| fail("a beam needs 2 node indices"));
            (num(&b[0]) as usize, num(&b[1]) as usize, r)
        })
        .collect();
    if beams.len() != list("beams").len() {
        fail(&format!(
            "{} radii for {} beams",
            radii.len(),
            list("beams").len()
        ));
    }
    let (e, nu) = (num(&v["E"]), num(&v["nu"]));
    let frame = Frame {
        nodes,
        beams,
        material: Some(BeamMaterial::isotropic(e, nu)),
    };

    let t = Instant::now();
    let k = frame.stiffness().unwrap_or_else(|e| fail(&e.to_string()));
    let assembly = t.elapsed().as_secs_f64();
    let rigid = rigid_modes(&frame.nodes, true);
    let r = smallest_positive(
        &k,
        &rigid,
        &EigenOptions {
            count,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| fail(&e.to_string()));
    println!("deflated rigid modes, qᵀKq: {:?}", r.rigid);
    println!(
        "smallest positive eigenvalue(s): {:?} after {} Lanczos steps",
        r.values, r.iterations
    );
    let mut eig = r.rigid.clone();
    eig.extend(&r.values);
    let rss = geom::process::peak_rss_mb();
    let out = serde_json::json!({
        "problem": "frame_eigsh", "solver": "trabecula shift-invert Lanczos + faer sparse Cholesky",
        "source": path, "nodes": frame.nodes.len(), "beams": frame.beams.len(), "dofs": frame.n_dofs(),
        "nnz": k.nnz(), "E": e, "nu": nu, "sigma": r.sigma,
        "assembly_time_s": assembly, "factor_time_s": r.factor_s, "lanczos_time_s": r.lanczos_s,
        "eigsh_time_s": r.factor_s + r.lanczos_s, "iterations": r.iterations,
        "eigenvalues": eig, "eig_residuals": r.residuals, "lambda_min_positive": r.values[0],
        "threads": rayon::current_num_threads(), "peak_rss_mb": rss,
    });
    let s = serde_json::to_string_pretty(&out).unwrap();
    println!("{s}");
    if let Some(p) = val("--json") {
        std::fs::write(&p, s + "\n").unwrap_or_else(|e| fail(&format!("{p}: {e}")));
    }
}
