//! The README's main job, end to end on a built-in task in minutes (`diffmorl demo`):
//!
//! 1. collect an MO-LQR (2 objectives) dataset from the Riccati-optimal policy with
//!    action noise, over uniformly sampled preferences;
//! 2. remove the preferences ω0 ∈ [0.4, 0.6] (centre [0.5, 0.5], radius 0.1);
//! 3. train DiffMORL with mixup (MT) and without (CT) on the incomplete data, side by side;
//! 4. evaluate both over a preference grid against the exact Pareto front;
//! 5. summarise the comparison and say whether mixup helped in the lacking region.

use std::path::Path;

use diffmorl_core::markdown::Table;
use diffmorl_core::{
    LackingRegion, OverwritePolicy, PreferenceBounds, PreferenceGrid, PreferenceKind,
    PreferenceSampler, SamplerKind,
};
use diffmorl_eval::{write_results, EvalReport};

use crate::runs::{self, ConfigChoice, EvalSpec, LoadedAgent, SamplingOverrides};
use crate::{Algorithm, ExperimentError};

/// The demo's task.
pub const ENV: &str = "MO-LQR-2obj";

/// The demo's sizes (the command line's defaults: 3 000 steps, 101 preferences, 3 seeds,
/// 1 000 trajectories, seed 0).
#[derive(Debug, Clone, PartialEq)]
pub struct DemoOptions {
    /// Training steps per model.
    pub steps: usize,
    /// Preferences evaluated.
    pub prefs: usize,
    /// Evaluation seeds.
    pub seeds: usize,
    /// Trajectories collected.
    pub trajectories: usize,
    /// Master seed.
    pub seed: u64,
}

/// What the caller sees of a demo run: its log lines and its evaluations (the command
/// line shows progress bars there).
pub trait DemoHooks {
    /// One line of progress.
    fn log(&mut self, line: &str);

    /// Evaluates `loaded` with `spec` (default: [`runs::evaluate`] without progress).
    fn evaluate(
        &mut self,
        loaded: &mut LoadedAgent,
        run: &Path,
        spec: &EvalSpec,
    ) -> Result<EvalReport, ExperimentError> {
        runs::evaluate(loaded, run, spec, "cpu", &mut |_, _| {}, &mut |_, _| {})
    }
}

/// The demo's network and training settings, as the cpu preset and overrides: CPU-sized
/// for a 2-core machine. With `mixup`, mixing stops after two thirds of the steps (the
/// paper's N′, §4.2, which it tunes per task): on this task mixup to the end pulls the
/// plans at the end preferences inwards (`docs/results/diffmorl-diagnosis.md`, "Mixup").
pub fn demo_config(steps: usize, seed: u64, mixup: bool) -> ConfigChoice {
    let mut overrides = vec![
        "horizon=8".to_string(),
        "dim=32".into(),
        "dim_mults=[1,2]".into(),
        format!("train.steps={steps}"),
        "train.batch_size=256".into(),
        "action_weight=10".into(),
        format!("train.checkpoint_every={}", steps.max(1)),
        format!("train.log_every={}", (steps / 10).max(1)),
        format!("train.seed={seed}"),
    ];
    if mixup {
        overrides.push(format!("data.augmentation.stop_step={}", 2 * steps / 3));
    } else {
        overrides.push("data.augmentation.kind=none".into());
    }
    ConfigChoice {
        preset: Some("cpu".into()),
        file: None,
        overrides,
    }
}

