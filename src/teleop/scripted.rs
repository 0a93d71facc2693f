//! Scripted demonstrators.
//!
//! [`TendonDemonstrator`] is the paper's scripted operator of the tendon arm
//! (`shared/design/tendon-arm.md`, "Demonstrator"): a feedback loop through
//! the body image with two style parameters, the force `f_style` and the
//! gain `beta`; [`TendonDemoSource`] is it as a station source.
//! [`record_tendon_demo`] runs one episode in lockstep; [`exp1_demos`] and
//! [`exp2_demos`] build the paper's two data sets.

use super::{
    record_lockstep, CommandSource, ParamSpec, Reading, SourceInfo, SourceKey, SourceKind,
};
use crate::episode::Episode;
use crate::sim::tendon::{body_image, TendonArm, TendonParams, N_MUSCLES};

/// Pulley radii r [m] of experiment 1.
pub const EXP1_R_M: [f64; 3] = [0.03, 0.035, 0.04];
/// Force styles f_style [N] of experiment 1.
pub const EXP1_F_STYLE_N: [f64; 5] = [10.0, 50.0, 100.0, 150.0, 200.0];
/// The gain beta [1] of experiment 1.
pub const EXP1_BETA: f64 = 0.10;
/// The pulley radius r [m] of experiment 2.
pub const EXP2_R_M: f64 = 0.04;
/// Force styles f_style [N] of experiment 2.
pub const EXP2_F_STYLE_N: [f64; 3] = [10.0, 50.0, 100.0];
/// Gains beta [1] (speed styles) of experiment 2.
pub const EXP2_BETA: [f64; 3] = [0.05, 0.10, 0.15];

/// The scripted operator of the tendon arm: moves the joint to
/// `theta_task_rad` with feedback on the measured angle while the co-contraction
/// force approaches `f_style_n`, both at rate `beta` per tick.
#[derive(Debug, Clone, PartialEq)]
pub struct TendonDemonstrator {
    /// Force style: the co-contraction tension the operator aims for [N].
    pub f_style_n: f64,
    /// Gain of both updates per tick (speed style) [1].
    pub beta: f64,
    /// Task angle [rad].
    pub theta_task_rad: f64,
    /// Current angle reference given to the body image [rad].
    pub theta_ref_rad: f64,
    /// Current force reference given to the body image [N].
    pub f_ref_n: f64,
    /// The arm's constants (the body image uses `r_nom_m`, never `r_m`).
    pub params: TendonParams,
}

impl TendonDemonstrator {
    /// A demonstrator at the spec's start: `theta_ref = 0`,
    /// `f_ref = params.f_ref_start_n`, task angle `params.theta_task_deg`.
    pub fn new(params: &TendonParams, f_style_n: f64, beta: f64) -> Self {
        Self {
            f_style_n,
            beta,
            theta_task_rad: params.theta_task_rad(),
            theta_ref_rad: 0.0,
            f_ref_n: params.f_ref_start_n,
            params: params.clone(),
        }
    }

    /// The command held while the arm settles: the body image of 0 rad at
    /// `f_ref_start_n` (lengths [m]).
    pub fn start_command(&self) -> [f64; N_MUSCLES] {
        body_image(&self.params, 0.0, self.params.f_ref_start_n)
    }

    /// One tick: update `theta_ref += beta*(theta_task - measured_theta_rad)`
    /// and `f_ref += beta*(f_style - f_ref)`, and return the next command
    /// `h_bodyimage(theta_ref, f_ref)` (lengths [m]).
    pub fn next_command(&mut self, measured_theta_rad: f64) -> [f64; N_MUSCLES] {
        self.theta_ref_rad += self.beta * (self.theta_task_rad - measured_theta_rad);
        self.f_ref_n += self.beta * (self.f_style_n - self.f_ref_n);
        body_image(&self.params, self.theta_ref_rad, self.f_ref_n)
    }
}

/// The device an episode of the scripted demonstrator records.
pub const DEMO_DEVICE: &str = "scripted-tendon";

/// The scripted demonstrator's parameters, in order: the force style
/// `f_style` [N] (keys f/F) and the gain `beta` (speed style, keys b/B).
pub fn demo_params() -> Vec<ParamSpec> {
    vec![
        ParamSpec {
            key: "f_style",
            aliases: &["force"],
            name: "force style",
            unit: "N",
            min: 0.0,
            max: 3000.0,
            step: 25.0,
            default: 100.0,
            decimals: 6,
            keys: (SourceKey::Char('f'), SourceKey::Char('F')),
        },
        ParamSpec {
            key: "beta",
            aliases: &[],
            name: "beta",
            unit: "",
            min: 0.01,
            max: 1.0,
            step: 0.01,
            default: 0.1,
            decimals: 3,
            keys: (SourceKey::Char('b'), SourceKey::Char('B')),
        },
    ]
}

