//! 3MF core: a zip holding `[Content_Types].xml`, `_rels/.rels` and the 3D model part(s).
//! Written in millimetres; read back with the unit the model declares.
//!
//! See [`read`] for what the reader follows of the 3MF Core Specification (1.3/1.4) and of
//! the production extension.

use super::Units;
use super::xml::{self, Element, Handler};
use crate::mesh::Mesh;
use glam::DVec3;
use glam::f64::DAffine3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::{Read, Write};

const CONTENT_TYPES: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
  <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>
  <Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>
</Types>
"#;
const RELS: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
  <Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>
</Relationships>
"#;

/// The 3MF package bytes. Entries carry a fixed timestamp, so output is byte-deterministic.
pub fn write_3mf(mesh: &Mesh) -> Result<Vec<u8>, String> {
    let mut model = String::with_capacity(64 * (mesh.positions.len() + mesh.triangles.len()));
    model.push_str(concat!(
        r#"<?xml version="1.0" encoding="UTF-8"?>"#, "\n",
        r#"<model unit="millimeter" xml:lang="en-US" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">"#, "\n",
        r#" <metadata name="Application">Trabecula</metadata>"#, "\n",
        " <resources>\n  <object id=\"1\" type=\"model\">\n   <mesh>\n    <vertices>\n"
    ));
    for p in &mesh.positions {
        let _ = writeln!(
            model,
            "     <vertex x=\"{:?}\" y=\"{:?}\" z=\"{:?}\"/>",
            p.x, p.y, p.z
        );
    }
    model.push_str("    </vertices>\n    <triangles>\n");
    for [a, b, c] in &mesh.triangles {
        let _ = writeln!(model, "     <triangle v1=\"{a}\" v2=\"{b}\" v3=\"{c}\"/>");
    }
    model.push_str("    </triangles>\n   </mesh>\n  </object>\n </resources>\n <build>\n  <item objectid=\"1\"/>\n </build>\n</model>\n");

    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    for (name, data) in [
        ("[Content_Types].xml", CONTENT_TYPES),
        ("_rels/.rels", RELS),
        ("3D/3dmodel.model", &model),
    ] {
        zip.start_file(name, opts).map_err(|e| e.to_string())?;
        zip.write_all(data.as_bytes()).map_err(|e| e.to_string())?;
    }
    Ok(zip.finish().map_err(|e| e.to_string())?.into_inner())
}

// ---------------------------------------------------------------------------------------------
// Reading

const CORE_NS: &str = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02";
const PRODUCTION_NS: &str = "http://schemas.microsoft.com/3dmanufacturing/production/2015/06";
const RELS_NS: &str = "http://schemas.openxmlformats.org/package/2006/relationships";
/// The relationship type of the 3MF Document StartPart (core spec, appendix C.2).
const START_PART: &str = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel";
/// Extensions a model may list in `requiredextensions` that this reader honours: the
/// production extension (its `p:path` references are followed) and those that do not change
/// the shape (materials and colours, triangle sets). Any other required extension is refused,
/// as the core spec (§2.3.1) demands.
const SUPPORTED_REQUIRED: &[&str] = &[
    PRODUCTION_NS,
    "http://schemas.microsoft.com/3dmanufacturing/material/2015/02",
    "http://schemas.microsoft.com/3dmanufacturing/trianglesets/2021/07",
];
/// The largest uncompressed part read (a bound on a zip bomb's work).
const MAX_PART_BYTES: u64 = 4 << 30;
/// The deepest chain of components followed.
const MAX_NESTING: usize = 64;
/// Core elements whose place the schema fixes: one found elsewhere is an error, not ignored.
const PLACED: &[&str] = &[
    "model",
    "resources",
    "object",
    "mesh",
    "vertices",
    "vertex",
    "triangles",
    "triangle",
    "components",
    "component",
    "build",
    "item",
];

