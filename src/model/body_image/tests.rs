use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::*;
use crate::sim::musashi::robot::MusashiSetup;

fn design() -> BodyParams {
    let profile = crate::robots::profile("musashilarm").unwrap();
    MusashiSetup::from_profile(&profile).unwrap().params.body
}

/// Samples of a robot built off `design` (rest lengths 2 mm, moment arms
/// 8 % off), with sensor noise, in random postures and tensions.
fn samples_of_a_built_robot(design: &BodyParams, n: usize, seed: u64) -> Vec<BodySample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut built = NominalMap::of(design);
    let mut build = ChaCha8Rng::seed_from_u64(99);
    let (offset, scale) = (
        Normal::new(0.0, 0.002).unwrap(),
        Normal::new(1.0, 0.08).unwrap(),
    );
    let nj = design.n_joints();
    for (i, l0) in built.l0_m.iter_mut().enumerate() {
        *l0 += offset.sample(&mut build);
        let k = scale.sample(&mut build);
        for g in &mut built.moment_arm_m[i * nj..(i + 1) * nj] {
            *g *= k;
        }
    }
    let (theta_noise, f_noise) = (
        Normal::new(0.0, 0.1f64.to_radians()).unwrap(),
        Normal::new(0.0, 0.5).unwrap(),
    );
    (0..n)
        .map(|_| {
            let theta: Vec<f64> = design
                .joint_limits_rad
                .iter()
                .map(|[lo, hi]| rng.random_range(*lo..*hi))
                .collect();
            let f: Vec<f64> = (0..design.n_muscles())
                .map(|_| rng.random_range(0.5..200.0))
                .collect();
            let length = built.lengths_m(&theta, &f);
            BodySample {
                theta_rad: theta
                    .iter()
                    .map(|q| q + theta_noise.sample(&mut rng))
                    .collect(),
                tension_n: f.iter().map(|v| v + f_noise.sample(&mut rng)).collect(),
                length_m: length,
            }
        })
        .collect()
}

#[test]
fn an_untrained_body_image_is_the_nominal_map() {
    let body = design();
    let h = BodyImage::untrained(&body, 16, 0).unwrap();
    let q = [0.3, 0.2, -0.1, 1.0, 0.4, -0.2, 0.1];
    let got = h.lengths_at_tension_m(&q, 10.0).unwrap();
    let want = body.nominal_lengths_m(&q, 10.0);
    for (a, b) in got.iter().zip(&want) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    // The design's map: l0 - G q - stretch, by hand for the deltoid middle
    // (abduction arm 3.5 cm).
    let stretch = elastic_stretch_m(body.k1_n_per_m, body.k2_n_per_m2, 10.0);
    assert!((got[1] - (0.18 - 0.035 * 0.2 - stretch)).abs() < 1e-12);
}

#[test]
fn fitting_learns_the_built_robot_within_a_fraction_of_a_millimetre() {
    let body = design();
    let train = samples_of_a_built_robot(&body, 1500, 1);
    let held_out = samples_of_a_built_robot(&body, 400, 2);
    let mut h = BodyImage::untrained(&body, 16, 3).unwrap();
    let (before, nominal) = h.rms_mm(&held_out).unwrap();
    assert!(
        (before - nominal).abs() < 1e-9 && nominal > 1.5,
        "nominal {nominal} mm"
    );
    let fit = h.fit(&train, 1500, 0.01).unwrap();
    let (learned, _) = h.rms_mm(&held_out).unwrap();
    assert!(
        learned < 0.3,
        "held out {learned} mm (nominal {nominal} mm, {fit:?})"
    );
}

#[test]
fn a_saved_body_image_loads_with_the_same_lengths_and_bad_files_are_named() {
    let body = design();
    let mut h = BodyImage::untrained(&body, 8, 4).unwrap();
    h.fit(&samples_of_a_built_robot(&body, 200, 5), 50, 0.01)
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("body_image.json");
    h.save(&path).unwrap();
    let back = BodyImage::load(&path).unwrap();
    let q = [0.5, 0.1, 0.2, 0.9, -0.3, 0.2, 0.0];
    let f: Vec<f64> = (0..18).map(|i| 5.0 + 7.0 * i as f64).collect();
    assert_eq!(
        h.lengths_m(&q, &f).unwrap(),
        back.lengths_m(&q, &f).unwrap()
    );
    std::fs::write(&path, b"{\"format_version\": 9}").unwrap();
    let err = BodyImage::load(&path).unwrap_err().to_string();
    assert!(err.contains("body_image.json"), "{err}");
    let err = h.lengths_m(&q[..3], &f).unwrap_err().to_string();
    assert!(err.contains("expected 25"), "{err}");
}
