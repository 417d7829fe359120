//! `--script FILE`: actions the app performs one after another, as a user would (the
//! end-to-end test drives the real app with them). One action a line, `#` starts a comment:
//!
//! ```text
//! load PATH                      open a model (as the path box does)
//! orbit DYAW DPITCH              turn the camera, degrees
//! zoom FACTOR                    > 1 closer
//! brush KEY=VALUE...             radius=MM value=E/E_s strength=0..1 mode=add|set|smooth
//!                                falloff=constant|linear|smooth
//! stroke X0 Y0 X1 Y1 [STEPS]     drag the brush across the viewport (fractions, y down)
//! undo | redo
//! grading painted|constant|crust
//! set KEY VALUE                  a setting of the active panel: foam's modulus, crust,
//!                                crust_mm, cell, seed, skin, pixel_size, layer_height,
//!                                supersample, supports, field_spacing, extra; octet's and
//!                                tpms's (crate::methods, crate::loads)
//! method NAME                    the method's tab: foam, octet, tpms
//! pick X Y                       click the viewport (fractions, y down) to place the active
//!                                panel's load case region there (`set pick support|load`)
//! foam                           run the active method's job (waits for it)
//! slice Z                        show the slice nearest height Z, mm
//! view 3d|slice                  which view the central panel shows
//! clip x|y|z OFFSET | clip off   the clipping plane (cuts away what lies above OFFSET;
//!                                -x, -y, -z: what lies below it)
//! closeup [X Y Z] SIDE           the structure in a box (at the model's centre without X Y Z)
//! screenshot FILE                the window as a PNG (waits for it)
//! wait FRAMES
//! expect error TEXT              fail unless the window shows an error containing TEXT
//! expect model                   fail unless a model is open
//! expect no-error                fail if the window shows an error
//! dismiss                        clear the errors shown
//! quit
//! ```

use std::path::PathBuf;

/// One scripted action.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Open a model.
    Load(PathBuf),
    /// Turn the camera by (yaw, pitch) degrees.
    Orbit(f32, f32),
    /// Zoom by a factor.
    Zoom(f32),
    /// Brush settings, as (key, value) pairs.
    Brush(Vec<(String, String)>),
    /// A drag from (x0, y0) to (x1, y1) in viewport fractions, in `steps` dabs.
    Stroke([f32; 4], usize),
    /// Undo a stroke.
    Undo,
    /// Redo a stroke.
    Redo,
    /// The foam's grading: painted, constant or crust.
    Grading(String),
    /// A foam setting.
    Set(String, String),
    /// Run the job and wait for it.
    Foam,
    /// Show a method's tab.
    Method(String),
    /// Click the viewport at (x, y) fractions to pick a region.
    Pick(f32, f32),
    /// Show the slice nearest this height.
    Slice(f64),
    /// `3d` or `slice`.
    View(String),
    /// The clipping plane (axis and offset; an upper-case axis is flipped), or none.
    Clip(Option<(char, f32)>),
    /// A close-up box: centre (None: the model's) and side.
    Closeup(Option<[f32; 3]>, f32),
    /// Write the window to a PNG.
    Screenshot(PathBuf),
    /// Let frames pass.
    Wait(usize),
    /// Fail unless an error containing this text is shown.
    ExpectError(String),
    /// Fail unless a model is open.
    ExpectModel,
    /// Fail if an error is shown.
    ExpectNoError,
    /// Clear the errors shown.
    Dismiss,
    /// Close the app.
    Quit,
}