/// Reads the meshes a 3MF package asks to build, in the root model's unit.
///
/// What it follows (3MF Core Specification 1.3/1.4, and the production extension's `path`):
/// - The root model part is the target of the package's StartPart relationship in
///   `_rels/.rels` (absolute or relative target); `3D/3dmodel.model` only when there is no
///   `_rels/.rels`. Part names match as OPC says: case-insensitively, percent-decoded.
/// - Only what `<build>` references is meshed: each `<item>` is one copy of its object with
///   the item's `transform`. An object made of `<components>` is resolved recursively, each
///   component's transform applied before its parent's (3MF matrices act on row vectors:
///   `x' = m00 x + m10 y + m20 z + m30`, …). Cycles and chains deeper than 64 are refused.
///   A transform with a negative determinant (a mirror) reverses the triangles' order, so the
///   result keeps its outward orientation (§3.3).
/// - Object types: `model` objects are meshed; `support`, `solidsupport` and `surface`
///   objects are skipped (the spec lets a consumer ignore supports — the slicer makes its own
///   — and a surface encloses no solid); a build that references `other` objects is refused
///   (§3.4.3.1 forbids it). A build with nothing but skipped objects is an error that says so.
/// - Components and items with the production extension's `p:path` take the object from that
///   model part (a part in another unit is scaled into the root's); a `path` inside a non-root
///   part is refused, as the extension requires.
/// - `requiredextensions` naming anything but the production, materials or triangle-set
///   extensions is refused. Elements and attributes of other namespaces are ignored (§2.3.3.1).
/// - The XML is read strictly (see [`xml`]): truncated or malformed parts are refused with the
///   part name, line and column. Numbers follow the schema's ST_Number; indices are checked
///   against the object's vertices; the expanded build is bounded (see [`super::MAX_TRIANGLES`]).
pub(super) fn read(bytes: &[u8]) -> Result<(Mesh, Units), String> {
    let mut pkg = Package::open(bytes)?;
    let root_name = pkg.root_part()?;
    let text = pkg.read_text(&root_name)?;
    let root = parse_model(&text, &root_name, true)?;
    drop(text);
    let mut parts = vec![root];
    // The non-root parts that the root's items and components name (the production extension
    // allows just this one level).
    let mut wanted: Vec<String> = Vec::new();
    let refs = parts[0]
        .items
        .iter()
        .chain(parts[0].objects.values().flat_map(|o| o.components.iter()));
    for r in refs {
        if let Some(p) = &r.path
            && norm(p) != norm(&parts[0].name)
            && !wanted.iter().any(|w| norm(w) == norm(p))
        {
            wanted.push(p.clone());
        }
    }
    wanted.sort();
    for p in wanted {
        let entry = pkg.find(&p).ok_or_else(|| {
            format!(
                "{}: a p:path names the model part /{p}, which the package does not hold",
                parts[0].name
            )
        })?;
        let text = pkg.read_text(&entry)?;
        parts.push(parse_model(&text, &entry, false)?);
    }
    let unit = parts[0].unit;
    let mesh = Resolver::new(&parts).build()?;
    Ok((mesh, unit))
}

/// The zip, and its part names.
struct Package<'z> {
    zip: zip::ZipArchive<std::io::Cursor<&'z [u8]>>,
    names: Vec<String>,
}

impl<'z> Package<'z> {
    fn open(bytes: &'z [u8]) -> Result<Self, String> {
        let zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
            .map_err(|e| format!("not a readable zip package: {e}"))?;
        let names = zip.file_names().map(str::to_string).collect();
        Ok(Package { zip, names })
    }

    /// The zip entry for a part name (leading '/' optional), matched as OPC says part names
    /// match: case-insensitively, percent-encoding decoded.
    fn find(&self, name: &str) -> Option<String> {
        let want = norm(name);
        let exact = name.trim_start_matches('/');
        self.names
            .iter()
            .find(|n| *n == exact)
            .or_else(|| self.names.iter().find(|n| norm(n) == want))
            .cloned()
    }

