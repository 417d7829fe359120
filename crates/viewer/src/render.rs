//! The 3D viewport on the GPU: `shaders/viewer.wgsl` drawn inside egui's own render pass
//! through egui-wgpu's paint callback ([`egui_wgpu::CallbackTrait`]). The pipeline and its
//! buffers live in egui-wgpu's callback resources, made once ([`init`]); each frame the
//! callback writes the uniforms and re-uploads a layer's vertices only when its version
//! changed (after a dab of paint, a new cut, a new close-up).
//!
//! Vertices carry flat normals and colours, so the mesh is drawn unindexed; [`mesh_vertices`]
//! and [`cap_vertices`] build them on the CPU (testable without a GPU).

use geom::glam::{Mat4, Vec3, Vec4};
use std::sync::Arc;

/// The shader's source (listed in the workspace's shader test).
pub const SHADER: &str = include_str!("../../../shaders/viewer.wgsl");
/// The shaders this crate owns.
pub const SHADERS: &[(&str, &str)] = &[("viewer.wgsl", SHADER)];
/// The depth buffer egui is asked for (`NativeOptions::depth_buffer`) and its format.
pub const DEPTH_BITS: u8 = 32;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// One vertex as the shader reads it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// mm.
    pub position: [f32; 3],
    /// The face's unit normal.
    pub normal: [f32; 3],
    /// Linear 0..1 RGBA as written to the (non-sRGB) target.
    pub colour: [f32; 4],
    /// 1 when the clipping plane cuts it away.
    pub clipped: f32,
}

/// The shader's uniforms.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Uniforms {
    /// Model to clip space.
    pub view_proj: [[f32; 4]; 4],
    /// Plane normal (xyz) and offset (w); a zero normal disables it.
    pub clip: [f32; 4],
    /// The eye.
    pub eye: [f32; 4],
}

impl Uniforms {
    /// From the camera matrix, the eye and the clipping plane (normal, offset).
    pub fn new(view_proj: Mat4, eye: Vec3, clip: Option<(Vec3, f32)>) -> Uniforms {
        let clip = clip.map_or(Vec4::ZERO, |(n, d)| n.extend(d));
        Uniforms {
            view_proj: view_proj.to_cols_array_2d(),
            clip: clip.to_array(),
            eye: eye.extend(1.0).to_array(),
        }
    }
}

fn rgba(c: [u8; 3]) -> [f32; 4] {
    [
        c[0] as f32 / 255.0,
        c[1] as f32 / 255.0,
        c[2] as f32 / 255.0,
        1.0,
    ]
}

/// The mesh's triangles with per-vertex colours (`colours[i]` for vertex i) and flat normals.
pub fn mesh_vertices(mesh: &geom::Mesh, colours: &[[u8; 3]], clipped: bool) -> Vec<Vertex> {
    let mut out = Vec::with_capacity(3 * mesh.triangles.len());
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let n = mesh.triangle_normal(t).to_array();
        for &i in tri {
            out.push(Vertex {
                position: mesh.positions[i as usize].to_array(),
                normal: n,
                colour: rgba(colours.get(i as usize).copied().unwrap_or([200, 200, 200])),
                clipped: if clipped { 1.0 } else { 0.0 },
            });
        }
    }
    out
}

/// Triangles of one colour, never clipped (the cap of the cut).
pub fn cap_vertices(tris: &[[Vec3; 3]], colour: [u8; 3]) -> Vec<Vertex> {
    tris.iter()
        .flat_map(|t| {
            let n = (t[1] - t[0])
                .cross(t[2] - t[0])
                .normalize_or_zero()
                .to_array();
            t.map(|p| Vertex {
                position: p.to_array(),
                normal: n,
                colour: rgba(colour),
                clipped: 0.0,
            })
        })
        .collect()
}

