//! The simulated MusashiLarm of the paper's box-closing experiment: a
//! 7-joint, 18-muscle [`MusculoBody`] laid out by its profile (a plausible
//! design, not the real robot's data), the box on the table with its lid
//! open towards the arm ([`crate::sim::box_scene`], hinge on the near side),
//! which the hand pushes shut, and a head camera rendered with
//! [`crate::sim::render`]. The simulated robot is built with small errors
//! in its muscle paths (seeded), so the profile's nominal moment arms are a
//! body image that is close but not exact, as on a real robot. Sensor noise
//! on joints, tensions and pixels is seeded. No I/O: a node or a lockstep
//! caller drives it.

pub mod robot;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::sim::box_scene::{BoxScene, SceneCommand, SceneParams};
use crate::sim::musculo::chain::Chain;
use crate::sim::musculo::{BodyParams, MusculoBody};
use crate::sim::render::{self, f32x3, FixedCamera, Renderer, Rgb};
use crate::wire::image::Frame;

/// Constants of the simulated MusashiLarm.
#[derive(Debug, Clone)]
pub struct MusashiParams {
    /// The body as the profile describes it: the nominal design.
    pub body: BodyParams,
    /// The table, the box and its lid.
    pub scene: SceneParams,
    /// The hand's contact point in the last link's frame [m].
    pub hand_m: [f64; 3],
    /// How far each built muscle's moment arms are off the design, as a
    /// standard deviation of a per-muscle scale [1].
    pub moment_arm_error: f64,
    /// Standard deviation of each built muscle's rest length off the
    /// design [m].
    pub rest_length_error_m: f64,
    /// Seed of the build errors: one seed, one robot.
    pub build_seed: u64,
    /// Standard deviation of the joint-angle sensor noise [rad].
    pub joint_noise_rad: f64,
    /// Standard deviation of the tension sensor noise [N].
    pub tension_noise_n: f64,
    /// The head camera.
    pub camera: FixedCamera,
    /// How often the lid's contact with the hand is evaluated [s].
    pub scene_step_s: f64,
}

/// One measurement of the simulated MusashiLarm, with sensor noise.
#[derive(Debug, Clone, PartialEq)]
pub struct MusashiMeasurement {
    /// Joint angles [rad].
    pub joints_rad: Vec<f64>,
    /// Muscle tensions [N].
    pub tensions_n: Vec<f64>,
    /// Muscle lengths, as the motors wind them (the commands held) [m].
    pub lengths_m: Vec<f64>,
}

/// The body the simulator runs: the design with the seeded build errors in
/// each muscle's moment arms and rest length.
pub fn built_body(params: &MusashiParams) -> BodyParams {
    let mut body = params.body.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(params.build_seed);
    let scale = Normal::new(1.0, params.moment_arm_error.max(0.0)).ok();
    let offset = Normal::new(0.0, params.rest_length_error_m.max(0.0)).ok();
    for m in &mut body.muscles {
        if let Some(s) = scale {
            let k = s.sample(&mut rng);
            for g in &mut m.moment_arm_m {
                *g *= k;
            }
        }
        if let Some(o) = offset {
            m.l0_m += o.sample(&mut rng);
        }
    }
    body
}

/// The simulated MusashiLarm with its scene and camera.
pub struct MusashiSim {
    params: MusashiParams,
    body: MusculoBody,
    scene: BoxScene,
    noise: Option<ChaCha8Rng>,
    renderer: Renderer,
    drawing: render::Scene,
}

impl std::fmt::Debug for MusashiSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MusashiSim")
            .field("time_s", &self.body.time_s())
            .field("q_rad", &self.body.q_rad())
            .field("lid_rad", &self.scene.lid_rad())
            .finish_non_exhaustive()
    }
}

impl MusashiSim {
    /// The arm hanging at rest (`q = 0`), every muscle at its rest length
    /// (slack), the box at yaw 0 with its lid open; sensor noise seeded by
    /// `noise_seed` (`None`: off).
    pub fn new(params: MusashiParams, noise_seed: Option<u64>) -> MusashiSim {
        let mut scene = BoxScene::new(params.scene.clone());
        scene.command(&SceneCommand::Open);
        MusashiSim {
            body: MusculoBody::new(built_body(&params)),
            scene,
            params,
            noise: noise_seed.map(ChaCha8Rng::seed_from_u64),
            renderer: Renderer::new(),
            drawing: render::Scene::new(),
        }
    }

    /// Its constants.
    pub fn params(&self) -> &MusashiParams {
        &self.params
    }

    /// The body in motion (the built one, not the design).
    pub fn body(&self) -> &MusculoBody {
        &self.body
    }

