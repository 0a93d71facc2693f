//! A small deterministic software rasterizer for the simulated PR2's head
//! camera: flat-shaded triangles, a depth buffer, near-plane clipping and a
//! top-left fill rule, into a reusable row-major RGB frame.
//!
//! # Conventions
//!
//! * **World frame**: right-handed, metres, **z up** (x forward from the
//!   robot base, y to the robot's left).
//! * **Camera**: [`Camera::look_at`] style; the image's right is
//!   `forward x up`, its up is `right x forward`. Square pixels;
//!   `fov_y_deg` is the full vertical field of view. Pixel `(col, row)` has its
//!   centre at image coordinates `(col + 0.5, row + 0.5)`, x to the right,
//!   y **down**, row 0 at the top. A point on the optical axis lands at
//!   `(width / 2, height / 2)`.
//! * **Frame bytes**: `R, G, B` per pixel, row-major, rows top to bottom,
//!   exactly `width * height * 3` bytes (the layout of a binary PPM, `P6`).
//! * **Winding**: the closed primitives ([`Scene::add_cuboid`],
//!   [`Scene::add_segment`]) are wound counter-clockwise seen from outside
//!   (normals point out) and may be back-face culled; [`Scene::add_triangle`]
//!   adds a two-sided triangle that is never culled.
//! * **Shading**: one colour per triangle,
//!   `base * (ambient + diffuse * max(0, n . l))`, with `n` the unit face
//!   normal turned towards the camera and `l` the unit direction towards the
//!   light ([`Lighting`]); rounded to the nearest integer, clamped to 0..=255.
//! * **Determinism**: plain `f32`/`f64` arithmetic, `sqrt`, integer edge
//!   functions on vertices snapped to 1/256 pixel, no threads, no hashing and
//!   no platform `sin`/`cos` (see [`sin_cos`]); the same scene and camera give
//!   the same bytes on every run and platform.

pub use math::{axis_angle, sin_cos, v3, Vec3};
use rand::RngCore;

use crate::wire::image::Frame;
use raster::{draw_triangle, Target, View};

mod math;
mod raster;

/// A colour, `[red, green, blue]`, 0..=255 each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Rgb(pub [u8; 3]);

impl Rgb {
    /// Black.
    pub const BLACK: Rgb = Rgb([0, 0, 0]);
    /// White.
    pub const WHITE: Rgb = Rgb([255, 255, 255]);

    /// The colour with these red, green and blue values.
    pub const fn new(r: u8, g: u8, b: u8) -> Self {
        Rgb([r, g, b])
    }
}

/// The one directional light and the ambient term used for flat shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Direction from the scene **towards** the light, world frame; need not
    /// be unit length (normalised at render time). A zero vector turns the
    /// diffuse term off.
    pub to_light: Vec3,
    /// Ambient factor, applied to every face (typically 0..1).
    pub ambient: f32,
    /// Diffuse factor, times `max(0, n . l)` (typically 0..1).
    pub diffuse: f32,
}

impl Default for Lighting {
    /// Light from above, slightly from behind the head camera and from the
    /// robot's left: `to_light = (-0.3, 0.4, 1.0)`, ambient 0.35, diffuse 0.65.
    fn default() -> Self {
        Lighting {
            to_light: [-0.3, 0.4, 1.0],
            ambient: 0.35,
            diffuse: 0.65,
        }
    }
}

/// One triangle of a [`Scene`], vertices in metres, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// The vertices; counter-clockwise seen from the front.
    pub v: [Vec3; 3],
    /// The base (unlit) colour.
    pub colour: Rgb,
    /// Drawn from both sides (never culled) when `true`; when `false` the
    /// triangle is part of a closed mesh and its back may be culled.
    pub two_sided: bool,
}

/// The background colour a new [`Scene`] starts with: a dark blue-grey.
pub const DEFAULT_BACKGROUND: Rgb = Rgb([40, 44, 52]);

/// The most sides [`Scene::add_segment`] uses; more are clamped to this.
pub const MAX_SEGMENT_SIDES: usize = 64;

