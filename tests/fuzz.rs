//! Seeded mutation fuzzing of every loader the command line uses: OBJ, STL, 3MF and glTF/GLB
//! meshes (`geom::io::load_bytes`, then `geom::validate`, as `slicer` reads a model), the
//! load-case JSON (`fem::loadcase::LoadCase::from_json`, then applied and solved on a small
//! voxel model) and the foam's modulus-field files (`foam::field::ModulusGrid::load`).
//!
//! Each format gets [`mutants`] mutants (250 by default; `TRABECULA_FUZZ_MUTANTS=N` for a
//! longer run) of a few valid inputs, by seeded byte- and token-level mutations, and for the
//! containers also structure-aware ones (the 3MF's model part re-zipped, the GLB's JSON
//! chunk re-framed with correct lengths, so the mutation reaches the readers behind them).
//! Each mutant must end within [`TIME_BOUND`] without a panic (a reader's panic contained by
//! `load_bytes` counts as one), and no allocation may take the process past [`MAX_BYTES`]:
//! the global allocator here refuses it, which aborts the test binary naming the mutant.
//! A failing mutant is written to `target/fuzz-failures/` to reproduce it.
//!
//! `fuzz/` holds a `cargo fuzz` target per loader for coverage-guided runs (README,
//! Development).

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// The most this test process may hold at once: 2 GiB (the valid inputs need a few MB; a
/// declared count trusted for an allocation asks for far more).
const MAX_BYTES: usize = 2 << 30;
/// The longest a mutant may take (the valid inputs take milliseconds).
const TIME_BOUND: Duration = Duration::from_secs(20);

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// The mutant being read (format index · 1 000 000 + mutant), for the abort's message.
static CURRENT: AtomicUsize = AtomicUsize::new(usize::MAX);

/// The system allocator with a bound on the bytes held.
struct Bounded;

impl Bounded {
    fn take(&self, n: usize) -> bool {
        let now = LIVE.fetch_add(n, Ordering::Relaxed) + n;
        if now > MAX_BYTES {
            LIVE.fetch_sub(n, Ordering::Relaxed);
            // No allocation here: the message from a stack buffer.
            let mut buf = [0u8; 96];
            let mut w = &mut buf[..];
            let _ = writeln!(
                w,
                "fuzz: mutant {} asked for {n} bytes",
                CURRENT.load(Ordering::Relaxed)
            );
            let used = 96 - w.len();
            let _ = std::io::stderr().write_all(&buf[..used]);
            return false;
        }
        PEAK.fetch_max(now, Ordering::Relaxed);
        true
    }
}

// SAFETY: defers to `System`, counting sizes; a refused request returns null as the trait
// allows (the caller's alloc-error handler then aborts).
unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if !self.take(l.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout, passed on.
        unsafe { System.alloc(l) }
    }

    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        if !self.take(l.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(l) }
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `System` with `l`.
        unsafe { System.dealloc(p, l) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if new > l.size() && !self.take(new - l.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: `p` came from `System` with `l`.
        let q = unsafe { System.realloc(p, l, new) };
        if q.is_null() {
            if new > l.size() {
                LIVE.fetch_sub(new - l.size(), Ordering::Relaxed);
            }
        } else if new < l.size() {
            LIVE.fetch_sub(l.size() - new, Ordering::Relaxed);
        }
        q
    }
}

#[global_allocator]
static ALLOC: Bounded = Bounded;

/// Mutants per format.
fn mutants() -> usize {
    std::env::var("TRABECULA_FUZZ_MUTANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(250)
}

/// Values a number in a text format is replaced with: extremes, specials, off-by-ones.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e19",
    "-1e20",
    "1e308",
    "-1e308",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999",
    "0.5",
    "1e6",
    "",
    "-",
    "1e",
    "0x10",
];

/// A seeded mutator over bytes.
struct Mutator(geom::rand::Xorshift64);

