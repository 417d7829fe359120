//! `slicer`: a mesh in, a printable slice stack out. All flags are defined in `cli.rs`.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = slicer::Args::parse();
    match slicer::run(&args) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
