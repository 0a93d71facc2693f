//! What each demonstrated style does in closed loop: one trial at every
//! trained `p_k`, and at `p = 0`, at each evaluation yaw, with `p` held. It
//! says what an update inside the hull of the `p_k` could reach at best
//! (the soonest close, the least tension) and whether the closed loop
//! reproduces a demonstration's style at all: how the trials' time to close
//! goes with the demonstrator's speed, and their tension with its `f_ref`.

use serde::Serialize;

use super::Trial;

/// One trial at a held `p`.
#[derive(Debug, Clone, Serialize)]
pub struct StyleTrial {
    /// Box yaw [deg].
    pub yaw_deg: f64,
    /// The demonstration whose `p_k` it ran (`None`: `p = 0`).
    pub demo: Option<usize>,
    /// That demonstration's speed label [1] (NaN for `p = 0`).
    pub speed: f64,
    /// That demonstration's `f_ref` label [N] (NaN for `p = 0`).
    pub f_ref_n: f64,
    /// The trial.
    pub trial: Trial,
}

/// One yaw of the sweep, summed up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StyleYaw {
    /// Box yaw [deg].
    pub yaw_deg: f64,
    /// `p = 0`'s time to close [s], `None` where it did not close.
    pub p0_time_to_close_s: Option<f64>,
    /// `p = 0`'s mean `||f||` [N].
    pub p0_mean_tension_norm_n: f64,
    /// The `p_k` that closed, of all.
    pub closed: (usize, usize),
    /// The soonest close of any `p_k` [s].
    pub soonest_close_s: Option<f64>,
    /// The least mean `||f||` of any `p_k` that closed [N].
    pub least_tension_n: Option<f64>,
    /// Pearson correlation of the trials' time to close with the speed of
    /// the demonstration whose `p_k` they ran (those that closed; negative:
    /// the faster demonstrator's `p_k` closes sooner).
    pub r_time_speed: f64,
    /// Pearson correlation of the trials' mean `||f||` with the `f_ref` of
    /// the demonstration whose `p_k` they ran (those that closed; positive:
    /// the closed loop keeps the demonstrated co-contraction).
    pub r_tension_f_ref: f64,
}

/// Sum up the trials of one yaw (`p = 0`'s first, if there).
pub fn summarize(yaw_deg: f64, trials: &[StyleTrial]) -> StyleYaw {
    let p0 = trials.iter().find(|t| t.demo.is_none());
    let closed: Vec<&StyleTrial> = trials
        .iter()
        .filter(|t| t.demo.is_some() && t.trial.time_to_close_s.is_some())
        .collect();
    let time = |t: &StyleTrial| t.trial.time_to_close_s.unwrap_or(f64::NAN);
    let pairs = |a: fn(&StyleTrial) -> f64, b: fn(&StyleTrial) -> f64| -> Vec<(f64, f64)> {
        closed.iter().map(|t| (a(t), b(t))).collect()
    };
    StyleYaw {
        yaw_deg,
        p0_time_to_close_s: p0.and_then(|t| t.trial.time_to_close_s),
        p0_mean_tension_norm_n: p0.map_or(f64::NAN, |t| t.trial.mean_tension_norm_n),
        closed: (
            closed.len(),
            trials.iter().filter(|t| t.demo.is_some()).count(),
        ),
        soonest_close_s: closed.iter().map(|t| time(t)).reduce(f64::min),
        least_tension_n: closed
            .iter()
            .map(|t| t.trial.mean_tension_norm_n)
            .reduce(f64::min),
        r_time_speed: pearson(&pairs(time, |t| t.speed)),
        r_tension_f_ref: pearson(&pairs(|t| t.trial.mean_tension_norm_n, |t| t.f_ref_n)),
    }
}

/// Pearson correlation of the pairs (NaN with fewer than two, or where
/// either side does not vary).
pub fn pearson(pairs: &[(f64, f64)]) -> f64 {
    let n = pairs.len() as f64;
    if pairs.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = pairs
        .iter()
        .fold((0.0, 0.0), |(sx, sy), (x, y)| (sx + x / n, sy + y / n));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in pairs {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    if sxx > 0.0 && syy > 0.0 {
        sxy / (sxx * syy).sqrt()
    } else {
        f64::NAN
    }
}

/// The sweep as CSV: one row per trial.
pub fn csv(trials: &[StyleTrial]) -> String {
    let mut out = String::from(
        "yaw_deg,demo,speed,f_ref_n,closed,time_to_close_s,mean_tension_norm_n,mean_lvelocity_m_s\n",
    );
    for t in trials {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            t.yaw_deg,
            t.demo.map_or("p0".to_string(), |k| k.to_string()),
            t.speed,
            t.f_ref_n,
            t.trial.closed,
            opt(t.trial.time_to_close_s),
            t.trial.mean_tension_norm_n,
            t.trial.mean_lvelocity_m_s
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(
        demo: Option<usize>,
        speed: f64,
        f_ref_n: f64,
        close: Option<f64>,
        f: f64,
    ) -> StyleTrial {
        StyleTrial {
            yaw_deg: 23.0,
            demo,
            speed,
            f_ref_n,
            trial: Trial {
                closed: close.is_some(),
                time_to_close_s: close,
                mean_tension_norm_n: f,
                mean_lvelocity_m_s: 0.01,
                l_dist_m: Vec::new(),
                f_norm_n: Vec::new(),
            },
        }
    }

    #[test]
    fn pearson_is_one_for_a_line_minus_one_reversed_and_nan_when_flat() {
        let line: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 3.0 * i as f64 + 1.0)).collect();
        assert!((pearson(&line) - 1.0).abs() < 1e-12);
        let reversed: Vec<(f64, f64)> = line.iter().map(|&(x, y)| (x, -y)).collect();
        assert!((pearson(&reversed) + 1.0).abs() < 1e-12);
        assert!(pearson(&[(1.0, 2.0), (1.0, 3.0)]).is_nan());
        assert!(pearson(&[(1.0, 2.0)]).is_nan());
    }

    /// The summary takes `p = 0` apart, leaves the `p_k` that never closed
    /// out of the best figures and the correlations, and counts them.
    #[test]
    fn summary_keeps_p0_apart_and_counts_only_the_closed_p_k() {
        let trials = vec![
            trial(None, f64::NAN, f64::NAN, Some(4.0), 110.0),
            trial(Some(0), 0.6, 2.0, Some(5.0), 100.0),
            trial(Some(1), 1.0, 10.0, Some(4.0), 105.0),
            trial(Some(2), 1.3, 20.0, Some(3.0), 112.0),
            // Never closed: least tension of all, but not a result.
            trial(Some(3), 0.7, 2.0, None, 50.0),
        ];
        let s = summarize(23.0, &trials);
        assert_eq!(s.p0_time_to_close_s, Some(4.0));
        assert_eq!(s.p0_mean_tension_norm_n, 110.0);
        assert_eq!(s.closed, (3, 4));
        assert_eq!(s.soonest_close_s, Some(3.0));
        assert_eq!(s.least_tension_n, Some(100.0));
        assert!(s.r_time_speed < -0.99, "{}", s.r_time_speed);
        assert!(s.r_tension_f_ref > 0.9, "{}", s.r_tension_f_ref);
        let text = csv(&trials);
        assert_eq!(text.lines().count(), 6);
        assert!(text
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("23,p0,NaN,NaN,true,4,110,"));
        assert!(text.lines().nth(5).unwrap().contains(",3,0.7,2,false,,50,"));
    }
}