impl Mutator {
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n.max(1) as u64) as usize
    }

    /// One byte-level change.
    fn bytes(&mut self, b: &mut Vec<u8>) {
        if b.is_empty() {
            b.push(self.below(256) as u8);
            return;
        }
        let at = self.below(b.len());
        match self.below(8) {
            0 => b[at] ^= 1 << self.below(8),
            1 => b[at] = self.below(256) as u8,
            2 => {
                // A 32-bit word (a count, a length, an index) set to an extreme.
                let v: u32 =
                    [0, 1, 0x7fff_ffff, 0xffff_ffff, 0x8000_0000, 1 << 20, 255][self.below(7)];
                for (k, byte) in v.to_le_bytes().into_iter().enumerate() {
                    if let Some(x) = b.get_mut(at + k) {
                        *x = byte;
                    }
                }
            }
            3 => {
                let end = (at + 1 + self.below(64)).min(b.len());
                b.drain(at..end);
            }
            4 => {
                let end = (at + 1 + self.below(64)).min(b.len());
                let piece = b[at..end].to_vec();
                let to = self.below(b.len());
                b.splice(to..to, piece);
            }
            5 => b.truncate(at),
            6 => {
                let n = 1 + self.below(16);
                let junk: Vec<u8> = (0..n).map(|_| self.below(256) as u8).collect();
                b.splice(at..at, junk);
            }
            _ => b.extend_from_within(..at.min(64)),
        }
    }

    /// One token-level change of a text: a number replaced, a line dropped or repeated.
    fn text(&mut self, b: &mut Vec<u8>) {
        let numbers: Vec<(usize, usize)> = {
            let mut v = Vec::new();
            let mut i = 0;
            while i < b.len() {
                if b[i].is_ascii_digit() || b[i] == b'-' {
                    let s = i;
                    while i < b.len() && (b[i].is_ascii_alphanumeric() || b"-+.".contains(&b[i])) {
                        i += 1;
                    }
                    v.push((s, i));
                }
                i += 1;
            }
            v
        };
        match self.below(4) {
            0 | 1 if !numbers.is_empty() => {
                let (s, e) = numbers[self.below(numbers.len())];
                let with = NUMBERS[self.below(NUMBERS.len())].as_bytes().to_vec();
                b.splice(s..e, with);
            }
            2 => {
                let lines: Vec<usize> = (0..b.len()).filter(|&i| b[i] == b'\n').collect();
                if lines.len() > 2 {
                    let k = self.below(lines.len() - 1);
                    let (s, e) = (lines[k] + 1, lines[k + 1] + 1);
                    if self.below(2) == 0 {
                        b.drain(s..e);
                    } else {
                        let line = b[s..e].to_vec();
                        b.splice(s..s, line);
                    }
                }
            }
            _ => self.bytes(b),
        }
    }
}

/// What one mutant's load ended in, when it is a failure.
fn failure(format: &str, index: usize, ext: &str, bytes: &[u8], why: String) -> String {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join(format!("{format}-{index}.{ext}"));
    let _ = std::fs::write(&p, bytes);
    format!("{format} mutant {index} ({}): {why}", p.display())
}

/// Runs `read` on each mutant of `seeds` (made by `mutate`) on its own thread, bounded in
/// time; returns the failures and how many mutants were read without error.
fn fuzz(
    code: usize,
    format: &str,
    ext: &str,
    seeds: &[Vec<u8>],
    mutate: impl Fn(&mut Mutator, &[u8]) -> Vec<u8>,
    read: impl Fn(Vec<u8>) -> Result<(), String> + Send + Sync + Clone + 'static,
) -> (Vec<String>, usize) {
    run(
        code,
        format,
        ext,
        seeds,
        mutants(),
        TIME_BOUND,
        mutate,
        read,
    )
}

