//! The rasterizer's inner rooms: world to screen ([`View`]), clipping
//! against the near plane and the guard band, and the top-left-rule
//! triangle fill into the colour and depth buffers ([`Target`]).

use super::math::{v3, Vec3};
use super::{Camera, Lighting, Triangle};

/// Everything per-frame that turns world points into screen points.
pub(super) struct View {
    eye: Vec3,
    right: Vec3,
    up: Vec3,
    fwd: Vec3,
    focal: f32,
    cx: f32,
    cy: f32,
    pub(super) near: f32,
    pub(super) far: f32,
    /// Half-size of the guard band around the image centre, pixels.
    guard: f32,
}

impl View {
    pub(super) fn new(cam: &Camera) -> Self {
        let [right, up, fwd] = cam.basis();
        let near = if cam.near.is_finite() && cam.near > 1e-6 {
            cam.near
        } else {
            1e-6
        };
        let far = if cam.far.is_nan() { 0.0 } else { cam.far };
        View {
            eye: cam.eye,
            right,
            up,
            fwd,
            focal: cam.focal_px(),
            cx: cam.width as f32 * 0.5,
            cy: cam.height as f32 * 0.5,
            near,
            far,
            guard: cam.width.max(cam.height) as f32 + 16.0,
        }
    }

    /// World -> view: `[right, up, depth]` in metres.
    #[inline]
    pub(super) fn to_view(&self, p: Vec3) -> Vec3 {
        let d = v3::sub(p, self.eye);
        [
            v3::dot(d, self.right),
            v3::dot(d, self.up),
            v3::dot(d, self.fwd),
        ]
    }

    /// View (depth > 0) -> image pixels, y down.
    #[inline]
    pub(super) fn to_screen(&self, q: Vec3) -> [f32; 2] {
        let inv = 1.0 / q[2];
        [
            self.cx + q[0] * inv * self.focal,
            self.cy - q[1] * inv * self.focal,
        ]
    }

    /// Signed distance of view point `q` to clip plane `k` (>= 0 inside):
    /// the near plane, then the four guard-band planes.
    #[inline]
    fn plane(&self, k: usize, q: Vec3) -> f32 {
        match k {
            0 => q[2] - self.near,
            1 => self.guard * q[2] - self.focal * q[0],
            2 => self.guard * q[2] + self.focal * q[0],
            3 => self.guard * q[2] - self.focal * q[1],
            _ => self.guard * q[2] + self.focal * q[1],
        }
    }
}

const CLIP_PLANES: usize = 5;
/// A triangle clipped by 5 planes has at most 8 vertices.
const MAX_POLY: usize = 3 + CLIP_PLANES;
/// View coordinates beyond this (metres) are treated as garbage and skipped.
const MAX_COORD: f32 = 1e9;
/// Sub-pixel precision of snapped vertices: 1/256 pixel.
const SUB_BITS: u32 = 8;
const SUB: i64 = 1 << SUB_BITS;

/// Clips `poly[..n]` against plane `k` into `out`, returning the new count.
/// Each new vertex is computed from its (inside, outside) endpoints in that
/// order, so an edge shared by two triangles is cut at the same point.
fn clip_against(view: &View, k: usize, poly: &[Vec3], out: &mut [Vec3; MAX_POLY]) -> usize {
    let mut m = 0;
    let n = poly.len();
    for i in 0..n {
        let cur = poly[i];
        let prev = poly[(i + n - 1) % n];
        let dc = view.plane(k, cur);
        let dp = view.plane(k, prev);
        let cut = |inside: Vec3, di: f32, outside: Vec3, dout: f32| {
            let t = di / (di - dout);
            v3::add(inside, v3::scale(v3::sub(outside, inside), t))
        };
        if dc >= 0.0 {
            if dp < 0.0 && m < MAX_POLY {
                out[m] = cut(cur, dc, prev, dp);
                m += 1;
            }
            if m < MAX_POLY {
                out[m] = cur;
                m += 1;
            }
        } else if dp >= 0.0 && m < MAX_POLY {
            out[m] = cut(prev, dp, cur, dc);
            m += 1;
        }
    }
    m
}

