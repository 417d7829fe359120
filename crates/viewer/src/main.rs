//! `viewer [MODEL] [--script FILE] [--screenshot FILE]`: the desktop app (see the crate docs).
//! `--script` runs actions one after another ([`viewer::script`]); `--screenshot` writes the
//! window to a PNG once the model is shown, then quits.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

const USAGE: &str = "usage: viewer [MODEL] [--script FILE] [--screenshot FILE] [--size W,H]";

fn main() -> ExitCode {
    let mut opts = viewer::app::StartOptions::default();
    let mut size = [1280.0f32, 800.0];
    let mut args = std::env::args_os().skip(1);
    while let Some(a) = args.next() {
        let s = a.to_string_lossy().to_string();
        let mut value = |name: &str| match args.next() {
            Some(v) => Ok(v),
            None => Err(format!("{name} needs a value\n{USAGE}")),
        };
        let r: Result<(), String> = match s.as_str() {
            "-h" | "--help" => {
                println!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            "--script" => value("--script").and_then(|p| {
                let p = PathBuf::from(p);
                let text =
                    std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
                opts.script = viewer::script::parse(&text)?;
                Ok(())
            }),
            "--screenshot" => {
                value("--screenshot").map(|p| opts.screenshot = Some(PathBuf::from(p)))
            }
            "--size" => value("--size").and_then(|v| {
                let v = v.to_string_lossy().to_string();
                let parts: Vec<f32> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
                match parts[..] {
                    [w, h] if w >= 200.0 && h >= 200.0 => {
                        size = [w, h];
                        Ok(())
                    }
                    _ => Err(format!("--size W,H (pixels, at least 200): got {v}")),
                }
            }),
            _ if s.starts_with('-') => Err(format!("unknown option {s}\n{USAGE}")),
            _ => {
                opts.model = Some(PathBuf::from(a));
                Ok(())
            }
        };
        if let Err(e) = r {
            eprintln!("viewer: {e}");
            return ExitCode::FAILURE;
        }
    }
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size(size)
            .with_title("Trabecula viewer"),
        depth_buffer: viewer::render::DEPTH_BITS,
        ..Default::default()
    };
    let code = std::sync::Arc::new(std::sync::atomic::AtomicI32::new(0));
    let c = code.clone();
    let run = eframe::run_native(
        "Trabecula viewer",
        native,
        Box::new(move |cc| {
            let gpu = match cc.wgpu_render_state.as_ref() {
                Some(rs) => {
                    viewer::render::init(rs);
                    eprintln!(
                        "viewer: wgpu on {} ({:?})",
                        rs.adapter.get_info().name,
                        rs.adapter.get_info().backend
                    );
                    true
                }
                None => false,
            };
            let app = viewer::app::ViewerApp::new(opts, gpu);
            let _ = c.swap(0, Ordering::SeqCst);
            Ok(Box::new(ExitOnDrop { app, code: c }))
        }),
    );
    match run {
        Ok(()) => ExitCode::from(code.load(Ordering::SeqCst).clamp(0, 255) as u8),
        Err(e) => {
            eprintln!("viewer: could not open a window: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The app, handing its exit code (set by a script) to `main` when the window closes.
struct ExitOnDrop {
    app: viewer::app::ViewerApp,
    code: std::sync::Arc<std::sync::atomic::AtomicI32>,
}

impl eframe::App for ExitOnDrop {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.app.ui(ui, frame);
        self.code
            .store(self.app.exit_code.load(Ordering::SeqCst), Ordering::SeqCst);
    }
}