/// The scripted demonstrator as a station source, for an arm with constants
/// `params`.
#[derive(Debug, Clone)]
pub struct TendonDemoSource {
    params: TendonParams,
    info: SourceInfo,
}

impl TendonDemoSource {
    /// The source for an arm with constants `params`.
    pub fn new(params: &TendonParams) -> Self {
        Self {
            params: params.clone(),
            info: SourceInfo {
                name: "scripted",
                title: "scripted demonstrator",
                device: DEMO_DEVICE,
                params: demo_params(),
                axes: Vec::new(),
                scripted: true,
            },
        }
    }
}

impl SourceKind for TendonDemoSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    /// `params` are `[f_style_n, beta]`; missing ones take their defaults.
    fn build(&self, params: &[f64]) -> Box<dyn CommandSource> {
        let value = |i: usize| {
            params
                .get(i)
                .copied()
                .unwrap_or(self.info.params[i].default)
        };
        Box::new(TendonDemonstrator::new(&self.params, value(0), value(1)))
    }
}

impl CommandSource for TendonDemonstrator {
    /// `[f_style_n, beta]`.
    fn set_params(&mut self, params: &[f64]) {
        if let Some(&f) = params.first() {
            self.f_style_n = f;
        }
        if let Some(&b) = params.get(1) {
            self.beta = b;
        }
    }

    fn start_command(&self) -> Vec<f64> {
        TendonDemonstrator::start_command(self).to_vec()
    }

    fn reset(&mut self) {
        *self = TendonDemonstrator::new(&self.params, self.f_style_n, self.beta);
    }

    /// The angle is state entry 0 (the tendon profile's `theta`).
    fn next_command(&mut self, reading: &Reading<'_>) -> Vec<f64> {
        let state = reading.state;
        let theta = state.first().copied().unwrap_or(f64::NAN);
        TendonDemonstrator::next_command(self, theta).to_vec()
    }
}

/// The id of a demo episode, e.g. `demo_r0.04_f100_b0.10`.
pub fn tendon_demo_id(r_m: f64, f_style_n: f64, beta: f64) -> String {
    format!("demo_r{r_m}_f{f_style_n}_b{beta:.2}")
}

/// Record one demonstration on a fresh tendon arm with constants `params`
/// (its `r_m` is the configuration): settle `settle_s` with the start command
/// (not recorded), then `steps` ticks of (measured `s_t`, held `u_t`), each
/// followed by the demonstrator's update and one control period. Sensor
/// noise is seeded by `noise_seed`; `None` turns it off.
///
/// Labels: `r` [m], `f_style` [N], `beta` [1], as decimal text (`0.04`,
/// `100`, `0.1`); id from [`tendon_demo_id`].
pub fn record_tendon_demo(
    params: &TendonParams,
    f_style_n: f64,
    beta: f64,
    steps: usize,
    noise_seed: Option<u64>,
) -> Episode {
    let mut demo = TendonDemonstrator::new(params, f_style_n, beta);
    let mut episode = record_lockstep(
        Box::new(TendonArm::new(params.clone(), noise_seed)),
        N_MUSCLES,
        params.control_period_s,
        params.settle_s,
        &mut demo,
        steps,
    );
    episode.id = tendon_demo_id(params.r_m, f_style_n, beta);
    episode.labels = params
        .configuration_labels()
        .into_iter()
        .chain(
            TendonDemoSource::new(params)
                .info()
                .labels(&[f_style_n, beta]),
        )
        .collect();
    episode
}

/// The noise seed of episode `index` of a data set seeded with `seed`:
/// `seed * 1000 + index` (wrapping), so episodes are independent and a data
/// set is reproducible.
pub fn episode_seed(seed: u64, index: usize) -> u64 {
    seed.wrapping_mul(1000).wrapping_add(index as u64)
}

/// Experiment 1's data set: `r` in [`EXP1_R_M`] x `f_style` in
/// [`EXP1_F_STYLE_N`] (r outer), `beta = 0.10`: 15 noisy episodes of `steps`
/// ticks. `params` gives every constant but `r_m`.
pub fn exp1_demos(params: &TendonParams, seed: u64, steps: usize) -> Vec<Episode> {
    let mut out = Vec::with_capacity(EXP1_R_M.len() * EXP1_F_STYLE_N.len());
    for r in EXP1_R_M {
        let mut p = params.clone();
        p.r_m = r;
        for f in EXP1_F_STYLE_N {
            let s = episode_seed(seed, out.len());
            out.push(record_tendon_demo(&p, f, EXP1_BETA, steps, Some(s)));
        }
    }
    out
}

