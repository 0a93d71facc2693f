//! The simulated PR2 of the paper's box-opening experiment: both 7-DOF arms
//! as kinematic chains from PR2's URDF ([`kinematics`]), the left (follower)
//! arm position-controlled with a first-order lag inside its velocity and
//! position limits, the right (leader) arm where the demonstrator puts it
//! (gravity-compensated: it does not move by itself), the box on the table
//! with its hinged lid ([`crate::sim::box_scene`]), and the head camera's 96x96 RGB frames,
//! rendered flat-shaded with [`crate::sim::render`]. Sensor noise on the
//! joints and the pixels is seeded. No I/O: a node or a lockstep caller
//! drives it.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use self::kinematics::{JointLimit, KinematicsError, Pr2Arms, Side, ARM_JOINTS};
use crate::sim::box_scene::{BoxScene, SceneCommand, SceneParams};
use crate::sim::render::{self, f32x3, FixedCamera, Renderer, Rgb, Vec3};
use crate::wire::image::Frame;

pub mod kinematics;
pub mod robot;

/// Joint angles of one arm [rad], URDF order (pan, lift, upper-arm roll,
/// elbow, forearm roll, wrist flex, wrist roll).
pub type ArmJoints = [f64; ARM_JOINTS];

/// Constants of the simulated PR2.
#[derive(Debug, Clone, PartialEq)]
pub struct Pr2Params {
    /// The table, box and lid.
    pub scene: SceneParams,
    /// Time constant of the follower's position controller [s].
    pub position_lag_s: f64,
    /// Physics substep [s].
    pub substep_s: f64,
    /// Standard deviation of the joint-angle sensor noise [rad].
    pub joint_noise_rad: f64,
    /// Standard deviation of the pixel noise [intensity, 0..255].
    pub pixel_noise: f64,
    /// Camera frame size [px].
    pub image_size_px: u32,
    /// Head camera position in `base_link` [m].
    pub camera_eye_m: [f64; 3],
    /// The point the head camera looks at, in `base_link` [m].
    pub camera_target_m: [f64; 3],
    /// Head camera's vertical field of view [deg].
    pub camera_fov_deg: f64,
    /// The posture both arms start in (left arm; the right is its mirror).
    pub rest_left: ArmJoints,
}

impl Default for Pr2Params {
    fn default() -> Self {
        Pr2Params {
            scene: SceneParams::default(),
            position_lag_s: 0.12,
            substep_s: 0.01,
            joint_noise_rad: 0.002,
            pixel_noise: 2.0,
            image_size_px: 96,
            camera_eye_m: [-0.02, 0.0, 1.30],
            camera_target_m: [0.62, 0.2, 0.84],
            camera_fov_deg: 50.0,
            rest_left: REST_LEFT,
        }
    }
}

/// Where the left arm waits between demonstrations [rad]: out to the side,
/// out of the camera's view of the box.
pub const REST_LEFT: ArmJoints = [1.3, 0.9, 0.5, -2.0, 0.0, -0.4, 0.0];

/// The follower's joint signs in the leader's: `q_left = MIRROR_SIGNS *
/// q_right`, reflection across the body's x-z plane (rotations about z and
/// x flip). The profile carries the same map for the station.
pub const MIRROR_SIGNS: ArmJoints = [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0];

/// `q` reflected to the other arm (the map is its own inverse).
pub fn mirrored(q: &ArmJoints) -> ArmJoints {
    std::array::from_fn(|i| MIRROR_SIGNS[i] * q[i])
}

/// One measurement of the simulated PR2.
#[derive(Debug, Clone, PartialEq)]
pub struct Pr2Measurement {
    /// Left (follower) arm joint angles, with sensor noise [rad].
    pub left: ArmJoints,
    /// Right (leader) arm joint angles, with sensor noise [rad].
    pub right: ArmJoints,
    /// Robot time [s].
    pub time_s: f64,
}

/// The simulated PR2 with its scene and camera.
pub struct Pr2Sim {
    params: Pr2Params,
    arms: Arc<Pr2Arms>,
    limits: [[JointLimit; ARM_JOINTS]; 2],
    left: ArmJoints,
    right: ArmJoints,
    left_command: ArmJoints,
    scene: BoxScene,
    time_s: f64,
    noise: Option<ChaCha8Rng>,
    renderer: Renderer,
    drawing: render::Scene,
}

impl std::fmt::Debug for Pr2Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pr2Sim")
            .field("time_s", &self.time_s)
            .field("left", &self.left)
            .field("right", &self.right)
            .field("lid_rad", &self.scene.lid_rad())
            .finish_non_exhaustive()
    }
}

fn side_index(side: Side) -> usize {
    match side {
        Side::Left => 0,
        Side::Right => 1,
    }
}

impl Pr2Sim {
    /// A PR2 at rest (both arms in the rest posture, the box at yaw 0 and
    /// closed); sensor noise seeded by `noise_seed` (`None`: off).
    pub fn new(params: Pr2Params, arms: Arc<Pr2Arms>, noise_seed: Option<u64>) -> Self {
        let limits = [arms.limits(Side::Left), arms.limits(Side::Right)];
        let left = arms.clamp(Side::Left, &params.rest_left, false);
        let right = arms.clamp(Side::Right, &mirrored(&left), false);
        Pr2Sim {
            scene: BoxScene::new(params.scene.clone()),
            params,
            arms,
            limits,
            left,
            right,
            left_command: left,
            time_s: 0.0,
            noise: noise_seed.map(ChaCha8Rng::seed_from_u64),
            renderer: Renderer::new(),
            drawing: render::Scene::new(),
        }
    }