    /// The root model part's entry name, from the StartPart relationship.
    fn root_part(&mut self) -> Result<String, String> {
        let Some(rels) = self.find("_rels/.rels") else {
            // No relationships at all: the conventional name is all there is to go by.
            return self.find("3D/3dmodel.model").ok_or_else(|| {
                "the package has neither _rels/.rels nor 3D/3dmodel.model: not a 3MF file".into()
            });
        };
        let text = self.read_text(&rels)?;
        let mut r = RelsReader {
            depth: 0,
            start_parts: Vec::new(),
            lines: LineCounter::new(&text),
        };
        xml::parse(&text, &rels, &mut r)?;
        let targets: Vec<_> = r.start_parts;
        let (target, line) = match targets.as_slice() {
            [] => {
                return Err(format!(
                    "{rels}: no relationship of type {START_PART}: the package names no 3D model"
                ));
            }
            [one] => one.clone(),
            [a, b, ..] => {
                return Err(format!(
                    "{rels}: {} StartPart relationships (lines {} and {}); a 3MF package has one",
                    targets.len(),
                    a.1,
                    b.1
                ));
            }
        };
        let name = resolve_target("", &target)
            .map_err(|e| format!("{rels}: line {line}: relationship target {target:?}: {e}"))?;
        self.find(&name).ok_or_else(|| {
            format!("{rels}: line {line}: the 3D model part {target:?} is not in the package")
        })
    }

    /// A part's text: bounded, UTF-8 checked.
    fn read_text(&mut self, entry: &str) -> Result<String, String> {
        let f = self
            .zip
            .by_name(entry)
            .map_err(|e| format!("{entry}: cannot open: {e}"))?;
        let mut buf = Vec::new();
        f.take(MAX_PART_BYTES + 1)
            .read_to_end(&mut buf)
            .map_err(|e| format!("{entry}: cannot decompress: {e}"))?;
        if buf.len() as u64 > MAX_PART_BYTES {
            return Err(format!("{entry}: larger than {} GiB", MAX_PART_BYTES >> 30));
        }
        String::from_utf8(buf).map_err(|e| {
            let at = e.utf8_error().valid_up_to();
            let text = String::from_utf8_lossy(&e.into_bytes()[..at]).into_owned();
            xml::locate(&text, entry, at, "not UTF-8 (3MF parts must be UTF-8)")
        })
    }
}

/// A part name for comparisons: no leading '/', percent-decoded, lower case.
fn norm(name: &str) -> String {
    let b = name.trim_start_matches('/').as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && let (Some(h), Some(l)) = (
                b.get(i + 1).and_then(|&c| hex(c)),
                b.get(i + 2).and_then(|&c| hex(c)),
            )
        {
            out.push((h * 16 + l) as u8);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).to_lowercase()
}

/// Resolves a relationship target against the folder of its source part ("" for the
/// package root) into a part name without the leading '/'.
fn resolve_target(base_dir: &str, target: &str) -> Result<String, String> {
    if target.contains("://") || target.starts_with("//") {
        return Err("an external URI; 3MF packages must hold their model".into());
    }
    let target = target.split(['#', '?']).next().unwrap_or("");
    let joined = match target.strip_prefix('/') {
        Some(abs) => abs.to_string(),
        None => format!("{base_dir}/{target}"),
    };
    let mut segs: Vec<&str> = Vec::new();
    for s in joined.split('/') {
        match s {
            "" | "." => {}
            ".." => {
                segs.pop().ok_or("it climbs above the package root")?;
            }
            s => segs.push(s),
        }
    }
    if segs.is_empty() {
        return Err("an empty part name".into());
    }
    Ok(segs.join("/"))
}

/// `_rels/.rels`: the StartPart targets, with their lines.
struct RelsReader<'a> {
    depth: usize,
    start_parts: Vec<(String, usize)>,
    lines: LineCounter<'a>,
}

