//! The mesh readers on hand-made files: 3MF packages written here from the core spec's XML
//! (not by our writer), hand-assembled GLB files, and a mutation fuzz over every format.

use geom::io::{Format, LoadOptions, load_bytes, write_obj, write_stl};
use geom::validate::{ValidateOptions, validate};
use geom::{Mesh, MeshError};
use std::io::Write;
use std::path::Path;

// ------------------------------------------------------------------------------------------
// 3MF packages by hand

const CONTENT_TYPES: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
 <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>
 <Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>
</Types>"#;

fn rels(target: &str) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
 <Relationship Target="{target}" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>
</Relationships>"#
    )
}

/// The unit cube [0, 1]³ as a 3MF mesh object: 8 vertices, 12 counter-clockwise triangles.
fn cube_object(id: u32, extra_attrs: &str) -> String {
    format!(
        r#"  <object id="{id}" type="model"{extra_attrs}>
   <mesh>
    <vertices>
     <vertex x="0" y="0" z="0"/>
     <vertex x="1" y="0" z="0"/>
     <vertex x="0" y="1" z="0"/>
     <vertex x="1" y="1" z="0"/>
     <vertex x="0" y="0" z="1"/>
     <vertex x="1" y="0" z="1"/>
     <vertex x="0" y="1" z="1"/>
     <vertex x="1" y="1" z="1"/>
    </vertices>
    <triangles>
     <triangle v1="0" v2="2" v3="3"/> <triangle v1="0" v2="3" v3="1"/>
     <triangle v1="4" v2="5" v3="7"/> <triangle v1="4" v2="7" v3="6"/>
     <triangle v1="0" v2="1" v3="5"/> <triangle v1="0" v2="5" v3="4"/>
     <triangle v1="2" v2="6" v3="7"/> <triangle v1="2" v2="7" v3="3"/>
     <triangle v1="0" v2="4" v3="6"/> <triangle v1="0" v2="6" v3="2"/>
     <triangle v1="1" v2="3" v3="7"/> <triangle v1="1" v2="7" v3="5"/>
    </triangles>
   </mesh>
  </object>
"#
    )
}

/// A model part: `resources` and `build` are the inner XML of those elements.
fn model(model_attrs: &str, resources: &str, build: &str) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<model unit="millimeter" xml:lang="en-US" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02"{model_attrs}>
 <metadata name="Title">hand-made test</metadata>
 <resources>
{resources} </resources>
 <build>
{build} </build>
</model>
"#
    )
}

/// A zip of the given entries (deflated).
fn zip(entries: &[(&str, &str)]) -> Vec<u8> {
    let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, data) in entries {
        z.start_file(*name, opts).unwrap();
        z.write_all(data.as_bytes()).unwrap();
    }
    z.finish().unwrap().into_inner()
}

/// A standard package: content types, rels to /3D/3dmodel.model, the model.
fn package(model_xml: &str) -> Vec<u8> {
    zip(&[
        ("[Content_Types].xml", CONTENT_TYPES),
        ("_rels/.rels", &rels("/3D/3dmodel.model")),
        ("3D/3dmodel.model", model_xml),
    ])
}

fn load3mf(bytes: &[u8]) -> Result<Mesh, MeshError> {
    load_bytes(
        bytes,
        Format::ThreeMf,
        Path::new("t.3mf"),
        &LoadOptions::default(),
    )
}

fn assert_close(got: f64, want: f64) {
    assert!(
        (got - want).abs() <= 1e-9 * want.abs(),
        "got {got}, want {want}"
    );
}

