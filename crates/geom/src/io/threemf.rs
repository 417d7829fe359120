//! 3MF core: a zip holding `[Content_Types].xml`, `_rels/.rels` and `3D/3dmodel.model`.
//! Written in millimetres; read back with the unit the model declares.

use super::Units;
use crate::mesh::Mesh;
use glam::Vec3;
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

/// Reads the meshes of `3D/3dmodel.model` (build transforms and components are not applied:
/// enough for files written by slicers' "export plate" and by us).
pub(super) fn read(bytes: &[u8]) -> Result<(Mesh, Units), String> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| e.to_string())?;
    let mut xml = String::new();
    let mut f = zip
        .by_name("3D/3dmodel.model")
        .map_err(|e| format!("3D/3dmodel.model: {e}"))?;
    if f.size() > 4 << 30 {
        return Err("3D/3dmodel.model larger than 4 GiB".into());
    }
    f.read_to_string(&mut xml).map_err(|e| e.to_string())?;
    let units = match tag_attr(&xml, "model", "unit") {
        Some(u) => Units::parse(u).ok_or_else(|| format!("unknown unit {u:?}"))?,
        None => Units::Millimetre,
    };
    let mut mesh = Mesh::default();
    for obj in xml.split("<mesh").skip(1) {
        let obj = obj.split("</mesh>").next().unwrap_or("");
        let mut pos = Vec::new();
        let mut idx = Vec::new();
        for el in obj.split('<').skip(1) {
            if let Some(rest) = el.strip_prefix("vertex ") {
                let c = ["x", "y", "z"].map(|k| attr(rest, k).and_then(|v| v.parse::<f32>().ok()));
                match c {
                    [Some(x), Some(y), Some(z)] => pos.push(Vec3::new(x, y, z)),
                    _ => return Err(format!("bad vertex <{}", el.trim_end())),
                }
            } else if let Some(rest) = el.strip_prefix("triangle ") {
                for k in ["v1", "v2", "v3"] {
                    idx.push(
                        attr(rest, k)
                            .and_then(|v| v.parse::<u32>().ok())
                            .ok_or_else(|| format!("bad triangle <{}", el.trim_end()))?,
                    );
                }
            }
        }
        mesh.append(&super::mesh_from(pos, &idx)?);
    }
    Ok((mesh, units))
}

/// Attribute `key="…"` inside one element's text.
fn attr<'a>(el: &'a str, key: &str) -> Option<&'a str> {
    let el = el.split('>').next()?;
    let mut rest = el;
    while let Some(i) = rest.find(key) {
        let before_ok = i == 0 || rest.as_bytes()[i - 1].is_ascii_whitespace();
        let after = rest[i + key.len()..].trim_start();
        if before_ok && let Some(after) = after.strip_prefix('=') {
            let after = after.trim_start();
            let q = after.chars().next()?;
            if q == '"' || q == '\'' {
                return after[1..].split(q).next();
            }
        }
        rest = &rest[i + key.len()..];
    }
    None
}

fn tag_attr<'a>(xml: &'a str, tag: &str, key: &str) -> Option<&'a str> {
    let start = xml.find(&format!("<{tag} "))?;
    attr(&xml[start + tag.len() + 2..], key)
}