impl<'a> Handler<'a> for RelsReader<'a> {
    fn start(&mut self, el: &Element<'_, 'a>) -> Result<(), String> {
        if self.depth == 0 && (el.ns != RELS_NS || el.local != "Relationships") {
            return Err(format!(
                "the root element is <{}> (namespace {:?}), not OPC <Relationships>",
                el.local, el.ns
            ));
        }
        if self.depth == 1 && el.ns == RELS_NS && el.local == "Relationship" {
            let ty = el.attr("Type").ok_or("<Relationship> without Type")?;
            if ty.trim() == START_PART {
                if el
                    .attr("TargetMode")
                    .is_some_and(|m| m.trim() == "External")
                {
                    return Err("the 3D model relationship points outside the package".into());
                }
                let target = el.attr("Target").ok_or("<Relationship> without Target")?;
                self.start_parts
                    .push((target.trim().to_string(), self.lines.line(el.at)));
            }
        }
        self.depth += 1;
        Ok(())
    }
    fn end(&mut self, _: &str, _: &'a str) -> Result<(), String> {
        self.depth -= 1;
        Ok(())
    }
}

/// Line numbers of (mostly) increasing byte offsets, in amortised linear time.
struct LineCounter<'a> {
    text: &'a str,
    at: usize,
    line: usize,
}

impl<'a> LineCounter<'a> {
    fn new(text: &'a str) -> Self {
        LineCounter {
            text,
            at: 0,
            line: 1,
        }
    }
    fn line(&mut self, at: usize) -> usize {
        let at = at.min(self.text.len());
        if at < self.at {
            (self.at, self.line) = (0, 1);
        }
        let b = &self.text.as_bytes()[self.at..at];
        self.line += b.iter().filter(|&&c| c == b'\n').count();
        self.at = at;
        self.line
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ObjType {
    Model,
    SolidSupport,
    Support,
    Surface,
    Other,
}

/// An `<object>` as read: a mesh or components (or, from an extension we ignore, neither).
struct Object {
    kind: ObjType,
    line: usize,
    has_mesh: bool,
    vertices: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    components: Vec<Ref>,
}

/// A `<component>` or build `<item>`.
struct Ref {
    /// The production extension's `p:path`: the part holding the object (no leading '/').
    path: Option<String>,
    objectid: u32,
    xf: DAffine3,
    line: usize,
}

/// One model part, parsed.
struct Part {
    name: String,
    unit: Units,
    objects: HashMap<u32, Object>,
    /// The build (read from the root part only).
    items: Vec<Ref>,
}

fn parse_model(text: &str, name: &str, root: bool) -> Result<Part, String> {
    let mut r = ModelReader {
        root,
        stack: Vec::new(),
        unit: Units::Millimetre,
        objects: HashMap::new(),
        cur: None,
        items: Vec::new(),
        seen_resources: false,
        seen_build: false,
        lines: LineCounter::new(text),
    };
    xml::parse(text, name, &mut r)?;
    if !r.seen_resources {
        return Err(format!("{name}: the model has no <resources>"));
    }
    if root && !r.seen_build {
        return Err(format!("{name}: the model has no <build>: nothing to make"));
    }
    Ok(Part {
        name: name.to_string(),
        unit: r.unit,
        objects: r.objects,
        items: r.items,
    })
}

/// Where the parse is: the core elements we read, or `Skip` for anything else.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ctx {
    Model,
    Resources,
    Object,
    Mesh,
    Vertices,
    Triangles,
    Components,
    Build,
    Item,
    Skip,
}

struct ModelReader<'a> {
    root: bool,
    stack: Vec<Ctx>,
    unit: Units,
    objects: HashMap<u32, Object>,
    cur: Option<(u32, Object)>,
    items: Vec<Ref>,
    seen_resources: bool,
    seen_build: bool,
    lines: LineCounter<'a>,
}