/// The colour and depth buffers being drawn into.
pub(super) struct Target<'a> {
    pub(super) colour: &'a mut [u8],
    /// Inverse depth (1 / metres) per pixel; larger is nearer.
    pub(super) inv_depth: &'a mut [f32],
    pub(super) width: usize,
    pub(super) height: usize,
}

#[inline]
fn floor_div(a: i64, b: i64) -> i64 {
    a.div_euclid(b)
}

/// Rasterizes one screen-space triangle: `p[k] = [x, y, 1/depth]` in pixels,
/// y down. Top-left rule at pixel centres on vertices snapped to 1/256 pixel,
/// exact integer edge functions; depth test on interpolated inverse depth.
fn raster_triangle(t: &mut Target<'_>, p: [[f32; 3]; 3], rgb: [u8; 3]) {
    let sub = SUB as f32;
    let mut x = [0i64; 3];
    let mut y = [0i64; 3];
    let mut w = [0f32; 3];
    for k in 0..3 {
        x[k] = (p[k][0] * sub).round() as i64;
        y[k] = (p[k][1] * sub).round() as i64;
        w[k] = p[k][2];
    }
    let mut area = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
    if area == 0 {
        return;
    }
    if area < 0 {
        x.swap(1, 2);
        y.swap(1, 2);
        w.swap(1, 2);
        area = -area;
    }
    // Pixel col i has its centre at i*SUB + SUB/2 (sub-pixel units).
    let half = SUB / 2;
    let (minx, maxx) = (x[0].min(x[1]).min(x[2]), x[0].max(x[1]).max(x[2]));
    let (miny, maxy) = (y[0].min(y[1]).min(y[2]), y[0].max(y[1]).max(y[2]));
    // Pixels whose centres lie in [min, max] (inclusive: the fill rule
    // decides the centres exactly on an edge).
    let i0 = (-floor_div(half - minx, SUB)).max(0);
    let i1 = floor_div(maxx - half, SUB).min(t.width as i64 - 1);
    let j0 = (-floor_div(half - miny, SUB)).max(0);
    let j1 = floor_div(maxy - half, SUB).min(t.height as i64 - 1);
    if i0 > i1 || j0 > j1 {
        return;
    }
    let px0 = i0 * SUB + half;
    let py0 = j0 * SUB + half;
    let mut e_row = [0i64; 3];
    let mut step_x = [0i64; 3];
    let mut step_y = [0i64; 3];
    let mut kw = [0f32; 3];
    let inv_area = 1.0 / area as f64;
    for k in 0..3 {
        // Edge k is opposite vertex k, from vertex a to vertex b; the interior
        // (positive orientation) is where E > 0.
        let (a, b) = ((k + 1) % 3, (k + 2) % 3);
        let dx = x[b] - x[a];
        let dy = y[b] - y[a];
        // With y down and this orientation, a top edge runs +x with dy == 0
        // and a left edge runs up the screen (dy < 0).
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        let bias = if top_left { 0 } else { -1 };
        e_row[k] = dx * (py0 - y[a]) - dy * (px0 - x[a]) + bias;
        step_x[k] = -dy * SUB;
        step_y[k] = dx * SUB;
        kw[k] = (f64::from(w[k]) * inv_area) as f32;
    }
    // Reciprocal column steps, for a floating-point first guess of each
    // row's span (truncated, saturating) that is then corrected, one column at
    // a time, with the exact integer test: the span is exact.
    let inv_sx = step_x.map(|sx| if sx != 0 { 1.0 / sx as f64 } else { 0.0 });
    let width = t.width;
    let cols = i1 - i0; // last column offset in the bounding box
    for j in j0..=j1 {
        // The exact span of columns where all three edge values are >= 0:
        // E_k(i) = e_row[k] + i * step_x[k] for column offset i in 0..=cols.
        let (mut lo, mut hi) = (0i64, cols);
        for k in 0..3 {
            let (e, sx) = (e_row[k], step_x[k]);
            if sx > 0 {
                // Smallest i with e + i * sx >= 0.
                let mut c = ((-(e as f64) * inv_sx[k]) as i64).clamp(-1, cols + 1);
                while c > lo && e + (c - 1) * sx >= 0 {
                    c -= 1;
                }
                while c <= hi && e + c * sx < 0 {
                    c += 1;
                }
                lo = lo.max(c);
            } else if sx < 0 {
                // Largest i with e + i * sx >= 0.
                let mut c = ((-(e as f64) * inv_sx[k]) as i64).clamp(-1, cols + 1);
                while c < hi && e + (c + 1) * sx >= 0 {
                    c += 1;
                }
                while c >= lo && e + c * sx < 0 {
                    c -= 1;
                }
                hi = hi.min(c);
            } else if e < 0 {
                hi = -1;
            }
        }
        if lo <= hi {
            let mut e = [0i64; 3];
            for k in 0..3 {
                e[k] = e_row[k] + lo * step_x[k];
            }
            let start = j as usize * width + (i0 + lo) as usize;
            let len = (hi - lo + 1) as usize;
            let depth = &mut t.inv_depth[start..start + len];
            let colour = &mut t.colour[start * 3..(start + len) * 3];
            for (d, c) in depth.iter_mut().zip(colour.chunks_exact_mut(3)) {
                let wv = e[0] as f32 * kw[0] + e[1] as f32 * kw[1] + e[2] as f32 * kw[2];
                if wv > *d {
                    *d = wv;
                    c.copy_from_slice(&rgb);
                }
                e[0] += step_x[0];
                e[1] += step_x[1];
                e[2] += step_x[2];
            }
        }
        e_row[0] += step_y[0];
        e_row[1] += step_y[1];
        e_row[2] += step_y[2];
    }
}

