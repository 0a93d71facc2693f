//! A fixed scene resembling the PR2 teaching setup (table, box with an open
//! lid, two arms reaching towards it), shared by the golden test and the
//! benchmark.

use kata::sim::render::{axis_angle, sin_cos, v3, Camera, Rgb, Scene, Vec3};

/// Table, box walls, lid, arm shells, arm dark parts.
pub const TABLE: Rgb = Rgb([150, 110, 70]);
/// Table legs.
pub const LEGS: Rgb = Rgb([90, 70, 50]);
/// Box walls.
pub const BOX: Rgb = Rgb([200, 120, 40]);
/// Box lid.
pub const LID: Rgb = Rgb([220, 160, 60]);
/// Upper arm / shoulder shells.
pub const ARM: Rgb = Rgb([190, 190, 195]);
/// Forearm, wrist and gripper.
pub const DARK: Rgb = Rgb([70, 70, 78]);

/// The head camera: eye above the torso looking down at the table.
pub fn pr2_camera(width: usize, height: usize) -> Camera {
    Camera::look_at(
        [0.05, 0.0, 1.35],
        [0.75, 0.0, 0.72],
        [0.0, 0.0, 1.0],
        65.0,
        width,
        height,
    )
}

/// Direction with `pitch` below horizontal and `yaw` to the left, radians.
fn dir(pitch: f32, yaw: f32) -> Vec3 {
    let (sp, cp) = sin_cos(pitch);
    let (sy, cy) = sin_cos(yaw);
    [cp * cy, cp * sy, -sp]
}

/// Adds one arm (8 segments); `side` is +1 (left) or -1 (right).
fn add_arm(scene: &mut Scene, side: f32, phase: f32) {
    let (wiggle, _) = sin_cos(phase);
    let p0 = [0.0, side * 0.188, 1.0];
    let p1 = v3::add(p0, [0.1, 0.0, 0.0]);
    let up = dir(0.35 + 0.05 * wiggle, -side * 0.12);
    let p2 = v3::add(p1, v3::scale(up, 0.4));
    let p3 = v3::add(p2, v3::scale(up, 0.05));
    let fore = dir(0.2 - 0.05 * wiggle, -side * 0.05);
    let p4 = v3::add(p3, v3::scale(fore, 0.3));
    let p5 = v3::add(p4, v3::scale(fore, 0.05));
    let p6 = v3::add(p5, v3::scale(fore, 0.07));
    let lateral = v3::normalize(v3::cross([0.0, 0.0, 1.0], fore));
    let f1 = v3::add(
        v3::add(p6, v3::scale(fore, 0.06)),
        v3::scale(lateral, 0.025),
    );
    let f2 = v3::add(
        v3::add(p6, v3::scale(fore, 0.06)),
        v3::scale(lateral, -0.025),
    );
    scene.add_segment(p0, p1, 0.08, 8, ARM);
    scene.add_segment(p1, p2, 0.055, 8, ARM);
    scene.add_segment(p2, p3, 0.05, 8, DARK);
    scene.add_segment(p3, p4, 0.045, 8, ARM);
    scene.add_segment(p4, p5, 0.035, 8, DARK);
    scene.add_segment(p5, p6, 0.03, 8, DARK);
    scene.add_segment(p6, f1, 0.01, 8, DARK);
    scene.add_segment(p6, f2, 0.01, 8, DARK);
}

/// Fills `scene` (cleared first) with the PR2 setup; `phase` (radians)
/// moves the arms a little, for the benchmark.
pub fn pr2_scene(scene: &mut Scene, phase: f32) {
    scene.clear();
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    // Table: top surface at z = 0.72.
    scene.add_cuboid([0.85, 0.0, 0.70], id, [0.40, 0.65, 0.02], TABLE);
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        scene.add_cuboid(
            [0.85 + sx * 0.36, sy * 0.6, 0.34],
            id,
            [0.025, 0.025, 0.34],
            LEGS,
        );
    }
    // Box on the table: 0.2 x 0.28 x 0.12 m, walls 8 mm; 5 walls.
    let (bx, bz, hx, hy, hz, t) = (0.72, 0.72, 0.10, 0.14, 0.06, 0.004);
    scene.add_cuboid([bx, 0.0, bz + t], id, [hx, hy, t], BOX);
    scene.add_cuboid([bx - hx + t, 0.0, bz + hz], id, [t, hy, hz], BOX);
    scene.add_cuboid([bx + hx - t, 0.0, bz + hz], id, [t, hy, hz], BOX);
    scene.add_cuboid([bx, hy - t, bz + hz], id, [hx - 2.0 * t, t, hz], BOX);
    scene.add_cuboid([bx, -hy + t, bz + hz], id, [hx - 2.0 * t, t, hz], BOX);
    // Lid hinged along y at the back top edge, opened 110 degrees.
    let hinge = [bx + hx, 0.0, bz + 2.0 * hz];
    let rot = axis_angle([0.0, 1.0, 0.0], 110f32.to_radians());
    let local = [-hx, 0.0, t];
    let offset = v3::add(
        v3::add(v3::scale(rot[0], local[0]), v3::scale(rot[1], local[1])),
        v3::scale(rot[2], local[2]),
    );
    scene.add_cuboid(v3::add(hinge, offset), rot, [hx, hy, t], LID);
    add_arm(scene, 1.0, phase);
    add_arm(scene, -1.0, phase);
}