impl<'a> ModelReader<'a> {
    /// The object being read (Ctx::Object and the contexts below it are only pushed with
    /// one set; the error is for the impossible case, as this reader must not panic).
    fn cur(&mut self) -> Result<&mut Object, String> {
        self.cur
            .as_mut()
            .map(|c| &mut c.1)
            .ok_or_else(|| "internal: no object open".into())
    }

    fn reference(&mut self, el: &Element<'_, 'a>, what: &str) -> Result<Ref, String> {
        let id = el
            .attr("objectid")
            .ok_or_else(|| format!("<{what}> without objectid"))?;
        let objectid = resource_id(id)
            .ok_or_else(|| format!("<{what}> objectid {id:?} is not a resource id"))?;
        let xf = match el.attr("transform") {
            Some(t) => matrix(t)?,
            None => DAffine3::IDENTITY,
        };
        let path = match el.attr_ns(PRODUCTION_NS, "path") {
            None => None,
            Some(_) if !self.root => {
                return Err(format!(
                    "<{what}> with p:path in a non-root model part (the production extension \
                     forbids it)"
                ));
            }
            Some(p) => {
                Some(resolve_target("", p.trim()).map_err(|e| format!("p:path {p:?}: {e}"))?)
            }
        };
        Ok(Ref {
            path,
            objectid,
            xf,
            line: self.lines.line(el.at),
        })
    }
}

