//! The table, the box and its hinged lid in front of a simulated robot (PR2
//! opens it, MusashiLarm closes it), the contact between the lid and a
//! hand's tool frame, and the scene's triangles for the camera.
//!
//! Frames: the world is the robot's base frame (x forward, y left, z up,
//! metres; PR2's `base_link`). The box frame has its origin at the centre of
//! the box's top, x towards the box's back (away from the robot at yaw 0
//! when [`SceneParams::base_yaw_rad`] is 0), z up. The lid is hinged
//! along the top of the back wall (the box frame's y axis through
//! `(depth/2, 0, 0)`) and, closed, lies over the box with its front edge a
//! lip past the front wall. Its angle `phi` is 0 closed and grows as it
//! opens, up to a stop past the vertical.
//!
//! The lid moves in its own plane (the box frame's x-z plane), and only two
//! things move it: gravity, and a tool frame in a band around its front edge
//! pushing it the way it moves along the lid's arc. An unsupported lid below
//! the vertical falls shut; past it, it falls back against the stop and
//! stays open. Nothing else collides: the arms pass through the box and the
//! table (a kinematic simulator).

use crate::sim::render::{self, f32x3, Rgb, Vec3};

/// Standard gravity [m/s^2].
const GRAVITY_M_S2: f64 = 9.81;

/// Sizes and constants of the table, the box and the lid.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneParams {
    /// Height of the table top in the world [m].
    pub table_z_m: f64,
    /// Table top centre, x and y in the world [m].
    pub table_center_m: [f64; 2],
    /// Table top size along x and y [m].
    pub table_size_m: [f64; 2],
    /// Box footprint centre on the table, x and y in the world [m].
    pub box_center_m: [f64; 2],
    /// Box depth (along its x), width (along its y) and height [m].
    pub box_size_m: [f64; 3],
    /// The box's yaw at scene yaw 0 [rad]: 0 puts the hinge on the far
    /// side (the lid opens away from the robot), pi on the near side.
    pub base_yaw_rad: f64,
    /// How far the closed lid reaches past the front wall [m].
    pub lid_lip_m: f64,
    /// The stop the open lid rests against [rad], past the vertical.
    pub lid_stop_rad: f64,
    /// Viscous damping of the free lid [1/s].
    pub lid_damping_per_s: f64,
    /// Half-width of the band around the lid's front edge, radially, in
    /// which a tool frame moves the lid [m].
    pub contact_band_m: f64,
    /// How far sideways past the lid's edge a tool still catches it [m].
    pub contact_side_margin_m: f64,
    /// The tool frame's clearance from the lid's surface when it pushes
    /// (the gripper's half thickness) [rad of lid angle].
    pub contact_clearance_rad: f64,
    /// A tool frame farther than this in lid angle from the lid's surface
    /// does not catch it [rad].
    pub contact_capture_rad: f64,
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            table_z_m: 0.70,
            table_center_m: [0.70, 0.10],
            table_size_m: [0.70, 1.20],
            box_center_m: [0.62, 0.22],
            box_size_m: [0.22, 0.28, 0.14],
            base_yaw_rad: 0.0,
            lid_lip_m: 0.02,
            lid_stop_rad: 110f64.to_radians(),
            lid_damping_per_s: 2.0,
            contact_band_m: 0.06,
            contact_side_margin_m: 0.03,
            contact_clearance_rad: 0.04,
            contact_capture_rad: 0.35,
        }
    }
}

/// A scene command, as the simulator's `sim/command` topic takes them
/// (`std_msgs/msg/String`): `yaw DEG`, `close`, `open`, `reset`.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneCommand {
    /// Turn the box to this yaw about its centre [deg]; the lid closes.
    Yaw(f64),
    /// Drop the lid shut (a disturbance).
    Close,
    /// Put the lid open against its stop.
    Open,
    /// Back to yaw 0 with the lid closed.
    Reset,
}