/// Loads, validates (closed, outward) and returns the mesh.
fn valid(bytes: &[u8]) -> Mesh {
    let mut m = load3mf(bytes).unwrap_or_else(|e| panic!("{e}"));
    validate(&mut m, Path::new("t.3mf"), &ValidateOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    m
}

fn err3mf(bytes: &[u8]) -> String {
    match load3mf(bytes) {
        Ok(m) => panic!("accepted ({} triangles)", m.triangles.len()),
        Err(e) => e.to_string(),
    }
}

const ITEM1: &str = "  <item objectid=\"1\"/>\n";

#[test]
fn plain_cube_and_units() {
    let m = valid(&package(&model("", &cube_object(1, ""), ITEM1)));
    assert_eq!(m.triangles.len(), 12);
    assert_close(m.signed_volume(), 1.0);
    let inch = model("", &cube_object(1, ""), ITEM1).replace("millimeter", "inch");
    // Scaled in f64, stored in f32: 25.4 is not an f32, so only f32 precision here.
    let v = valid(&package(&inch)).signed_volume();
    assert!((v / 25.4f64.powi(3) - 1.0).abs() < 1e-6, "{v}");
}

#[test]
fn our_writer_reads_back() {
    let mut c = Mesh::cube(3.0);
    c.positions.iter_mut().for_each(|p| p.x += 0.1);
    let back = valid(&geom::io::write_3mf(&c).unwrap());
    c.weld(); // what loading does
    assert_eq!(back, c);
}

#[test]
fn build_item_transform_scales() {
    let build = "  <item objectid=\"1\" transform=\"2 0 0 0 2 0 0 0 2 0 0 0\"/>\n";
    let m = valid(&package(&model("", &cube_object(1, ""), build)));
    assert_close(m.signed_volume(), 8.0);
    assert_eq!(m.bounds().max.to_array(), [2.0, 2.0, 2.0]);
}

#[test]
fn two_build_items_are_two_copies() {
    let build = concat!(
        "  <item objectid=\"1\" transform=\"1 0 0 0 1 0 0 0 1 0 0 0\"/>\n",
        "  <item objectid=\"1\" transform=\"1 0 0 0 1 0 0 0 1 5 0 0\"/>\n"
    );
    let m = valid(&package(&model("", &cube_object(1, ""), build)));
    assert_close(m.signed_volume(), 2.0);
    // Two separate shells: 2 × 8 welded vertices, 2 × 12 triangles, the second at x = 5 (the
    // translation is the last row of the 3MF matrix).
    assert_eq!((m.positions.len(), m.triangles.len()), (16, 24));
    assert_eq!(m.bounds().min.x, 0.0);
    assert_eq!(m.bounds().max.x, 6.0);
    let x_of_shell = |t: usize| m.corners(t)[0].x;
    assert!(x_of_shell(0) <= 1.0 && x_of_shell(12) >= 5.0);
}

#[test]
fn components_compose_transforms_component_first() {
    // Object 2 = the cube, plus the cube stretched 2× along x and lifted by 3. The item turns
    // object 2 by 90° about z (row vectors: x' = -y, y' = x) and moves it by 10 along x.
    let resources = format!(
        "{}  <object id=\"2\" type=\"model\">\n   <components>\n{}{}   </components>\n  </object>\n",
        cube_object(1, ""),
        "    <component objectid=\"1\"/>\n",
        "    <component objectid=\"1\" transform=\"2 0 0 0 1 0 0 0 1 0 0 3\"/>\n"
    );
    let build = "  <item objectid=\"2\" transform=\"0 1 0 -1 0 0 0 0 1 10 0 0\"/>\n";
    let m = valid(&package(&model("", &resources, build)));
    assert_close(m.signed_volume(), 3.0);
    // Stretch first, then turn: the long side ends up along y.
    let b = m.bounds();
    assert_eq!(b.min.to_array(), [9.0, 0.0, 0.0]);
    assert_eq!(b.max.to_array(), [10.0, 2.0, 4.0]);
}

#[test]
fn objects_outside_the_build_are_not_meshed() {
    let resources = format!(
        "{}{}",
        cube_object(1, ""),
        cube_object(7, " name=\"spare\"").replace("x=\"1\"", "x=\"100\"")
    );
    let m = valid(&package(&model("", &resources, ITEM1)));
    assert_close(m.signed_volume(), 1.0);
    assert_eq!(m.bounds().max.x, 1.0);
}

#[test]
fn root_part_found_through_rels() {
    let good = model("", &cube_object(1, ""), ITEM1);
    // A decoy at the conventional name, which must not be read.
    let decoy = model(
        "",
        &cube_object(1, ""),
        "  <item objectid=\"1\" transform=\"3 0 0 0 3 0 0 0 3 0 0 0\"/>\n",
    );
    for target in [
        "/3D/part.model",
        "3D/part.model",
        "./3D/Part.model",
        "/3D/p%61rt.model",
    ] {
        let bytes = zip(&[
            ("[Content_Types].xml", CONTENT_TYPES),
            ("_rels/.rels", &rels(target)),
            ("3D/3dmodel.model", &decoy),
            ("3D/part.model", &good),
        ]);
        assert_close(valid(&bytes).signed_volume(), 1.0);
    }
    // Without rels: the conventional name.
    let bytes = zip(&[("3D/3dmodel.model", &good)]);
    assert_close(valid(&bytes).signed_volume(), 1.0);
    // Rels naming a missing part, or none at all.
    let bytes = zip(&[
        ("_rels/.rels", &rels("/3D/gone.model")),
        ("3D/part.model", &good),
    ]);
    assert!(err3mf(&bytes).contains("not in the package"));
    let no_start = rels("/3D/part.model").replace("2013/01/3dmodel", "2013/01/printticket");
    let bytes = zip(&[("_rels/.rels", &no_start), ("3D/part.model", &good)]);
    assert!(err3mf(&bytes).contains("names no 3D model"));
}

#[test]
fn mirroring_transforms_keep_the_volume_positive() {
    let build = "  <item objectid=\"1\" transform=\"-1 0 0 0 1 0 0 0 1 0 0 0\"/>\n";
    let m = valid(&package(&model("", &cube_object(1, ""), build)));
    assert_close(m.signed_volume(), 1.0);
    assert_eq!(m.bounds().min.x, -1.0);
    // Two mirrors (component and item) make a rotation: no flip.
    let resources = format!(
        "{}  <object id=\"2\"><components><component objectid=\"1\" transform=\"1 0 0 0 -1 0 0 0 1 0 0 0\"/></components></object>\n",
        cube_object(1, "")
    );
    let build = "  <item objectid=\"2\" transform=\"-1 0 0 0 1 0 0 0 1 0 0 0\"/>\n";
    let m = valid(&package(&model("", &resources, build)));
    assert_close(m.signed_volume(), 1.0);
    assert_eq!(m.bounds().min.to_array(), [-1.0, -1.0, 0.0]);
}

#[test]
fn support_objects_are_skipped_other_objects_refused() {
    let support = cube_object(2, "").replace("type=\"model\"", "type=\"support\"");
    let resources = format!("{}{support}", cube_object(1, ""));
    let build = "  <item objectid=\"1\"/>\n  <item objectid=\"2\" transform=\"1 0 0 0 1 0 0 0 1 5 0 0\"/>\n";
    let m = valid(&package(&model("", &resources, build)));
    assert_close(m.signed_volume(), 1.0);
    let e = err3mf(&package(&model(
        "",
        &resources,
        "  <item objectid=\"2\"/>\n",
    )));
    assert!(e.contains("only support"), "{e}");
    let other = cube_object(1, "").replace("type=\"model\"", "type=\"other\"");
    let e = err3mf(&package(&model("", &other, ITEM1)));
    assert!(e.contains("\"other\""), "{e}");
}

#[test]
fn production_paths_are_followed() {
    let ns = " xmlns:p=\"http://schemas.microsoft.com/3dmanufacturing/production/2015/06\" requiredextensions=\"p\"";
    let root = model(
        ns,
        "  <object id=\"5\"><components><component p:path=\"/3D/Objects/cube.model\" objectid=\"1\" transform=\"1 0 0 0 1 0 0 0 1 0 0 2\"/></components></object>\n",
        "  <item objectid=\"5\"/>\n  <item p:path=\"/3D/Objects/cube.model\" objectid=\"1\"/>\n",
    );
    // The referenced part is in centimetres: its cube is 10 mm on a side.
    let objects = model("", &cube_object(1, ""), "").replace("millimeter", "centimeter");
    let bytes = zip(&[
        ("_rels/.rels", &rels("/3D/3dmodel.model")),
        ("3D/3dmodel.model", &root),
        ("3D/Objects/cube.model", &objects),
    ]);
    let m = valid(&bytes);
    assert_close(m.signed_volume(), 2000.0);
    assert_eq!(m.bounds().max.z, 12.0);
    // A missing referenced part.
    let bytes = zip(&[
        ("_rels/.rels", &rels("/3D/3dmodel.model")),
        ("3D/3dmodel.model", &root),
    ]);
    assert!(err3mf(&bytes).contains("does not hold"));
    // An unsupported required extension.
    let beams = " xmlns:b=\"http://schemas.microsoft.com/3dmanufacturing/beamlattice/2017/02\" requiredextensions=\"b\"";
    let e = err3mf(&package(&model(beams, &cube_object(1, ""), ITEM1)));
    assert!(e.contains("requires the 3MF extension"), "{e}");
}

#[test]
fn reference_errors_are_refused() {
    let cube = cube_object(1, "");
    let comp = |id: u32, to: u32| {
        format!(
            "  <object id=\"{id}\"><components><component objectid=\"{to}\"/></components></object>\n"
        )
    };
    let cycle = format!("{cube}{}{}", comp(2, 3), comp(3, 2));
    let e = err3mf(&package(&model("", &cycle, "  <item objectid=\"2\"/>\n")));
    assert!(
        e.contains("contains itself") && e.contains("2 → 3 → 2"),
        "{e}"
    );
    let e = err3mf(&package(&model("", &cube, "  <item objectid=\"9\"/>\n")));
    assert!(e.contains("object 9") && e.contains("line 29"), "{e}");
    // Doubling 30 times: 12 · 2^30 triangles from a tiny file.
    let mut res = cube.clone();
    for id in 2..32 {
        let c = id - 1;
        res.push_str(&format!(
            "  <object id=\"{id}\"><components><component objectid=\"{c}\"/><component objectid=\"{c}\" transform=\"1 0 0 0 1 0 0 0 1 0 0 1\"/></components></object>\n"
        ));
    }
    let t = std::time::Instant::now();
    let e = err3mf(&package(&model("", &res, "  <item objectid=\"31\"/>\n")));
    assert!(e.contains("expands to"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 1.0);
    // Vertex index out of range, and absurd ones.
    for bad in ["8", "99999999999", "-1", "1.5", ""] {
        let xml = model(
            "",
            &cube.replacen("v3=\"3\"", &format!("v3=\"{bad}\""), 1),
            ITEM1,
        );
        let e = err3mf(&package(&xml));
        assert!(
            e.contains("3D/3dmodel.model: line ") && e.contains("v3"),
            "{bad}: {e}"
        );
    }
    // Bad numbers and transforms.
    for (from, to) in [
        ("x=\"1\"", "x=\"1e999\""),
        ("x=\"1\"", "x=\"nan\""),
        ("x=\"1\"", "x=\"1.\""),
        (
            "<item objectid=\"1\"/>",
            "<item objectid=\"1\" transform=\"1 0 0\"/>",
        ),
        ("<item objectid=\"1\"/>", "<item objectid=\"0\"/>"),
        ("millimeter", "furlong"),
    ] {
        let xml = model("", &cube, ITEM1).replacen(from, to, 1);
        assert!(load3mf(&package(&xml)).is_err(), "{to} accepted");
    }
}

#[test]
fn truncated_and_malformed_xml_is_refused_with_its_place() {
    let xml = model("", &cube_object(1, ""), ITEM1);
    let end = xml.find("</model>").unwrap() + "</model>".len();
    // Every cut before the root element closes.
    for cut in (1..end).step_by(7).chain([end - 1, end - 2]) {
        let e = err3mf(&package(&xml[..cut]));
        assert!(e.contains("3D/3dmodel.model: "), "cut {cut}: {e}");
    }
    // Cut after it: still whole.
    assert_close(valid(&package(&xml[..end])).signed_volume(), 1.0);
    for (from, to, want) in [
        (
            "<vertex x=\"0\" y=\"0\" z=\"0\"/>",
            "<vertex x=\"0\" y=\"0\" z=\"0\">",
            "closes <vertex>",
        ),
        ("y=\"1\" z=\"0\"", "y=1 z=\"0\"", "not quoted"),
        ("y=\"1\" z=\"0\"", "y=\"1\"z=\"0\"", "expected an attribute"),
        ("y=\"1\" z=\"0\"", "y=\"1\" y=\"0\"", "given twice"),
        ("</vertices>", "</vertice>", "closes <vertices>"),
        ("</build>", "", "closes <build>"),
        ("<build>", "<build><build>", "not allowed"),
        ("hand-made", "hand-made & co", "entity"),
        ("<resources>", "<!DOCTYPE x><resources>", "DTD"),
        ("</model>", "</model><model/>", "second root"),
    ] {
        assert!(xml.contains(from), "{from}");
        let e = err3mf(&package(&xml.replacen(from, to, 1)));
        assert!(e.contains("3D/3dmodel.model: line "), "{to}: {e}");
        assert!(e.contains(want), "{to}: {e}");
    }
    // A truncated zip.
    let bytes = package(&xml);
    for cut in [bytes.len() / 2, bytes.len() - 1, 30] {
        assert!(load3mf(&bytes[..cut]).is_err());
    }
}

// ------------------------------------------------------------------------------------------
// GLB by hand

/// A GLB holding the tetrahedron (0,0,0), (1,0,0), (0,1,0), (0,0,1) m, outward, u16 indices;
/// `json_edit` rewrites the JSON before it is packed.
fn glb(json_edit: impl Fn(String) -> String) -> Vec<u8> {
    let mut bin = Vec::new();
    for p in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in [0u16, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    assert_eq!(bin.len(), 72);
    let json = json_edit(
        r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
"meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],
"buffers":[{"byteLength":72}],
"bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":48},{"buffer":0,"byteOffset":48,"byteLength":24}],
"accessors":[{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,1]},
{"bufferView":1,"componentType":5123,"count":12,"type":"SCALAR"}]}"#
            .to_string(),
    );
    let mut json = json.into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