/// Runs the demo into `out` (a directory that must not exist yet) and returns its
/// Markdown summary (also written to `out/summary.md`).
pub fn run_demo(
    a: &DemoOptions,
    out: &Path,
    hooks: &mut dyn DemoHooks,
) -> Result<String, ExperimentError> {
    let start = std::time::Instant::now();
    // Every option is checked before the folder is made and data collected, so a bad one
    // leaves nothing behind that would block the corrected rerun.
    if a.steps == 0 || a.trajectories < 2 || a.seeds == 0 {
        let key = if a.steps == 0 {
            "steps"
        } else if a.trajectories < 2 {
            "trajectories"
        } else {
            "seeds"
        };
        return Err(ExperimentError::bad_value(
            key,
            format!(
                "the demo needs at least 1 training step, 2 trajectories and 1 evaluation seed \
                 (got --steps {}, --trajectories {}, --seeds {})",
                a.steps, a.trajectories, a.seeds
            ),
        ));
    }
    let grid = PreferenceGrid::with_count(2, a.prefs)
        .map_err(|e| ExperimentError::bad_value("prefs", format!("prefs: {e}")))?;
    let diffmorl = Algorithm::parse("diffmorl")?;
    for mixup in [true, false] {
        runs::resolve_config(diffmorl, &demo_config(a.steps, a.seed, mixup))
            .map_err(|e| e.within(format!("--steps {}", a.steps)))?;
    }
    crate::create_fresh_dir(out)?;
    hooks.log(&format!("demo: writing everything to {}", out.display()));

    // 1–2. Data.
    let sampler = PreferenceSampler::new(SamplerKind::Uniform, PreferenceBounds::simplex(2))?;
    let mut cc = diffmorl_collect::CollectConfig::new(ENV, a.trajectories, a.seed, sampler);
    cc.max_attempts_per_trajectory = 1;
    let behaviour = diffmorl_envs::behaviour_policy(ENV, 0.3)?;
    let complete = diffmorl_collect::collect(&cc, behaviour.as_ref(), None, &|_| {})?;
    let complete_path = out.join("complete.safetensors");
    diffmorl_data::save(&complete, &complete_path, OverwritePolicy::Refuse)?;
    let region = LackingRegion::new(vec![vec![0.5, 0.5]], vec![0.1], 2)?;
    let incomplete = diffmorl_data::make_incomplete(&complete, &region)?;
    diffmorl_data::save(
        &incomplete,
        &out.join("incomplete.safetensors"),
        OverwritePolicy::Refuse,
    )?;
    hooks.log(&format!(
        "demo: collected {} trajectories of {ENV}; {} remain after removing ω0 ∈ [0.4, 0.6]",
        complete.len(),
        incomplete.len()
    ));

    // 3. Train MT and CT side by side, one libtorch thread each as every command uses by
    // default: each run's numbers are those of a run alone, and two cores train both in
    // the time of one. Their progress lines come to this thread, which logs them.
    let variants = [
        ("DiffMORL (MT: mixup)", "mt", true),
        ("DiffMORL (CT: no mixup)", "ct", false),
    ];
    let (lines, received) = std::sync::mpsc::channel::<String>();
    let trained: Vec<Result<f64, ExperimentError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = variants
            .iter()
            .map(|&(_, name, mixup)| {
                let lines = lines.clone();
                let (incomplete, out) = (&incomplete, out);
                scope.spawn(move || {
                    let cfg = demo_config(a.steps, a.seed, mixup);
                    let run_dir = out.join(format!("run-{name}"));
                    let t0 = std::time::Instant::now();
                    let request = runs::TrainRequest {
                        config: &cfg,
                        dataset: incomplete,
                        dataset_name: "incomplete.safetensors",
                        run_dir: &run_dir,
                        resume: false,
                        device: tch::Device::Cpu,
                    };
                    let outcome = runs::train_run(diffmorl, &request, &mut |p| {
                        // The receiver lives until every trainer has ended.
                        let _ = lines.send(format!(
                            "train {name} step {}/{} loss {:.5} {:.1} steps/s",
                            p.step, p.total, p.loss, p.steps_per_sec
                        ));
                    })?;
                    let secs = t0.elapsed().as_secs_f64();
                    let _ = lines.send(format!(
                        "demo: trained {name} in {secs:.0} s ({:.1} steps/s)",
                        outcome.steps_per_sec
                    ));
                    Ok(secs)
                })
            })
            .collect();
        drop(lines);
        for line in received {
            hooks.log(&line);
        }
        handles
            .into_iter()
            .map(|h| h.join().expect("a training thread panicked"))
            .collect()
    });

    // 4. Evaluate both.
    let mut reports: Vec<(String, EvalReport, f64)> = Vec::new();
    for ((label, name, _), result) in variants.into_iter().zip(trained) {
        let train_secs = result?;
        let run_dir = out.join(format!("run-{name}"));
        let mut loaded =
            runs::load_agent(&run_dir, tch::Device::Cpu, &SamplingOverrides::default())?;
        let spec = EvalSpec {
            prefs: Some(grid.len()),
            seeds: a.seeds,
            seed: a.seed,
            reference: Some(complete_path.clone()),
            label: Some(label.to_string()),
            ..EvalSpec::default()
        };
        let report = hooks.evaluate(&mut loaded, &run_dir, &spec)?;
        write_results(&out.join(format!("eval-{name}")), &report, false)?;
        reports.push((label.to_string(), report, train_secs));
    }

    // 5. Compare.
    // Mean ‖G_opt − G‖₁ over the lacking region (every seed has the same preferences).
    let interp = |r: &EvalReport| -> f64 {
        r.mean_optimal_distance_where(PreferenceKind::Interpolation)
            .unwrap_or(f64::NAN)
    };
    let hv_opt = reports[0].1.hv_optimal.expect("known front");
    let mut md = format!(
        "# diffmorl demo: {ENV}, incomplete data (ω0 ∈ [0.4, 0.6] removed)\n\n{} trajectories collected ({} kept), {} training steps per model, {} preferences × {} seeds.\n\n",
        complete.len(), incomplete.len(), a.steps, grid.len(), a.seeds
    );
    // Per objective, joined by " / ": ω0's and ω1's value.
    let per_objective = |v: &[Option<diffmorl_eval::MeanSe>]| -> String {
        v.iter()
            .map(|m| m.map_or("n/a".into(), |m| format!("{:.3}", m.mean)))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let mut table = Table::new([
        "method",
        "HV ↑",
        "HV / optimal",
        "SP ↓",
        "RM lacking region ↓",
        "RM all ↓",
        "‖G_opt − G‖₁ in lacking region ↓",
        "Spearman(ω_i, G_i) ↑",
        "ends: ‖G − G_opt‖₂ / span ↓",
        "train s",
    ]);
    for (label, r, secs) in &reports {
        table.row([
            label.clone(),
            r.hv.display(),
            format!("{:.3}", r.hv.mean / hv_opt),
            r.sp.display(),
            r.rm_interpolation.map(|m| m.display()).unwrap_or_default(),
            r.rm_all.map(|m| m.display()).unwrap_or_default(),
            format!("{:.2}", interp(r)),
            per_objective(&r.spearman),
            per_objective(r.end_distance.as_deref().unwrap_or_default()),
            format!("{secs:.0}"),
        ]);
    }
    let optimum = reports[0].1.setup.optimal.as_deref().expect("known front");
    let optimum_rho = diffmorl_metrics::spearman_per_objective(&reports[0].1.setup.prefs, optimum)?
        .iter()
        .map(|r| r.map_or("n/a".into(), |r| format!("{r:.3}")))
        .collect::<Vec<_>>()
        .join(" / ");
    table.row([
        "Riccati optimum (exact)".to_string(),
        format!("{hv_opt:.4e}"),
        "1.000".into(),
        String::new(),
        String::new(),
        String::new(),
        "0".into(),
        optimum_rho,
        "0 / 0".into(),
        String::new(),
    ]);
    let hv_data = reports[0].1.hv_dataset;
    let mut behaviour = vec![
        "behaviour data (incomplete)".to_string(),
        format!("{hv_data:.4e}"),
        format!("{:.3}", hv_data / hv_opt),
    ];
    behaviour.resize(10, String::new());
    table.row(behaviour);
    md += &table.render();
    let (mt, ct) = (&reports[0].1, &reports[1].1);
    let (rm_mt, rm_ct) = (
        mt.rm_interpolation.map(|m| m.mean).unwrap_or(f64::NAN),
        ct.rm_interpolation.map(|m| m.mean).unwrap_or(f64::NAN),
    );
    md += &format!(
        "\nIn the lacking region, mixup {} Return Mismatch ({:.2} with mixup vs {:.2} without) and {} the distance to the exact optimum ({:.2} vs {:.2}).\n",
        if rm_mt < rm_ct { "lowered" } else { "did not lower" },
        rm_mt,
        rm_ct,
        if interp(mt) < interp(ct) { "lowered" } else { "did not lower" },
        interp(mt),
        interp(ct),
    );
    md += &format!(
        "\nTotal wall time: {:.0} s. Plots: `eval-mt/pareto.png`, `eval-ct/pareto.png`.\n",
        start.elapsed().as_secs_f64()
    );
    let p = out.join("summary.md");
    diffmorl_core::io::write_bytes_atomic(&p, OverwritePolicy::Refuse, md.as_bytes())
        .map_err(ExperimentError::io(&p))?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_data::mixup::{Augmentation, MixupConfig};
    use diffmorl_planner::PlannerConfig;
    use diffmorl_train::TrainSettings;

    /// The demo's settings as a struct: the overrides must resolve to exactly these (mixup
    /// that stops at N′ = 2/3 of the steps), or the README's demo numbers would change.
    fn demo_config_as_a_struct(steps: usize, seed: u64, mixup: bool) -> PlannerConfig {
        let mut cfg = PlannerConfig {
            horizon: 8,
            dim: 32,
            dim_mults: vec![1, 2],
            action_weight: 10.0,
            train: TrainSettings {
                steps,
                batch_size: 256,
                checkpoint_every: steps.max(1),
                log_every: (steps / 10).max(1),
                seed,
            },
            ..PlannerConfig::default()
        };
        cfg.data.augmentation = if mixup {
            Augmentation::Mixup(MixupConfig {
                stop_step: Some(2 * steps / 3),
                ..MixupConfig::default()
            })
        } else {
            Augmentation::None
        };
        cfg
    }

    #[test]
    fn the_demo_overrides_resolve_to_the_demo_settings() {
        for (steps, seed, mixup) in [(3000, 0, true), (3000, 0, false), (7, 5, true)] {
            let got: PlannerConfig =
                crate::method::resolve(&demo_config(steps, seed, mixup)).unwrap();
            let want = demo_config_as_a_struct(steps, seed, mixup);
            assert_eq!(
                serde_json::to_value(&got).unwrap(),
                serde_json::to_value(&want).unwrap()
            );
        }
    }
}
