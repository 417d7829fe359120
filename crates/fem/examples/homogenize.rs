//! Homogenizes a periodic voxel cell (1 mm voxels) stored as raw bytes, x fastest, then y,
//! then z; 0 = void (E·1e-9), anything else = solid.
//!
//! ```sh
//! cargo run --release -p fem --example homogenize -- --raw cell.u8 --dims 24 24 24 [--E 1] [--nu 0.3] [--json out.json]
//! ```

use fem::homogenize;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let fail = |m: &str| -> ! {
        eprintln!(
            "error: {m}\nusage: homogenize --raw FILE --dims NX NY NZ [--E E] [--nu NU] [--tol T] [--json FILE]"
        );
        std::process::exit(2)
    };
    let val = |name: &str| {
        args.iter().position(|a| a == name).map(|i| {
            args.get(i + 1)
                .cloned()
                .unwrap_or_else(|| fail(&format!("{name} needs a value")))
        })
    };
    let num = |name: &str, d: f64| {
        val(name).map_or(d, |v| {
            v.parse()
                .unwrap_or_else(|_| fail(&format!("{name}: not a number: {v}")))
        })
    };
    let raw = val("--raw").unwrap_or_else(|| fail("--raw is required"));
    let i = args
        .iter()
        .position(|a| a == "--dims")
        .unwrap_or_else(|| fail("--dims is required"));
    let dims: Vec<usize> = args
        .iter()
        .skip(i + 1)
        .take(3)
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| fail("--dims needs three whole numbers"))
        })
        .collect();
    if dims.len() != 3 || dims.contains(&0) {
        fail("--dims needs three positive whole numbers");
    }
    let dims = [dims[0], dims[1], dims[2]];
    let (e, nu, tol) = (num("--E", 1.0), num("--nu", 0.3), num("--tol", 1e-8));
    let bytes = std::fs::read(&raw).unwrap_or_else(|err| fail(&format!("{raw}: {err}")));
    let n: usize = dims.iter().product();
    if bytes.len() != n {
        fail(&format!(
            "{raw} has {} bytes, --dims {dims:?} needs {n}",
            bytes.len()
        ));
    }
    let solid: Vec<bool> = bytes.iter().map(|&b| b != 0).collect();
    let mat: Vec<u8> = solid.iter().map(|&s| s as u8).collect();
    let t = std::time::Instant::now();
    let h = homogenize(dims, 1.0, &mat, &[(e * 1e-9, nu), (e, nu)], &solid, tol)
        .unwrap_or_else(|err| fail(&err.to_string()));
    let rows: Vec<String> =
        h.c.iter()
            .map(|r| {
                format!(
                    "[{}]",
                    r.iter()
                        .map(|x| format!("{x:.10e}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
            .collect();
    let out = format!(
        "{{\n  \"dims\": {dims:?}, \"E\": {e}, \"nu\": {nu},\n  \"C\": [\n    {}\n  ],\n  \"E_iso\": {:.10e}, \"nu_iso\": {:.10}, \"isotropy_error\": {:.6e}, \"volume_fraction\": {:.6},\n  \"iterations\": {:?}, \"time_s\": {:.3}\n}}",
        rows.join(",\n    "),
        h.e_iso,
        h.nu_iso,
        h.isotropy_error,
        h.volume_fraction,
        h.iterations,
        t.elapsed().as_secs_f64()
    );
    println!("{out}");
    if let Some(p) = val("--json") {
        std::fs::write(&p, out + "\n").unwrap_or_else(|err| fail(&format!("{p}: {err}")));
    }
}
