//! Rollouts in batches: the same returns as one batch for a deterministic agent (every
//! environment keeps its seed), distinct planning seeds per batch, progress per batch.

use diffmorl_eval::{batch_seeds, episode_seeds, run_episodes_in_batches, Agent, AgentError};

/// A deterministic agent whose actions depend on the observation and the preference, so
/// that its returns depend on each environment's reset seed.
struct Deterministic {
    prefs: Vec<Vec<f64>>,
    act_dim: usize,
    resets: Vec<(usize, u64)>,
}

impl Agent for Deterministic {
    fn reset(&mut self, prefs: &[Vec<f64>], seed: u64) -> Result<(), AgentError> {
        self.prefs = prefs.to_vec();
        self.resets.push((prefs.len(), seed));
        Ok(())
    }

    fn act(&mut self, active: &[usize], obs: &[f64]) -> Result<Vec<f64>, AgentError> {
        let obs_dim = obs.len() / active.len();
        let mut out = Vec::new();
        for (k, &i) in active.iter().enumerate() {
            let o = &obs[k * obs_dim..(k + 1) * obs_dim];
            for j in 0..self.act_dim {
                let s: f64 = o
                    .iter()
                    .enumerate()
                    .map(|(m, v)| v * ((m + j) as f64).sin())
                    .sum();
                out.push((s * self.prefs[i][0] + self.prefs[i][1] - 0.5).tanh());
            }
        }
        Ok(out)
    }
}

fn agent() -> Deterministic {
    Deterministic {
        prefs: Vec::new(),
        act_dim: 3,
        resets: Vec::new(),
    }
}

const ENV: &str = "MO-Hopper-v2";

fn prefs(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let w = i as f64 / (n - 1) as f64;
            vec![w, 1.0 - w]
        })
        .collect()
}

#[test]
fn batches_give_the_returns_of_one_batch_for_a_deterministic_agent() {
    let p = prefs(7);
    let whole = run_episodes_in_batches(&mut agent(), ENV, &p, 5, 2, 1024, &mut |_| {}).unwrap();
    let mut a = agent();
    let mut events = Vec::new();
    let batched = run_episodes_in_batches(&mut a, ENV, &p, 5, 2, 3, &mut |e| {
        if e.step == 0 || e.running == 0 {
            events.push((e.episode, e.batch, e.batches, e.step, e.running, e.total));
        }
    })
    .unwrap();
    assert_eq!(
        whole, batched,
        "an environment's return depends on its batch"
    );
    // The returns differ between preferences and resets: the test would see wrong seeds.
    assert!(whole.windows(2).all(|w| w[0] != w[1]), "{whole:?}");
    // Episodes 0 and 1 run batches of 3, 3 and 1, each reset with its own agent seed.
    let sizes: Vec<usize> = a.resets.iter().map(|r| r.0).collect();
    assert_eq!(sizes, [3, 3, 1, 3, 3, 1]);
    let mut seeds: Vec<u64> = a.resets.iter().map(|r| r.1).collect();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), 6, "two batches drew the same agent seed");
    // A reset event (step 0, all running) and a finished event (0 running) per batch.
    let mut expected = Vec::new();
    for e in 0..2 {
        for (b, n) in [3, 3, 1].into_iter().enumerate() {
            expected.push((e, b, 3, 0, n, n));
            expected.push((e, b, 3, usize::MAX, 0, n));
        }
    }
    let steps_masked: Vec<_> = events
        .iter()
        .map(|&(e, b, bs, s, r, t)| (e, b, bs, if r == 0 { usize::MAX } else { s }, r, t))
        .collect();
    assert_eq!(steps_masked, expected);
}

#[test]
fn batch_seeds_keep_the_environment_seeds_and_batch_zero_is_the_whole_grids() {
    let (all, agent0) = episode_seeds(3, 10, 2);
    let (first, a0) = batch_seeds(3, 10, 2, 0, 0..4);
    let (second, a1) = batch_seeds(3, 10, 2, 1, 4..8);
    assert_eq!(first, all[0..4]);
    assert_eq!(second, all[4..8]);
    assert_eq!(a0, agent0);
    assert_ne!(a1, agent0);
    assert_ne!(batch_seeds(3, 10, 2, 2, 8..10).1, a1);
}

#[test]
fn a_batch_of_zero_is_an_error() {
    let e =
        run_episodes_in_batches(&mut agent(), ENV, &prefs(3), 0, 1, 0, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("batch"), "{e}");
}
