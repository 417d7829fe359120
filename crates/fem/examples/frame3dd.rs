//! Reads a Frame3DD input file and prints node displacements and reactions per static load
//! case in Frame3DD's `.out` table layout and units.
//!
//! ```sh
//! cargo run --release -p fem --example frame3dd -- ../shared/reference/frame3dd/exA.3dd
//! ```

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: frame3dd FILE.3dd");
        std::process::exit(2)
    };
    let run = || -> Result<String, String> {
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
        let f = fem::frame3dd::Frame3dd::parse(&text).map_err(|e| format!("{path}: {e}"))?;
        let r = f.solve().map_err(|e| format!("{path}: {e}"))?;
        Ok(f.report(&r))
    };
    match run() {
        Ok(s) => print!("{s}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1)
        }
    }
}
