//! `slicer`: a mesh in, a printable slice stack out. All flags are defined in `cli.rs`.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = slicer::Args::parse();
    // Ctrl-C or a kill: the staged outputs go, the previous outputs stay as they were.
    let _ = ctrlc::set_handler(|| {
        slicer::remove_partials();
        eprintln!("interrupted: nothing was written");
        std::process::exit(130);
    });
    match slicer::run(&args) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
