//! Reads a Frame3DD input file and prints node displacements and reactions per static load
//! case in Frame3DD's `.out` table layout and units.
//!
//! ```sh
//! cargo run --release -p fem --example frame3dd -- ../shared/reference/frame3dd/exA.3dd [--json out.json] [--frame3dd-member-loads]
//! ```
//! `--frame3dd-member-loads` turns member loads into fixed-end forces the way Frame3DD
//! 20140514 does where it departs from statics (see `Frame3dd::frame3dd_member_loads`), to
//! reproduce its numbers exactly.
//! `--json` writes every case's displacements and reactions at full precision, keyed by node
//! number as `../shared/peers/frame3dd_peer.py` writes them.

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: frame3dd FILE.3dd");
        std::process::exit(2)
    };
    let json = std::env::args().skip_while(|a| a != "--json").nth(1);
    let run = || -> Result<String, String> {
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
        let mut f = fem::frame3dd::Frame3dd::parse(&text).map_err(|e| format!("{path}: {e}"))?;
        f.frame3dd_member_loads = std::env::args().any(|a| a == "--frame3dd-member-loads");
        let r = f.solve().map_err(|e| format!("{path}: {e}"))?;
        if let Some(j) = &json {
            let cases: Vec<serde_json::Value> = r
                .iter()
                .map(|c| {
                    let d: serde_json::Map<String, serde_json::Value> = c
                        .displacements
                        .iter()
                        .enumerate()
                        .map(|(n, v)| ((n + 1).to_string(), serde_json::json!(v)))
                        .collect();
                    let re: serde_json::Map<String, serde_json::Value> = c
                        .reactions
                        .iter()
                        .map(|(n, v)| ((n + 1).to_string(), serde_json::json!(v)))
                        .collect();
                    serde_json::json!({ "displacements": d, "reactions": re })
                })
                .collect();
            std::fs::write(
                j,
                serde_json::to_string_pretty(&serde_json::json!({ "cases": cases })).unwrap(),
            )
            .map_err(|e| format!("{j}: {e}"))?;
        }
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
