//! Developer tool: train (cached) the paper's experiments at several seeds,
//! then compare PB-update methods on the acceptance criteria. Edit
//! `methods()` to try variants; trained models are cached in
//! `$KATA_SWEEP_CACHE` (default /tmp/kata-cache), so only the PB part reruns.
//!
//! `cargo run --release --example pb_sweep -- [EPOCHS] [SEEDS...]`

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

use kata::experiment::{
    condition_checks, evaluate, train, ExperimentKind, ExperimentOptions, PbMethod,
};

fn methods() -> Vec<PbMethod> {
    let mut plain_start = PbMethod::robust();
    plain_start.start_at_best_pk = false;
    plain_start.name = "kata-from-p0".into();
    let mut all_matched = PbMethod::robust();
    all_matched.settings.match_unstyled = false;
    all_matched.name = "kata-match-all".into();
    vec![
        PbMethod::robust(),
        plain_start,
        all_matched,
        PbMethod::literal(),
    ]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let epochs: usize = args.first().map_or(Ok(3000), |s| s.parse())?;
    let seeds: Vec<u64> = if args.len() > 1 {
        args[1..]
            .iter()
            .map(|s| s.parse())
            .collect::<Result<_, _>>()?
    } else {
        vec![0, 1, 2]
    };
    let profile = kata::robots::profile("tendon-1dof")?;
    let cancel = AtomicBool::new(false);
    let cache_dir = std::env::var("KATA_SWEEP_CACHE").unwrap_or_else(|_| "/tmp/kata-cache".into());
    std::fs::create_dir_all(&cache_dir)?;
    let mut tally: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for kind in [ExperimentKind::Tendon1, ExperimentKind::Tendon2] {
        for &seed in &seeds {
            let mut opts = ExperimentOptions::new(kind, epochs, seed);
            opts.methods = methods();
            let cache = format!("{cache_dir}/{}-s{seed}-e{epochs}.safetensors", kind.name());
            let trained = train(&profile, &opts, Some(cache.as_ref()), &cancel, |_| {})?;
            let out = evaluate(&profile, &opts, &trained)?;
            let m = &out.metrics;
            println!(
                "== {} seed {seed}: loss {:.2e} r2 {:?} replay {:.1} N",
                kind.name(),
                m.training.final_loss,
                m.training.r2_quadratic,
                m.training.replay_mean_force_abs_err_n
            );
            let mut all = vec![(m.methods[0].name.clone(), m.conditions.clone())];
            all.extend(m.other_methods.iter().map(|(k, v)| (k.clone(), v.clone())));
            for (name, conds) in all {
                let checks = condition_checks(kind, &conds);
                let passed = checks.iter().filter(|c| c.pass).count();
                let summary: Vec<String> = conds
                    .iter()
                    .map(|(k, v)| {
                        format!(
                            "{k}:{:.0}N/{:.1}d/{}",
                            v.metrics.mean_force_n,
                            v.metrics.final_error_deg,
                            v.metrics
                                .ticks_to_10deg
                                .map_or("-".into(), |t| t.to_string())
                        )
                    })
                    .collect();
                println!(
                    "  {name:<45} {passed}/{} | {}",
                    checks.len(),
                    summary.join(" ")
                );
                for c in checks.iter().filter(|c| !c.pass) {
                    println!("      FAIL {}", c.what);
                }
                tally
                    .entry(format!("{} {name}", kind.name()))
                    .or_default()
                    .push(format!("{passed}/{}", checks.len()));
            }
        }
    }
    println!("== tally");
    for (k, v) in tally {
        println!("{k:<60} {}", v.join(" "));
    }
    Ok(())
}