fn load_glb(bytes: &[u8]) -> Result<Mesh, MeshError> {
    load_bytes(
        bytes,
        Format::Gltf,
        Path::new("t.glb"),
        &LoadOptions::default(),
    )
}

#[test]
fn glb_tetrahedron_and_node_transforms() {
    let mut m = load_glb(&glb(|j| j)).unwrap();
    validate(&mut m, Path::new("t.glb"), &ValidateOptions::default()).unwrap();
    assert_close(m.signed_volume(), 1e9 / 6.0); // 1/6 m³ in mm³
    // A mirroring node scale keeps the volume positive.
    let mirrored = glb(|j| j.replace(r#"{"mesh":0}"#, r#"{"mesh":0,"scale":[-2,1,1]}"#));
    assert_close(load_glb(&mirrored).unwrap().signed_volume(), 2e9 / 6.0);
    // A node reached twice is refused (the hierarchy must be a tree), so is a cycle.
    let twice = glb(|j| j.replace(r#""nodes":[0]}"#, r#""nodes":[0,0]}"#));
    assert!(load_glb(&twice).unwrap_err().to_string().contains("twice"));
    let cycle = glb(|j| j.replace(r#"{"mesh":0}"#, r#"{"mesh":0,"children":[0]}"#));
    assert!(load_glb(&cycle).is_err());
}

/// Loads inside catch_unwind: a panic is a test failure, and so is the loader's own
/// "panicked" error (its last-resort net caught something a check should have).
fn no_panic(bytes: &[u8], format: Format) -> Result<Mesh, String> {
    let r = std::panic::catch_unwind(|| {
        let p = Path::new("fuzz");
        let mut m = load_bytes(bytes, format, p, &LoadOptions::default())?;
        validate(&mut m, p, &ValidateOptions::default())?;
        Ok::<_, MeshError>(m)
    });
    match r {
        Err(_) => Err("PANIC".into()),
        Ok(Err(e)) if e.to_string().contains("panicked") => Err(format!("PANIC: {e}")),
        Ok(r) => Ok(r.map_err(|e| e.to_string())?),
    }
}

#[test]
fn malformed_glb_files_are_errors_not_panics() {
    let cases = [
        // The two that panicked the gltf crate's validation and reader.
        (
            "POSITION accessor 99",
            glb(|j| j.replace(r#""POSITION":0"#, r#""POSITION":99"#)),
            "accessor 99",
        ),
        (
            "float index accessor",
            glb(|j| j.replace(r#""componentType":5123"#, r#""componentType":5126"#)),
            "component type",
        ),
        (
            "bad stride",
            glb(|j| j.replace(r#""byteLength":48}"#, r#""byteLength":48,"byteStride":4}"#)),
            "stride",
        ),
        (
            "count too big",
            glb(|j| j.replace(r#""count":12"#, r#""count":13"#)),
            "overrun",
        ),
        (
            "count 0",
            glb(|j| j.replace(r#""count":12"#, r#""count":0"#)),
            "count 0",
        ),
        (
            "view past buffer",
            glb(|j| j.replace(r#""byteOffset":48"#, r#""byteOffset":52"#)),
            "overruns",
        ),
        (
            "index past vertices",
            glb(|j| j.replace(r#""count":4"#, r#""count":3"#)),
            "out of range",
        ),
        (
            "no such view",
            glb(|j| j.replace(r#""bufferView":1"#, r#""bufferView":7"#)),
            "buffer view 7",
        ),
        (
            "no such mesh",
            glb(|j| j.replace(r#"{"mesh":0}"#, r#"{"mesh":3}"#)),
            "mesh 3",
        ),
        (
            "no such node",
            glb(|j| j.replace(r#""nodes":[0]}"#, r#""nodes":[5]}"#)),
            "node 5",
        ),
        (
            "position as VEC2",
            glb(|j| j.replace(r#""type":"VEC3""#, r#""type":"VEC2""#)),
            "type",
        ),
        (
            "draco",
            glb(|j| {
                j.replacen(
                    '{',
                    r#"{"extensionsRequired":["KHR_draco_mesh_compression"],"#,
                    1,
                )
            }),
            "draco",
        ),
    ];
    for (what, bytes, want) in cases {
        let e = no_panic(&bytes, Format::Gltf)
            .err()
            .unwrap_or_else(|| panic!("{what}: accepted"));
        assert!(!e.contains("PANIC"), "{what}: {e}");
        assert!(e.contains("fuzz") && e.contains(want), "{what}: {e}");
    }
    // The GLB container itself: short header length, chunk past the end.
    let mut b = glb(|j| j);
    b[8..12].copy_from_slice(&3u32.to_le_bytes());
    assert!(
        no_panic(&b, Format::Gltf)
            .unwrap_err()
            .contains("GLB header")
    );
    let mut b = glb(|j| j);
    b[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(
        no_panic(&b, Format::Gltf)
            .unwrap_err()
            .contains("past the end")
    );
}

// ------------------------------------------------------------------------------------------
// Mutation fuzz

/// xorshift64*: deterministic.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One random mutation: flipped bytes, a truncation, a duplicated or deleted range, inserted
/// digits or XML/JSON punctuation.
fn mutate(rng: &mut Rng, src: &[u8]) -> Vec<u8> {
    let mut b = src.to_vec();
    for _ in 0..1 + rng.below(3) {
        let n = b.len();
        if n == 0 {
            break;
        }
        let i = rng.below(n);
        match rng.below(7) {
            0 => b[i] ^= 1 << rng.below(8),
            1 => b[i] = rng.next() as u8,
            2 => b.truncate(i),
            3 => {
                let len = rng.below(64.min(n - i)) + 1;
                let dup = b[i..i + len].to_vec();
                let at = rng.below(b.len());
                b.splice(at..at, dup);
            }
            4 => {
                let len = rng.below(16.min(n - i)) + 1;
                b.drain(i..i + len);
            }
            5 => {
                let digits: Vec<u8> = (0..1 + rng.below(12))
                    .map(|_| b'0' + rng.below(10) as u8)
                    .collect();
                b.splice(i..i, digits);
            }
            _ => {
                let p = b"<>/\"'&=-.e;:{}[],9 \n"[rng.below(20)];
                b[i] = p;
            }
        }
    }
    b
}

fn fuzz(name: &str, seed: &[u8], format: Format, rounds: usize, rng: &mut Rng) -> usize {
    assert!(
        no_panic(seed, format).is_ok(),
        "{name}: the seed itself fails"
    );
    let mut ok = 0;
    for k in 0..rounds {
        let m = mutate(rng, seed);
        match no_panic(&m, format) {
            Err(e) if e.contains("PANIC") => {
                panic!("{name}: mutation {k} ({} bytes) panicked: {e}", m.len())
            }
            Err(_) => {}
            Ok(_) => ok += 1,
        }
    }
    ok
}

#[test]
fn mutations_never_panic_any_reader() {
    let t = std::time::Instant::now();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let cube = Mesh::cube(1.0);
    // A tetrahedron, by hand.
    let ascii = "solid t\n".to_string()
        + " facet normal 0 0 -1\n  outer loop\n   vertex 0 0 0\n   vertex 0 1 0\n   vertex 1 0 0\n  endloop\n endfacet\n"
        + " facet normal 0 -1 0\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 0 1\n  endloop\n endfacet\n"
        + " facet normal -1 0 0\n  outer loop\n   vertex 0 0 0\n   vertex 0 0 1\n   vertex 0 1 0\n  endloop\n endfacet\n"
        + " facet normal 1 1 1\n  outer loop\n   vertex 1 0 0\n   vertex 0 1 0\n   vertex 0 0 1\n  endloop\n endfacet\n"
        + "endsolid t\n";
    let resources = format!(
        "{}  <object id=\"2\"><components><component objectid=\"1\"/><component objectid=\"1\" transform=\"1 0 0 0 1 0 0 0 1 3 0 0\"/></components></object>\n",
        cube_object(1, "")
    );
    let model_xml = model(
        "",
        &resources,
        "  <item objectid=\"2\" transform=\"-1 0 0 0 1 0 0 0 1 0 0 0\"/>\n",
    );
    let r = rels("/3D/3dmodel.model");
    let seeds: Vec<(&str, Vec<u8>, Format)> = vec![
        ("binary STL", write_stl(&cube), Format::Stl),
        ("ASCII STL", ascii.into_bytes(), Format::Stl),
        ("OBJ", write_obj(&cube), Format::Obj),
        ("GLB", glb(|j| j), Format::Gltf),
        ("3MF zip", package(&model_xml), Format::ThreeMf),
    ];
    let mut summary = Vec::new();
    for (name, seed, format) in &seeds {
        let ok = fuzz(name, seed, *format, 1000, &mut rng);
        summary.push(format!("{name}: {ok}/1000 still load"));
    }
    // 3MF: mutate the XML inside, then zip it again, so the XML reader sees the damage.
    for (k, (entry, text)) in [("3D/3dmodel.model", &model_xml), ("_rels/.rels", &r)]
        .into_iter()
        .enumerate()
    {
        let mut ok = 0;
        let rounds = if k == 0 { 3000 } else { 500 };
        for i in 0..rounds {
            let m = mutate(&mut rng, text.as_bytes());
            let m = String::from_utf8_lossy(&m).into_owned();
            let bytes = if k == 0 {
                zip(&[("_rels/.rels", &r), (entry, &m)])
            } else {
                zip(&[(entry, &m), ("3D/3dmodel.model", &model_xml)])
            };
            match no_panic(&bytes, Format::ThreeMf) {
                Err(e) if e.contains("PANIC") => {
                    panic!("3MF {entry} mutation {i} panicked: {e}\n{m}")
                }
                Err(_) => {}
                Ok(_) => ok += 1,
            }
        }
        summary.push(format!("3MF {entry}: {ok}/{rounds} still load"));
    }
    // GLB: mutate the JSON inside and pack it again, so the structural checks see the damage.
    let mut ok = 0;
    let json = std::cell::RefCell::new(String::new());
    glb(|j| {
        *json.borrow_mut() = j.clone();
        j
    });
    let json = json.into_inner();
    for i in 0..1500 {
        let m = String::from_utf8_lossy(&mutate(&mut rng, json.as_bytes())).into_owned();
        match no_panic(&glb(|_| m.clone()), Format::Gltf) {
            Err(e) if e.contains("PANIC") => panic!("GLB JSON mutation {i} panicked: {e}\n{m}"),
            Err(_) => {}
            Ok(_) => ok += 1,
        }
    }
    summary.push(format!("GLB JSON: {ok}/1500 still load"));
    // Every format's bytes through every other reader.
    for (_, seed, _) in &seeds {
        for format in [Format::Obj, Format::Stl, Format::Gltf, Format::ThreeMf] {
            let e = no_panic(seed, format);
            assert!(!matches!(&e, Err(e) if e.contains("PANIC")), "{e:?}");
        }
    }
    eprintln!(
        "{} in {:.1} s",
        summary.join("; "),
        t.elapsed().as_secs_f64()
    );
}
