//! Mutation fuzzing of the readers a user points at untrusted files: the pickle reader, the
//! D4MORL loader on top of it and the native safetensors dataset loader. Valid files are
//! damaged in seeded random ways (bytes flipped, runs overwritten, cut short, chunks
//! duplicated or dropped) and each result must be an `Ok` or an `Err`, never a panic, a hang
//! or an unbounded allocation (the readers' limits are those of the real loaders). Every
//! file that once made a reader fail this way is kept under `tests/fuzz-regressions/` and
//! read on every run.
//!
//! The number of cases per target is bounded (`DIFFMORL_FUZZ_CASES`, default 2000) so the
//! test fits in CI; raise it for a longer local run.

use std::path::{Path, PathBuf};

use diffmorl_core::OverwritePolicy;
use diffmorl_data::pickle::{read_pickle, Limits};
use diffmorl_data::{Dataset, DatasetBuilder, DatasetMeta, TrajectoryRef};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn cases() -> usize {
    std::env::var("DIFFMORL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

/// Three short trajectories of a 3-state, 2-action, 2-objective task.
fn small_dataset() -> Dataset {
    let mut meta = DatasetMeta::new(3, 2, 2);
    meta.env_id = Some("fuzz".into());
    let mut b = DatasetBuilder::new(meta);
    for (i, t) in [4usize, 1, 3].into_iter().enumerate() {
        let obs: Vec<f32> = (0..t * 3).map(|k| (k + i) as f32 * 0.25).collect();
        let act: Vec<f32> = (0..t * 2).map(|k| k as f32 * 0.1 - 0.3).collect();
        let rew: Vec<f64> = (0..t * 2).map(|k| k as f64).collect();
        let mut term = vec![false; t];
        term[t - 1] = true;
        let w = 0.2 + 0.3 * i as f64;
        b.push(TrajectoryRef {
            preference: &[w, 1.0 - w],
            observations: &obs,
            next_observations: &obs,
            actions: &act,
            raw_rewards: &rew,
            terminals: &term,
        })
        .unwrap();
    }
    b.finish().unwrap()
}

/// One seeded random damage of `bytes`.
fn mutate(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let rounds = rng.random_range(1..=4);
    for _ in 0..rounds {
        if out.is_empty() {
            out.push(rng.random());
            continue;
        }
        let at = rng.random_range(0..out.len());
        match rng.random_range(0..6) {
            0 => out[at] ^= 1 << rng.random_range(0..8),
            1 => out[at] = rng.random(),
            2 => {
                let len = rng.random_range(1..=8.min(out.len() - at));
                let fill: u8 = *[0u8, 0xff, 0x7f, 0x80].get(rng.random_range(0..4)).unwrap();
                out[at..at + len].fill(fill);
            }
            3 => out.truncate(at),
            4 => {
                let len = rng.random_range(1..=16.min(out.len() - at));
                let chunk = out[at..at + len].to_vec();
                let to = rng.random_range(0..=out.len());
                out.splice(to..to, chunk);
            }
            _ => {
                let len = rng.random_range(1..=16.min(out.len() - at));
                out.drain(at..at + len);
            }
        }
    }
    out
}

fn regressions(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == kind))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// Runs `read` on every regression file of `kind` and on `cases()` mutations of `seed_file`;
/// a panic fails the test and names the case (its bytes are written next to the test's
/// temporary files so they can be kept as a regression).
fn fuzz(kind: &str, seed_file: &[u8], read: &dyn Fn(&[u8]) -> bool) {
    for file in regressions(kind) {
        let bytes = std::fs::read(&file).unwrap();
        let _ = read(&bytes);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0xF022 ^ kind.len() as u64);
    let (mut ok, mut refused) = (0, 0);
    for case in 0..cases() {
        let bytes = mutate(seed_file, &mut rng);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(&bytes)));
        match result {
            Ok(true) => ok += 1,
            Ok(false) => refused += 1,
            Err(_) => {
                let keep = std::env::temp_dir().join(format!("diffmorl-fuzz-{kind}-{case}.{kind}"));
                std::fs::write(&keep, &bytes).unwrap();
                panic!(
                    "{kind} case {case} panicked; its input is {} (keep it under tests/fuzz-regressions/)",
                    keep.display()
                );
            }
        }
    }
    // The mutations must exercise both outcomes, or they test nothing.
    assert!(refused > 0, "{kind}: no mutation was refused");
    eprintln!("{kind}: {ok} mutated files read, {refused} refused");
}

#[test]
fn the_pickle_reader_never_panics_on_damaged_pickles() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seed.pkl");
    diffmorl_data::d4morl::write(&small_dataset(), &path, OverwritePolicy::Refuse).unwrap();
    let seed = std::fs::read(&path).unwrap();
    fuzz("pkl", &seed, &|bytes| {
        read_pickle(bytes, &Limits::for_input_len(bytes.len() as u64)).is_ok()
    });
}

#[test]
fn the_d4morl_loader_never_panics_on_damaged_pickles() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seed.pkl");
    diffmorl_data::d4morl::write(&small_dataset(), &path, OverwritePolicy::Refuse).unwrap();
    let seed = std::fs::read(&path).unwrap();
    let case = dir.path().join("case.pkl");
    fuzz("pkl", &seed, &|bytes| {
        std::fs::write(&case, bytes).unwrap();
        diffmorl_data::d4morl::read(&case).is_ok()
    });
}

#[test]
fn the_native_loader_never_panics_on_damaged_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seed.safetensors");
    diffmorl_data::native::write(&small_dataset(), &path, OverwritePolicy::Refuse).unwrap();
    let seed = std::fs::read(&path).unwrap();
    let case = dir.path().join("case.safetensors");
    fuzz("safetensors", &seed, &|bytes| {
        std::fs::write(&case, bytes).unwrap();
        diffmorl_data::native::read(&case).is_ok()
    });
}
