//! The affine maps between raw data and the networks' [−1, 1] space: states (min-max or
//! Gaussian), actions (min-max) and vector returns (to [0, 1] per objective), fitted on a
//! dataset and stored with every checkpoint.

use serde::{Deserialize, Serialize};

use crate::Dataset;

/// How states are scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateScaling {
    /// Per-dimension min-max to [−1, 1] (default: the sampler clips x0 to [−1, 1], so the
    /// data must live there).
    #[default]
    MinMax,
    /// Per-dimension (x − mean)/std (then clipped to [−1, 1] only by the sampler).
    Gaussian,
}

/// Affine maps between raw data and the network's [−1, 1] space, fitted on a dataset and
/// stored with every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    /// State scaling mode.
    pub state_scaling: StateScaling,
    /// Per state dimension: normalised = (x − obs_shift) / obs_scale.
    pub obs_shift: Vec<f64>,
    /// See `obs_shift`.
    pub obs_scale: Vec<f64>,
    /// Per action dimension: normalised = (a − act_shift) / act_scale (data min-max).
    pub act_shift: Vec<f64>,
    /// See `act_shift`.
    pub act_scale: Vec<f64>,
    /// Per objective: normalised return = (R − ret_low) / (r_max − ret_low).
    pub ret_low: Vec<f64>,
    /// R_max: the largest trajectory return per objective.
    pub r_max: Vec<f64>,
}

/// Per column of row-major `values` (`width` columns): the smallest and the largest value.
pub fn min_max<T: Copy + Into<f64>>(values: &[T], width: usize) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![f64::INFINITY; width];
    let mut hi = vec![f64::NEG_INFINITY; width];
    for row in values.chunks_exact(width) {
        for k in 0..width {
            let v: f64 = row[k].into();
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    (lo, hi)
}

/// shift/scale mapping [lo, hi] onto [−1, 1]; a constant dimension maps to 0.
fn to_unit(lo: &[f64], hi: &[f64]) -> (Vec<f64>, Vec<f64>) {
    lo.iter()
        .zip(hi)
        .map(|(&l, &h)| {
            let half = (h - l) / 2.0;
            ((l + h) / 2.0, if half > 1e-12 { half } else { 1.0 })
        })
        .unzip()
}

impl Normaliser {
    /// Fits the maps on `dataset`.
    ///
    /// Returns are divided by R_max per objective (as in Decision Diffuser's return normalisation) when every trajectory return
    /// of that objective is ≥ 0; tasks with negative returns (MO-LQR) instead map
    /// [min return, R_max] to [0, 1], so that 1 still means "the best return in the data"
    /// (the planner's target ω ⊙ 1) and the label keeps its direction.
    pub fn fit(dataset: &Dataset, state_scaling: StateScaling) -> Self {
        let m = dataset.meta();
        let (obs_shift, obs_scale) = match state_scaling {
            StateScaling::MinMax => {
                let (lo, hi) = min_max(dataset.observations(), m.obs_dim);
                to_unit(&lo, &hi)
            }
            StateScaling::Gaussian => {
                let n = dataset.n_steps() as f64;
                let mut mean = vec![0.0; m.obs_dim];
                for row in dataset.observations().chunks_exact(m.obs_dim) {
                    for k in 0..m.obs_dim {
                        mean[k] += row[k] as f64 / n;
                    }
                }
                let mut var = vec![0.0; m.obs_dim];
                for row in dataset.observations().chunks_exact(m.obs_dim) {
                    for k in 0..m.obs_dim {
                        var[k] += (row[k] as f64 - mean[k]).powi(2) / n;
                    }
                }
                let std = var
                    .iter()
                    .map(|v| if v.sqrt() > 1e-12 { v.sqrt() } else { 1.0 })
                    .collect();
                (mean, std)
            }
        };
        let (alo, ahi) = min_max(dataset.actions(), m.act_dim);
        let (act_shift, act_scale) = to_unit(&alo, &ahi);
        let returns = dataset.returns();
        let r_max = dataset.r_max();
        let ret_low = (0..m.n_objectives)
            .map(|k| {
                let lo = returns.iter().map(|g| g[k]).fold(f64::INFINITY, f64::min);
                if lo >= 0.0 {
                    0.0
                } else {
                    lo
                }
            })
            .collect();
        Self {
            state_scaling,
            obs_shift,
            obs_scale,
            act_shift,
            act_scale,
            ret_low,
            r_max,
        }
    }

    /// Normalises one state into `out`.
    pub fn normalise_obs_into<T: Copy + Into<f64>>(&self, obs: &[T], out: &mut [f32]) {
        for k in 0..obs.len() {
            out[k] = ((obs[k].into() - self.obs_shift[k]) / self.obs_scale[k]) as f32;
        }
    }

    /// Normalises one action into `out`.
    pub fn normalise_action_into<T: Copy + Into<f64>>(&self, act: &[T], out: &mut [f32]) {
        for k in 0..act.len() {
            out[k] = ((act[k].into() - self.act_shift[k]) / self.act_scale[k]) as f32;
        }
    }

    /// Maps a network action in [−1, 1] back to the environment's units.
    pub fn denormalise_action(&self, act: &[f32]) -> Vec<f64> {
        act.iter()
            .enumerate()
            .map(|(k, &a)| a as f64 * self.act_scale[k] + self.act_shift[k])
            .collect()
    }

    /// De-normalises one state (the inverse of [`Self::normalise_obs_into`]).
    pub fn denormalise_obs(&self, obs: &[f32]) -> Vec<f64> {
        obs.iter()
            .enumerate()
            .map(|(k, &x)| x as f64 * self.obs_scale[k] + self.obs_shift[k])
            .collect()
    }

    /// Normalised return of a raw vector return.
    pub fn normalise_return(&self, ret: &[f64]) -> Vec<f64> {
        ret.iter()
            .enumerate()
            .map(|(k, &g)| {
                let span = self.r_max[k] - self.ret_low[k];
                if span.abs() > 1e-12 {
                    (g - self.ret_low[k]) / span
                } else {
                    1.0
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::tests::toy;

    #[test]
    fn normaliser_maps_data_into_unit_box() {
        let d = toy(5);
        let n = Normaliser::fit(&d, StateScaling::MinMax);
        let mut out = [0f32; 2];
        let (lo, hi) = min_max(d.observations(), 2);
        n.normalise_obs_into(&[lo[0], lo[1]], &mut out);
        assert_eq!(out, [-1.0, -1.0]);
        n.normalise_obs_into(&[hi[0], hi[1]], &mut out);
        assert_eq!(out, [1.0, 1.0]);
        let mut a = [0f32];
        n.normalise_action_into(&[0.4f32], &mut a);
        assert!((n.denormalise_action(&a)[0] - 0.4).abs() < 1e-6);
        // Returns ≥ 0: divided by R_max = (5, 1.5).
        assert_eq!(n.normalise_return(&[2.5, 1.5]), vec![0.5, 1.0]);
    }
}
