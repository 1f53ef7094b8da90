//! Poses, oriented boxes and the three frames of the method.
//!
//! - world (sensor or map) frame: z up;
//! - object frame O: origin at the box centre, +x along the heading, metres;
//! - model frame M: O scaled by [`model_scale`] so the longest half-extent maps to 0.44.

/// A 4-DoF pose: translation and yaw about +z. The object frame in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Centre x (m).
    pub x: f32,
    /// Centre y (m).
    pub y: f32,
    /// Centre z (m).
    pub z: f32,
    /// Heading about +z (rad).
    pub yaw: f32,
}

impl Pose {
    /// A pose from its parts.
    pub const fn new(x: f32, y: f32, z: f32, yaw: f32) -> Self {
        Self { x, y, z, yaw }
    }

    /// World point to object frame: `R(-yaw) (p - t)`.
    pub fn to_object(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = (libm::sinf(self.yaw), libm::cosf(self.yaw));
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy, p[2] - self.z]
    }

    /// Object point to world frame: `R(yaw) p + t`.
    pub fn to_world(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = (libm::sinf(self.yaw), libm::cosf(self.yaw));
        [
            c * p[0] - s * p[1] + self.x,
            s * p[0] + c * p[1] + self.y,
            p[2] + self.z,
        ]
    }

    /// The pose's parameters as `[x, y, z, yaw]`.
    pub const fn to_array(&self) -> [f32; 4] {
        [self.x, self.y, self.z, self.yaw]
    }

    /// `self` moved by `d` (componentwise; yaw wrapped to (-pi, pi]).
    pub fn offset(&self, d: [f32; 4]) -> Self {
        Self::new(
            self.x + d[0],
            self.y + d[1],
            self.z + d[2],
            wrap_angle(self.yaw + d[3]),
        )
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f32) -> f32 {
    use core::f32::consts::{PI, TAU};
    let mut r = libm::fmodf(a + PI, TAU);
    if r < 0.0 {
        r += TAU;
    }
    let w = r - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// An oriented 3D box: centre, yaw, and size (l along +x, w along +y, h along +z).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoundingBox {
    /// Pose of the box centre.
    pub pose: Pose,
    /// Length (m), along the heading.
    pub l: f32,
    /// Width (m).
    pub w: f32,
    /// Height (m).
    pub h: f32,
}

impl BoundingBox {
    /// A box from pose and size.
    pub const fn new(pose: Pose, l: f32, w: f32, h: f32) -> Self {
        Self { pose, l, w, h }
    }

    /// Whether world point `p` lies in the box scaled by `scale` about its centre.
    pub fn contains(&self, p: [f32; 3], scale: f32) -> bool {
        let q = self.pose.to_object(p);
        libm::fabsf(q[0]) <= 0.5 * self.l * scale
            && libm::fabsf(q[1]) <= 0.5 * self.w * scale
            && libm::fabsf(q[2]) <= 0.5 * self.h * scale
    }

    /// Object-to-model scale factor for this box's size (see [`model_scale`]).
    pub fn model_scale(&self) -> f32 {
        model_scale(self.l, self.w, self.h)
    }

    /// The box's volume (m^3).
    pub fn volume(&self) -> f32 {
        self.l * self.w * self.h
    }
}

/// Half-extent of the longest box side in the model frame (the public code's 0.44).
pub const MODEL_HALF_EXTENT: f32 = 0.44;

/// Object-to-model scale: `p_M = p_O * model_scale(l, w, h)`, `2 * 0.44 / max(l, w, h)`.
pub fn model_scale(l: f32, w: f32, h: f32) -> f32 {
    let m = l.max(w).max(h);
    if m > 0.0 {
        2.0 * MODEL_HALF_EXTENT / m
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_frames() {
        let pose = Pose::new(3.0, -2.0, 0.5, 0.7);
        let p = [4.0, 1.0, 2.0];
        let q = pose.to_world(pose.to_object(p));
        for (a, b) in p.iter().zip(q.iter()) {
            assert!((a - b).abs() < 1e-5);
        }
        // The heading axis maps to world (cos, sin).
        let h = pose.to_world([1.0, 0.0, 0.0]);
        assert!((h[0] - 3.0 - libm::cosf(0.7)).abs() < 1e-6);
        assert!((h[1] + 2.0 - libm::sinf(0.7)).abs() < 1e-6);
    }

    #[test]
    fn wraps() {
        use core::f32::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-7);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-5);
    }

    #[test]
    fn box_contains() {
        let b = BoundingBox::new(
            Pose::new(10.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2),
            4.0,
            2.0,
            1.5,
        );
        assert!(b.contains([10.0, 1.9, 0.0], 1.0));
        assert!(!b.contains([11.1, 0.0, 0.0], 1.0));
        assert!(b.contains([11.1, 0.0, 0.0], 1.2));
        assert!((model_scale(4.4, 1.8, 1.5) - 0.2).abs() < 1e-7);
    }
}
