//! The shell's thickness ζ over S (§4.3) and the surface area each surface beam stands for
//! (eq. 6), from one map so the budget pays for the shell that is printed.
//!
//! S is first refined (`geom::Mesh::refined`) until no edge is longer than half the median
//! surface beam, so a CAD part's long facets do not leave ζ set by a few corners and most
//! surface beams standing for no area. Each vertex of that S reads ζ from the frame's nearest
//! outer face of E_S (a face whose three nodes carry surface beams: the paper's "triangle of
//! three surface beams"), linear over it from 2 × each node's mean surface-beam radius. A face
//! the shape's cut left with an interior node is not one: its interior node has no surface
//! beam, and reading ζ = 0 there printed holes in the shell. ζ is then linear over S's
//! triangles, so the shell's volume is Σ_v A_v ζ_v (A_v a third of the area of S's triangles
//! at v) = Σ_j 2 r_j a_j with a_j = Σ over j's two nodes i of A_i / c_i, A_i = Σ_v A_v w_vi the
//! area node i carries and c_i its count of surface beams. The a_j sum to S's area.

use crate::initial::FrameModel;
use geom::bvh::MeshBvh;
use geom::glam::DVec3;

/// Where each vertex of S reads ζ: an E_S face's nodes and the vertex's barycentric weights
/// on it (the closest point's).
#[derive(Clone, Debug, PartialEq)]
pub struct ShellMap {
    /// S, refined: the surface the shell is printed from.
    pub surface: geom::Mesh,
    /// Per vertex of `surface`.
    pub at: Vec<([u32; 3], [f64; 3])>,
}

/// Surface beams at each node.
fn surface_beams(m: &FrameModel) -> Vec<usize> {
    let mut count = vec![0usize; m.nodes.len()];
    for (j, e) in m.beams.iter().enumerate() {
        if m.beam_on_surface[j] {
            for &n in e {
                count[n as usize] += 1;
            }
        }
    }
    count
}

/// The barycentric weights of the point of triangle abc closest to p.
fn barycentric_closest(p: DVec3, [a, b, c]: [DVec3; 3]) -> [f64; 3] {
    crate::solid::triangle_closest(p.to_array(), a.to_array(), b.to_array(), c.to_array()).1
}

impl ShellMap {
    /// The map of frame `m` in the part of `surface`; all weights 0 (no shell) when the frame
    /// has no E_S face.
    pub fn new(m: &FrameModel, surface: &MeshBvh) -> ShellMap {
        let count = surface_beams(m);
        let faces: Vec<[u32; 3]> = m
            .faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&i| count[i as usize] > 0))
            // A face a merge collapsed (two corners one node) has no barycentric weights.
            .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .collect();
        let node = |i: u32| DVec3::from(m.nodes[i as usize]);
        let mut lengths: Vec<f64> = (0..m.beams.len())
            .filter(|&j| m.beam_on_surface[j])
            .map(|j| node(m.beams[j][0]).distance(node(m.beams[j][1])))
            .collect();
        lengths.sort_by(f64::total_cmp);
        let median = lengths.get(lengths.len() / 2).copied().unwrap_or(0.0);
        let surface = surface.mesh().refined((0.5 * median) as f32);
        let vertices = &surface.positions;
        if faces.is_empty() {
            return ShellMap {
                at: vec![([0; 3], [0.0; 3]); vertices.len()],
                surface,
            };
        }
        let outer = MeshBvh::new(geom::Mesh::new(
            m.nodes.iter().map(|&p| DVec3::from(p).as_vec3()).collect(),
            faces.clone(),
        ));
        let at = vertices
            .iter()
            .map(|&v| {
                // No closest face (every E_S face degenerate): no shell there, not a panic.
                outer
                    .closest(v, f32::INFINITY)
                    .map_or(([0; 3], [0.0; 3]), |c| {
                        let f = faces[c.triangle as usize];
                        (f, barycentric_closest(v.as_dvec3(), f.map(node)))
                    })
            })
            .collect();
        ShellMap { surface, at }
    }

    /// ζ at each vertex of S for the radii of `m`, mm (0 everywhere without an E_S face).
    pub fn zeta(&self, m: &FrameModel) -> Vec<f64> {
        let count = surface_beams(m);
        let mut sum = vec![0.0f64; m.nodes.len()];
        for (j, e) in m.beams.iter().enumerate() {
            if m.beam_on_surface[j] {
                for &n in e {
                    sum[n as usize] += m.radii[j];
                }
            }
        }
        let node = |i: u32| 2.0 * sum[i as usize] / count[i as usize].max(1) as f64;
        self.at
            .iter()
            .map(|(f, w)| (0..3).map(|k| w[k] * node(f[k])).sum())
            .collect()
    }

    /// The area a_j each surface beam of `m` stands for (0 for interior beams), mm², so that
    /// Σ_j 2 r_j a_j is the printed shell's volume to first order.
    pub fn areas(&self, m: &FrameModel) -> Vec<f64> {
        let mesh = &self.surface;
        let mut vertex = vec![0.0f64; mesh.positions.len()];
        for t in 0..mesh.triangles.len() {
            let third = geom::mesh::triangle_area(mesh.corners(t)) / 3.0;
            for &v in &mesh.triangles[t] {
                vertex[v as usize] += third;
            }
        }
        let mut carried = vec![0.0f64; m.nodes.len()];
        for ((f, w), a) in self.at.iter().zip(&vertex) {
            for k in 0..3 {
                carried[f[k] as usize] += a * w[k];
            }
        }
        let count = surface_beams(m);
        m.beams
            .iter()
            .enumerate()
            .map(|(j, e)| {
                if m.beam_on_surface[j] {
                    e.iter()
                        .map(|&i| carried[i as usize] / count[i as usize] as f64)
                        .sum()
                } else {
                    0.0
                }
            })
            .collect()
    }
}