impl<'a> Handler<'a> for ModelReader<'a> {
    fn start(&mut self, el: &Element<'_, 'a>) -> Result<(), String> {
        let Some(&parent) = self.stack.last() else {
            if el.ns != CORE_NS || el.local != "model" {
                return Err(format!(
                    "the root element is <{}> (namespace {:?}), not a 3MF <model> ({CORE_NS})",
                    el.local, el.ns
                ));
            }
            if let Some(u) = el.attr("unit") {
                self.unit = Units::parse(u.trim()).ok_or_else(|| format!("unknown unit {u:?}"))?;
            }
            for prefix in el
                .attr("requiredextensions")
                .unwrap_or("")
                .split_ascii_whitespace()
            {
                let ns = el.resolve(prefix).ok_or_else(|| {
                    format!("requiredextensions names the undeclared prefix {prefix:?}")
                })?;
                if ns != CORE_NS && !SUPPORTED_REQUIRED.contains(&ns) {
                    return Err(format!(
                        "the model requires the 3MF extension {ns} (prefix {prefix:?}), which \
                         this reader does not support"
                    ));
                }
            }
            self.stack.push(Ctx::Model);
            return Ok(());
        };
        if parent == Ctx::Skip || el.ns != CORE_NS {
            // Extensions' elements (and everything inside ignored elements) are skipped.
            self.stack.push(Ctx::Skip);
            return Ok(());
        }
        let ctx = match (parent, el.local) {
            (Ctx::Model, "resources") => {
                if std::mem::replace(&mut self.seen_resources, true) {
                    return Err("a second <resources>".into());
                }
                Ctx::Resources
            }
            (Ctx::Model, "build") => {
                if std::mem::replace(&mut self.seen_build, true) {
                    return Err("a second <build>".into());
                }
                Ctx::Build
            }
            (Ctx::Resources, "object") => {
                let id = el.attr("id").ok_or("<object> without id")?;
                let id = resource_id(id)
                    .ok_or_else(|| format!("<object> id {id:?} is not a resource id"))?;
                if self.objects.contains_key(&id) {
                    return Err(format!("a second object with id {id}"));
                }
                let kind = match el.attr("type").map(str::trim) {
                    None | Some("model") => ObjType::Model,
                    Some("solidsupport") => ObjType::SolidSupport,
                    Some("support") => ObjType::Support,
                    Some("surface") => ObjType::Surface,
                    Some("other") => ObjType::Other,
                    Some(t) => return Err(format!("object {id}: unknown type {t:?}")),
                };
                let line = self.lines.line(el.at);
                self.cur = Some((
                    id,
                    Object {
                        kind,
                        line,
                        has_mesh: false,
                        vertices: Vec::new(),
                        triangles: Vec::new(),
                        components: Vec::new(),
                    },
                ));
                Ctx::Object
            }
            (Ctx::Object, "mesh" | "components") => {
                let id = self.cur.as_ref().map_or(0, |c| c.0);
                let o = self.cur()?;
                if o.has_mesh || !o.components.is_empty() {
                    return Err(format!(
                        "object {id} has more than one <mesh> or <components>"
                    ));
                }
                if el.local == "mesh" {
                    o.has_mesh = true;
                    Ctx::Mesh
                } else {
                    Ctx::Components
                }
            }
            (Ctx::Mesh, "vertices") => Ctx::Vertices,
            (Ctx::Mesh, "triangles") => Ctx::Triangles,
            (Ctx::Vertices, "vertex") => {
                let mut c = [0.0; 3];
                for (k, v) in ["x", "y", "z"].into_iter().zip(&mut c) {
                    let s = el.attr(k).ok_or_else(|| format!("<vertex> without {k}"))?;
                    *v = number(s).ok_or_else(|| format!("<vertex> {k}={s:?} is not a number"))?;
                }
                let o = self.cur()?;
                if o.vertices.len() >= i32::MAX as usize {
                    return Err("more than 2^31 - 1 vertices in one mesh".into());
                }
                o.vertices.push(DVec3::from_array(c));
                Ctx::Skip
            }
            (Ctx::Triangles, "triangle") => {
                let id = self.cur.as_ref().map_or(0, |c| c.0);
                let o = self.cur()?;
                let n = o.vertices.len();
                let mut t = [0u32; 3];
                for (k, v) in ["v1", "v2", "v3"].into_iter().zip(&mut t) {
                    let s = el
                        .attr(k)
                        .ok_or_else(|| format!("<triangle> without {k}"))?;
                    let i = resource_index(s)
                        .ok_or_else(|| format!("<triangle> {k}={s:?} is not a vertex index"))?;
                    if i as usize >= n {
                        return Err(format!(
                            "<triangle> {k}={i} is out of range: object {id} has {n} vertices \
                             (before this triangle)"
                        ));
                    }
                    *v = i;
                }
                if o.triangles.len() >= i32::MAX as usize {
                    return Err("more than 2^31 - 1 triangles in one mesh".into());
                }
                o.triangles.push(t);
                Ctx::Skip
            }
            (Ctx::Components, "component") => {
                let r = self.reference(el, "component")?;
                self.cur()?.components.push(r);
                Ctx::Skip
            }
            (Ctx::Build, "item") => {
                let r = self.reference(el, "item")?;
                if self.root {
                    self.items.push(r);
                }
                Ctx::Item
            }
            (p, name) if PLACED.contains(&name) => {
                return Err(format!(
                    "<{name}> is not allowed here (inside {})",
                    format!("{p:?}").to_lowercase()
                ));
            }
            // Metadata, materials and core elements of later versions: not geometry.
            _ => Ctx::Skip,
        };
        self.stack.push(ctx);
        Ok(())
    }

    fn end(&mut self, _: &str, _: &'a str) -> Result<(), String> {
        if self.stack.pop() == Some(Ctx::Object)
            && let Some((id, o)) = self.cur.take()
        {
            self.objects.insert(id, o);
        }
        Ok(())
    }
}

/// ST_ResourceID: a positive integer below 2^31.
fn resource_id(s: &str) -> Option<u32> {
    resource_index(s).filter(|&i| i > 0)
}

/// ST_ResourceIndex: a non-negative integer below 2^31.
fn resource_index(s: &str) -> Option<u32> {
    let t = s.trim_matches(|c: char| c.is_ascii_whitespace());
    let t = t.strip_prefix('+').unwrap_or(t);
    if t.is_empty() || !t.bytes().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let t = t.trim_start_matches('0');
    if t.len() > 10 {
        return None;
    }
    let v: u64 = if t.is_empty() { 0 } else { t.parse().ok()? };
    (v < 1 << 31).then_some(v as u32)
}