/// A list of flat-coloured triangles plus the lighting and background to
/// draw them with. Rebuild it every tick with [`Scene::clear`] and the `add_*`
/// methods; its storage is kept, so that allocates nothing once warm.
#[derive(Clone, Debug)]
pub struct Scene {
    triangles: Vec<Triangle>,
    /// The light and ambient term.
    pub lighting: Lighting,
    /// The colour of pixels no triangle covers.
    pub background: Rgb,
}

impl Default for Scene {
    fn default() -> Self {
        Self::new()
    }
}

impl Scene {
    /// An empty scene with [`Lighting::default`] and [`DEFAULT_BACKGROUND`].
    pub fn new() -> Self {
        Scene {
            triangles: Vec::new(),
            lighting: Lighting::default(),
            background: DEFAULT_BACKGROUND,
        }
    }

    /// Removes every triangle, keeping the storage, lighting and background.
    pub fn clear(&mut self) {
        self.triangles.clear();
    }

    /// The triangles, in the order they were added.
    pub fn triangles(&self) -> &[Triangle] {
        &self.triangles
    }

    /// The number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// `true` when the scene has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Adds one two-sided triangle (corners in metres, world frame); it is
    /// never culled and is lit from whichever side faces the camera.
    pub fn add_triangle(&mut self, a: Vec3, b: Vec3, c: Vec3, colour: Rgb) {
        self.triangles.push(Triangle {
            v: [a, b, c],
            colour,
            two_sided: true,
        });
    }

    fn push_closed(&mut self, a: Vec3, b: Vec3, c: Vec3, colour: Rgb) {
        self.triangles.push(Triangle {
            v: [a, b, c],
            colour,
            two_sided: false,
        });
    }

    /// Adds an oriented box (12 triangles, closed, outward normals).
    ///
    /// `center` in metres; `axes` are the box's local x, y, z axes in the world
    /// frame (the columns of its rotation matrix, e.g. from [`axis_angle`]),
    /// expected orthonormal (a left-handed set is accepted; winding is fixed
    /// up); `half_extents` are the half sizes along those axes in metres
    /// (signs ignored). Use a thin box for a plate such as a lid.
    pub fn add_cuboid(&mut self, center: Vec3, axes: [Vec3; 3], half_extents: Vec3, colour: Rgb) {
        let h = half_extents.map(f32::abs);
        // Corner i has sign bit k set when it is on the + side of axis k. Each
        // corner is computed once so faces share bit-identical vertices.
        let mut corners = [[0.0f32; 3]; 8];
        for (i, corner) in corners.iter_mut().enumerate() {
            let s = |k: usize| if i >> k & 1 == 1 { h[k] } else { -h[k] };
            *corner = v3::add(
                v3::add(
                    v3::add(center, v3::scale(axes[0], s(0))),
                    v3::scale(axes[1], s(1)),
                ),
                v3::scale(axes[2], s(2)),
            );
        }
        let left_handed = v3::dot(v3::cross(axes[0], axes[1]), axes[2]) < 0.0;
        const QUAD: [(usize, usize); 4] = [(0, 0), (1, 0), (1, 1), (0, 1)];
        for k in 0..3 {
            let (u, v) = ((k + 1) % 3, (k + 2) % 3);
            for side in 0..2 {
                let mut q = [0usize; 4];
                for (slot, &(bu, bv)) in q.iter_mut().zip(QUAD.iter()) {
                    *slot = (side << k) | (bu << u) | (bv << v);
                }
                // (u, v, k) is right-handed: the QUAD order is CCW about +axis k.
                if (side == 0) != left_handed {
                    q.reverse();
                }
                let p = q.map(|i| corners[i]);
                self.push_closed(p[0], p[1], p[2], colour);
                self.push_closed(p[0], p[2], p[3], colour);
            }
        }
    }