    /// A PR2 with the default constants and the embedded URDF.
    pub fn with_defaults(noise_seed: Option<u64>) -> Result<Self, KinematicsError> {
        Ok(Self::new(
            Pr2Params::default(),
            Arc::new(Pr2Arms::new()?),
            noise_seed,
        ))
    }

    /// Its constants.
    pub fn params(&self) -> &Pr2Params {
        &self.params
    }

    /// The arms' kinematics.
    pub fn arms(&self) -> &Arc<Pr2Arms> {
        &self.arms
    }

    /// The box and its lid.
    pub fn scene(&self) -> &BoxScene {
        &self.scene
    }

    /// Apply a scene command (box yaw, close, open, reset).
    pub fn scene_command(&mut self, command: &SceneCommand) {
        self.scene.command(command);
    }

    /// The follower's position command from now on [rad]; non-finite
    /// values keep that joint's last command, and each is clamped to the
    /// joint's limits.
    pub fn command_left(&mut self, q: &ArmJoints) {
        for (i, (&v, limit)) in q.iter().zip(&self.limits[0]).enumerate() {
            if v.is_finite() {
                self.left_command[i] = limit.clamp(v, false);
            }
        }
    }

    /// The demonstrator puts the leader (right) arm at `q` [rad]: within
    /// its limits; non-finite values leave that joint where it is.
    pub fn place_leader(&mut self, q: &ArmJoints) {
        for (i, (&v, limit)) in q.iter().zip(&self.limits[1]).enumerate() {
            if v.is_finite() {
                self.right[i] = limit.clamp(v, false);
            }
        }
    }

    /// The true joint angles of `side` (no noise) [rad].
    pub fn joints(&self, side: Side) -> ArmJoints {
        match side {
            Side::Left => self.left,
            Side::Right => self.right,
        }
    }

    /// Robot time since the start [s].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Advance by `duration_s` [s]: the follower moves towards its command
    /// (first-order lag, velocity-limited, inside its limits) and its tool
    /// frame moves the lid, in substeps.
    pub fn advance(&mut self, duration_s: f64) {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return;
        }
        let steps = (duration_s / self.params.substep_s).ceil().max(1.0) as usize;
        let h = duration_s / steps as f64;
        let lag = self.params.position_lag_s.max(h);
        for _ in 0..steps {
            for i in 0..ARM_JOINTS {
                let limit = &self.limits[side_index(Side::Left)][i];
                let max_step = limit.velocity * h;
                let want = (self.left_command[i] - self.left[i]) * (h / lag);
                self.left[i] = limit.clamp(self.left[i] + want.clamp(-max_step, max_step), false);
            }
            let tool = self.arms.tool_pose(Side::Left, &self.left).position;
            self.scene.step(h, Some(tool));
            self.time_s += h;
        }
    }

    /// The joint sensors: both arms with seeded noise (when on).
    pub fn measure(&mut self) -> Pr2Measurement {
        let sd = self.params.joint_noise_rad;
        let mut noisy = |q: &ArmJoints| -> ArmJoints {
            match (self.noise.as_mut(), Normal::new(0.0, sd)) {
                (Some(rng), Ok(n)) if sd > 0.0 => std::array::from_fn(|i| q[i] + n.sample(rng)),
                _ => *q,
            }
        };
        Pr2Measurement {
            left: noisy(&self.left),
            right: noisy(&self.right),
            time_s: self.time_s,
        }
    }

    /// The head camera's frame: table, box, lid and both arms, with seeded
    /// pixel noise (when on).
    pub fn render(&mut self) -> Frame {
        self.draw_scene();
        let p = &self.params;
        let camera = FixedCamera {
            eye_m: p.camera_eye_m,
            target_m: p.camera_target_m,
            fov_deg: p.camera_fov_deg,
            size_px: p.image_size_px,
            pixel_noise: p.pixel_noise,
        };
        camera.shoot(&mut self.renderer, &self.drawing, self.noise.as_mut())
    }

    /// Rebuild the triangles of the scene as it is now.
    fn draw_scene(&mut self) {
        let d = &mut self.drawing;
        d.clear();
        d.background = Rgb::new(92, 100, 112);
        self.scene.draw(d);
        let ident: [Vec3; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        // The torso and both arms as segments through their joint origins.
        d.add_cuboid(
            [-0.12, 0.0, 0.75],
            ident,
            [0.16, 0.12, 0.25],
            Rgb::new(200, 200, 205),
        );
        for (side, q) in [(Side::Left, self.left), (Side::Right, self.right)] {
            let points = self.arms.joint_positions(side, &q);
            for (k, w) in points.windows(2).enumerate() {
                let (radius, colour) = if k + 2 == points.len() {
                    (0.025, Rgb::new(40, 40, 48))
                } else {
                    (0.045, Rgb::new(160, 165, 175))
                };
                d.add_segment(f32x3(w[0]), f32x3(w[1]), radius, 8, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests;
