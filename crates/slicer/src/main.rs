//! `slicer`: a mesh in, a printable slice stack out (`slicer MODEL [options]`), a shard of it
//! (`--slices A..B`), or a sharded run's later steps (`slicer decide`, `slicer finish`,
//! `slicer merge`). All flags are defined in `cli.rs`.

use clap::Parser;

fn main() -> std::process::ExitCode {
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
    let argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let sub = |name: &str| {
        std::iter::once(std::ffi::OsString::from(format!("slicer {name}")))
            .chain(argv[2..].iter().cloned())
    };
    let step = argv.get(1).and_then(|a| a.to_str());
    let done = if step == Some("merge") {
        slicer::merge(&slicer::MergeArgs::parse_from(sub("merge"))).map(|_| ())
    } else if step == Some("decide") {
        slicer::decide(&slicer::DecideArgs::parse_from(sub("decide"))).map(|_| ())
    } else if step == Some("finish") {
        slicer::finish(&slicer::FinishArgs::parse_from(sub("finish"))).map(|_| ())
    } else {
        let args = slicer::Args::parse();
        if args.slices.is_some() || args.shard.is_some() {
            slicer::run_shard(&args).map(|_| ())
        } else {
            // `run` writes the mesh too, after the slices (its size checked before them).
            if args.no_slices {
                slicer::export_mesh(&args).map(|_| ())
            } else {
                slicer::run(&args).map(|_| ())
            }
        }
    };
    match done {
        Ok(()) => std::process::ExitCode::SUCCESS,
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