    /// Adds a capped prism of `sides` sides (clamped to 3..=[`MAX_SEGMENT_SIDES`])
    /// around the segment from `a` to `b` (metres), its corners at distance
    /// `radius` (metres, sign ignored) from the axis: a closed mesh of
    /// `4 * sides - 4` triangles, for arm links. Nothing is added when the
    /// segment or radius is zero or not finite.
    pub fn add_segment(&mut self, a: Vec3, b: Vec3, radius: f32, sides: usize, colour: Rgb) {
        let r = radius.abs();
        let d = v3::normalize(v3::sub(b, a));
        let usable =
            d != [0.0; 3] && r > 0.0 && r.is_finite() && v3::is_finite(a) && v3::is_finite(b);
        if !usable {
            return;
        }
        let n = sides.clamp(3, MAX_SEGMENT_SIDES);
        // The world axis least aligned with d gives a stable perpendicular.
        let ad = d.map(f32::abs);
        let helper = if ad[0] <= ad[1] && ad[0] <= ad[2] {
            [1.0, 0.0, 0.0]
        } else if ad[1] <= ad[2] {
            [0.0, 1.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        let u = v3::normalize(v3::cross(d, helper));
        let v = v3::cross(d, u); // (u, v, d) right-handed
        let mut ring_a = [[0.0f32; 3]; MAX_SEGMENT_SIDES];
        let mut ring_b = [[0.0f32; 3]; MAX_SEGMENT_SIDES];
        for i in 0..n {
            let theta = std::f32::consts::TAU * i as f32 / n as f32;
            let (s, c) = sin_cos(theta);
            let off = v3::add(v3::scale(u, r * c), v3::scale(v, r * s));
            ring_a[i] = v3::add(a, off);
            ring_b[i] = v3::add(b, off);
        }
        for i in 0..n {
            let j = (i + 1) % n;
            self.push_closed(ring_a[i], ring_a[j], ring_b[j], colour);
            self.push_closed(ring_a[i], ring_b[j], ring_b[i], colour);
        }
        for i in 1..n - 1 {
            self.push_closed(ring_b[0], ring_b[i], ring_b[i + 1], colour);
            self.push_closed(ring_a[0], ring_a[i + 1], ring_a[i], colour);
        }
    }
}

/// A pinhole camera: pose, field of view, image size and depth range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The centre of projection, metres, world frame.
    pub eye: Vec3,
    /// A point the optical axis passes through, metres, world frame.
    pub target: Vec3,
    /// Roughly "up" in the image (world frame); only its part perpendicular
    /// to the view direction matters. Usually `[0, 0, 1]`.
    pub up: Vec3,
    /// Full vertical field of view in degrees (clamped to 0.01..=179).
    pub fov_y_deg: f32,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Near clipping distance along the view axis, metres (> 0).
    pub near: f32,
    /// Far distance along the view axis, metres; farther surfaces are not
    /// drawn.
    pub far: f32,
}

impl Camera {
    /// The near distance [`Camera::look_at`] uses, metres.
    pub const DEFAULT_NEAR: f32 = 0.05;
    /// The far distance [`Camera::look_at`] uses, metres.
    pub const DEFAULT_FAR: f32 = 20.0;

    /// A camera at `eye` looking at `target` with `up` roughly up in the
    /// image (all metres / world frame), full vertical field of view
    /// `fov_y_deg` degrees, a `width` x `height` pixel image, and the default
    /// depth range [`Camera::DEFAULT_NEAR`]..[`Camera::DEFAULT_FAR`].
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        fov_y_deg: f32,
        width: usize,
        height: usize,
    ) -> Self {
        Camera {
            eye,
            target,
            up,
            fov_y_deg,
            width,
            height,
            near: Self::DEFAULT_NEAR,
            far: Self::DEFAULT_FAR,
        }
    }

    /// The camera's orthonormal axes in the world frame:
    /// `[right, up, forward]` (image x, image up, view direction). A
    /// degenerate pose (eye at the target, `up` along the view) falls back to
    /// looking along +x / another up axis instead of producing NaNs.
    pub fn basis(&self) -> [Vec3; 3] {
        let mut f = v3::normalize(v3::sub(self.target, self.eye));
        if f == [0.0; 3] {
            f = [1.0, 0.0, 0.0];
        }
        let mut r = v3::normalize(v3::cross(f, self.up));
        if r == [0.0; 3] {
            r = v3::normalize(v3::cross(f, [0.0, 0.0, 1.0]));
        }
        if r == [0.0; 3] {
            r = v3::normalize(v3::cross(f, [0.0, 1.0, 0.0]));
        }
        let u = v3::cross(r, f);
        [r, u, f]
    }

