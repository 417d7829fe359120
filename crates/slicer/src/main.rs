//! `slicer`: a mesh in, a printable slice stack out. All flags are defined in `cli.rs`.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = slicer::Args::parse();
    // Ctrl-C or a kill: the run stops at its next window and removes what it staged (the
    // previous outputs stay as they were); a second signal removes it at once and exits.
    let _ = ctrlc::set_handler(|| {
        if slicer::cancelled() {
            slicer::remove_partials();
            eprintln!("interrupted: nothing was written");
            std::process::exit(130);
        }
        slicer::cancel();
    });
    match slicer::run(&args) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(slicer::SliceError::Interrupted) => {
            eprintln!("interrupted: nothing was written");
            std::process::ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
