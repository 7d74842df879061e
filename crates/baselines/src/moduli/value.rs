//! MODULI's "normalised value" label (`dev/dataset/peda_mujoco_dataset.py`,
//! `PEDAMuJoCoDataset` with the `mo_dd.py` arguments `gamma = 1`, `avg = True`,
//! `normalize_rewards = True`, `discount = 0.997`, `terminal_penalty = 100`):
//!
//! 1. **score**: per step t of a trajectory of length L, per objective,
//!    `score_t = (Σ_{k≥t} r_k) / (T − t)` with T the longest trajectory of the data (500 on
//!    D4MORL) and `terminal_penalty` subtracted from the last reward of a trajectory that
//!    truly terminates (shorter than T with its terminal flag set);
//! 2. **neighbourhood normalisation**: `ŝ_t = (score_t − min_t) / (max_t − min_t + 10⁻⁶)`,
//!    where min/max run over the trajectories of nearby preferences at the *same* step
//!    index t, the trajectory itself included: `|ω₀′ − ω₀| ≤ ε` for two objectives,
//!    `‖ω′ − ω‖₂ < ε·√2` for more. Steps past a neighbour's end count as a score of 0,
//!    because MODULI pads every trajectory to 500 steps with zeros before taking min/max;
//! 3. **segment value** of a fragment starting at t: `Σ_h γ^h ŝ_{t+h} / Σ_h γ^h` over its
//!    H rows (γ = `discount`), which is `val / return_scale` of `mo_dd.py`.
//!
//! Deviations: our fragments may run past the end of a trajectory (padded and masked,
//! see `FragmentSampler`) where MODULI only cuts complete windows; such a fragment's value
//! averages its real rows only. ε defaults to MODULI's 10⁻³ (2 objectives) or 3·10⁻³
//! (more) only for datasets of at least D4MORL's 50 000 trajectories; smaller datasets
//! widen it by `(50 000 / N)^(1/(n−1))` so that a preference keeps about as many
//! neighbours as in MODULI (with 500 trajectories and ε = 10⁻³ almost every trajectory
//! would be its own only neighbour, and the label `(s − s)/(0 + 10⁻⁶)` would be 0
//! everywhere).

use diffmorl_data::Dataset;

/// D4MORL's trajectory count, for which MODULI's ε was chosen.
const MODULI_TRAJECTORIES: f64 = 50_000.0;

/// MODULI's neighbourhood radius for `n_objectives` objectives (`mo_dd.py`: 10⁻³;
/// `mo_dd_3obj.py`: 3·10⁻³).
pub fn moduli_eps(n_objectives: usize) -> f64 {
    if n_objectives <= 2 {
        1e-3
    } else {
        3e-3
    }
}

/// The neighbourhood radius used for a dataset of `trajectories` trajectories: MODULI's,
/// widened for smaller datasets so that the expected number of neighbours stays the same
/// (see the module docs).
pub fn default_eps(n_objectives: usize, trajectories: usize) -> f64 {
    let base = moduli_eps(n_objectives);
    let ratio = MODULI_TRAJECTORIES / trajectories.max(1) as f64;
    if ratio <= 1.0 {
        base
    } else {
        base * ratio.powf(1.0 / (n_objectives.max(2) - 1) as f64)
    }
}