/// ST_Number: `[+-]?(\d+(\.\d+)?|\.\d+)([eE][+-]?\d+)?`, finite.
fn number(s: &str) -> Option<f64> {
    let t = s.trim_matches(|c: char| c.is_ascii_whitespace());
    let b = t.as_bytes();
    let mut i = usize::from(matches!(b.first(), Some(b'+' | b'-')));
    let digits = |i: &mut usize| {
        let s = *i;
        while *i < b.len() && b[*i].is_ascii_digit() {
            *i += 1;
        }
        *i - s
    };
    let int = digits(&mut i);
    if b.get(i) == Some(&b'.') {
        i += 1;
        if digits(&mut i) == 0 {
            return None;
        }
    } else if int == 0 {
        return None;
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        i += 1;
        if matches!(b.get(i), Some(b'+' | b'-')) {
            i += 1;
        }
        if digits(&mut i) == 0 {
            return None;
        }
    }
    if i != b.len() {
        return None;
    }
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// ST_Matrix3D: "m00 m01 m02 m10 m11 m12 m20 m21 m22 m30 m31 m32", row-vector convention
/// (`[x y z 1]·M`), which is glam's column order: the first three numbers are the image of the
/// x axis, the last three the translation.
fn matrix(s: &str) -> Result<DAffine3, String> {
    let mut m = [0.0; 12];
    let mut n = 0;
    for w in s.split_ascii_whitespace() {
        let v = number(w).ok_or_else(|| format!("transform: {w:?} is not a number"))?;
        if n < 12 {
            m[n] = v;
        }
        n += 1;
    }
    if n != 12 {
        return Err(format!("transform has {n} numbers; a 3MF matrix has 12"));
    }
    Ok(DAffine3::from_cols_array(&m))
}

/// Expands the build into one mesh.
struct Resolver<'p> {
    parts: &'p [Part],
    by_name: HashMap<String, usize>,
    /// Per object: `None` while its components are being visited (for cycles), then its
    /// solid (vertex, triangle) counts.
    counts: HashMap<(usize, u32), Option<(u64, u64)>>,
    chain: Vec<u32>,
    skipped: usize,
}

impl<'p> Resolver<'p> {
    fn new(parts: &'p [Part]) -> Self {
        let by_name = parts
            .iter()
            .enumerate()
            .map(|(i, p)| (norm(&p.name), i))
            .collect();
        Resolver {
            parts,
            by_name,
            counts: HashMap::new(),
            chain: Vec::new(),
            skipped: 0,
        }
    }

    /// The part and object a reference in part `from` points to.
    fn target(&self, from: usize, r: &Ref, what: &str) -> Result<(usize, &'p Object), String> {
        let p = match &r.path {
            None => from,
            Some(path) => *self.by_name.get(&norm(path)).ok_or_else(|| {
                format!(
                    "{}: line {}: p:path /{path} is not loaded",
                    self.parts[from].name, r.line
                )
            })?,
        };
        let o = self.parts[p].objects.get(&r.objectid).ok_or_else(|| {
            format!(
                "{}: line {}: the {what} refers to object {}, which {} does not define",
                self.parts[from].name, r.line, r.objectid, self.parts[p].name
            )
        })?;
        Ok((p, o))
    }

    /// The unit change from part `to`'s coordinates into part `from`'s.
    fn unit_change(&self, from: usize, to: usize) -> DAffine3 {
        if from == to {
            return DAffine3::IDENTITY;
        }
        let s = self.parts[to].unit.to_mm() / self.parts[from].unit.to_mm();
        DAffine3::from_scale(DVec3::splat(s))
    }

