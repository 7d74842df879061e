//! Streamed writing (`collect_to_file`, `write_streamed`): the same bytes as collecting in
//! memory and saving, nothing left behind on errors, no overwrite without being asked.

use std::path::Path;

use diffmorl_collect::{collect, collect_to_file, CollectConfig};
use diffmorl_core::{OverwritePolicy, PreferenceBounds, PreferenceSampler, SamplerKind};
use diffmorl_data::{save, write_streamed, DataError};

fn config(n: usize) -> CollectConfig {
    let bounds = PreferenceBounds::new(vec![0.0; 2], vec![1.0; 2]).unwrap();
    let sampler = PreferenceSampler::new(SamplerKind::Uniform, bounds).unwrap();
    CollectConfig::new("MO-PointMass", n, 7, sampler)
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn streamed_files_equal_saved_ones_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let policy = diffmorl_envs::behaviour_policy("MO-PointMass", 0.1).unwrap();
    // More trajectories than one batch of rollouts, so several batches are streamed.
    let cfg = config(300);
    let data = collect(&cfg, policy.as_ref(), None, &|_| {}).unwrap();
    for ext in ["pkl", "safetensors"] {
        let saved = dir.path().join(format!("saved.{ext}"));
        let streamed = dir.path().join(format!("streamed.{ext}"));
        save(&data, &saved, OverwritePolicy::Refuse).unwrap();
        let w = collect_to_file(
            &cfg,
            policy.as_ref(),
            None,
            &|_| {},
            &streamed,
            OverwritePolicy::Refuse,
        )
        .unwrap();
        assert_eq!((w.trajectories, w.steps), (data.len(), data.n_steps()));
        assert_eq!(
            std::fs::read(&saved).unwrap(),
            std::fs::read(&streamed).unwrap(),
            "{ext}"
        );
        // Refused before any work is done; replaced when asked.
        let again = collect_to_file(
            &cfg,
            policy.as_ref(),
            None,
            &|_| {},
            &streamed,
            OverwritePolicy::Refuse,
        );
        assert!(
            again.unwrap_err().to_string().contains("already exists"),
            "{ext}"
        );
        collect_to_file(
            &cfg,
            policy.as_ref(),
            None,
            &|_| {},
            &streamed,
            OverwritePolicy::Replace,
        )
        .unwrap();
    }
    assert_eq!(
        files_in(dir.path()),
        [
            "saved.pkl",
            "saved.safetensors",
            "streamed.pkl",
            "streamed.safetensors"
        ]
    );
}

#[test]
fn a_failing_producer_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let policy = diffmorl_envs::behaviour_policy("MO-PointMass", 0.1).unwrap();
    let meta = diffmorl_collect::collect::collection_meta(&config(5)).unwrap();
    let source = collect(&config(5), policy.as_ref(), None, &|_| {}).unwrap();
    for ext in ["pkl", "safetensors"] {
        let path = dir.path().join(format!("broken.{ext}"));
        let err = write_streamed(&path, &meta, OverwritePolicy::Refuse, |sink| {
            sink.push(source.trajectory(0))?;
            sink.push(source.trajectory(1))?;
            Err(DataError::Argument("the behaviour policy failed".into()))
        })
        .unwrap_err();
        assert!(
            err.to_string().contains("the behaviour policy failed"),
            "{ext}: {err}"
        );
        // A trajectory that fails the checks is refused by name, as by DatasetBuilder.
        let mut bad_obs = source.trajectory(0).observations.to_vec();
        bad_obs[3] = f32::NAN;
        let err = write_streamed(&path, &meta, OverwritePolicy::Refuse, |sink| {
            let mut t = source.trajectory(0);
            t.observations = &bad_obs;
            sink.push(t)
        })
        .unwrap_err();
        assert!(
            err.to_string().contains("field 'observations'"),
            "{ext}: {err}"
        );
        let err = write_streamed(&path, &meta, OverwritePolicy::Refuse, |_| Ok(())).unwrap_err();
        assert!(err.to_string().contains("no trajectories"), "{ext}: {err}");
    }
    assert!(
        files_in(dir.path()).is_empty(),
        "{:?}",
        files_in(dir.path())
    );
}

#[test]
fn a_full_size_pickle_reads_back() {
    // The reader charges a fixed cost per object (160 bytes) on top of the arrays' bytes; a
    // D4MORL file holds about 23 small objects per trajectory (dicts, keys, shapes, dtypes),
    // so a full-size one was refused when the budget was the file's size plus 64 MiB (the
    // 50 000-trajectory MO-HalfCheetah file of BENCHMARKS.md, 8.8 GB). 8 000 Hopper-shaped
    // trajectories (100 steps, 11-dimensional states) are enough to exceed that budget.
    use diffmorl_data::{DatasetBuilder, DatasetMeta, TrajectoryRef};
    let (steps, obs, act) = (100, 11, 3);
    let mut b = DatasetBuilder::new(DatasetMeta::new(obs, act, 2));
    let o: Vec<f32> = (0..steps * obs).map(|k| k as f32 * 0.01).collect();
    let a: Vec<f32> = vec![0.25; steps * act];
    let r: Vec<f64> = vec![1.0; steps * 2];
    let mut term = vec![false; steps];
    term[steps - 1] = true;
    for i in 0..8_000 {
        let w = (i % 11) as f64 / 10.0;
        b.push(TrajectoryRef {
            preference: &[w, 1.0 - w],
            observations: &o,
            next_observations: &o,
            actions: &a,
            raw_rewards: &r,
            terminals: &term,
        })
        .unwrap();
    }
    let data = b.finish().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.pkl");
    save(&data, &path, OverwritePolicy::Refuse).unwrap();
    let len = std::fs::metadata(&path).unwrap().len();
    assert!(len > 170 << 20, "{len}");
    let back = diffmorl_data::load(&path).unwrap();
    assert_eq!(back.len(), 8_000);
    assert_eq!(back.observations(), data.observations());
    assert_eq!(back.preferences(), data.preferences());
}
