//! The renderer's small vector maths: [`Vec3`], [`v3`], a platform-independent
//! [`sin_cos`] and [`axis_angle`].

/// A point or direction in metres in the world frame (right-handed, z up).
pub type Vec3 = [f32; 3];

/// The few vector operations the renderer (and its callers) need on
/// [`Vec3`].
pub mod v3 {
    use super::Vec3;

    /// `a + b`.
    #[inline]
    pub fn add(a: Vec3, b: Vec3) -> Vec3 {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
    }

    /// `a - b`.
    #[inline]
    pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    /// `a * s`.
    #[inline]
    pub fn scale(a: Vec3, s: f32) -> Vec3 {
        [a[0] * s, a[1] * s, a[2] * s]
    }

    /// The dot product `a . b`.
    #[inline]
    pub fn dot(a: Vec3, b: Vec3) -> f32 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    /// The cross product `a x b` (right-handed).
    #[inline]
    pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }

    /// The Euclidean length `|a|`.
    #[inline]
    pub fn length(a: Vec3) -> f32 {
        dot(a, a).sqrt()
    }

    /// `a / |a|`, or `[0, 0, 0]` when `a` has zero or non-finite length.
    #[inline]
    pub fn normalize(a: Vec3) -> Vec3 {
        let len = length(a);
        if len > 0.0 && len.is_finite() {
            scale(a, 1.0 / len)
        } else {
            [0.0; 3]
        }
    }

    /// `true` when every component is finite.
    #[inline]
    pub fn is_finite(a: Vec3) -> bool {
        a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
    }
}

/// `(sin x, cos x)` for an angle `x` in radians, computed with a fixed
/// polynomial (no platform libm), so the result is bit-identical on every
/// platform. Accurate to about 1 ulp of `f32` for moderate angles; returns
/// NaNs for a non-finite `x`. Use it for geometry that feeds golden images.
pub fn sin_cos(x: f32) -> (f32, f32) {
    use std::f64::consts::{FRAC_PI_2, TAU};
    if !x.is_finite() {
        return (f32::NAN, f32::NAN);
    }
    let x = f64::from(x);
    let r = x - (x / TAU).round() * TAU; // [-pi, pi]
    let q = (r / FRAC_PI_2).round(); // -2..=2
    let y = r - q * FRAC_PI_2; // [-pi/4, pi/4]
    let (s, c) = taylor(y);
    match q as i64 {
        0 => (s as f32, c as f32),
        1 => (c as f32, -s as f32),
        -1 => (-c as f32, s as f32),
        _ => (-s as f32, -c as f32),
    }
}

/// Taylor series of `(sin y, cos y)` for `|y| <= pi/4`, Horner form, in f64.
fn taylor(y: f64) -> (f64, f64) {
    let y2 = y * y;
    // sin y = y (1 - y2/(2*3) (1 - y2/(4*5) (1 - ... )))
    let mut s = 1.0;
    let mut c = 1.0;
    for n in (1..=8).rev() {
        let k = f64::from(n);
        s = 1.0 - y2 / ((2.0 * k) * (2.0 * k + 1.0)) * s;
        c = 1.0 - y2 / ((2.0 * k - 1.0) * (2.0 * k)) * c;
    }
    (y * s, c)
}

/// The rotation by `angle_rad` (right-hand rule) about `axis` (normalised
/// here), as its three columns: the images of the world x, y and z axes. Pass
/// the result as `axes` to [`Scene::add_cuboid`]. A zero axis gives the
/// identity.
pub fn axis_angle(axis: Vec3, angle_rad: f32) -> [Vec3; 3] {
    let k = v3::normalize(axis);
    if k == [0.0; 3] {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let (s, c) = sin_cos(angle_rad);
    let t = 1.0 - c;
    let [x, y, z] = k;
    [
        [t * x * x + c, t * x * y + s * z, t * x * z - s * y],
        [t * x * y - s * z, t * y * y + c, t * y * z + s * x],
        [t * x * z + s * y, t * y * z - s * x, t * z * z + c],
    ]
}