    /// The focal length in pixels: `(height / 2) / tan(fov_y / 2)`.
    pub fn focal_px(&self) -> f32 {
        let fov = if self.fov_y_deg.is_finite() {
            self.fov_y_deg.clamp(0.01, 179.0)
        } else {
            60.0
        };
        let (s, c) = sin_cos(fov.to_radians() * 0.5);
        (self.height as f32 * 0.5) * c / s
    }

    /// Where world point `p` lands: `[x, y, depth]` with x, y in image
    /// pixels (x right, y down, pixel `(col, row)` centred at
    /// `(col + 0.5, row + 0.5)`) and depth in metres along the view axis;
    /// `None` when `p` is nearer than `near` (or behind the camera).
    pub fn project(&self, p: Vec3) -> Option<[f32; 3]> {
        let view = View::new(self);
        let q = view.to_view(p);
        // Also rejects NaN depths.
        if q[2].partial_cmp(&view.near).is_none_or(|o| o.is_lt()) {
            return None;
        }
        let [x, y] = view.to_screen(q);
        Some([x, y, q[2]])
    }
}

/// Draws scenes into reusable colour and depth buffers. After the first
/// frame of a given size, [`Renderer::render`] allocates nothing.
#[derive(Clone, Debug)]
pub struct Renderer {
    colour: Vec<u8>,
    inv_depth: Vec<f32>,
    width: usize,
    height: usize,
    inv_far: f32,
    /// Skip the back faces of closed meshes (cuboids, segments). Closed meshes
    /// look the same either way; culling only saves time. Default `true`.
    pub cull_back_faces: bool,
}

impl Default for Renderer {
    fn default() -> Self {
        Self::new()
    }
}

impl Renderer {
    /// The largest image width or height drawn; a camera with a larger (or
    /// zero) size yields an empty frame.
    pub const MAX_DIM: usize = 8192;

    /// A renderer with empty buffers (allocated on the first render).
    pub fn new() -> Self {
        Renderer {
            colour: Vec::new(),
            inv_depth: Vec::new(),
            width: 0,
            height: 0,
            inv_far: f32::INFINITY,
            cull_back_faces: true,
        }
    }

    /// Renders `scene` as seen by `camera` and returns the frame:
    /// `camera.width * camera.height * 3` bytes, `R, G, B` per pixel,
    /// row-major, rows top to bottom (empty when the size is zero or above
    /// [`Renderer::MAX_DIM`]). Triangles with non-finite or absurd (> 1e9 m
    /// from the camera) vertices are skipped.
    pub fn render(&mut self, scene: &Scene, camera: &Camera) -> &[u8] {
        let (w, h) = (camera.width, camera.height);
        if w == 0 || h == 0 || w > Self::MAX_DIM || h > Self::MAX_DIM {
            self.width = 0;
            self.height = 0;
            self.colour.clear();
            self.inv_depth.clear();
            return &self.colour;
        }
        self.width = w;
        self.height = h;
        self.colour.resize(w * h * 3, 0);
        self.inv_depth.resize(w * h, 0.0);
        let row_bytes = w * 3;
        for px in self.colour[..row_bytes].chunks_exact_mut(3) {
            px.copy_from_slice(&scene.background.0);
        }
        for row in 1..h {
            self.colour.copy_within(0..row_bytes, row * row_bytes);
        }
        let view = View::new(camera);
        // Anything at or beyond `far` (inverse depth <= 1/far) is rejected.
        let inv_far = if view.far > 0.0 {
            1.0 / view.far
        } else {
            f32::INFINITY
        };
        self.inv_depth.fill(inv_far);
        self.inv_far = inv_far;
        let light = v3::normalize(scene.lighting.to_light);
        let mut target = Target {
            colour: &mut self.colour,
            inv_depth: &mut self.inv_depth,
            width: w,
            height: h,
        };
        for tri in scene.triangles() {
            draw_triangle(
                &mut target,
                &view,
                tri,
                light,
                &scene.lighting,
                self.cull_back_faces,
            );
        }
        &self.colour
    }

    /// The last rendered frame (same layout as [`Renderer::render`]'s).
    pub fn frame(&self) -> &[u8] {
        &self.colour
    }