/// Per-step normalised scores ŝ (`n_steps × n_objectives`, row-major, the dataset's
/// step order) with neighbourhood radius `eps` (see the module docs).
pub fn normalised_scores(dataset: &Dataset, terminal_penalty: f64, eps: f64) -> Vec<f32> {
    let n = dataset.meta().n_objectives;
    let offsets = dataset.offsets();
    let lens: Vec<usize> = offsets.windows(2).map(|w| w[1] - w[0]).collect();
    let longest = lens.iter().copied().max().unwrap_or(1);
    let rew = dataset.raw_rewards();
    let term = dataset.terminals();
    // f32 as MODULI's arrays (D4MORL has 25 M steps).
    let mut score = vec![0f32; dataset.n_steps() * n];
    for (i, w) in offsets.windows(2).enumerate() {
        let mut acc = vec![0f64; n];
        for s in (w[0]..w[1]).rev() {
            let last = s + 1 == w[1];
            for k in 0..n {
                let mut r = rew[s * n + k];
                if last && lens[i] < longest && term[s] {
                    r -= terminal_penalty;
                }
                acc[k] += r;
                score[s * n + k] = (acc[k] / (longest - (s - w[0])) as f64) as f32;
            }
        }
    }
    // Sorted by ω (lexicographically), the candidates of a neighbourhood are one
    // contiguous range: every neighbour has |ω₀′ − ω₀| ≤ ε (two objectives) or < ε√2 (L2
    // ball, more objectives). Trajectories of one preference are adjacent and share their
    // neighbourhood, whose min/max is then computed once (datasets collected on a
    // preference grid would otherwise cost a pass over the whole group per member).
    let prefs = dataset.preferences();
    let pref = |i: usize| &prefs[i * n..(i + 1) * n];
    let mut order: Vec<usize> = (0..lens.len()).collect();
    order.sort_by(|&a, &b| {
        pref(a)
            .iter()
            .zip(pref(b))
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let reach = if n <= 2 {
        eps
    } else {
        eps * std::f64::consts::SQRT_2
    };
    let is_neighbour = |i: usize, j: usize| {
        if n <= 2 {
            (prefs[i * n] - prefs[j * n]).abs() <= eps
        } else {
            let d2: f64 = pref(i)
                .iter()
                .zip(pref(j))
                .map(|(a, b)| (a - b).powi(2))
                .sum();
            d2.sqrt() < eps * std::f64::consts::SQRT_2
        }
    };
    let width = longest * n;
    let mut mn = vec![0f32; width];
    let mut mx = vec![0f32; width];
    let mut out = vec![0f32; score.len()];
    let (mut lo, mut hi) = (0usize, 0usize);
    for (pos, &i) in order.iter().enumerate() {
        let w0 = prefs[i * n];
        while prefs[order[lo] * n] < w0 - reach {
            lo += 1;
        }
        hi = hi.max(pos);
        while hi + 1 < order.len() && prefs[order[hi + 1] * n] <= w0 + reach {
            hi += 1;
        }
        if pos == 0 || pref(order[pos - 1]) != pref(i) {
            mn.fill(f32::INFINITY);
            mx.fill(f32::NEG_INFINITY);
            for &j in &order[lo..=hi] {
                if !is_neighbour(i, j) {
                    continue;
                }
                let sj = &score[offsets[j] * n..offsets[j + 1] * n];
                for (e, &v) in sj.iter().enumerate() {
                    mn[e] = mn[e].min(v);
                    mx[e] = mx[e].max(v);
                }
                // MODULI's zero padding past the neighbour's end takes part in min/max.
                for e in sj.len()..width {
                    mn[e] = mn[e].min(0.0);
                    mx[e] = mx[e].max(0.0);
                }
            }
        }
        let si = &score[offsets[i] * n..offsets[i + 1] * n];
        for (e, &v) in si.iter().enumerate() {
            out[offsets[i] * n + e] = (v - mn[e]) / (mx[e] - mn[e] + 1e-6);
        }
    }
    out
}

/// The segment value of the fragment of `horizon` rows starting at every step of the
/// dataset (`n_steps × n_objectives`): the γ-discounted mean of the normalised scores
/// over the fragment's real rows.
pub fn segment_values(dataset: &Dataset, scores: &[f32], horizon: usize, gamma: f64) -> Vec<f32> {
    let n = dataset.meta().n_objectives;
    let mut out = vec![0f32; scores.len()];
    let powers: Vec<f64> = (0..horizon).map(|h| gamma.powi(h as i32)).collect();
    for w in dataset.offsets().windows(2) {
        for s in w[0]..w[1] {
            let real = horizon.min(w[1] - s);
            let norm: f64 = powers[..real].iter().sum();
            for k in 0..n {
                let v: f64 = (0..real)
                    .map(|h| powers[h] * scores[(s + h) * n + k] as f64)
                    .sum();
                out[s * n + k] = (v / norm) as f32;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_data::{DatasetBuilder, DatasetMeta, TrajectoryRef};

    /// Trajectories with ω₀ from `w0s`, each `len` steps earning (c, 1 − c) per step.
    fn data(w0s: &[f64], lens: &[usize], reward: &[f64]) -> Dataset {
        let mut b = DatasetBuilder::new(DatasetMeta::new(1, 1, 2));
        for ((&w0, &len), &c) in w0s.iter().zip(lens).zip(reward) {
            let obs = vec![0f32; len];
            let rew: Vec<f64> = (0..len).flat_map(|_| [c, 1.0 - c]).collect();
            let mut term = vec![false; len];
            term[len - 1] = true;
            b.push(TrajectoryRef {
                preference: &[w0, 1.0 - w0],
                observations: &obs,
                next_observations: &obs,
                actions: &obs,
                raw_rewards: &rew,
                terminals: &term,
            })
            .unwrap();
        }
        b.finish().unwrap()
    }

    #[test]
    fn scores_are_normalised_among_neighbours_only() {
        // Two neighbours at ω₀ ≈ 0.1 (rewards 1 and 3 for objective 0) and a far one.
        let d = data(&[0.1, 0.1005, 0.9], &[4, 4, 4], &[1.0, 3.0, 0.5]);
        let s = normalised_scores(&d, 100.0, 1e-3);
        // Average future reward is c at every step: objective 0 maps to 0 and 1.
        for t in 0..4 {
            assert!(s[t * 2].abs() < 1e-5, "{s:?}");
            assert!((s[(4 + t) * 2] - 1.0).abs() < 1e-5, "{s:?}");
            // Alone in its neighbourhood: (s − s)/(0 + 1e-6) = 0, as in MODULI.
            assert_eq!(s[(8 + t) * 2], 0.0);
        }
    }

    #[test]
    fn terminal_penalty_and_zero_padding_of_shorter_neighbours() {
        // T = 4. Trajectory 1 terminates after 2 steps: its last reward loses 100.
        let d = data(&[0.5, 0.5], &[4, 2], &[1.0, 1.0]);
        let s = normalised_scores(&d, 100.0, 1e-3);
        // Trajectory 0: score 1 at every step (Σ to go / (4 − t) = 1). Trajectory 1 at
        // t = 0: (1 + 1 − 100)/4 = −24.5; at t = 1: −99/3 = −33. Trajectory 0's steps 2, 3
        // compete with trajectory 1's zero padding: (1 − 0)/(1 − 0) = 1.
        assert!((s[0] - 1.0).abs() < 1e-5 && (s[2] - 1.0).abs() < 1e-5);
        assert!((s[4] - 1.0).abs() < 1e-5 && (s[6] - 1.0).abs() < 1e-5);
        assert!(s[8].abs() < 1e-6 && s[10].abs() < 1e-6);
    }

    #[test]
    fn trajectories_of_one_preference_share_their_neighbourhood() {
        // Grid-collected data: three trajectories at ω₀ = 0.5 (interleaved with one at
        // 0.2), rewards 1, 2, 4 for objective 0: normalised to 0, 1/3, 1.
        let d = data(&[0.5, 0.2, 0.5, 0.5], &[3, 3, 3, 3], &[2.0, 0.0, 1.0, 4.0]);
        let s = normalised_scores(&d, 100.0, 1e-3);
        let at = |traj: usize, t: usize| s[(traj * 3 + t) * 2];
        for t in 0..3 {
            assert!((at(0, t) - 1.0 / 3.0).abs() < 1e-5, "{s:?}");
            assert!(at(2, t).abs() < 1e-5 && (at(3, t) - 1.0).abs() < 1e-5);
            assert_eq!(at(1, t), 0.0);
        }
    }

    #[test]
    fn segment_values_discount_and_stop_at_the_end() {
        let d = data(&[0.5], &[3], &[1.0]);
        let scores = vec![1.0f32, 0.0, 0.5, 0.0, 0.25, 0.0];
        let v = segment_values(&d, &scores, 2, 0.5);
        // From t = 0: (1 + 0.5·0.5)/1.5; from t = 2 only one real row: 0.25.
        assert!((v[0] - 1.25 / 1.5).abs() < 1e-6);
        assert!((v[4] - 0.25).abs() < 1e-6);
    }

    #[test]
    fn default_eps_keeps_moduli_s_neighbour_count() {
        assert_eq!(default_eps(2, 50_000), 1e-3);
        assert!((default_eps(2, 500) - 0.1).abs() < 1e-12);
        assert!((default_eps(3, 500) - 3e-3 * 10.0).abs() < 1e-12);
    }
}