/// [`fuzz`] with the count and the time bound given.
#[allow(clippy::too_many_arguments)]
fn run(
    code: usize,
    format: &str,
    ext: &str,
    seeds: &[Vec<u8>],
    count: usize,
    bound: Duration,
    mutate: impl Fn(&mut Mutator, &[u8]) -> Vec<u8>,
    read: impl Fn(Vec<u8>) -> Result<(), String> + Send + Sync + Clone + 'static,
) -> (Vec<String>, usize) {
    let mut m = Mutator(geom::rand::Xorshift64::new(0x5eed_0000 + code as u64));
    let (mut failures, mut accepted) = (Vec::new(), 0);
    for i in 0..count {
        let bytes = mutate(&mut m, &seeds[i % seeds.len()]);
        CURRENT.store(code * 1_000_000 + i, Ordering::Relaxed);
        let (tx, rx) = std::sync::mpsc::channel();
        let (r, b) = (read.clone(), bytes.clone());
        std::thread::spawn(move || {
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| r(b)));
            let _ = tx.send(out);
        });
        match rx.recv_timeout(bound) {
            Ok(Ok(Ok(()))) => accepted += 1,
            Ok(Ok(Err(e))) if e.contains("internal error") || e.contains("panicked") => {
                failures.push(failure(format, i, ext, &bytes, e))
            }
            Ok(Ok(Err(_))) => {}
            Ok(Err(_)) => failures.push(failure(format, i, ext, &bytes, "panicked".into())),
            Err(_) => failures.push(failure(
                format,
                i,
                ext,
                &bytes,
                format!("still running after {bound:?}"),
            )),
        }
    }
    (failures, accepted)
}

/// 1–3 byte-level mutations.
fn raw(m: &mut Mutator, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + m.below(3) {
        m.bytes(&mut b);
    }
    b
}

/// 1–3 mutations, text-level or byte-level.
fn textual(m: &mut Mutator, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + m.below(3) {
        m.text(&mut b);
    }
    b
}

/// A mesh format's reader as the slicer calls it: load, then validate (as given, and with
/// --repair).
fn mesh_reader(
    format: geom::io::Format,
    name: &'static str,
) -> impl Fn(Vec<u8>) -> Result<(), String> + Send + Sync + Clone + 'static {
    move |bytes: Vec<u8>| {
        let path = Path::new(name);
        let mesh = geom::io::load_bytes(&bytes, format, path, &Default::default())
            .map_err(|e| e.to_string())?;
        for repair in [false, true] {
            let mut m = mesh.clone();
            let o = geom::validate::ValidateOptions {
                repair,
                ..Default::default()
            };
            if let Err(e) = geom::validate::validate(&mut m, path, &o)
                && repair
            {
                return Err(e.to_string());
            }
        }
        Ok(())
    }
}

/// Asserts no failure and that some mutants were still read (the mutations are not all
/// fatal, so the readers' inner code is reached).
fn check(format: &str, (failures, accepted): (Vec<String>, usize)) {
    assert!(failures.is_empty(), "{format}:\n{}", failures.join("\n"));
    assert!(accepted > 0, "{format}: every mutant was refused");
    eprintln!(
        "{format}: {} mutants, {accepted} read, peak {:.1} MB held",
        mutants(),
        PEAK.load(Ordering::Relaxed) as f64 / 1e6
    );
}