    /// The width of the last rendered frame, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The height of the last rendered frame, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The depth (metres along the view axis) of the surface drawn at pixel
    /// (`col`, `row`) in the last frame, or `None` for background or a pixel
    /// outside the image.
    pub fn depth_at(&self, col: usize, row: usize) -> Option<f32> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let wv = *self.inv_depth.get(row * self.width + col)?;
        // Drawn pixels passed a strict `>` test against 1/far.
        if wv > self.inv_far && wv.is_finite() {
            Some(1.0 / wv)
        } else {
            None
        }
    }
}

/// A fixed camera looking at a point (a robot's head camera): its square
/// frames, with seeded pixel noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedCamera {
    /// Where it is, in the world [m].
    pub eye_m: [f64; 3],
    /// The point it looks at [m].
    pub target_m: [f64; 3],
    /// Vertical field of view [deg].
    pub fov_deg: f64,
    /// Frame width and height [px].
    pub size_px: u32,
    /// Standard deviation of the pixel noise [intensity, 0..255].
    pub pixel_noise: f64,
}

impl FixedCamera {
    /// The frame of `scene` by `renderer`, z up; pixel noise drawn from
    /// `noise` when given.
    pub fn shoot(
        &self,
        renderer: &mut Renderer,
        scene: &Scene,
        noise: Option<&mut impl RngCore>,
    ) -> Frame {
        let size = self.size_px as usize;
        let camera = Camera::look_at(
            f32x3(self.eye_m),
            f32x3(self.target_m),
            [0.0, 0.0, 1.0],
            self.fov_deg as f32,
            size,
            size,
        );
        let mut rgb = renderer.render(scene, &camera).to_vec();
        if let Some(rng) = noise {
            add_pixel_noise(&mut rgb, self.pixel_noise, rng);
        }
        Frame {
            width: self.size_px,
            height: self.size_px,
            rgb,
        }
    }
}

/// A world point in the renderer's single precision [m].
pub fn f32x3(v: [f64; 3]) -> Vec3 {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

/// Add seeded, near-Gaussian noise of standard deviation `sd` [intensity,
/// 0..255] to every byte of `rgb`, cheaply: the sum of four 16-bit uniforms
/// from one draw (variance 1/3 of a unit uniform's four times). Nothing
/// when `sd <= 0`.
pub fn add_pixel_noise(rgb: &mut [u8], sd: f64, rng: &mut impl RngCore) {
    if sd.is_nan() || sd <= 0.0 {
        return;
    }
    let scale = sd * 3f64.sqrt() / 65536.0;
    for v in rgb.iter_mut() {
        let r = rng.next_u64();
        let sum: u64 = (0..4).map(|k| (r >> (16 * k)) & 0xffff).sum();
        let u = sum as f64 - 2.0 * 65536.0;
        *v = (f64::from(*v) + u * scale).round().clamp(0.0, 255.0) as u8;
    }
}

/// Encodes an RGB frame (layout as [`Renderer::render`]'s) as a binary PPM
/// (`P6`, maxval 255). Returns `None` when `rgb.len() != width * height * 3`.
pub fn encode_ppm(width: usize, height: usize, rgb: &[u8]) -> Option<Vec<u8>> {
    if width.checked_mul(height)?.checked_mul(3)? != rgb.len() {
        return None;
    }
    let mut out = format!("P6\n{width} {height}\n255\n").into_bytes();
    out.extend_from_slice(rgb);
    Some(out)
}

/// Nearest-neighbour upscale of an RGB frame by an integer `factor`, for
/// looking at tiny frames; returns the new frame (`width * factor` by
/// `height * factor`), or `None` when the sizes do not match or overflow.
pub fn upscale_nearest(width: usize, height: usize, rgb: &[u8], factor: usize) -> Option<Vec<u8>> {
    if width.checked_mul(height)?.checked_mul(3)? != rgb.len() || factor == 0 {
        return None;
    }
    let ow = width.checked_mul(factor)?;
    let oh = height.checked_mul(factor)?;
    let mut out = Vec::with_capacity(ow.checked_mul(oh)?.checked_mul(3)?);
    for row in 0..oh {
        let src = &rgb[(row / factor) * width * 3..(row / factor + 1) * width * 3];
        for col in 0..ow {
            let i = (col / factor) * 3;
            out.extend_from_slice(&src[i..i + 3]);
        }
    }
    Some(out)
}