impl SceneCommand {
    /// Parse `yaw DEG`, `close`, `open` or `reset` (case-insensitive, extra
    /// spaces allowed); the error says what is accepted.
    pub fn parse(text: &str) -> Result<SceneCommand, String> {
        let words: Vec<&str> = text.split_whitespace().collect();
        let lower: Vec<String> = words.iter().map(|w| w.to_ascii_lowercase()).collect();
        match lower
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>()
            .as_slice()
        {
            ["close"] => Ok(SceneCommand::Close),
            ["open"] => Ok(SceneCommand::Open),
            ["reset"] => Ok(SceneCommand::Reset),
            ["yaw", deg] => match deg.parse::<f64>() {
                Ok(d) if d.is_finite() && d.abs() <= 90.0 => Ok(SceneCommand::Yaw(d)),
                _ => Err(format!(
                    "`{text}`: the yaw must be a number of degrees in -90..90"
                )),
            },
            _ => Err(format!(
                "`{text}`: scene commands are `yaw DEG`, `close`, `open`, `reset`"
            )),
        }
    }
}

/// Which side of the lid a tool frame was on last tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Below,
    Above,
    Away,
}

/// The box with its lid, and the lid's motion.
#[derive(Debug, Clone)]
pub struct BoxScene {
    params: SceneParams,
    yaw_rad: f64,
    lid_rad: f64,
    lid_rate_rad_s: f64,
    tool_side: Side,
    pushed: bool,
}

/// A point in the lid's plane, relative to the hinge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidCoordinates {
    /// Distance from the hinge axis in the lid's plane [m].
    pub radius_m: f64,
    /// Angle about the hinge from the closed lid's direction, upwards
    /// positive [rad] (where the lid would be to pass through the point).
    pub angle_rad: f64,
    /// Offset along the hinge from the lid's middle [m].
    pub lateral_m: f64,
}

impl BoxScene {
    /// A box at yaw 0 with its lid closed.
    pub fn new(params: SceneParams) -> Self {
        BoxScene {
            params,
            yaw_rad: 0.0,
            lid_rad: 0.0,
            lid_rate_rad_s: 0.0,
            tool_side: Side::Away,
            pushed: false,
        }
    }

    /// Its sizes and constants.
    pub fn params(&self) -> &SceneParams {
        &self.params
    }