    /// Solid vertex and triangle counts of one instance of an object; refuses cycles, deep
    /// chains and `other` objects.
    fn count(&mut self, p: usize, id: u32, o: &'p Object) -> Result<(u64, u64), String> {
        let parts = self.parts;
        let part = &parts[p].name;
        match self.counts.get(&(p, id)) {
            Some(Some(c)) => return Ok(*c),
            Some(None) => {
                let chain: Vec<String> = self
                    .chain
                    .iter()
                    .skip_while(|&&c| c != id)
                    .chain([&id])
                    .map(u32::to_string)
                    .collect();
                return Err(format!(
                    "{part}: line {}: object {id} contains itself through its components ({})",
                    o.line,
                    chain.join(" → ")
                ));
            }
            None => {}
        }
        if self.chain.len() >= MAX_NESTING {
            return Err(format!(
                "{part}: line {}: components nested deeper than {MAX_NESTING}",
                o.line
            ));
        }
        self.counts.insert((p, id), None);
        self.chain.push(id);
        let mut total = (0u64, 0u64);
        if !o.components.is_empty() {
            for c in &o.components {
                let (cp, co) = self.target(p, c, "component")?;
                let (v, t) = self.count(cp, c.objectid, co)?;
                total = (total.0.saturating_add(v), total.1.saturating_add(t));
            }
        } else {
            match o.kind {
                ObjType::Model => total = (o.vertices.len() as u64, o.triangles.len() as u64),
                ObjType::Other => {
                    return Err(format!(
                        "{part}: line {}: the build uses object {id} of type \"other\", which \
                         3MF forbids (core spec §3.4.3.1)",
                        o.line
                    ));
                }
                ObjType::Support | ObjType::SolidSupport | ObjType::Surface => {
                    if o.has_mesh {
                        self.skipped += 1;
                    }
                }
            }
        }
        self.chain.pop();
        self.counts.insert((p, id), Some(total));
        Ok(total)
    }

    fn build(mut self) -> Result<Mesh, String> {
        let root = &self.parts[0];
        if root.items.is_empty() {
            return Err(format!(
                "{}: the <build> has no items: nothing to make",
                root.name
            ));
        }
        let mut total = (0u64, 0u64);
        for item in &root.items {
            let (p, o) = self.target(0, item, "build item")?;
            let (v, t) = self.count(p, item.objectid, o)?;
            total = (total.0.saturating_add(v), total.1.saturating_add(t));
        }
        let max = super::MAX_TRIANGLES as u64;
        if total.0 > max || total.1 > max {
            return Err(format!(
                "{}: the build expands to {} vertices and {} triangles, more than the {max} this \
                 reader accepts",
                root.name, total.0, total.1
            ));
        }
        if total.1 == 0 && self.skipped > 0 {
            return Err(format!(
                "{}: the build holds only support or surface objects, which are not sliced",
                root.name
            ));
        }
        let mut mesh = Mesh {
            positions: Vec::with_capacity(total.0 as usize),
            triangles: Vec::with_capacity(total.1 as usize),
        };
        for item in &root.items {
            let (p, o) = self.target(0, item, "build item")?;
            self.emit(p, o, item.xf * self.unit_change(0, p), &mut mesh)?;
        }
        Ok(mesh)
    }

    /// Appends one instance of an object under transform `xf` (already checked by `count`).
    fn emit(&self, p: usize, o: &'p Object, xf: DAffine3, out: &mut Mesh) -> Result<(), String> {
        for c in &o.components {
            let (cp, co) = self.target(p, c, "component")?;
            self.emit(cp, co, xf * c.xf * self.unit_change(p, cp), out)?;
        }
        if o.kind != ObjType::Model || o.triangles.is_empty() {
            return Ok(());
        }
        let base = out.positions.len() as u32;
        out.positions
            .extend(o.vertices.iter().map(|&v| xf.transform_point3(v).as_vec3()));
        let mirror = xf.matrix3.determinant() < 0.0;
        out.triangles.extend(o.triangles.iter().map(|&[a, b, c]| {
            if mirror {
                [base + a, base + c, base + b]
            } else {
                [base + a, base + b, base + c]
            }
        }));
        Ok(())
    }
}