/// Parses a script; an error names the line.
pub fn parse(text: &str) -> Result<Vec<Action>, String> {
    let mut out = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |why: &str| format!("script line {}: {why}: `{line}`", n + 1);
        let w: Vec<&str> = line.split_whitespace().collect();
        let num = |s: &str| {
            s.parse::<f32>()
                .map_err(|_| err(&format!("`{s}` is not a number")))
        };
        let rest = |i: usize| w[i.min(w.len())..].join(" ");
        let a = match (w[0], w.len()) {
            ("load", n) if n >= 2 => Action::Load(PathBuf::from(rest(1))),
            ("orbit", 3) => Action::Orbit(num(w[1])?, num(w[2])?),
            ("zoom", 2) => Action::Zoom(num(w[1])?),
            ("brush", _) => Action::Brush(
                w[1..]
                    .iter()
                    .map(|kv| {
                        kv.split_once('=')
                            .map(|(k, v)| (k.to_string(), v.to_string()))
                            .ok_or_else(|| err("brush takes KEY=VALUE pairs"))
                    })
                    .collect::<Result<_, _>>()?,
            ),
            ("stroke", 5 | 6) => Action::Stroke(
                [num(w[1])?, num(w[2])?, num(w[3])?, num(w[4])?],
                match w.get(5) {
                    Some(s) => s.parse().map_err(|_| err("STEPS is a whole number"))?,
                    None => 16,
                },
            ),
            ("undo", 1) => Action::Undo,
            ("redo", 1) => Action::Redo,
            ("grading", 2) if ["painted", "constant", "crust"].contains(&w[1]) => {
                Action::Grading(w[1].into())
            }
            ("set", n) if n >= 2 => Action::Set(w[1].into(), rest(2)),
            ("foam", 1) => Action::Foam,
            ("method", 2) => Action::Method(w[1].into()),
            ("pick", 3) => Action::Pick(num(w[1])?, num(w[2])?),
            ("slice", 2) => Action::Slice(num(w[1])? as f64),
            ("view", 2) if ["3d", "slice"].contains(&w[1]) => Action::View(w[1].into()),
            ("clip", 2) if w[1] == "off" => Action::Clip(None),
            ("clip", 3) if ["x", "y", "z", "-x", "-y", "-z"].contains(&w[1]) => {
                // An upper-case axis: flipped (cuts away what lies below).
                let axis = w[1].trim_start_matches('-').chars().next().unwrap_or('z');
                let axis = if w[1].starts_with('-') {
                    axis.to_ascii_uppercase()
                } else {
                    axis
                };
                Action::Clip(Some((axis, num(w[2])?)))
            }
            ("closeup", 2) => Action::Closeup(None, num(w[1])?),
            ("closeup", 5) => {
                Action::Closeup(Some([num(w[1])?, num(w[2])?, num(w[3])?]), num(w[4])?)
            }
            ("screenshot", n) if n >= 2 => Action::Screenshot(PathBuf::from(rest(1))),
            ("wait", 2) => Action::Wait(w[1].parse().map_err(|_| err("FRAMES is a whole number"))?),
            ("quit", 1) => Action::Quit,
            ("expect", n) if n >= 3 && w[1] == "error" => Action::ExpectError(rest(2)),
            ("expect", 2) if w[1] == "model" => Action::ExpectModel,
            ("expect", 2) if w[1] == "no-error" => Action::ExpectNoError,
            ("dismiss", 1) => Action::Dismiss,
            _ => return Err(err("unknown action or wrong number of arguments")),
        };
        out.push(a);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_script_parses_into_its_actions_and_bad_lines_are_named() {
        let s = "# a comment\nload /tmp/a b.obj\norbit 30 -10\nbrush radius=4 mode=add\n\
                 stroke 0.4 0.5 0.6 0.5\nclip z 10\ncloseup 12\nscreenshot out.png # shot\nquit\n";
        let a = parse(s).expect("parses");
        assert_eq!(a[0], Action::Load("/tmp/a b.obj".into()));
        assert_eq!(a[1], Action::Orbit(30.0, -10.0));
        assert_eq!(
            a[2],
            Action::Brush(vec![
                ("radius".into(), "4".into()),
                ("mode".into(), "add".into())
            ])
        );
        assert_eq!(a[3], Action::Stroke([0.4, 0.5, 0.6, 0.5], 16));
        assert_eq!(a[4], Action::Clip(Some(('z', 10.0))));
        assert_eq!(a[5], Action::Closeup(None, 12.0));
        assert_eq!(a[6], Action::Screenshot("out.png".into()));
        assert_eq!(a[7], Action::Quit);
        let e = parse("load x\norbit 1 two\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("two"), "{e}");
        assert!(parse("fly away").unwrap_err().contains("line 1"));
        assert_eq!(
            parse("method octet\npick 0.5 0.25\n").expect("parses"),
            [Action::Method("octet".into()), Action::Pick(0.5, 0.25)]
        );
        assert!(parse("pick 0.5").is_err());
    }
}
