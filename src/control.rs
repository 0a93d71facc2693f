//! The closed-loop runner: drive a [`RobotLink`] with the network. Each tick:
//! read `s_t`, feed `(s_t, u_t, p)` with the carried LSTM state, send the
//! predicted `u_{t+1}`, and optionally update `p` online.

use crate::episode::Episode;
use crate::link::{LinkError, RobotLink};
use crate::model::engine::{Engine, Workspace};
use crate::model::norm::Normalizer;
use crate::model::pb::{OnlinePb, PbIteration};

/// The network as a controller: one step per tick, LSTM state carried.
#[derive(Debug, Clone)]
pub struct Policy {
    ws: Workspace,
    ticks: usize,
    normalizer: Normalizer,
}

impl Policy {
    /// A controller over `engine`'s network with the model's normaliser.
    pub fn new(engine: &Engine, normalizer: Normalizer) -> Self {
        Self {
            ws: engine.workspace(1, 2),
            ticks: 0,
            normalizer,
        }
    }

    /// Forget the recurrent state (a new episode).
    pub fn reset(&mut self) {
        self.ticks = 0;
    }

    /// Predict `x_{t+1}` (physical) from `x_t = (s_t, u_t)` (physical) and `p`.
    pub fn step(&mut self, engine: &Engine, x_t: &[f64], p: &[f64]) -> Vec<f64> {
        let t = self.ticks.min(1);
        if self.ticks >= 2 {
            self.ws.roll_state();
        }
        let (n_x, n_in) = (self.ws.n_x(), self.ws.n_in());
        let row = &mut self.ws.x0[t * n_in..(t + 1) * n_in];
        self.normalizer.to_z(x_t, &mut row[..n_x]);
        for (dst, &v) in row[n_x..].iter_mut().zip(p) {
            *dst = v as f32;
        }
        engine.forward_step(&mut self.ws, t);
        self.ticks += 1;
        self.normalizer
            .from_z(&self.ws.output()[t * n_x..(t + 1) * n_x])
    }
}

/// How a closed-loop run starts and how long it lasts.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// Ticks to run (and record).
    pub steps: usize,
    /// Ticks to hold `start_command` before the run, unrecorded (settling).
    pub settle_ticks: usize,
    /// Command held while settling, and `u_0`.
    pub start_command: Vec<f64>,
}

/// What a closed-loop run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// State and command of every tick.
    pub episode: Episode,
    /// `p` used at every tick.
    pub p_trail: Vec<Vec<f64>>,
    /// Every online PB iteration, in order.
    pub pb_iterations: Vec<PbIteration>,
}

