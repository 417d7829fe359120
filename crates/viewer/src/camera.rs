//! The orbit camera: a target, a yaw about +z (up), a pitch and a distance; drag to orbit,
//! shift- or right-drag to pan, scroll to zoom. It gives the view–projection matrix the
//! shader uses and the picking ray under a point of the viewport.

use geom::glam::{Mat4, Vec3, Vec4};

/// The right-handed view matrix of an eye looking at `target` with `up` (glam 0.34 has no
/// projection helpers, so they are written here).
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Mat4 {
    let f = (target - eye).normalize_or(Vec3::NEG_Z);
    let s = f.cross(up).normalize_or(Vec3::X);
    let u = s.cross(f);
    Mat4::from_cols(
        Vec4::new(s.x, u.x, -f.x, 0.0),
        Vec4::new(s.y, u.y, -f.y, 0.0),
        Vec4::new(s.z, u.z, -f.z, 0.0),
        Vec4::new(-s.dot(eye), -u.dot(eye), f.dot(eye), 1.0),
    )
}

/// The right-handed perspective projection to wgpu's clip space (depth 0 at `near`, 1 at
/// `far`).
pub fn perspective(fov_y: f32, aspect: f32, near: f32, far: f32) -> Mat4 {
    let f = 1.0 / (0.5 * fov_y).tan();
    let r = far / (near - far);
    Mat4::from_cols(
        Vec4::new(f / aspect, 0.0, 0.0, 0.0),
        Vec4::new(0.0, f, 0.0, 0.0),
        Vec4::new(0.0, 0.0, r, -1.0),
        Vec4::new(0.0, 0.0, r * near, 0.0),
    )
}

/// An orbit camera, z up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// The point it orbits, mm.
    pub target: Vec3,
    /// Turn about +z, radians.
    pub yaw: f32,
    /// Elevation above the xy plane, radians (kept within ±89°).
    pub pitch: f32,
    /// Distance from the target, mm.
    pub distance: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera {
            target: Vec3::ZERO,
            yaw: -0.9,
            pitch: 0.45,
            distance: 100.0,
            fov_y: 35f32.to_radians(),
        }
    }
}

impl OrbitCamera {
    /// Looks at the whole box from the current direction.
    pub fn frame(&mut self, b: geom::mesh::Aabb) {
        self.target = b.center();
        let r = 0.5 * b.size().length().max(1e-3);
        self.distance = r / (0.5 * self.fov_y).sin() * 1.05;
    }

    /// The eye's position.
    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * Vec3::new(cp * cy, cp * sy, sp)
    }

    /// Orbits by (dx, dy) radians.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx;
        let lim = 89f32.to_radians();
        self.pitch = (self.pitch + dy).clamp(-lim, lim);
    }

    /// Pans by a drag of (dx, dy) pixels in a viewport `height` pixels high.
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let view = look_at(self.eye(), self.target, Vec3::Z);
        let right = view.row(0).truncate();
        let up = view.row(1).truncate();
        let mm_per_px = 2.0 * self.distance * (0.5 * self.fov_y).tan() / height.max(1.0);
        self.target += (-dx * right + dy * up) * mm_per_px;
    }

    /// Zooms by a factor (> 1 closer).
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.distance / factor).clamp(1e-2, 1e6);
        }
    }

    fn near_far(&self) -> (f32, f32) {
        (
            (self.distance * 0.01).max(1e-3),
            self.distance * 20.0 + 10.0,
        )
    }

    /// The view–projection matrix (wgpu's depth range 0..1) for a viewport of `aspect`.
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let (n, f) = self.near_far();
        perspective(self.fov_y, aspect.max(1e-3), n, f) * look_at(self.eye(), self.target, Vec3::Z)
    }

    /// The ray (origin, unit direction) through the viewport point at normalised device
    /// coordinates (x right, y up, both −1..1).
    pub fn ray(&self, ndc_x: f32, ndc_y: f32, aspect: f32) -> (Vec3, Vec3) {
        let inv = self.view_proj(aspect).inverse();
        let a = inv.project_point3(Vec3::new(ndc_x, ndc_y, 0.0));
        let b = inv.project_point3(Vec3::new(ndc_x, ndc_y, 1.0));
        (a, (b - a).normalize_or(Vec3::NEG_Z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_centre_ray_goes_from_the_eye_to_the_target() {
        let mut c = OrbitCamera::default();
        c.orbit(0.3, -0.2);
        c.pan(10.0, 5.0, 600.0);
        c.zoom(1.5);
        let (o, d) = c.ray(0.0, 0.0, 1.6);
        let to_target = (c.target - c.eye()).normalize();
        assert!(d.dot(to_target) > 0.99999, "{d} vs {to_target}");
        // The origin lies on the line from the eye through the target.
        assert!((o - c.eye()).cross(to_target).length() < 1e-3);
        // The target projects to the viewport's centre.
        let p = c.view_proj(1.6).project_point3(c.target);
        assert!(p.x.abs() < 1e-5 && p.y.abs() < 1e-5 && (0.0..1.0).contains(&p.z));
    }
}
