//! # viewer — paint elasticity fields and preview slices (egui/eframe)
//!
//! Not built yet: eframe is not even a dependency so far, to keep CI builds short until the
//! viewer's issue is taken. Running it says so and exits with an error.

fn main() -> std::process::ExitCode {
    eprintln!("viewer: not built yet (the egui viewer is planned; use `slicer` meanwhile)");
    std::process::ExitCode::FAILURE
}