/// Run the network on `link` for `settings.steps` ticks with `p0`, updating `p`
/// online after each command when `online` is given.
pub fn run_closed_loop(
    link: &mut dyn RobotLink,
    engine: &Engine,
    normalizer: &Normalizer,
    p0: &[f64],
    mut online: Option<&mut OnlinePb>,
    settings: &RunSettings,
) -> Result<RunRecord, LinkError> {
    for _ in 0..settings.settle_ticks {
        link.send_command(&settings.start_command)?;
    }
    let n_state = normalizer.len() - settings.start_command.len();
    let mut policy = Policy::new(engine, normalizer.clone());
    let mut u = settings.start_command.clone();
    let mut p = p0.to_vec();
    let mut record = RunRecord {
        episode: Episode {
            id: String::new(),
            labels: Default::default(),
            state: Vec::new(),
            command: Vec::new(),
        },
        p_trail: Vec::new(),
        pb_iterations: Vec::new(),
    };
    for _ in 0..settings.steps {
        let s = link
            .latest_state()?
            .ok_or_else(|| LinkError::Down("no state from the robot".into()))?
            .values;
        let mut x = s.clone();
        x.extend_from_slice(&u);
        let next = policy.step(engine, &x, &p);
        let u_next = next[n_state..].to_vec();
        link.send_command(&u_next)?;
        record.episode.state.push(s);
        record.episode.command.push(u);
        record.p_trail.push(p.clone());
        if let Some(online) = online.as_deref_mut() {
            record
                .pb_iterations
                .extend(online.tick(engine, normalizer, x));
            p = online.p().to_vec();
        }
        u = u_next;
    }
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::engine::Params;
    use crate::model::rnnpb::RnnpbConfig;

    #[test]
    fn policy_steps_equal_a_teacher_forced_sequence() {
        let cfg = RnnpbConfig {
            n_state: 2,
            n_command: 1,
            n_pb: 2,
            pre: vec![8],
            lstm: vec![6, 5],
            post: vec![7],
        };
        let engine = Engine::new(Params::init_pytorch(&cfg, 4));
        let norm = Normalizer {
            mean: vec![0.0, 1.0, -1.0],
            std: vec![1.0, 2.0, 0.5],
        };
        let p = [0.2, -0.4];
        let xs: Vec<Vec<f64>> = (0..7)
            .map(|t| {
                vec![
                    (t as f64 * 0.3).sin(),
                    1.0 + t as f64 * 0.1,
                    -1.0 + (t as f64).cos() * 0.2,
                ]
            })
            .collect();
        let mut policy = Policy::new(&engine, norm.clone());
        let stepped: Vec<Vec<f64>> = xs.iter().map(|x| policy.step(&engine, x, &p)).collect();
        let mut ws = engine.workspace(1, xs.len());
        let n_in = cfg.n_in();
        for (t, x) in xs.iter().enumerate() {
            norm.to_z(x, &mut ws.x0[t * n_in..t * n_in + 3]);
            ws.x0[t * n_in + 3] = p[0] as f32;
            ws.x0[t * n_in + 4] = p[1] as f32;
        }
        engine.forward_seq(&mut ws, xs.len());
        for (t, want) in stepped.iter().enumerate() {
            let got = norm.from_z(&ws.output()[t * 3..t * 3 + 3]);
            for c in 0..3 {
                assert!(
                    (got[c] - want[c]).abs() < 1e-5,
                    "t{t} c{c}: {} vs {}",
                    got[c],
                    want[c]
                );
            }
        }
    }
}

#[cfg(test)]
mod loop_tests {
    use super::*;
    use crate::link::inproc::LockstepLink;
    use crate::model::engine::Params;
    use crate::model::pb::{Channels, PbSettings, StyleCost, StyleTerm};
    use crate::model::rnnpb::RnnpbConfig;
    use crate::sim::tendon::{body_image, TendonArm, TendonParams};

    #[test]
    fn closed_loop_records_every_tick_and_updates_p_online_after_the_threshold() {
        let cfg = RnnpbConfig {
            n_state: 4,
            n_command: 3,
            n_pb: 2,
            pre: vec![16],
            lstm: vec![8],
            post: vec![16],
        };
        let engine = Engine::new(Params::init_pytorch(&cfg, 2));
        let norm = Normalizer {
            mean: vec![-0.8, 100.0, 100.0, 100.0, 0.3, 0.3, 0.3],
            std: vec![0.5, 50.0, 50.0, 50.0, 0.01, 0.01, 0.01],
        };
        let params = TendonParams::default();
        let mut link = LockstepLink::new(
            TendonArm::new(params.clone(), Some(1)),
            3,
            params.control_period_s,
        );
        let channels = Channels {
            state: vec![0, 1, 2, 3],
            by_cost: [vec![1, 2, 3], vec![4, 5, 6], vec![0]],
        };
        let mut online = OnlinePb::new(
            vec![0.0, 0.0],
            PbSettings::paper(
                true,
                vec![StyleTerm {
                    cost: StyleCost::Tension,
                    alpha: 0.1,
                }],
            ),
            channels,
        );
        let settings = RunSettings {
            steps: 25,
            settle_ticks: 10,
            start_command: body_image(&params, 0.0, 10.0).to_vec(),
        };
        let rec = run_closed_loop(
            &mut link,
            &engine,
            &norm,
            &[0.0, 0.0],
            Some(&mut online),
            &settings,
        )
        .unwrap();
        assert_eq!(rec.episode.len(), 25);
        assert_eq!(rec.p_trail.len(), 25);
        assert_eq!(rec.episode.command[0], settings.start_command);
        // N_thre = 10: the first update happens at the 10th tick, one per tick after.
        assert_eq!(rec.pb_iterations.len(), 25 - 9);
        assert!(rec.p_trail[..10].iter().all(|p| p == &vec![0.0, 0.0]));
        assert_ne!(rec.p_trail[24], vec![0.0, 0.0]);
    }
}