    /// The box and its lid.
    pub fn scene(&self) -> &BoxScene {
        &self.scene
    }

    /// Apply a scene command. Turning the box (`yaw`) and `reset` leave its
    /// lid open, ready to be closed.
    pub fn scene_command(&mut self, command: &SceneCommand) {
        self.scene.command(command);
        if matches!(command, SceneCommand::Yaw(_) | SceneCommand::Reset) {
            self.scene.command(&SceneCommand::Open);
        }
    }

    /// Hold the muscle lengths `l_ref_m` [m]; non-finite values keep that
    /// muscle's command.
    pub fn command(&mut self, l_ref_m: &[f64]) {
        let mut l = self.body.l_ref_m().to_vec();
        for (slot, v) in l.iter_mut().zip(l_ref_m) {
            if v.is_finite() {
                *slot = *v;
            }
        }
        self.body.set_l_ref(&l);
    }

    /// Put the arm at `q_rad` at rest (tests, homing).
    pub fn place(&mut self, q_rad: &[f64]) {
        let zeros = vec![0.0; q_rad.len()];
        self.body.set_state(q_rad, &zeros);
    }

    /// Robot time since the start [s].
    pub fn time_s(&self) -> f64 {
        self.body.time_s()
    }

    /// The hand's contact point in the base frame [m].
    pub fn hand_m(&self) -> [f64; 3] {
        hand_position(
            &self.params.body.chain,
            self.body.q_rad(),
            self.params.hand_m,
        )
    }

    /// Advance by `duration_s` [s]: the body's physics in substeps, the
    /// lid's contact with the hand every [`MusashiParams::scene_step_s`].
    pub fn advance(&mut self, duration_s: f64) {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return;
        }
        let dt = self.body.params().dt_s;
        let total = (duration_s / dt).round() as usize;
        let chunk = ((self.params.scene_step_s / dt).round() as usize).max(1);
        let mut done = 0;
        while done < total {
            let n = chunk.min(total - done);
            self.body.step_n(n);
            done += n;
            let h = n as f64 * dt;
            let hand = self.hand_m();
            self.scene.step(h, Some(hand));
        }
    }

    /// The sensors: joints, tensions and the motors' lengths, with seeded
    /// noise on joints and tensions (when on).
    pub fn measure(&mut self) -> MusashiMeasurement {
        let mut joints = self.body.q_rad().to_vec();
        let mut tensions = self.body.tensions_n();
        if let Some(rng) = self.noise.as_mut() {
            if let Ok(n) = Normal::new(0.0, self.params.joint_noise_rad) {
                joints.iter_mut().for_each(|q| *q += n.sample(rng));
            }
            if let Ok(n) = Normal::new(0.0, self.params.tension_noise_n) {
                tensions.iter_mut().for_each(|f| *f += n.sample(rng));
            }
        }
        MusashiMeasurement {
            joints_rad: joints,
            tensions_n: tensions,
            lengths_m: self.body.l_ref_m().to_vec(),
        }
    }

    /// The head camera's frame: table, box, lid and the arm, with seeded
    /// pixel noise (when on).
    pub fn render(&mut self) -> Frame {
        self.draw_scene();
        self.params
            .camera
            .shoot(&mut self.renderer, &self.drawing, self.noise.as_mut())
    }

    fn draw_scene(&mut self) {
        let hand = self.hand_m();
        let d = &mut self.drawing;
        d.clear();
        d.background = Rgb::new(96, 104, 100);
        self.scene.draw(d);
        let chain = &self.params.body.chain;
        let poses = chain.poses(self.body.q_rad());
        let mut points: Vec<[f64; 3]> = vec![[0.0; 3]];
        for pose in &poses {
            let p: [f64; 3] = pose.joint_m.into();
            if points.last().is_none_or(|last| dist(last, &p) > 1e-6) {
                points.push(p);
            }
        }
        points.push(hand);
        for (k, w) in points.windows(2).enumerate() {
            let (radius, colour) = if k + 2 == points.len() {
                (0.022, Rgb::new(40, 40, 48))
            } else {
                (0.035, Rgb::new(225, 225, 230))
            };
            d.add_segment(f32x3(w[0]), f32x3(w[1]), radius, 8, colour);
        }
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The hand's contact point `hand_m` (in the last link's frame) in the base
/// frame at `q_rad` [m].
pub fn hand_position(chain: &Chain, q_rad: &[f64], hand_m: [f64; 3]) -> [f64; 3] {
    let poses = chain.poses(q_rad);
    Chain::point(&poses, poses.len() - 1, hand_m).into()
}

#[cfg(test)]
mod tests;