/// The harness itself can fail: a reader's panic, a reader that does not end and a reader
/// that panics inside `load_bytes` (contained there as an "internal error") are each
/// reported; an allocation past the bound is refused (the abort it leads to is the
/// allocator's, not testable in-process) and leaves the count as it was.
#[test]
fn the_harness_reports_panics_hangs_contained_panics_and_refuses_huge_allocations() {
    let seeds = [b"0123456789".to_vec()];
    let reader = |bytes: Vec<u8>| -> Result<(), String> {
        match bytes.iter().map(|&b| b as usize).sum::<usize>() % 4 {
            0 => panic!("a reader's panic"),
            1 => {
                std::thread::sleep(Duration::from_millis(400));
                Ok(())
            }
            2 => Err("internal error: the X reader panicked".into()),
            _ => Ok(()),
        }
    };
    let (failures, accepted) = run(
        99,
        "harness",
        "bin",
        &seeds,
        40,
        Duration::from_millis(100),
        raw,
        reader,
    );
    for says in ["panicked", "still running after", "internal error"] {
        assert!(
            failures.iter().any(|f| f.contains(says)),
            "{says}: {failures:?}"
        );
    }
    assert!(accepted > 0 && failures.len() + accepted == 40);
    // Refused, and not counted (the other tests' allocations move the count meanwhile, but
    // never near the bound).
    assert!(!ALLOC.take(MAX_BYTES + 1));
    assert!(LIVE.load(Ordering::Relaxed) < MAX_BYTES / 2);
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
    for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with("harness-") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn cube() -> geom::Mesh {
    geom::Mesh::cube(10.0)
}

#[test]
fn obj_mutants_end_cleanly() {
    let hand = b"# a hand-written OBJ: normals, texture coordinates, negative indices, a group\n\
        o box\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        vt 0 0\nvn 0 0 1\ng faces\n\
        f 1/1/1 3/1/1 2/1/1\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf -8 -7 -3\nf 1 6 5\n\
        f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n"
        .to_vec();
    let seeds = [geom::io::write_obj(&cube()), hand];
    check(
        "obj",
        fuzz(
            1,
            "obj",
            "obj",
            &seeds,
            textual,
            mesh_reader(geom::io::Format::Obj, "m.obj"),
        ),
    );
}

#[test]
fn stl_mutants_end_cleanly() {
    let binary = geom::io::write_stl(&cube());
    let mut ascii = String::from("solid cube\n");
    let m = cube();
    for t in &m.triangles {
        ascii.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &v in t {
            let p = m.positions[v as usize];
            ascii.push_str(&format!("   vertex {} {} {}\n", p.x, p.y, p.z));
        }
        ascii.push_str("  endloop\n endfacet\n");
    }
    ascii.push_str("endsolid cube\n");
    let mutate = |m: &mut Mutator, s: &[u8]| {
        if s.starts_with(b"solid") {
            textual(m, s)
        } else {
            raw(m, s)
        }
    };
    check(
        "stl",
        fuzz(
            2,
            "stl",
            "stl",
            &[binary, ascii.into_bytes()],
            mutate,
            mesh_reader(geom::io::Format::Stl, "m.stl"),
        ),
    );
}

/// The 3MF's model part, and the package re-zipped around a mutated one.
fn model_part(pkg: &[u8]) -> String {
    let mut z = zip::ZipArchive::new(std::io::Cursor::new(pkg)).unwrap();
    let mut s = String::new();
    std::io::Read::read_to_string(&mut z.by_name("3D/3dmodel.model").unwrap(), &mut s).unwrap();
    s
}

fn rezip(pkg: &[u8], model: &[u8]) -> Vec<u8> {
    let mut z = zip::ZipArchive::new(std::io::Cursor::new(pkg)).unwrap();
    let mut out = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let o = zip::write::SimpleFileOptions::default();
    for i in 0..z.len() {
        let mut f = z.by_index(i).unwrap();
        let name = f.name().to_string();
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut f, &mut b).unwrap();
        out.start_file(name.as_str(), o).unwrap();
        out.write_all(if name == "3D/3dmodel.model" {
            model
        } else {
            &b
        })
        .unwrap();
    }
    out.finish().unwrap().into_inner()
}

#[test]
fn threemf_mutants_end_cleanly() {
    let pkg = geom::io::write_3mf(&cube()).unwrap();
    let model = model_part(&pkg);
    let base = pkg.clone();
    let mutate = move |m: &mut Mutator, s: &[u8]| {
        if m.below(2) == 0 {
            raw(m, s)
        } else {
            rezip(&base, &textual(m, model.as_bytes()))
        }
    };
    check(
        "3mf",
        fuzz(
            3,
            "3mf",
            "3mf",
            &[pkg],
            mutate,
            mesh_reader(geom::io::Format::ThreeMf, "m.3mf"),
        ),
    );
}

/// A GLB's JSON chunk and the GLB re-framed around a new one (lengths and padding right).
fn glb_json(glb: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    (glb[20..20 + len].to_vec(), glb[20 + len..].to_vec())
}

fn reframe(json: &[u8], rest: &[u8]) -> Vec<u8> {
    let mut j = json.to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + rest.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(rest);
    out
}

