// The viewer's 3D viewport (crates/viewer/src/render.rs): a lit, per-vertex coloured mesh,
// cut by an optional clipping plane. Flat normals come with each vertex.

struct Uniforms {
    view_proj: mat4x4<f32>,
    // The clipping plane: fragments with dot(normal, p) > offset are discarded; a zero normal
    // keeps everything.
    clip: vec4<f32>,
    // The eye's position (w unused).
    eye: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    // 1: the clipping plane cuts it; 0: never (the cap, the close-up).
    @location(3) clipped: f32,
};

struct VertexOut {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    @location(3) clipped: f32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    o.clip_position = u.view_proj * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.colour = v.colour;
    o.clipped = v.clipped;
    return o;
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    if (f.clipped > 0.5 && dot(u.clip.xyz, u.clip.xyz) > 0.0 && dot(u.clip.xyz, f.world) > u.clip.w) {
        discard;
    }
    let to_eye = normalize(u.eye.xyz - f.world);
    let n = normalize(f.normal);
    // Two-sided headlight, with a little ambient, so the inside seen through the cut is lit.
    let diffuse = abs(dot(n, to_eye));
    let shade = 0.35 + 0.65 * diffuse;
    return vec4<f32>(f.colour.rgb * shade, f.colour.a);
}