/// A layer of the scene: an id (its slot), a version, and its vertices.
#[derive(Clone)]
pub struct Layer {
    /// Its slot (0: the model, 1: the cap, 2: the close-up).
    pub slot: usize,
    /// Re-uploaded when this changes.
    pub version: u64,
    /// The vertices.
    pub vertices: Arc<Vec<Vertex>>,
}

struct Uploaded {
    buffer: wgpu::Buffer,
    count: u32,
    version: u64,
}

/// The GPU side of the scene, kept in egui-wgpu's callback resources.
struct SceneGpu {
    pipeline: wgpu::RenderPipeline,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    slots: Vec<Option<Uploaded>>,
    draw: Vec<usize>,
}

/// Makes the pipeline and stores it in the renderer's callback resources.
pub fn init(rs: &egui_wgpu::RenderState) {
    let device = &rs.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("viewer.wgsl"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("viewer uniforms"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("viewer"),
        bind_group_layouts: &[Some(&bgl)],
        immediate_size: 0,
    });
    let attrs =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32];
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("viewer"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs,
            })],
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: rs.target_format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        primitive: wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        multiview_mask: None,
        cache: None,
    });
    let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("viewer uniforms"),
        size: std::mem::size_of::<Uniforms>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("viewer uniforms"),
        layout: &bgl,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: uniforms.as_entire_binding(),
        }],
    });
    rs.renderer.write().callback_resources.insert(SceneGpu {
        pipeline,
        uniforms,
        bind_group,
        slots: Vec::new(),
        draw: Vec::new(),
    });
}

/// One frame of the viewport.
pub struct SceneCallback {
    /// The uniforms of this frame.
    pub uniforms: Uniforms,
    /// The layers to draw.
    pub layers: Vec<Layer>,
}

impl egui_wgpu::CallbackTrait for SceneCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(gpu) = resources.get_mut::<SceneGpu>() else {
            return Vec::new();
        };
        queue.write_buffer(&gpu.uniforms, 0, bytemuck::bytes_of(&self.uniforms));
        gpu.draw.clear();
        for l in &self.layers {
            if gpu.slots.len() <= l.slot {
                gpu.slots.resize_with(l.slot + 1, || None);
            }
            let stale = gpu.slots[l.slot]
                .as_ref()
                .is_none_or(|u| u.version != l.version);
            if stale {
                gpu.slots[l.slot] = (!l.vertices.is_empty()).then(|| {
                    use wgpu::util::DeviceExt;
                    Uploaded {
                        buffer: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                            label: Some("viewer vertices"),
                            contents: bytemuck::cast_slice(&l.vertices),
                            usage: wgpu::BufferUsages::VERTEX,
                        }),
                        count: l.vertices.len() as u32,
                        version: l.version,
                    }
                });
            }
            gpu.draw.push(l.slot);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(gpu) = resources.get::<SceneGpu>() else {
            return;
        };
        pass.set_pipeline(&gpu.pipeline);
        pass.set_bind_group(0, &gpu.bind_group, &[]);
        for &s in &gpu.draw {
            if let Some(Some(u)) = gpu.slots.get(s) {
                pass.set_vertex_buffer(0, u.buffer.slice(..));
                pass.draw(0..u.count, 0..1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uniforms_and_vertex_match_the_shaders_layout() {
        let module = naga::front::wgsl::parse_str(SHADER).expect("parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("lays out");
        let find = |name: &str| {
            module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(name))
                .map(|(h, t)| (h, t.clone()))
                .expect(name)
        };
        let (h, _) = find("Uniforms");
        assert_eq!(layouter[h].size as usize, std::mem::size_of::<Uniforms>());
        assert_eq!(std::mem::size_of::<Vertex>(), 44);
        let m = geom::Mesh::cube(1.0);
        let v = mesh_vertices(&m, &[[255, 0, 0]; 8], true);
        assert_eq!(v.len(), 36);
        assert!(
            v.iter()
                .all(|x| x.colour == [1.0, 0.0, 0.0, 1.0] && x.clipped == 1.0)
        );
    }
}
