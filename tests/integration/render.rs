//! Behaviour tests for the head-camera rasterizer.

mod scene;

use kata::sim::render::{
    axis_angle, encode_ppm, upscale_nearest, Camera, Lighting, Renderer, Rgb, Scene, Vec3,
};

const BG: Rgb = Rgb([1, 2, 3]);
const ID: [Vec3; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Camera at the origin looking along +x, z up, 90 degree vertical field of
/// view, 96x96: the focal length is 48 px, so a world point (x, y, z) with
/// x > 0 lands at pixel coordinates (48 - 48 y / x, 48 - 48 z / x).
fn axis_camera() -> Camera {
    Camera::look_at([0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 90.0, 96, 96)
}

fn scene() -> Scene {
    let mut s = Scene::new();
    s.background = BG;
    s.lighting = Lighting {
        to_light: [-1.0, 1.0, 1.0],
        ambient: 0.3,
        diffuse: 0.7,
    };
    s
}

fn render(scene: &Scene, cam: &Camera) -> Vec<u8> {
    Renderer::new().render(scene, cam).to_vec()
}

fn px(frame: &[u8], w: usize, col: usize, row: usize) -> [u8; 3] {
    let i = (row * w + col) * 3;
    [frame[i], frame[i + 1], frame[i + 2]]
}

/// Which pixels are not background.
fn mask(frame: &[u8]) -> Vec<bool> {
    frame.chunks_exact(3).map(|p| p != BG.0).collect()
}

/// The point on the plane x = 1.5 that the axis camera sees at pixel
/// coordinates (sx, sy).
fn on_plane(sx: f64, sy: f64) -> Vec3 {
    let d = 1.5f64;
    [
        d as f32,
        ((48.0 - sx) * d / 48.0) as f32,
        ((48.0 - sy) * d / 48.0) as f32,
    ]
}

#[test]
fn cuboid_covers_its_projection_with_the_expected_shade() {
    let mut s = scene();
    s.add_cuboid([2.0, 0.0, 0.0], ID, [0.5, 0.5, 0.5], Rgb([200, 100, 50]));
    let cam = axis_camera();
    let frame = render(&s, &cam);
    assert_eq!(frame.len(), 96 * 96 * 3);
    // Front face x = 1.5, |y|, |z| <= 0.5 -> pixel coords 48 -+ 16 = [32, 64];
    // the back face (x = 2.5) projects inside that. Pixel centres 32.5..63.5.
    let f = 0.3 + 0.7 / 3f64.sqrt(); // face normal -x, light (-1,1,1)/sqrt3
    let expect = [200.0, 100.0, 50.0].map(|c: f64| (c * f).round() as u8);
    assert_eq!(expect, [141, 70, 35]);
    for row in 0..96 {
        for col in 0..96 {
            let inside = (32..64).contains(&row) && (32..64).contains(&col);
            let want = if inside { expect } else { BG.0 };
            assert_eq!(px(&frame, 96, col, row), want, "pixel ({col}, {row})");
        }
    }
}

#[test]
fn rotated_cuboid_matches_projected_corners_and_culling_is_invisible() {
    let mut s = scene();
    let rot = axis_angle([0.3, -0.5, 0.8], 0.7);
    let (c, h) = ([2.5, 0.2, -0.1], [0.4, 0.3, 0.6]);
    s.add_cuboid(c, rot, h, Rgb([90, 200, 120]));
    s.add_segment(
        [2.0, -1.0, -0.8],
        [3.0, 0.5, 0.9],
        0.15,
        7,
        Rgb([250, 250, 0]),
    );
    let cam = axis_camera();
    let mut r = Renderer::new();
    let culled = r.render(&s, &cam).to_vec();
    r.cull_back_faces = false;
    let unculled = r.render(&s, &cam).to_vec();
    assert_eq!(culled, unculled);

    // Coverage of the cuboid alone vs its corners projected by hand (f64):
    // every pixel centre clearly inside the hull of the corners is covered,
    // every one clearly outside is not.
    let mut s = scene();
    s.add_cuboid(c, rot, h, Rgb([90, 200, 120]));
    let m = mask(&render(&s, &cam));
    let mut pts = Vec::new();
    for i in 0..8 {
        let sg = |k: usize| if i >> k & 1 == 1 { 1.0 } else { -1.0 };
        let mut p = [0f64; 3];
        for (a, pa) in p.iter_mut().enumerate() {
            *pa = f64::from(c[a])
                + (0..3)
                    .map(|k| sg(k) * f64::from(h[k]) * f64::from(rot[k][a]))
                    .sum::<f64>();
        }
        pts.push((48.0 - 48.0 * p[1] / p[0], 48.0 - 48.0 * p[2] / p[0]));
    }
    let hull = convex_hull(pts);
    let (mut inside, mut outside) = (0, 0);
    for row in 0..96 {
        for col in 0..96 {
            let d = signed_dist(&hull, col as f64 + 0.5, row as f64 + 0.5);
            if d > 0.01 {
                assert!(m[row * 96 + col], "hole at ({col}, {row})");
                inside += 1;
            } else if d < -0.01 {
                assert!(!m[row * 96 + col], "spill at ({col}, {row})");
                outside += 1;
            }
        }
    }
    assert!(inside > 300 && outside > 3000, "{inside} {outside}");
}

/// Counter-clockwise (in y-down pixel coords: clockwise on screen) hull.
fn convex_hull(mut p: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    p.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut h: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let iter: Vec<_> = if pass == 0 {
            p.clone()
        } else {
            p.iter().rev().cloned().collect()
        };
        for q in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// Distance from (x, y) to the hull boundary, positive inside.
fn signed_dist(hull: &[(f64, f64)], x: f64, y: f64) -> f64 {
    let mut d = f64::INFINITY;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let len = (ex * ex + ey * ey).sqrt();
        d = d.min((ex * (y - a.1) - ey * (x - a.0)) / len);
    }
    d
}

#[test]
fn nearer_surface_wins_regardless_of_order() {
    let red = |s: &mut Scene| s.add_cuboid([2.0, 0.3, 0.0], ID, [0.4; 3], Rgb([255, 0, 0]));
    let blue = |s: &mut Scene| s.add_cuboid([4.0, -0.3, 0.0], ID, [0.8; 3], Rgb([0, 0, 255]));
    let cam = axis_camera();
    let mut a = scene();
    red(&mut a);
    blue(&mut a);
    let mut b = scene();
    blue(&mut b);
    red(&mut b);
    let mut r = Renderer::new();
    let fa = r.render(&a, &cam).to_vec();
    let fb = r.render(&b, &cam).to_vec();
    assert_eq!(fa, fb);
    // Red front face x = 1.6 spans cols 48 - 30 y for y in [-0.1, 0.7]: 27..51;
    // blue front face x = 3.2 spans cols 48 - 15 y for y in [-1.1, 0.5]: 40.5..64.5.
    let overlap = px(&fa, 96, 45, 48);
    assert!(
        overlap[0] > 0 && overlap[1] == 0 && overlap[2] == 0,
        "{overlap:?}"
    );
    let blue_only = px(&fa, 96, 60, 48);
    assert!(blue_only[0] == 0 && blue_only[2] > 0, "{blue_only:?}");
    let red_only = px(&fa, 96, 30, 48);
    assert!(red_only[0] > 0 && red_only[2] == 0, "{red_only:?}");
    let d = r.depth_at(45, 48).unwrap_or(f32::NAN);
    assert!((d - 1.6).abs() < 1e-4, "{d}");
    assert_eq!(r.depth_at(2, 2), None);
}

/// Renders each triangle alone and all together; checks that the single
/// masks are pairwise disjoint and their union is the joint mask.
fn assert_partition(tris: &[[Vec3; 3]], cam: &Camera) -> Vec<bool> {
    let mut all = scene();
    let mut union = vec![false; cam.width * cam.height];
    let mut r = Renderer::new();
    for (k, t) in tris.iter().enumerate() {
        let mut one = scene();
        let colour = Rgb([(10 + k * 37 % 200) as u8, 200, 100]);
        one.add_triangle(t[0], t[1], t[2], colour);
        all.add_triangle(t[0], t[1], t[2], colour);
        for (i, covered) in mask(r.render(&one, cam)).into_iter().enumerate() {
            if covered {
                assert!(!union[i], "pixel {} drawn by two triangles", i);
                union[i] = true;
            }
        }
    }
    assert_eq!(mask(r.render(&all, cam)), union);
    union
}

#[test]
fn shared_edges_leave_no_cracks_and_no_overlap() {
    let cam = axis_camera();
    // A square split along its diagonal, which passes exactly through the
    // pixel centres (i + 0.5, i + 0.5): the fill rule must give each to one.
    let (a, b, c, d) = (
        on_plane(32.0, 32.0),
        on_plane(64.0, 32.0),
        on_plane(64.0, 64.0),
        on_plane(32.0, 64.0),
    );
    let union = assert_partition(&[[a, b, c], [a, c, d]], &cam);
    for row in 0..96 {
        for col in 0..96 {
            let inside = (32..64).contains(&row) && (32..64).contains(&col);
            assert_eq!(union[row * 96 + col], inside, "({col}, {row})");
        }
    }
    // The rule is top-left: a square whose edges run exactly through pixel
    // centres 10.5 and 20.5 owns its top and left rows/columns only.
    let sq = [
        on_plane(10.5, 10.5),
        on_plane(20.5, 10.5),
        on_plane(20.5, 20.5),
        on_plane(10.5, 20.5),
    ];
    let union = assert_partition(&[[sq[0], sq[1], sq[2]], [sq[0], sq[2], sq[3]]], &cam);
    for row in 0..96 {
        for col in 0..96 {
            let inside = (10..20).contains(&row) && (10..20).contains(&col);
            assert_eq!(union[row * 96 + col], inside, "top-left ({col}, {row})");
        }
    }
    // Also through centres horizontally and vertically: a plus-shaped split.
    let m = on_plane(48.5, 48.5);
    let e = [
        on_plane(48.5, 20.5),
        on_plane(70.5, 48.5),
        on_plane(48.5, 80.5),
        on_plane(10.5, 48.5),
    ];
    assert_partition(
        &[
            [m, e[0], e[1]],
            [m, e[1], e[2]],
            [m, e[2], e[3]],
            [m, e[3], e[0]],
        ],
        &cam,
    );

    // A fan of 13 thin triangles around an off-grid interior point: pairwise
    // disjoint, and every pixel centre clearly inside the polygon covered.
    let centre = (47.3, 51.9);
    let n = 13;
    let mut ring = Vec::new();
    for k in 0..n {
        let t = std::f64::consts::TAU * k as f64 / n as f64 + 0.1;
        let r = 30.0 + 7.0 * ((k * 5) % 3) as f64;
        ring.push((centre.0 + r * t.cos(), centre.1 + r * t.sin()));
    }
    let tris: Vec<[Vec3; 3]> = (0..n)
        .map(|k| {
            let (p, q) = (ring[k], ring[(k + 1) % n]);
            [
                on_plane(centre.0, centre.1),
                on_plane(p.0, p.1),
                on_plane(q.0, q.1),
            ]
        })
        .collect();
    let union = assert_partition(&tris, &cam);
    // The fan's outline is star-shaped about the centre: test each pixel centre
    // against its own sector's triangle (f64, independent of the renderer).
    for row in 0..96 {
        for col in 0..96 {
            let (x, y) = (col as f64 + 0.5, row as f64 + 0.5);
            let inside = (0..n).any(|k| {
                let tri = [centre, ring[k], ring[(k + 1) % n]];
                let hull = convex_hull(tri.to_vec());
                signed_dist(&hull, x, y) > 0.01
            });
            if inside {
                assert!(union[row * 96 + col], "hole at ({col}, {row})");
            }
        }
    }
}

#[test]
fn shared_edge_through_the_near_plane_stays_watertight() {
    // A floor quad at z = -1 from behind the camera to far ahead, split along
    // a diagonal that crosses the near plane.
    let cam = axis_camera();
    let (a, b, c, d) = (
        [-3.0, -4.0, -1.0],
        [9.0, -5.0, -1.0],
        [8.0, 6.0, -1.0],
        [-2.0, 3.0, -1.0],
    );
    let union = assert_partition(&[[a, b, c], [a, c, d]], &cam);
    assert!(union.iter().filter(|&&m| m).count() > 96 * 30);
}

#[test]
fn triangles_crossing_the_near_plane_are_clipped() {
    let cam = axis_camera();
    let mut s = scene();
    // A floor triangle at z = -1 that starts 5 m behind the camera.
    s.add_triangle(
        [-5.0, -20.0, -1.0],
        [-5.0, 20.0, -1.0],
        [30.0, 0.0, -1.0],
        Rgb([0, 200, 0]),
    );
    let mut r = Renderer::new();
    let frame = r.render(&s, &cam).to_vec();
    let m = mask(&frame);
    // Row j looks down at slope (j + 0.5 - 48) / 48 and meets the floor at
    // depth 48 / (j + 0.5 - 48); at row 60 that is 3.84 m, where the
    // triangle is 16 m wide: the bottom rows are fully covered, the sky empty.
    for row in 0..96 {
        for col in 0..96 {
            if row < 48 {
                assert!(!m[row * 96 + col], "sky pixel ({col}, {row})");
            } else if row >= 60 {
                assert!(m[row * 96 + col], "floor pixel ({col}, {row})");
                let d = r.depth_at(col, row).unwrap_or(f32::NAN);
                let want = 48.0 / (row as f32 + 0.5 - 48.0);
                assert!((d - want).abs() < 1e-3 * want, "depth {d} vs {want}");
            }
        }
    }
    // Entirely behind the camera: nothing. A vertex exactly at the eye: fine.
    let mut s = scene();
    s.add_triangle(
        [-1.0, -1.0, -1.0],
        [-1.0, 1.0, 0.0],
        [-2.0, 0.0, 1.0],
        Rgb::WHITE,
    );
    assert!(!mask(&render(&s, &cam)).contains(&true));
    // A vertex exactly at the eye: the triangle is seen edge-on, so nothing.
    let mut s = scene();
    s.add_triangle([0.0; 3], [2.0, -1.0, -1.0], [2.0, 1.0, -1.0], Rgb::WHITE);
    assert!(!mask(&render(&s, &cam)).contains(&true));
    // Camera inside a box: its inner faces are back faces (culled), and with
    // culling off they fill the whole frame.
    let mut s = scene();
    s.add_cuboid([0.0; 3], ID, [0.3; 3], Rgb::WHITE);
    let mut r = Renderer::new();
    assert!(!mask(r.render(&s, &cam)).contains(&true));
    r.cull_back_faces = false;
    assert!(mask(r.render(&s, &cam)).iter().all(|&m| m));
}

#[test]
fn hostile_input_neither_panics_nor_corrupts() {
    let mut s = scene();
    let bad = [
        f32::NAN,
        f32::INFINITY,
        -f32::INFINITY,
        1e30,
        -1e30,
        f32::MAX,
    ];
    for &x in &bad {
        s.add_triangle([x, 0.0, 0.0], [2.0, 1.0, 0.0], [2.0, 0.0, 1.0], Rgb::WHITE);
        s.add_cuboid([2.0, x, 0.0], ID, [0.1, x, 0.1], Rgb::WHITE);
        s.add_cuboid(
            [2.0, 0.0, 0.0],
            [[x, 0.0, 0.0], ID[1], ID[2]],
            [0.1; 3],
            Rgb::WHITE,
        );
        s.add_segment([2.0, 0.0, 0.0], [x, 1.0, 0.0], 0.1, 5, Rgb::WHITE);
        s.add_segment([2.0, 0.0, 0.0], [2.0, 1.0, 0.0], x, usize::MAX, Rgb::WHITE);
    }
    s.add_segment([1.0; 3], [1.0; 3], 0.1, 0, Rgb::WHITE); // zero length
    let mut r = Renderer::new();
    for cam in [
        axis_camera(),
        Camera {
            near: f32::NAN,
            far: f32::NAN,
            fov_y_deg: f32::NAN,
            ..axis_camera()
        },
        Camera {
            near: -1.0,
            far: -1.0,
            fov_y_deg: 0.0,
            ..axis_camera()
        },
        Camera {
            eye: [1.0; 3],
            target: [1.0; 3],
            up: [0.0; 3],
            ..axis_camera()
        },
        Camera {
            up: [1.0, 0.0, 0.0],
            fov_y_deg: 1000.0,
            ..axis_camera()
        },
        Camera {
            eye: [f32::NAN; 3],
            ..axis_camera()
        },
    ] {
        assert_eq!(r.render(&s, &cam).len(), 96 * 96 * 3);
    }
    for (w, h) in [
        (0, 10),
        (10, 0),
        (Renderer::MAX_DIM + 1, 1),
        (1, usize::MAX),
    ] {
        let cam = Camera {
            width: w,
            height: h,
            ..axis_camera()
        };
        assert!(r.render(&s, &cam).is_empty());
    }
}

#[test]
fn segment_covers_a_band_across_the_view() {
    let cam = axis_camera();
    let mut s = scene();
    // Along y at depth 2, radius 0.1: half-height 48 * 0.1 / 2 = 2.4 px
    // (2.2 px across the flats of the octagon) about row coordinate 48.
    s.add_segment(
        [2.0, -1.0, 0.0],
        [2.0, 1.0, 0.0],
        0.1,
        8,
        Rgb([255, 255, 255]),
    );
    let m = mask(&render(&s, &cam));
    for col in 30..66 {
        for row in 0..96 {
            if (46..=49).contains(&row) {
                assert!(m[row * 96 + col], "({col}, {row})");
            } else if !(45..=50).contains(&row) {
                assert!(!m[row * 96 + col], "({col}, {row})");
            }
        }
    }
}

#[test]
fn frame_layout_is_row_major_rgb_top_to_bottom() {
    let cam = Camera::look_at([0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 60.0, 120, 80);
    let mut s = scene();
    // A small square above-left of the optical axis (+z up, +y left).
    s.add_cuboid([3.0, 0.4, 0.4], ID, [0.05; 3], Rgb([0, 0, 250]));
    let mut r = Renderer::new();
    let frame = r.render(&s, &cam).to_vec();
    assert_eq!(frame.len(), 120 * 80 * 3);
    assert_eq!((r.width(), r.height()), (120, 80));
    let p = cam.project([2.95, 0.4, 0.4]).unwrap_or([f32::NAN; 3]);
    assert!(p[0] < 60.0 && p[1] < 40.0, "{p:?}");
    let (col, row) = (p[0] as usize, p[1] as usize);
    assert_eq!(px(&frame, 120, col, row)[1], 0);
    assert!(px(&frame, 120, col, row)[2] > 0);
    assert_eq!(px(&frame, 120, 119 - col, 79 - row), BG.0);
    let c = cam.project([5.0, 0.0, 0.0]).unwrap_or([f32::NAN; 3]);
    assert_eq!(c, [60.0, 40.0, 5.0]);
    assert_eq!(cam.project([-1.0, 0.0, 0.0]), None);
}

#[test]
fn rendering_is_deterministic_and_reuses_buffers() {
    let cam = scene::pr2_camera(96, 96);
    let mut s = Scene::new();
    scene::pr2_scene(&mut s, 0.0);
    let mut r = Renderer::new();
    let first = r.render(&s, &cam).to_vec();
    let ptr = r.frame().as_ptr();
    let mut other = Scene::new();
    scene::pr2_scene(&mut other, 1.3);
    let moved = r.render(&other, &cam).to_vec();
    assert_ne!(first, moved);
    scene::pr2_scene(&mut other, 0.0);
    assert_eq!(r.render(&other, &cam), &first[..]);
    assert_eq!(r.frame().as_ptr(), ptr, "buffers reallocated");
    assert_eq!(Renderer::new().render(&s, &cam), &first[..]);
}

#[test]
fn golden_pr2_scene() {
    let cam = scene::pr2_camera(96, 96);
    let mut s = Scene::new();
    scene::pr2_scene(&mut s, 0.0);
    let mut r = Renderer::new();
    let frame = r.render(&s, &cam).to_vec();
    let ppm = encode_ppm(96, 96, &frame).unwrap_or_default();
    let tmp = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    let big = upscale_nearest(96, 96, &frame, 4).unwrap_or_default();
    let view = tmp.join("pr2_scene_96_x4.ppm");
    std::fs::write(&view, encode_ppm(384, 384, &big).unwrap_or_default()).unwrap_or_default();
    eprintln!("upscaled frame: {}", view.display());

    let golden =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/pr2_scene_96.ppm");
    if std::env::var_os("KATA_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&golden, &ppm).unwrap_or_else(|e| panic!("write {}: {e}", golden.display()));
        return;
    }
    let want = std::fs::read(&golden).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run with KATA_BLESS=1 to create)",
            golden.display()
        )
    });
    if want != ppm {
        let actual = tmp.join("pr2_scene_96.actual.ppm");
        std::fs::write(&actual, &ppm).unwrap_or_default();
        let differing = want.iter().zip(&ppm).filter(|(a, b)| a != b).count();
        panic!(
            "frame differs from {} ({differing} bytes; lengths {} vs {}); actual in {}; \
             KATA_BLESS=1 rewrites the golden file",
            golden.display(),
            want.len(),
            ppm.len(),
            actual.display()
        );
    }
}