#[test]
fn glb_mutants_end_cleanly() {
    let glb = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/spot.glb")).unwrap();
    let (json, rest) = glb_json(&glb);
    assert_eq!(reframe(&json, &rest), glb, "the re-framing is exact");
    let mutate = move |m: &mut Mutator, s: &[u8]| {
        if m.below(2) == 0 {
            raw(m, s)
        } else {
            reframe(&textual(m, &json), &rest)
        }
    };
    check(
        "glb",
        fuzz(
            4,
            "glb",
            "glb",
            &[glb],
            mutate,
            mesh_reader(geom::io::Format::Gltf, "m.glb"),
        ),
    );
}

#[test]
fn load_case_mutants_end_cleanly() {
    let case = br#"{ "materials": [{ "name": "PLA", "E": 1200, "nu": 0.35, "yield": 50, "density": 1.24 }],
  "gravity_m_s2": [0, 0, -9.81],
  "supports": [
    { "name": "base", "region": { "halfspace": { "point": [0, 0, 0.5], "normal": [0, 0, -1] } },
      "fix": ["x", "y", "z"] }
  ],
  "loads": [
    { "name": "top", "region": { "box": { "min": [0, 0, 7.5], "max": [8, 8, 8] } },
      "facing": { "direction": [0, 0, 1], "angle_deg": 30 }, "force_N": [0, 0, -100] },
    { "name": "side", "region": { "sphere": { "center": [8, 4, 4], "radius": 2 } },
      "pressure_MPa": 0.2 }
  ]
}
"#
    .to_vec();
    let read = |bytes: Vec<u8>| -> Result<(), String> {
        let text = String::from_utf8(bytes).map_err(|e| e.to_string())?;
        let lc =
            fem::loadcase::LoadCase::from_json(&text, "case.json").map_err(|e| e.to_string())?;
        let mut m = fem::VoxelModel::solid([4, 4, 4], 2.0, fem::Material::pla());
        lc.apply(&mut m).map_err(|e| e.to_string())?;
        fem::solve(&m, &Default::default()).map_err(|e| e.to_string())?;
        Ok(())
    };
    check(
        "load case",
        fuzz(5, "loadcase", "json", &[case], textual, read),
    );
}

#[test]
fn foam_field_mutants_end_cleanly() {
    let dir = std::env::temp_dir().join(format!("trabecula-fuzz-field-{}", std::process::id()));
    let values: Vec<u8> = (0..64)
        .flat_map(|i| (0.01 + 0.001 * i as f32).to_le_bytes())
        .collect();
    let header =
        br#"{ "dims": [4, 4, 4], "origin_mm": [0, 0, 0], "spacing_mm": [2.5, 2.5, 2.5], "data": "e.f32" }"#
            .to_vec();
    // A mutant of the header (tag 0) or of the data file (tag 1), the other file valid.
    let data_seed = values.clone();
    let mutate = move |m: &mut Mutator, s: &[u8]| {
        let data = s == data_seed.as_slice();
        let mut out = vec![u8::from(data)];
        out.extend(if data { raw(m, s) } else { textual(m, s) });
        out
    };
    let (h, v, d) = (header.clone(), values.clone(), dir.clone());
    let count = std::sync::Arc::new(AtomicUsize::new(0));
    let read = move |bytes: Vec<u8>| -> Result<(), String> {
        let sub = d.join(count.fetch_add(1, Ordering::Relaxed).to_string());
        std::fs::create_dir_all(&sub).map_err(|e| e.to_string())?;
        let (header, data) = match bytes[0] {
            0 => (&bytes[1..], &v[..]),
            _ => (&h[..], &bytes[1..]),
        };
        std::fs::write(sub.join("field.json"), header).map_err(|e| e.to_string())?;
        std::fs::write(sub.join("e.f32"), data).map_err(|e| e.to_string())?;
        let r = foam::field::ModulusGrid::load(&sub.join("field.json")).map(|g| g.range());
        let _ = std::fs::remove_dir_all(&sub);
        r.map(|_| ()).map_err(|e| e.to_string())
    };
    check(
        "foam field",
        fuzz(6, "foam-field", "bin", &[header, values], mutate, read),
    );
    let _ = std::fs::remove_dir_all(&dir);
}