/// Shades, culls, clips and rasterizes one world triangle.
pub(super) fn draw_triangle(
    t: &mut Target<'_>,
    view: &View,
    tri: &Triangle,
    light: Vec3,
    lighting: &Lighting,
    cull: bool,
) {
    let [a, b, c] = tri.v;
    let n = v3::cross(v3::sub(b, a), v3::sub(c, a));
    if !v3::is_finite(n) {
        return;
    }
    let facing = v3::dot(n, v3::sub(view.eye, a));
    // Facing away, edge-on, or NaN.
    let front = facing > 0.0;
    if cull && !tri.two_sided && !front {
        return;
    }
    let mut nu = v3::normalize(n);
    if facing < 0.0 {
        nu = v3::scale(nu, -1.0);
    }
    let lambert = v3::dot(nu, light).max(0.0);
    let factor = lighting.ambient + lighting.diffuse * lambert;
    let rgb = tri
        .colour
        .0
        .map(|ch| (f32::from(ch) * factor).round().clamp(0.0, 255.0) as u8);

    let mut poly = [[0.0f32; 3]; MAX_POLY];
    let mut inside_all = true;
    for (k, p) in tri.v.iter().enumerate() {
        let q = view.to_view(*p);
        if !(q[0].abs() < MAX_COORD && q[1].abs() < MAX_COORD && q[2].abs() < MAX_COORD) {
            return;
        }
        poly[k] = q;
    }
    if poly[..3].iter().all(|q| q[2] > view.far) {
        return;
    }
    for k in 0..CLIP_PLANES {
        let d = [
            view.plane(k, poly[0]),
            view.plane(k, poly[1]),
            view.plane(k, poly[2]),
        ];
        if d.iter().all(|&x| x < 0.0) {
            return;
        }
        if d.iter().any(|&x| x < 0.0) {
            inside_all = false;
        }
    }
    let mut n_poly = 3;
    if !inside_all {
        let mut tmp = [[0.0f32; 3]; MAX_POLY];
        for k in 0..CLIP_PLANES {
            n_poly = clip_against(view, k, &poly[..n_poly], &mut tmp);
            poly = tmp;
            if n_poly < 3 {
                return;
            }
        }
    }
    let mut s = [[0.0f32; 3]; MAX_POLY];
    for k in 0..n_poly {
        let [x, y] = view.to_screen(poly[k]);
        let wv = 1.0 / poly[k][2];
        if !(x.is_finite() && y.is_finite() && wv.is_finite()) {
            return;
        }
        s[k] = [x, y, wv];
    }
    for k in 1..n_poly - 1 {
        raster_triangle(t, [s[0], s[k], s[k + 1]], rgb);
    }
}