/// Experiment 2's data set: `r = 0.04`, `f_style` in [`EXP2_F_STYLE_N`] x
/// `beta` in [`EXP2_BETA`] (f_style outer): 9 noisy episodes of `steps`
/// ticks. `params` gives every constant but `r_m`.
pub fn exp2_demos(params: &TendonParams, seed: u64, steps: usize) -> Vec<Episode> {
    let mut p = params.clone();
    p.r_m = EXP2_R_M;
    let mut out = Vec::with_capacity(EXP2_F_STYLE_N.len() * EXP2_BETA.len());
    for f in EXP2_F_STYLE_N {
        for b in EXP2_BETA {
            let s = episode_seed(seed, out.len());
            out.push(record_tendon_demo(&p, f, b, steps, Some(s)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_force(ep: &Episode) -> f64 {
        let sum: f64 = ep
            .state
            .iter()
            .map(|s| (s[1] * s[1] + s[2] * s[2] + s[3] * s[3]).sqrt())
            .sum();
        sum / ep.len() as f64
    }

    #[test]
    fn demo_matches_the_sanity_figures() {
        let p = TendonParams::default();
        let ep = record_tendon_demo(&p, 100.0, 0.1, 60, None);
        assert_eq!(ep.len(), 60);
        assert_eq!(ep.id, "demo_r0.04_f100_b0.10");
        assert_eq!(ep.labels["r"], "0.04");
        assert_eq!(ep.labels["f_style"], "100");
        assert_eq!(ep.labels["beta"], "0.1");
        let th10 = ep.state[10][0].to_degrees();
        let th59 = ep.state[59][0].to_degrees();
        assert!((th10 + 54.0).abs() < 1.5, "{th10}");
        assert!((th59 + 89.7).abs() < 0.5, "{th59}");
        assert!((mean_force(&ep) / 156.0 - 1.0).abs() < 0.03);
        let f10 = mean_force(&record_tendon_demo(&p, 10.0, 0.1, 60, None));
        let f200 = mean_force(&record_tendon_demo(&p, 200.0, 0.1, 60, None));
        assert!((f10 / 53.0 - 1.0).abs() < 0.03, "{f10}");
        assert!((f200 / 301.0 - 1.0).abs() < 0.03, "{f200}");
    }

    #[test]
    fn first_command_is_the_start_command() {
        let p = TendonParams::default();
        let d = TendonDemonstrator::new(&p, 100.0, 0.1);
        let ep = record_tendon_demo(&p, 100.0, 0.1, 3, None);
        assert_eq!(ep.command[0], d.start_command().to_vec());
        let mut d2 = d.clone();
        let u1 = d2.next_command(ep.state[0][0]);
        assert_eq!(ep.command[1], u1.to_vec());
    }

    #[test]
    fn noisy_demos_are_reproducible_by_seed() {
        let p = TendonParams::default();
        let a = record_tendon_demo(&p, 50.0, 0.1, 10, Some(5));
        let b = record_tendon_demo(&p, 50.0, 0.1, 10, Some(5));
        let c = record_tendon_demo(&p, 50.0, 0.1, 10, Some(6));
        assert_eq!(a, b);
        assert_ne!(a.state, c.state);
    }

    #[test]
    fn paper_data_sets_have_the_right_episodes() {
        let p = TendonParams::default();
        let e1 = exp1_demos(&p, 7, 5);
        assert_eq!(e1.len(), 15);
        let mut seen = std::collections::BTreeSet::new();
        for ep in &e1 {
            assert_eq!(ep.labels["beta"], "0.1");
            assert!(["0.03", "0.035", "0.04"].contains(&ep.labels["r"].as_str()));
            seen.insert((ep.labels["r"].clone(), ep.labels["f_style"].clone()));
        }
        assert_eq!(seen.len(), 15);
        assert_eq!(e1[0].id, "demo_r0.03_f10_b0.10");
        assert_eq!(e1[14].id, "demo_r0.04_f200_b0.10");
        let e2 = exp2_demos(&p, 7, 5);
        assert_eq!(e2.len(), 9);
        let ids: std::collections::BTreeSet<_> = e2.iter().map(|e| e.id.clone()).collect();
        assert_eq!(ids.len(), 9);
        assert!(ids.contains("demo_r0.04_f50_b0.15"));
        assert!(e2.iter().all(|e| e.labels["r"] == "0.04"));
        // Independent noise per episode: the same style in both sets differs.
        assert_eq!(e1[12].id, e2[7].id);
        assert_ne!(e1[12].state, e2[7].state);
        assert_eq!(exp2_demos(&p, 7, 5), e2);
    }
}