    /// The box's yaw about the vertical through its centre [rad].
    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }

    /// The lid's angle: 0 closed, [`SceneParams::lid_stop_rad`] fully open [rad].
    pub fn lid_rad(&self) -> f64 {
        self.lid_rad
    }

    /// Whether the lid is open: past the vertical, where it stays by itself.
    pub fn is_open(&self) -> bool {
        self.lid_rad > std::f64::consts::FRAC_PI_2
    }

    /// Whether a tool frame moved the lid in the last step.
    pub fn is_pushed(&self) -> bool {
        self.pushed
    }

    /// Length of the lid from its hinge to its front edge [m].
    pub fn lid_length_m(&self) -> f64 {
        self.params.box_size_m[0] + self.params.lid_lip_m
    }

    /// Apply a scene command.
    pub fn command(&mut self, command: &SceneCommand) {
        match command {
            SceneCommand::Yaw(deg) => {
                self.yaw_rad = deg.to_radians();
                self.close();
            }
            SceneCommand::Close => self.close(),
            SceneCommand::Open => {
                self.lid_rad = self.params.lid_stop_rad;
                self.lid_rate_rad_s = 0.0;
            }
            SceneCommand::Reset => {
                self.yaw_rad = 0.0;
                self.close();
            }
        }
    }

    fn close(&mut self) {
        self.lid_rad = 0.0;
        self.lid_rate_rad_s = 0.0;
        self.tool_side = Side::Away;
    }

    /// The box frame's origin (centre of the box's top) in the world [m].
    pub fn box_origin_m(&self) -> [f64; 3] {
        let [x, y] = self.params.box_center_m;
        [x, y, self.params.table_z_m + self.params.box_size_m[2]]
    }

    /// The box frame's x and y axes in the world.
    pub fn box_axes(&self) -> ([f64; 3], [f64; 3]) {
        let (s, c) = (self.yaw_rad + self.params.base_yaw_rad).sin_cos();
        ([c, s, 0.0], [-s, c, 0.0])
    }

    /// World point `p` [m] in the box frame.
    pub fn to_box(&self, p: [f64; 3]) -> [f64; 3] {
        let o = self.box_origin_m();
        let (ex, ey) = self.box_axes();
        let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        [
            d[0] * ex[0] + d[1] * ex[1],
            d[0] * ey[0] + d[1] * ey[1],
            d[2],
        ]
    }

    /// Box-frame point `b` [m] in the world.
    pub fn to_world(&self, b: [f64; 3]) -> [f64; 3] {
        let o = self.box_origin_m();
        let (ex, ey) = self.box_axes();
        [
            o[0] + b[0] * ex[0] + b[1] * ey[0],
            o[1] + b[0] * ex[1] + b[1] * ey[1],
            o[2] + b[2],
        ]
    }

    /// The hinge axis's middle, box frame [m].
    pub fn hinge_box_m(&self) -> [f64; 3] {
        [self.params.box_size_m[0] / 2.0, 0.0, 0.0]
    }

    /// World point `p` [m] in the lid's polar coordinates about the hinge.
    pub fn lid_coordinates(&self, p: [f64; 3]) -> LidCoordinates {
        let b = self.to_box(p);
        let h = self.hinge_box_m();
        let back = h[0] - b[0]; // towards the front, the closed lid's direction
        let up = b[2] - h[2];
        LidCoordinates {
            radius_m: back.hypot(up),
            angle_rad: up.atan2(back),
            lateral_m: b[1] - h[1],
        }
    }

    /// A point on the lid at `along_m` from the hinge towards its edge and
    /// `lateral_m` along the hinge, at the lid's angle, in the world [m].
    pub fn lid_point_world(&self, along_m: f64, lateral_m: f64) -> [f64; 3] {
        let h = self.hinge_box_m();
        let (s, c) = self.lid_rad.sin_cos();
        self.to_world([h[0] - along_m * c, lateral_m, h[2] + along_m * s])
    }

    /// The middle of the lid's front edge in the world [m].
    pub fn lid_edge_world(&self) -> [f64; 3] {
        self.lid_point_world(self.lid_length_m(), 0.0)
    }

    /// Add the table top, the box's floor and walls and the lid as they
    /// are now to `d`.
    pub fn draw(&self, d: &mut render::Scene) {
        let p = &self.params;
        let ident: [Vec3; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        // Table top and floor-facing legs are out of view; the top is enough.
        d.add_cuboid(
            f32x3([p.table_center_m[0], p.table_center_m[1], p.table_z_m - 0.02]),
            ident,
            f32x3([p.table_size_m[0] / 2.0, p.table_size_m[1] / 2.0, 0.02]),
            Rgb::new(150, 111, 70),
        );
        // The box: floor and four walls, in its own frame.
        let (ex, ey) = self.box_axes();
        let axes = [f32x3(ex), f32x3(ey), [0.0, 0.0, 1.0]];
        let [bx, by, bz] = p.box_size_m;
        let wall = 0.008;
        let box_colour = Rgb::new(214, 120, 40);
        let walls: [([f64; 3], [f64; 3]); 5] = [
            (
                [0.0, 0.0, -bz + wall / 2.0],
                [bx / 2.0, by / 2.0, wall / 2.0],
            ),
            ([bx / 2.0, 0.0, -bz / 2.0], [wall / 2.0, by / 2.0, bz / 2.0]),
            (
                [-bx / 2.0, 0.0, -bz / 2.0],
                [wall / 2.0, by / 2.0, bz / 2.0],
            ),
            ([0.0, by / 2.0, -bz / 2.0], [bx / 2.0, wall / 2.0, bz / 2.0]),
            (
                [0.0, -by / 2.0, -bz / 2.0],
                [bx / 2.0, wall / 2.0, bz / 2.0],
            ),
        ];
        for (centre, half) in walls {
            d.add_cuboid(f32x3(self.to_world(centre)), axes, f32x3(half), box_colour);
        }
        // The lid: a plate from the hinge to its edge at the lid's angle.
        let length = self.lid_length_m();
        let (s, c) = self.lid_rad().sin_cos();
        let along = [-c * ex[0], -c * ex[1], s];
        let normal = [s * ex[0], s * ex[1], c];
        let mid = self.lid_point_world(length / 2.0, 0.0);
        d.add_cuboid(
            f32x3(mid),
            [f32x3(along), f32x3(ey), f32x3(normal)],
            f32x3([length / 2.0, by / 2.0 + 0.005, 0.006]),
            Rgb::new(250, 214, 90),
        );
    }

    /// Whether a point is in the band where it catches the lid's edge, and
    /// where it is relative to the lid's surface.
    fn side_of(&self, c: &LidCoordinates) -> Side {
        let p = &self.params;
        let half_width = p.box_size_m[1] / 2.0 + p.contact_side_margin_m;
        let in_band = (c.radius_m - self.lid_length_m()).abs() <= p.contact_band_m
            && c.lateral_m.abs() <= half_width;
        let gap = c.angle_rad - self.lid_rad;
        if !in_band || gap.abs() > p.contact_capture_rad {
            Side::Away
        } else if gap < 0.0 {
            Side::Below
        } else {
            Side::Above
        }
    }

    /// Advance the lid by `dt_s` [s] with the tool frame at `tool_m` (world,
    /// [m]; `None`: no tool near). A tool that was below the lid's surface
    /// and rises pushes it open, one above it that falls pushes it shut;
    /// otherwise gravity and damping move it, between shut and the stop.
    pub fn step(&mut self, dt_s: f64, tool_m: Option<[f64; 3]>) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let before = self.lid_rad;
        self.pushed = false;
        if let Some(c) = tool_m
            .filter(|t| t.iter().all(|v| v.is_finite()))
            .map(|t| self.lid_coordinates(t))
        {
            let clearance = self.params.contact_clearance_rad;
            let now = self.side_of(&c);
            // Past the lid's front edge a tool is over nothing: it can pass
            // the edge going down, but rising under the lip it lifts it.
            let over_lid = c.radius_m <= self.lid_length_m();
            match self.tool_side {
                Side::Below if now != Side::Away && c.angle_rad + clearance > self.lid_rad => {
                    self.lid_rad = c.angle_rad + clearance;
                    self.pushed = true;
                }
                Side::Above
                    if over_lid && now != Side::Away && c.angle_rad - clearance < self.lid_rad =>
                {
                    self.lid_rad = c.angle_rad - clearance;
                    self.pushed = true;
                }
                _ => {}
            }
            // A pushing tool stays on its side, however far the lid moved.
            if !self.pushed {
                self.tool_side = now;
            }
        } else {
            self.tool_side = Side::Away;
        }
        if self.pushed {
            self.lid_rad = self.lid_rad.clamp(0.0, self.params.lid_stop_rad);
            self.lid_rate_rad_s = (self.lid_rad - before) / dt_s;
        } else {
            self.free_fall(dt_s);
        }
    }

    /// The unsupported lid under gravity (a thin plate about its edge:
    /// `phi'' = -3 g cos(phi) / (2 L) - c phi'`), in substeps of at most 5
    /// ms, stopping dead at shut and at the stop.
    fn free_fall(&mut self, dt_s: f64) {
        let steps = (dt_s / 0.005).ceil().max(1.0) as usize;
        let h = dt_s / steps as f64;
        let k = 1.5 * GRAVITY_M_S2 / self.lid_length_m();
        for _ in 0..steps {
            let acc = -k * self.lid_rad.cos() - self.params.lid_damping_per_s * self.lid_rate_rad_s;
            self.lid_rate_rad_s += acc * h;
            self.lid_rad += self.lid_rate_rad_s * h;
            if self.lid_rad <= 0.0 {
                self.lid_rad = 0.0;
                self.lid_rate_rad_s = 0.0;
            } else if self.lid_rad >= self.params.lid_stop_rad {
                self.lid_rad = self.params.lid_stop_rad;
                self.lid_rate_rad_s = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn scene(yaw_deg: f64) -> BoxScene {
        let mut s = BoxScene::new(SceneParams::default());
        s.command(&SceneCommand::Yaw(yaw_deg));
        s
    }

    /// A tool on the lid's arc at `angle` and a small radial offset.
    fn on_arc(s: &BoxScene, angle: f64, lateral: f64) -> [f64; 3] {
        let h = s.hinge_box_m();
        let r = s.lid_length_m() + 0.005;
        s.to_world([h[0] - r * angle.cos(), lateral, h[2] + r * angle.sin()])
    }

    #[test]
    fn frames_round_trip_at_any_yaw() {
        for yaw in [-30.0, 0.0, 17.0, 30.0] {
            let s = scene(yaw);
            let p = [0.5, 0.3, 0.9];
            let back = s.to_world(s.to_box(p));
            for k in 0..3 {
                assert!((back[k] - p[k]).abs() < 1e-12);
            }
            let edge = s.lid_edge_world();
            let c = s.lid_coordinates(edge);
            assert!((c.radius_m - s.lid_length_m()).abs() < 1e-12);
            assert!(c.angle_rad.abs() < 1e-12 && c.lateral_m.abs() < 1e-12);
        }
    }

    #[test]
    fn with_the_hinge_near_the_robot_a_hand_from_its_side_pushes_the_open_lid_shut() {
        let mut s = BoxScene::new(SceneParams {
            base_yaw_rad: std::f64::consts::PI,
            ..SceneParams::default()
        });
        s.command(&SceneCommand::Open);
        // The open lid leans towards the robot: its edge is nearer than the hinge.
        let hinge = s.to_world(s.hinge_box_m());
        assert!(s.lid_edge_world()[0] < hinge[0]);
        // A hand on the robot's side of the lid, just inside its edge,
        // moving away from the robot and over: it pushes the lid back past
        // the vertical.
        let near_edge = |s: &BoxScene, angle: f64| {
            let h = s.hinge_box_m();
            let r = s.lid_length_m() - 0.01;
            s.to_world([h[0] - r * angle.cos(), 0.0, h[2] + r * angle.sin()])
        };
        let mut a = s.lid_rad() + 0.05;
        assert!(
            near_edge(&s, a)[0] < s.lid_edge_world()[0],
            "the hand is on the robot's side"
        );
        s.step(0.05, Some(near_edge(&s, a)));
        while a > 1.3 {
            a -= 0.02;
            s.step(0.05, Some(near_edge(&s, a)));
            assert!(s.is_pushed(), "lost the lid at {a}");
        }
        // Let go: below the vertical it falls shut.
        for _ in 0..100 {
            s.step(0.05, Some([0.0, 0.0, 2.0]));
        }
        assert_eq!(s.lid_rad(), 0.0);
    }

    #[test]
    fn a_tool_lifting_along_the_arc_opens_the_lid_and_it_stays_open() {
        for yaw in [-25.0, 0.0, 25.0] {
            let mut s = scene(yaw);
            s.step(0.05, Some(on_arc(&s, -0.03, 0.0)));
            let mut a = -0.03;
            while a < 1.9 {
                a += 0.02;
                s.step(0.05, Some(on_arc(&s, a, 0.03)));
                assert!(s.is_pushed(), "lost the lid at {a} (yaw {yaw})");
            }
            assert!(s.is_open());
            // Withdraw: the lid falls back against its stop and stays open.
            for _ in 0..100 {
                s.step(0.05, Some([0.2, 0.2, 0.9]));
            }
            assert!((s.lid_rad() - s.params().lid_stop_rad).abs() < 1e-9);
        }
    }

    #[test]
    fn released_below_the_vertical_the_lid_falls_shut() {
        let mut s = scene(0.0);
        s.step(0.05, Some(on_arc(&s, -0.1, 0.0)));
        let mut a = -0.1;
        while a < 1.2 {
            a += 0.02;
            s.step(0.05, Some(on_arc(&s, a, 0.0)));
        }
        assert!(s.lid_rad() > 1.1 && !s.is_open());
        let mut t = 0.0;
        while s.lid_rad() > 0.0 && t < 5.0 {
            s.step(0.05, None);
            t += 0.05;
        }
        assert_eq!(s.lid_rad(), 0.0);
        assert!(t < 1.5, "fell shut in {t} s");
    }

    #[test]
    fn the_lid_only_moves_for_a_tool_at_its_edge() {
        let mut s = scene(10.0);
        // From above a closed lid: pushes it further shut, stays 0.
        s.step(0.05, Some(on_arc(&s, 0.2, 0.0)));
        s.step(0.05, Some(on_arc(&s, 0.1, 0.0)));
        assert_eq!(s.lid_rad(), 0.0);
        // Past the lid's side, or far inside the radius: no contact.
        for p in [
            on_arc(&s, -0.1, 0.3),
            s.lid_point_world(0.08, 0.0),
            [0.3, 0.0, 1.0],
        ] {
            let mut t = scene(10.0);
            t.step(0.05, Some(p));
            let c = t.lid_coordinates(p);
            let lifted = [p[0], p[1], p[2] + 0.1];
            t.step(0.05, Some(lifted));
            assert_eq!(t.lid_rad(), 0.0, "moved by {c:?}");
        }
    }

    #[test]
    fn a_tool_coming_down_past_the_edge_then_rising_under_the_lip_lifts_it() {
        let mut s = scene(-17.0);
        let h = s.hinge_box_m();
        let at = |s: &BoxScene, r: f64, a: f64| {
            s.to_world([h[0] - r * a.cos(), 0.0, h[2] + r * a.sin()])
        };
        let l = s.lid_length_m();
        // In front of the edge and above the lid's plane, into the band...
        s.step(0.05, Some(at(&s, l + 0.035, 0.02)));
        // ...down past the edge (nothing to push there)...
        for a in [0.0, -0.03, -0.06] {
            s.step(0.05, Some(at(&s, l + 0.02, a)));
            assert_eq!(s.lid_rad(), 0.0);
        }
        // ...and up under the lip: the lid rises with it.
        let mut a = -0.06;
        while a < 0.5 {
            a += 0.02;
            s.step(0.05, Some(at(&s, l + 0.01, a)));
        }
        assert!(s.lid_rad() > 0.45, "{}", s.lid_rad());
    }

    #[test]
    fn a_tool_above_an_open_lid_pushes_it_shut() {
        let mut s = scene(0.0);
        s.command(&SceneCommand::Open);
        let stop = s.params().lid_stop_rad;
        // Over the lid, a little short of its edge.
        let h = s.hinge_box_m();
        let r = s.lid_length_m() - 0.02;
        let over = |s: &BoxScene, a: f64| s.to_world([h[0] - r * a.cos(), 0.0, h[2] + r * a.sin()]);
        s.step(0.05, Some(over(&s, stop + 0.1)));
        let mut a = stop + 0.1;
        while a > FRAC_PI_2 - 0.1 {
            a -= 0.02;
            s.step(0.05, Some(over(&s, a)));
        }
        assert!(!s.is_open());
        for _ in 0..40 {
            s.step(0.05, None);
        }
        assert_eq!(s.lid_rad(), 0.0);
    }

    #[test]
    fn scene_commands_parse_and_apply() {
        assert_eq!(
            SceneCommand::parse("yaw -12.5"),
            Ok(SceneCommand::Yaw(-12.5))
        );
        assert_eq!(SceneCommand::parse("  CLOSE "), Ok(SceneCommand::Close));
        assert_eq!(SceneCommand::parse("reset"), Ok(SceneCommand::Reset));
        assert!(SceneCommand::parse("yaw nan").is_err());
        assert!(SceneCommand::parse("yaw 400").is_err());
        assert!(SceneCommand::parse("spin").unwrap_err().contains("yaw DEG"));
        let mut s = scene(20.0);
        s.command(&SceneCommand::Open);
        assert!(s.is_open());
        s.command(&SceneCommand::Reset);
        assert_eq!((s.yaw_rad(), s.lid_rad()), (0.0, 0.0));
        s.step(f64::NAN, Some([f64::NAN; 3]));
        assert_eq!(s.lid_rad(), 0.0);
    }
}
