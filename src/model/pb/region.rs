//! Where `p` is kept during a PB update ([`PbRegion`]): a ball around the
//! trained `p_k`, balls around each, or their convex hull, with the
//! projections back onto them.

/// Where `p` is kept (projected back after every step): the network is only
/// trustworthy near the `p_k` it was trained with.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PbRegion {
    /// One ball.
    Ball {
        /// Centre.
        center: Vec<f64>,
        /// Radius.
        radius: f64,
    },
    /// The convex hull of the trained `p_k` (inflated about their centroid).
    Hull {
        /// Corner points.
        points: Vec<Vec<f64>>,
    },
    /// The union of balls of one radius around each trained `p_k`.
    NearDemos {
        /// The trained `p_k`.
        points: Vec<Vec<f64>>,
        /// Radius of each ball.
        radius: f64,
    },
}

impl PbRegion {
    /// The ball around the centroid of the trained `p_k`, with `margin` times the
    /// largest distance of a `p_k` from it as radius.
    pub fn around(pks: &[Vec<f64>], margin: f64) -> Option<Self> {
        let d = pks.first()?.len();
        let n = pks.len() as f64;
        let center: Vec<f64> = (0..d)
            .map(|j| pks.iter().map(|p| p[j]).sum::<f64>() / n)
            .collect();
        let radius = pks.iter().map(|p| dist(p, &center)).fold(0.0, f64::max) * margin;
        (radius > 0.0).then_some(Self::Ball { center, radius })
    }

    /// Balls around every `p_k` with `margin` times the median distance from
    /// a `p_k` to its nearest neighbour as radius: `p` may move between
    /// neighbouring demonstrations and a little beyond, never far from all.
    pub fn near_demos(pks: &[Vec<f64>], margin: f64) -> Option<Self> {
        if pks.len() < 2 {
            return None;
        }
        let mut nn: Vec<f64> = pks
            .iter()
            .enumerate()
            .map(|(i, a)| {
                pks.iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, b)| dist(a, b))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        nn.sort_by(f64::total_cmp);
        let radius = nn[nn.len() / 2] * margin;
        (radius > 0.0 && radius.is_finite()).then(|| Self::NearDemos {
            points: pks.to_vec(),
            radius,
        })
    }

    /// The convex hull of the `p_k`, inflated about their centroid by
    /// `1 + margin`: `p` stays among the demonstrated styles, where the
    /// network interpolates rather than extrapolates.
    pub fn hull(pks: &[Vec<f64>], margin: f64) -> Option<Self> {
        let d = pks.first()?.len();
        let n = pks.len() as f64;
        let center: Vec<f64> = (0..d)
            .map(|j| pks.iter().map(|p| p[j]).sum::<f64>() / n)
            .collect();
        let points = pks
            .iter()
            .map(|p| {
                p.iter()
                    .zip(&center)
                    .map(|(v, c)| c + (v - c) * (1.0 + margin))
                    .collect()
            })
            .collect();
        Some(Self::Hull { points })
    }

    /// Whether `p` lies in the region (within `tol`).
    pub fn contains(&self, p: &[f64], tol: f64) -> bool {
        match self {
            PbRegion::Ball { center, radius } => dist(p, center) <= radius + tol,
            PbRegion::NearDemos { points, radius } => {
                points.iter().any(|c| dist(p, c) <= radius + tol)
            }
            PbRegion::Hull { points } => dist(p, &project_onto_hull(points, p)) <= tol,
        }
    }

    /// `p` projected into the region (onto the nearest ball when outside).
    pub fn project(&self, p: &mut [f64]) {
        if let PbRegion::Hull { points } = self {
            let q = project_onto_hull(points, p);
            p.copy_from_slice(&q);
            return;
        }
        let (center, radius) = match self {
            PbRegion::Hull { .. } => return,
            PbRegion::Ball { center, radius } => (center, *radius),
            PbRegion::NearDemos { points, radius } => {
                let Some(nearest) = points
                    .iter()
                    .min_by(|a, b| dist(p, a).total_cmp(&dist(p, b)))
                else {
                    return;
                };
                (nearest, *radius)
            }
        };
        let r = dist(p, center);
        if r > radius {
            let s = radius / r;
            for (v, c) in p.iter_mut().zip(center) {
                *v = c + (*v - c) * s;
            }
        }
    }
}

/// Euclidean projection of `v` onto the probability simplex (Duchi et al. 2008).
fn project_onto_simplex(v: &mut [f64]) {
    let mut u = v.to_vec();
    u.sort_by(|a, b| b.total_cmp(a));
    let mut cumulative = 0.0;
    let mut theta = 0.0;
    for (j, &uj) in u.iter().enumerate() {
        cumulative += uj;
        let t = (cumulative - 1.0) / (j + 1) as f64;
        if uj - t > 0.0 {
            theta = t;
        }
    }
    for x in v.iter_mut() {
        *x = (*x - theta).max(0.0);
    }
}

/// The point of the convex hull of `points` nearest to `p`: minimise
/// `||sum_k w_k points_k - p||^2` over the simplex by accelerated projected
/// gradient (the problem is tiny: a few dozen points in a few dimensions).
fn project_onto_hull(points: &[Vec<f64>], p: &[f64]) -> Vec<f64> {
    let k = points.len();
    let d = p.len();
    if k == 0 {
        return p.to_vec();
    }
    let combo = |w: &[f64]| -> Vec<f64> {
        (0..d)
            .map(|j| w.iter().zip(points).map(|(wk, pk)| wk * pk[j]).sum())
            .collect()
    };
    // Lipschitz constant of the gradient: the largest eigenvalue of the Gram
    // matrix, bounded by its trace.
    let lipschitz: f64 = points
        .iter()
        .map(|q| q.iter().map(|v| v * v).sum::<f64>())
        .sum::<f64>()
        .max(1e-12);
    let mut w = vec![1.0 / k as f64; k];
    let mut y = w.clone();
    let mut t = 1.0f64;
    for _ in 0..2000 {
        let r: Vec<f64> = combo(&y).iter().zip(p).map(|(a, b)| a - b).collect();
        let mut next: Vec<f64> = (0..k)
            .map(|i| y[i] - points[i].iter().zip(&r).map(|(a, b)| a * b).sum::<f64>() / lipschitz)
            .collect();
        project_onto_simplex(&mut next);
        let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        let moved: f64 = next.iter().zip(&w).map(|(a, b)| (a - b).abs()).sum();
        y = next
            .iter()
            .zip(&w)
            .map(|(n, o)| n + (t - 1.0) / t_next * (n - o))
            .collect();
        w = next;
        t = t_next;
        if moved < 1e-13 {
            break;
        }
    }
    combo(&w)
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
