//! Scoring evaluated returns: HV, SP, RM, preference kinds, distance to a known front, and
//! the indicators morl-baselines logs (EUM, cardinality, IGD).
//!
//! EUM, cardinality and IGD follow morl-baselines' `log_all_multi_policy_metrics`: all
//! three are computed on the distinct non-dominated returns of a seed
//! ([`diffmorl_metrics::multi_policy_metrics`]).
//!
//! * **EUM** (expected utility) uses the evaluated preferences ([`EvalSetup::prefs`]) as
//!   its weights: the uniform simplex lattice `{ω : ω_i = k_i/(L − 1), Σ k_i = L − 1}` of
//!   the evaluation grid (501 points for 2 objectives, 325 for 3 by default;
//!   [`diffmorl_core::PreferenceGrid`]). Its size is recorded as
//!   [`EvalReport::eum_weights`]. (morl-baselines samples its weights with pymoo's
//!   Riesz-energy method instead, which cannot be reproduced without pymoo.)
//! * **IGD** needs a reference front ([`IgdReference`]): the exact optimal front where the
//!   task has one (MO-LQR, [`EvalSetup::optimal`]), otherwise the non-dominated returns of
//!   the training data ([`EvalSetup::dataset_front`]); with neither it is `None`.
//! * **Cardinality** is the number of distinct non-dominated returns (the same count as
//!   [`SeedResult::n_nondominated`], under the field's name).
//!
//! # Utility per preference and MUL
//!
//! For every evaluated preference ω with return G(ω), the **utility**
//!
//! ```text
//! U(ω) = ω · (G(ω) − z) / max_{p ∈ F} ω · (p − z)
//! ```
//!
//! ([`diffmorl_metrics::utility_per_preference`]) with z the HV reference point
//! ([`EvalSetup::hv_reference`]; the origin for the D4MORL tasks) and F a reference front
//! ([`UtilityReference`]): the training data's non-dominated returns
//! ([`EvalSetup::dataset_front`]; [`SeedResult::utility`]) and, where an RM reference (the
//! complete dataset) is given, also its non-dominated returns
//! ([`EvalSetup::rm_reference_front`]; [`SeedResult::utility_complete`]). U = 1: the agent
//! does as well for ω as the best trajectory of that data; U is undefined (`None`) where
//! the denominator is ≤ 0 or not finite. Each seed's values are summarised
//! ([`diffmorl_metrics::UtilitySummary`]: mean, 10th percentile, minimum, shares below
//! 0.9 and 0.5, over the preferences where U is defined), and each summary statistic
//! over the seeds ([`UtilityOverSeeds`]).
//!
//! The **maximum utility loss** (MUL, morl-baselines'; [`diffmorl_metrics::maximum_utility_loss`])
//! is measured against the same fronts with the evaluated preferences as weights: the
//! largest, over ω, of what the data's best trajectory for ω scores above the best
//! evaluated return for ω. It is negative where the agent beats the data for every ω.

use std::collections::BTreeMap;

use diffmorl_core::{PreferenceKind, PreferenceRegion};
use diffmorl_metrics::{
    end_distances, hypervolume, maximum_utility_loss, multi_policy_metrics, non_dominated,
    return_mismatch_per_preference, sparsity_with_reference, spearman_per_objective,
    try_non_dominated, utility_per_preference, utility_summary, UtilitySummary,
};
use serde::{Deserialize, Serialize};

use crate::EvalError;

/// Mean and standard error (sample std / √n; 0 when n = 1) over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSe {
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean.
    pub se: f64,
    /// Number of values.
    pub n: usize,
}

impl MeanSe {
    /// Mean ± SE of `values`; `None` if empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let se = if n > 1 {
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        } else {
            0.0
        };
        Some(Self { mean, se, n })
    }

    /// `mean ± se` with `digits` significant digits in scientific notation.
    pub fn display(&self) -> String {
        format!("{:.4e} ± {:.2e}", self.mean, self.se)
    }
}

/// Everything about an evaluation except the agent's returns.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalSetup {
    /// Environment id.
    pub env_id: String,
    /// Agent label (e.g. `diffmorl`, `bc`).
    pub agent: String,
    /// Objective names.
    pub objective_names: Vec<String>,
    /// Evaluated preferences.
    pub prefs: Vec<Vec<f64>>,
    /// The training data's preference support (for the kind of every preference).
    pub region: PreferenceRegion,
    /// Hypervolume reference point.
    pub hv_reference: Vec<f64>,
    /// Name of the complete dataset used for Return Mismatch, if any.
    pub rm_reference_name: Option<String>,
    /// Its trajectory preferences (not written to results files).
    #[serde(skip)]
    pub rm_reference_prefs: Vec<Vec<f64>>,
    /// Its trajectory returns (not written to results files).
    #[serde(skip)]
    pub rm_reference_returns: Vec<Vec<f64>>,
    /// The optimal return per evaluated preference, for tasks with a known front.
    pub optimal: Option<Vec<Vec<f64>>>,
    /// The training data's non-dominated returns (for plots, the IGD where no exact front
    /// is known, and the utility [`SeedResult::utility`]).
    pub dataset_front: Vec<Vec<f64>>,
    /// The non-dominated returns of the RM reference (the complete dataset): the front of
    /// [`SeedResult::utility_complete`]. [`build_report`] fills it in from
    /// [`Self::rm_reference_returns`]; `None` without an RM reference, and in results
    /// files written before it was recorded (which therefore get no
    /// `utility_complete` when read back: the complete data is not in them).
    #[serde(default)]
    pub rm_reference_front: Option<Vec<Vec<f64>>>,
    /// Free-form settings recorded with the results (sampler, guidance, episodes, …).
    pub settings: serde_json::Value,
    /// Training steps of the evaluated checkpoint (`global_step` in `metrics.jsonl`);
    /// `None` where unknown (results written before it was recorded, agents without a
    /// checkpoint).
    #[serde(default)]
    pub train_steps: Option<usize>,
}

/// The reference front an IGD was computed against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IgdReference {
    /// The task's exact optimal returns at the evaluated preferences
    /// ([`EvalSetup::optimal`], MO-LQR's Riccati solution).
    OptimalFront,
    /// The non-dominated returns of the training data's trajectories
    /// ([`EvalSetup::dataset_front`]); a good agent may go beyond them, which IGD counts
    /// as distance too.
    DatasetFront,
}

impl IgdReference {
    /// The reference front `setup` offers: the exact front where known, else the training
    /// data's front, else none.
    pub fn choose(setup: &EvalSetup) -> Option<(Self, &[Vec<f64>])> {
        match &setup.optimal {
            Some(opt) if !opt.is_empty() => Some((Self::OptimalFront, opt.as_slice())),
            _ if !setup.dataset_front.is_empty() => {
                Some((Self::DatasetFront, setup.dataset_front.as_slice()))
            }
            _ => None,
        }
    }

    /// How the Markdown summary names it.
    pub fn describe(self) -> &'static str {
        match self {
            Self::OptimalFront => "the exact optimal front at the evaluated preferences",
            Self::DatasetFront => "the training data's non-dominated returns",
        }
    }
}

/// The reference front F a utility U(ω) and a MUL were computed against (see the
/// [module](self) docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UtilityReference {
    /// The non-dominated returns of the training data's trajectories
    /// ([`EvalSetup::dataset_front`]): U = 1 is as good as the best trajectory the agent
    /// learnt from.
    DatasetFront,
    /// The non-dominated returns of the complete dataset given for Return Mismatch
    /// ([`EvalSetup::rm_reference_front`]): for incomplete training data, U below 1 in
    /// the lacking region shows what the removed trajectories did better.
    CompleteDatasetFront,
}

impl UtilityReference {
    /// How the Markdown summary names it.
    pub fn describe(self) -> &'static str {
        match self {
            Self::DatasetFront => "the training data's non-dominated returns",
            Self::CompleteDatasetFront => {
                "the complete dataset's non-dominated returns (the RM reference)"
            }
        }
    }

    /// A short name for table rows.
    pub fn short(self) -> &'static str {
        match self {
            Self::DatasetFront => "training data's front",
            Self::CompleteDatasetFront => "complete data's front",
        }
    }
}

/// The statistics of [`UtilitySummary`], each as mean ± s.e. over the evaluation seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UtilityOverSeeds {
    /// Mean U per seed.
    pub mean: MeanSe,
    /// 10th percentile of U per seed (the worst 10 % of preferences).
    pub p10: MeanSe,
    /// Smallest U per seed.
    pub min: MeanSe,
    /// Share of the preferences with U < 0.9 per seed.
    pub share_below_0_9: MeanSe,
    /// Share of the preferences with U < 0.5 per seed.
    pub share_below_0_5: MeanSe,
}

impl UtilityOverSeeds {
    /// Each statistic of `summaries` (one per seed) over the seeds; `None` if there are
    /// none.
    pub fn of(summaries: &[UtilitySummary]) -> Option<Self> {
        let over = |f: fn(&UtilitySummary) -> f64| {
            MeanSe::of(&summaries.iter().map(f).collect::<Vec<_>>())
        };
        Some(Self {
            mean: over(|s| s.mean)?,
            p10: over(|s| s.p10)?,
            min: over(|s| s.min)?,
            share_below_0_9: over(|s| s.share_below_0_9)?,
            share_below_0_5: over(|s| s.share_below_0_5)?,
        })
    }
}

impl EvalSetup {
    /// The setup for evaluating `agent` on the registered task `env_id` over `prefs`: the
    /// task's objective names and HV reference point, and its exact front when one is known
    /// ([`crate::known_front`]). No RM reference and empty settings; see
    /// [`Self::with_rm_reference`].
    pub fn for_task(
        env_id: &str,
        agent: &str,
        prefs: Vec<Vec<f64>>,
        region: PreferenceRegion,
        dataset_front: Vec<Vec<f64>>,
    ) -> Result<Self, EvalError> {
        let spec = diffmorl_envs::make_env(env_id)?.spec().clone();
        Ok(Self {
            env_id: env_id.to_string(),
            agent: agent.to_string(),
            objective_names: spec.objective_names,
            optimal: crate::known_front(env_id, &prefs),
            prefs,
            region,
            hv_reference: spec.hv_reference,
            rm_reference_name: None,
            rm_reference_prefs: Vec::new(),
            rm_reference_returns: Vec::new(),
            dataset_front,
            rm_reference_front: None,
            settings: serde_json::Value::Null,
            train_steps: None,
        })
    }

    /// Uses the complete dataset `reference` (called `name` in the results) for Return
    /// Mismatch; its objective count must match the task's.
    pub fn with_rm_reference(
        mut self,
        name: &str,
        reference: &diffmorl_data::Dataset,
    ) -> Result<Self, EvalError> {
        if let Some(id) = &reference.meta().env_id {
            if *id != self.env_id {
                return Err(EvalError::Invalid(format!(
                    "RM reference {name} was collected on {id}, not on the task {}",
                    self.env_id
                )));
            }
        }
        let names = &reference.meta().objective_names;
        if !names.is_empty() && *names != self.objective_names {
            return Err(EvalError::Invalid(format!(
                "RM reference {name} has objectives [{}], the task {} has [{}]",
                names.join(", "),
                self.env_id,
                self.objective_names.join(", ")
            )));
        }
        let (got, want) = (reference.meta().n_objectives, self.objective_names.len());
        if got != want {
            return Err(EvalError::Invalid(format!(
                "RM reference {name} has {got} objectives, the task {} has {want}",
                self.env_id
            )));
        }
        self.rm_reference_name = Some(name.to_string());
        self.rm_reference_prefs = reference.preference_rows();
        self.rm_reference_returns = reference.returns();
        Ok(self)
    }
}

/// The results of one seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SeedResult {
    /// Evaluation seed.
    pub seed: u64,
    /// Mean return vector per preference.
    pub returns: Vec<Vec<f64>>,
    /// Hypervolume of all returns.
    pub hv: f64,
    /// Sparsity over the non-dominated points not below the HV reference (PEDA's rule with
    /// reference 0).
    pub sp: f64,
    /// Number of distinct non-dominated returns.
    pub n_nondominated: usize,
    /// ‖G*(ω) − G(ω)‖₁ per preference (when an RM reference is given).
    pub rm_per_preference: Option<Vec<f64>>,
    /// RM over the preferences inside the lacking region (the headline RM).
    pub rm_interpolation: Option<f64>,
    /// RM over all preferences.
    pub rm_all: Option<f64>,
    /// RM per preference kind.
    pub rm_by_kind: BTreeMap<String, f64>,
    /// ‖G_opt(ω) − G(ω)‖₁ per preference (known front only).
    pub optimal_distance: Option<Vec<f64>>,
    /// Mean of `optimal_distance`.
    pub mean_optimal_distance: Option<f64>,
    /// Hypervolume of the returns per preference kind.
    pub hv_by_kind: BTreeMap<String, f64>,
    /// Per objective i, Spearman's rank correlation of ω_i and G_i over the preference
    /// grid (`None` where ω_i does not vary); see [`diffmorl_metrics::spearman`].
    #[serde(default)]
    pub spearman: Vec<Option<f64>>,
    /// The same over the preferences inside the data's preference support (the
    /// in-distribution and interpolated ones): whether the agent follows ω where the data
    /// shows how to; `None` where fewer than two such preferences vary ω_i.
    #[serde(default)]
    pub spearman_supported: Vec<Option<f64>>,
    /// Per objective i (known front only): at the grid preference closest to e_i, the
    /// distance ‖G − G*‖₂ to the optimal return as a fraction of the optimal front's
    /// span; see [`diffmorl_metrics::end_distances`].
    #[serde(default)]
    pub end_distance: Option<Vec<Option<f64>>>,
    /// Expected utility of the non-dominated returns with the evaluated preferences as
    /// weights (see the [module](self) docs); `None` only in results files written before
    /// it existed, until [`EvalReport::score_indicators`] fills it in.
    #[serde(default)]
    pub eum: Option<f64>,
    /// Number of distinct non-dominated returns (morl-baselines' cardinality); `None` as
    /// for `eum`.
    #[serde(default)]
    pub cardinality: Option<usize>,
    /// IGD of the non-dominated returns against [`EvalReport::igd_reference`]; `None`
    /// without a reference front.
    #[serde(default)]
    pub igd: Option<f64>,
    /// U(ω) per preference (same order as [`EvalSetup::prefs`]) against the training
    /// data's front ([`UtilityReference::DatasetFront`]), `None` (JSON `null`) where
    /// undefined; the whole field `None` where the data's front is not recorded, and in
    /// results files written before it existed until [`EvalReport::score_indicators`]
    /// fills it in.
    #[serde(default)]
    pub utility: Option<Vec<Option<f64>>>,
    /// The summary of [`Self::utility`]; `None` where no U is defined.
    #[serde(default)]
    pub utility_summary: Option<UtilitySummary>,
    /// Maximum utility loss against the training data's front, with the evaluated
    /// preferences as weights.
    #[serde(default)]
    pub mul: Option<f64>,
    /// U(ω) per preference against the complete dataset's front
    /// ([`UtilityReference::CompleteDatasetFront`]); `None` without it.
    #[serde(default)]
    pub utility_complete: Option<Vec<Option<f64>>>,
    /// The summary of [`Self::utility_complete`].
    #[serde(default)]
    pub utility_complete_summary: Option<UtilitySummary>,
    /// Maximum utility loss against the complete dataset's front.
    #[serde(default)]
    pub mul_complete: Option<f64>,
}

/// A complete evaluation: setup, per-seed results and the summary over seeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    /// The setup.
    pub setup: EvalSetup,
    /// Kind of every preference.
    pub kinds: Vec<PreferenceKind>,
    /// Preferences per kind.
    pub kind_counts: BTreeMap<String, usize>,
    /// Per-seed results.
    pub seeds: Vec<SeedResult>,
    /// HV over seeds.
    pub hv: MeanSe,
    /// SP over seeds.
    pub sp: MeanSe,
    /// RM inside the lacking region over seeds.
    pub rm_interpolation: Option<MeanSe>,
    /// RM over all preferences, over seeds.
    pub rm_all: Option<MeanSe>,
    /// HV of the known optimal front (MO-LQR).
    pub hv_optimal: Option<f64>,
    /// Mean distance to the optimal returns, over seeds.
    pub mean_optimal_distance: Option<MeanSe>,
    /// HV of the training data's returns.
    pub hv_dataset: f64,
    /// Per objective, Spearman(ω_i, G_i) over seeds (seeds where it is defined).
    #[serde(default)]
    pub spearman: Vec<Option<MeanSe>>,
    /// Per objective, Spearman(ω_i, G_i) inside the data's preference support, over seeds.
    #[serde(default)]
    pub spearman_supported: Vec<Option<MeanSe>>,
    /// Per objective, the end preference's distance to the optimum over seeds (known
    /// front only).
    #[serde(default)]
    pub end_distance: Option<Vec<Option<MeanSe>>>,
    /// EUM over seeds (see the [module](self) docs for its weights).
    #[serde(default)]
    pub eum: Option<MeanSe>,
    /// Number of weights EUM averages over: the evaluated preferences, `setup.prefs`.
    #[serde(default)]
    pub eum_weights: Option<usize>,
    /// Cardinality over seeds.
    #[serde(default)]
    pub cardinality: Option<MeanSe>,
    /// IGD over seeds; `None` without a reference front.
    #[serde(default)]
    pub igd: Option<MeanSe>,
    /// The front IGD is measured against; `None` when there is none (IGD is then `None`).
    #[serde(default)]
    pub igd_reference: Option<IgdReference>,
    /// The seeds' [`SeedResult::utility_summary`] over seeds; `None` unless every seed has
    /// one.
    #[serde(default)]
    pub utility: Option<UtilityOverSeeds>,
    /// MUL against the same front over seeds.
    #[serde(default)]
    pub mul: Option<MeanSe>,
    /// The front of `utility` and `mul` ([`UtilityReference::DatasetFront`]); `None`
    /// when they are.
    #[serde(default)]
    pub utility_reference: Option<UtilityReference>,
    /// The seeds' [`SeedResult::utility_complete_summary`] over seeds.
    #[serde(default)]
    pub utility_complete: Option<UtilityOverSeeds>,
    /// MUL against the complete dataset's front over seeds.
    #[serde(default)]
    pub mul_complete: Option<MeanSe>,
    /// The front of `utility_complete` and `mul_complete`
    /// ([`UtilityReference::CompleteDatasetFront`]); `None` when they are.
    #[serde(default)]
    pub utility_complete_reference: Option<UtilityReference>,
}

fn mean_of_defined(v: &[Option<MeanSe>]) -> Option<f64> {
    let means: Option<Vec<f64>> = v.iter().map(|m| m.map(|m| m.mean)).collect();
    means
        .filter(|m| !m.is_empty())
        .map(|m| m.iter().sum::<f64>() / m.len() as f64)
}

fn l1(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

fn mean_where(values: &[f64], keep: impl Fn(usize) -> bool) -> Option<f64> {
    let sel: Vec<f64> = values
        .iter()
        .enumerate()
        .filter(|(i, _)| keep(*i))
        .map(|(_, v)| *v)
        .collect();
    if sel.is_empty() {
        None
    } else {
        Some(sel.iter().sum::<f64>() / sel.len() as f64)
    }
}

const KINDS: [PreferenceKind; 3] = [
    PreferenceKind::InDistribution,
    PreferenceKind::Interpolation,
    PreferenceKind::Extrapolation,
];

/// Scores the returns of every seed (`(seed, returns per preference)`).
pub fn build_report(
    mut setup: EvalSetup,
    runs: Vec<(u64, Vec<Vec<f64>>)>,
) -> Result<EvalReport, EvalError> {
    if runs.is_empty() {
        return Err(EvalError::Invalid("no evaluation runs".into()));
    }
    // The complete data's trajectories are not written to results files; its front is,
    // so that the utility against it can be recomputed from the file.
    if !setup.rm_reference_returns.is_empty() {
        let r = &setup.rm_reference_returns;
        setup.rm_reference_front = Some(
            try_non_dominated(r)?
                .into_iter()
                .map(|i| r[i].clone())
                .collect(),
        );
    }
    let n = setup.prefs.len();
    let kinds: Vec<PreferenceKind> = setup
        .prefs
        .iter()
        .map(|p| setup.region.classify(p))
        .collect();
    let mut kind_counts = BTreeMap::new();
    for k in KINDS {
        kind_counts.insert(
            k.label().to_string(),
            kinds.iter().filter(|&&x| x == k).count(),
        );
    }
    let reference = &setup.hv_reference;
    let mut seeds = Vec::with_capacity(runs.len());
    for (seed, returns) in runs {
        if returns.len() != n {
            return Err(EvalError::Invalid(format!(
                "seed {seed}: {} returns for {n} preferences",
                returns.len()
            )));
        }
        let hv = hypervolume(&returns, reference)?;
        // PEDA drops points below 0 before SP; with the task's reference point instead, tasks
        // with negative returns (MO-LQR) get a meaningful SP and D4MORL tasks (reference 0) PEDA's.
        let sp = sparsity_with_reference(&returns, reference)?;
        let n_nondominated = non_dominated(&returns).len();
        let mut hv_by_kind = BTreeMap::new();
        for k in KINDS {
            let pts: Vec<&Vec<f64>> = returns
                .iter()
                .zip(&kinds)
                .filter(|(_, &kk)| kk == k)
                .map(|(r, _)| r)
                .collect();
            if !pts.is_empty() {
                hv_by_kind.insert(k.label().to_string(), hypervolume(&pts, reference)?);
            }
        }
        let rm = if setup.rm_reference_prefs.is_empty() {
            None
        } else {
            Some(return_mismatch_per_preference(
                &setup.prefs,
                &returns,
                &setup.rm_reference_prefs,
                &setup.rm_reference_returns,
            )?)
        };
        let mut rm_by_kind = BTreeMap::new();
        if let Some(rm) = &rm {
            for k in KINDS {
                if let Some(m) = mean_where(rm, |i| kinds[i] == k) {
                    rm_by_kind.insert(k.label().to_string(), m);
                }
            }
        }
        let optimal_distance = setup.optimal.as_ref().map(|opt| {
            opt.iter()
                .zip(&returns)
                .map(|(o, g)| l1(o, g))
                .collect::<Vec<f64>>()
        });
        seeds.push(SeedResult {
            seed,
            hv,
            sp,
            n_nondominated,
            rm_interpolation: rm
                .as_ref()
                .and_then(|rm| mean_where(rm, |i| kinds[i] == PreferenceKind::Interpolation)),
            rm_all: rm.as_ref().and_then(|rm| mean_where(rm, |_| true)),
            rm_by_kind,
            mean_optimal_distance: optimal_distance
                .as_ref()
                .and_then(|d| mean_where(d, |_| true)),
            optimal_distance,
            rm_per_preference: rm,
            hv_by_kind,
            returns,
            spearman: Vec::new(),
            spearman_supported: Vec::new(),
            end_distance: None,
            eum: None,
            cardinality: None,
            igd: None,
            utility: None,
            utility_summary: None,
            mul: None,
            utility_complete: None,
            utility_complete_summary: None,
            mul_complete: None,
        });
    }
    let collect = |f: &dyn Fn(&SeedResult) -> Option<f64>| -> Option<MeanSe> {
        let v: Vec<f64> = seeds.iter().filter_map(f).collect();
        if v.len() == seeds.len() {
            MeanSe::of(&v)
        } else {
            None
        }
    };
    let hv_optimal = match &setup.optimal {
        Some(opt) => Some(hypervolume(opt, reference)?),
        None => None,
    };
    let hv_dataset = hypervolume(&setup.dataset_front, reference)?;
    let mut report = EvalReport {
        hv: collect(&|s| Some(s.hv)).expect("non-empty"),
        sp: collect(&|s| Some(s.sp)).expect("non-empty"),
        rm_interpolation: collect(&|s| s.rm_interpolation),
        rm_all: collect(&|s| s.rm_all),
        mean_optimal_distance: collect(&|s| s.mean_optimal_distance),
        hv_optimal,
        hv_dataset,
        kinds,
        kind_counts,
        seeds,
        setup,
        spearman: Vec::new(),
        spearman_supported: Vec::new(),
        end_distance: None,
        eum: None,
        eum_weights: None,
        cardinality: None,
        igd: None,
        igd_reference: None,
        utility: None,
        mul: None,
        utility_reference: None,
        utility_complete: None,
        mul_complete: None,
        utility_complete_reference: None,
    };
    report.score_preference_following()?;
    report.score_indicators()?;
    Ok(report)
}

/// Mean ± s.e. per objective over the seeds where the value is defined.
fn per_objective_summary(values: &[&[Option<f64>]]) -> Vec<Option<MeanSe>> {
    let d = values.iter().map(|v| v.len()).max().unwrap_or(0);
    (0..d)
        .map(|i| {
            let v: Vec<f64> = values
                .iter()
                .filter_map(|s| s.get(i).copied().flatten())
                .collect();
            MeanSe::of(&v)
        })
        .collect()
}

/// A seed's U(ω) per preference, their summary and its MUL against one front.
type UtilityScores = (
    Option<Vec<Option<f64>>>,
    Option<UtilitySummary>,
    Option<f64>,
);

/// [`UtilityScores`] of the seed `s` against `front` (all `None` without a front,
/// preferences or returns).
fn score_utility_against(
    setup: &EvalSetup,
    s: &SeedResult,
    front: Option<&[Vec<f64>]>,
) -> Result<UtilityScores, EvalError> {
    let Some(front) = front else {
        return Ok((None, None, None));
    };
    if s.returns.is_empty() || setup.prefs.is_empty() {
        return Ok((None, None, None));
    }
    let u = utility_per_preference(&setup.prefs, &s.returns, front, &setup.hv_reference)?;
    let mul = maximum_utility_loss(&s.returns, front, &setup.prefs)?;
    let summary = utility_summary(&u);
    Ok((Some(u), summary, Some(mul)))
}

impl EvalReport {
    /// (Re)computes EUM, cardinality, IGD, the utility per preference and MUL of every
    /// seed and their summary from the stored returns, preferences and fronts (see the
    /// [module](self) docs). Results files written before these indicators existed get
    /// them when read back through this (the utility against the complete data only where
    /// the file holds its front, [`EvalSetup::rm_reference_front`]).
    pub fn score_indicators(&mut self) -> Result<(), EvalError> {
        let prefs = &self.setup.prefs;
        let reference = IgdReference::choose(&self.setup);
        for s in &mut self.seeds {
            if s.returns.is_empty() || prefs.is_empty() {
                (s.eum, s.cardinality, s.igd) = (None, None, None);
                continue;
            }
            let m = multi_policy_metrics(&s.returns, prefs, reference.map(|(_, f)| f))?;
            s.eum = Some(m.eum);
            s.cardinality = Some(m.cardinality);
            s.igd = m.igd;
        }
        let over_seeds = |f: &dyn Fn(&SeedResult) -> Option<f64>| -> Option<MeanSe> {
            let v: Option<Vec<f64>> = self.seeds.iter().map(f).collect();
            v.and_then(|v| MeanSe::of(&v))
        };
        self.eum = over_seeds(&|s| s.eum);
        self.cardinality = over_seeds(&|s| s.cardinality.map(|c| c as f64));
        self.igd = over_seeds(&|s| s.igd);
        self.eum_weights = self.eum.map(|_| prefs.len());
        self.igd_reference = reference.filter(|_| self.igd.is_some()).map(|(r, _)| r);
        self.score_utility()
    }

    /// The utility per preference, its summary and MUL of every seed against both
    /// reference fronts, and their summary over seeds.
    fn score_utility(&mut self) -> Result<(), EvalError> {
        let setup = &self.setup;
        let dataset = (!setup.dataset_front.is_empty()).then_some(setup.dataset_front.as_slice());
        let complete = setup
            .rm_reference_front
            .as_deref()
            .filter(|f| !f.is_empty());
        for s in &mut self.seeds {
            (s.utility, s.utility_summary, s.mul) = score_utility_against(setup, s, dataset)?;
            (
                s.utility_complete,
                s.utility_complete_summary,
                s.mul_complete,
            ) = score_utility_against(setup, s, complete)?;
        }
        let over_seeds = |f: &dyn Fn(&SeedResult) -> Option<UtilitySummary>| {
            let v: Option<Vec<UtilitySummary>> = self.seeds.iter().map(f).collect();
            v.and_then(|v| UtilityOverSeeds::of(&v))
        };
        let mul_over_seeds = |f: &dyn Fn(&SeedResult) -> Option<f64>| {
            let v: Option<Vec<f64>> = self.seeds.iter().map(f).collect();
            v.and_then(|v| MeanSe::of(&v))
        };
        self.utility = over_seeds(&|s| s.utility_summary);
        self.mul = mul_over_seeds(&|s| s.mul);
        self.utility_reference = (self.utility.is_some() || self.mul.is_some())
            .then_some(UtilityReference::DatasetFront);
        self.utility_complete = over_seeds(&|s| s.utility_complete_summary);
        self.mul_complete = mul_over_seeds(&|s| s.mul_complete);
        self.utility_complete_reference = (self.utility_complete.is_some()
            || self.mul_complete.is_some())
        .then_some(UtilityReference::CompleteDatasetFront);
        Ok(())
    }

    /// (Re)computes the preference-following measures of every seed and their summary
    /// from the stored returns: Spearman(ω_i, G_i) per objective and, where the optimum
    /// is known, the end preferences' distance to it. Results files written before these
    /// measures existed get them when read back through this.
    pub fn score_preference_following(&mut self) -> Result<(), EvalError> {
        let prefs = &self.setup.prefs;
        let supported: Vec<usize> = (0..prefs.len())
            .filter(|&i| self.kinds.get(i) != Some(&PreferenceKind::Extrapolation))
            .collect();
        let n_obj = self.setup.objective_names.len();
        for s in &mut self.seeds {
            s.spearman = spearman_per_objective(prefs, &s.returns)?;
            s.spearman_supported = if supported.len() >= 2 {
                let p: Vec<&[f64]> = supported.iter().map(|&i| prefs[i].as_slice()).collect();
                let g: Vec<&[f64]> = supported.iter().map(|&i| s.returns[i].as_slice()).collect();
                spearman_per_objective(&p, &g)?
            } else {
                vec![None; n_obj]
            };
            s.end_distance = match &self.setup.optimal {
                Some(opt) => Some(
                    end_distances(prefs, &s.returns, opt)?
                        .into_iter()
                        .map(|(_, d)| d)
                        .collect(),
                ),
                None => None,
            };
        }
        let rho: Vec<&[Option<f64>]> = self.seeds.iter().map(|s| s.spearman.as_slice()).collect();
        self.spearman = per_objective_summary(&rho);
        let rho: Vec<&[Option<f64>]> = self
            .seeds
            .iter()
            .map(|s| s.spearman_supported.as_slice())
            .collect();
        self.spearman_supported = per_objective_summary(&rho);
        self.end_distance = self.setup.optimal.as_ref().map(|_| {
            let ends: Vec<&[Option<f64>]> = self
                .seeds
                .iter()
                .filter_map(|s| s.end_distance.as_deref())
                .collect();
            per_objective_summary(&ends)
        });
        Ok(())
    }

    /// Spearman(ω_i, G_i) averaged over objectives (the mean of the per-seed means), or
    /// `None` if undefined for some objective.
    pub fn mean_spearman(&self) -> Option<f64> {
        mean_of_defined(&self.spearman)
    }

    /// Spearman(ω_i, G_i) inside the data's preference support, averaged over objectives
    /// (as [`Self::mean_spearman`]).
    pub fn mean_spearman_supported(&self) -> Option<f64> {
        mean_of_defined(&self.spearman_supported)
    }

    /// Mean ‖G_opt − G‖₁ over the preferences of kind `kind`, averaged over seeds (known
    /// front and at least one such preference only).
    pub fn mean_optimal_distance_where(&self, kind: PreferenceKind) -> Option<f64> {
        let per_seed: Option<Vec<f64>> = self
            .seeds
            .iter()
            .map(|s| {
                let d = s.optimal_distance.as_ref()?;
                mean_where(d, |i| self.kinds[i] == kind)
            })
            .collect();
        per_seed
            .filter(|v| !v.is_empty())
            .map(|v| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// The end preferences' distance to the optimum, averaged over objectives.
    pub fn mean_end_distance(&self) -> Option<f64> {
        self.end_distance.as_deref().and_then(mean_of_defined)
    }

    /// Per preference, the return vector averaged over seeds.
    pub fn mean_returns(&self) -> Vec<Vec<f64>> {
        let n_seeds = self.seeds.len() as f64;
        let mut out = vec![
            vec![
                0.0;
                self.setup
                    .objective_names
                    .len()
                    .max(self.seeds[0].returns[0].len())
            ];
            self.setup.prefs.len()
        ];
        for s in &self.seeds {
            for (o, r) in out.iter_mut().zip(&s.returns) {
                for (ok, rk) in o.iter_mut().zip(r) {
                    *ok += rk / n_seeds;
                }
            }
        }
        out
    }

    /// The Markdown summary.
    pub fn to_markdown(&self) -> String {
        let s = &self.setup;
        let mut md = format!(
            "# Evaluation: {} on {}\n\n{} preferences ({}), {} seed(s). HV reference [{}].\n\n",
            s.agent,
            s.env_id,
            s.prefs.len(),
            self.kind_counts
                .iter()
                .map(|(k, v)| format!("{v} {k}"))
                .collect::<Vec<_>>()
                .join(", "),
            self.seeds.len(),
            s.hv_reference
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(", "),
        );
        let mut t = diffmorl_core::markdown::Table::new(["metric", "mean ± s.e."]);
        t.row(["HV ↑".to_string(), self.hv.display()]);
        t.row(["SP ↓".to_string(), self.sp.display()]);
        if let (Some(eum), Some(n)) = (&self.eum, self.eum_weights) {
            t.row([
                format!("EUM ↑ (weights: the {n} evaluated preferences)"),
                eum.display(),
            ]);
        }
        if let Some(c) = &self.cardinality {
            t.row([
                "cardinality (distinct non-dominated returns) ↑".to_string(),
                format!("{:.2} ± {:.2}", c.mean, c.se),
            ]);
        }
        match (&self.igd, self.igd_reference) {
            (Some(igd), Some(r)) => {
                t.row([
                    format!("IGD ↓ (reference: {})", r.describe()),
                    igd.display(),
                ]);
            }
            _ if self.eum.is_some() => {
                t.row(["IGD ↓", "n/a (no reference front)"]);
            }
            _ => {}
        }
        let three = |m: &MeanSe| format!("{:.3} ± {:.3}", m.mean, m.se);
        for (utility, mul, reference) in [
            (&self.utility, &self.mul, self.utility_reference),
            (
                &self.utility_complete,
                &self.mul_complete,
                self.utility_complete_reference,
            ),
        ] {
            let Some(r) = reference else { continue };
            let vs = r.short();
            if let Some(u) = utility {
                t.row([format!("mean U ↑ (vs {vs})"), three(&u.mean)]);
                t.row([
                    format!("U at the worst 10 % of preferences (p10) ↑ (vs {vs})"),
                    three(&u.p10),
                ]);
                t.row([format!("min U ↑ (vs {vs})"), three(&u.min)]);
                t.row([
                    format!("share of preferences with U < 0.9 ↓ (vs {vs})"),
                    three(&u.share_below_0_9),
                ]);
                t.row([
                    format!("share of preferences with U < 0.5 ↓ (vs {vs})"),
                    three(&u.share_below_0_5),
                ]);
            }
            if let Some(m) = mul {
                t.row([
                    format!(
                        "MUL ↓ (vs {vs}; weights: the {} evaluated preferences)",
                        s.prefs.len()
                    ),
                    m.display(),
                ]);
            }
        }
        match &self.rm_interpolation {
            Some(rm) => {
                t.row(["RM (lacking region) ↓".to_string(), rm.display()]);
            }
            None if s.rm_reference_name.is_some() => {
                t.row([
                    "RM (lacking region) ↓",
                    "n/a (no preference in a lacking region)",
                ]);
            }
            None => {}
        }
        if let Some(rm) = &self.rm_all {
            t.row(["RM (all) ↓".to_string(), rm.display()]);
        }
        t.row([
            "HV of the dataset".to_string(),
            format!("{:.4e}", self.hv_dataset),
        ]);
        if let Some(h) = self.hv_optimal {
            t.row(["HV of the optimal front".to_string(), format!("{h:.4e}")]);
            t.row([
                "HV / optimal".to_string(),
                format!("{:.4}", self.hv.mean / h),
            ]);
        }
        if let Some(d) = &self.mean_optimal_distance {
            t.row(["mean ‖G_opt − G‖₁".to_string(), d.display()]);
        }
        let names = &s.objective_names;
        let name = |i: usize| names.get(i).cloned().unwrap_or_else(|| format!("{i}"));
        let mean_se =
            |m: &Option<MeanSe>| m.map_or("n/a".into(), |m| format!("{:.3} ± {:.3}", m.mean, m.se));
        for (i, rho) in self.spearman.iter().enumerate() {
            t.row([
                format!("Spearman(ω{i}, G{i}) ({}) ↑", name(i)),
                mean_se(rho),
            ]);
        }
        for (i, rho) in self.spearman_supported.iter().enumerate() {
            t.row([
                format!(
                    "Spearman(ω{i}, G{i}) inside the data's ω range ({}) ↑",
                    name(i)
                ),
                mean_se(rho),
            ]);
        }
        for (i, d) in self.end_distance.iter().flatten().enumerate() {
            t.row([format!("end ω = e{i}: ‖G − G_opt‖₂ / span ↓"), mean_se(d)]);
        }
        md += &t.render();
        if let Some(name) = &s.rm_reference_name {
            md += &format!("\nRM reference: `{name}`.\n");
        }
        md += &self.utility_note();
        md
    }

    /// The paragraph under the summary table saying what U and MUL were computed against,
    /// and how many preferences had U undefined; empty without them.
    fn utility_note(&self) -> String {
        let references: Vec<String> = [self.utility_reference, self.utility_complete_reference]
            .into_iter()
            .flatten()
            .map(|r| format!("{} in the rows \"vs {}\"", r.describe(), r.short()))
            .collect();
        if references.is_empty() {
            return String::new();
        }
        let mut note = format!(
            "\nU(ω) = ω·(G(ω) − z) / max_{{p ∈ F}} ω·(p − z), with z the HV reference and F \
             {}; its statistics are per seed over the preferences, then mean ± s.e. over \
             seeds. MUL (morl-baselines' maximum utility loss) is against the same F.",
            references.join(", ")
        );
        let undefined = self
            .seeds
            .iter()
            .flat_map(|s| [&s.utility, &s.utility_complete])
            .flatten()
            .flatten()
            .filter(|u| u.is_none())
            .count();
        if undefined > 0 {
            note += &format!(
                " U is undefined (no point of F above z in the direction ω) and left out for \
                 {undefined} (seed, preference, front) combinations."
            );
        }
        note + "\n"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_core::LackingRegion;

    fn setup(prefs: Vec<Vec<f64>>) -> EvalSetup {
        EvalSetup {
            env_id: "toy".into(),
            agent: "test".into(),
            objective_names: vec!["a".into(), "b".into()],
            region: PreferenceRegion {
                pref_min: vec![0.25, 0.25],
                pref_max: vec![0.75, 0.75],
                lacking: LackingRegion::new(vec![vec![0.5, 0.5]], vec![0.05], 2).unwrap(),
            },
            prefs,
            hv_reference: vec![0.0, 0.0],
            rm_reference_name: Some("ref".into()),
            rm_reference_prefs: vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]],
            rm_reference_returns: vec![vec![0.0, 4.0], vec![3.0, 3.0], vec![4.0, 0.0]],
            optimal: Some(vec![vec![0.0, 4.0], vec![3.0, 3.0], vec![4.0, 0.0]]),
            dataset_front: vec![vec![1.0, 1.0]],
            rm_reference_front: None,
            settings: serde_json::json!({}),
            train_steps: None,
        }
    }

    #[test]
    fn report_by_hand() {
        let prefs = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
        let r1 = vec![vec![0.0, 4.0], vec![2.0, 2.0], vec![4.0, 0.0]];
        let r2 = vec![vec![0.0, 4.0], vec![3.0, 3.0], vec![4.0, 0.0]];
        let rep = build_report(setup(prefs), vec![(0, r1), (1, r2)]).unwrap();
        assert_eq!(
            rep.kinds,
            vec![
                PreferenceKind::Extrapolation,
                PreferenceKind::Interpolation,
                PreferenceKind::Extrapolation
            ]
        );
        // Seed 0: HV of (0,4),(2,2),(4,0) = 2·4 − ... staircase: 2·2 + 2·0 + ... = 4 + 0 (x in [2,4] has height 0)
        // exactly: boxes [0,0]×[0,4] (area 0), [0,2]×[0,2] (4), [0,4]×[0,0] (0) → 4.
        assert!((rep.seeds[0].hv - 4.0).abs() < 1e-12);
        assert!((rep.seeds[1].hv - 9.0).abs() < 1e-12);
        assert!((rep.hv.mean - 6.5).abs() < 1e-12);
        assert!(
            (rep.hv.se - 2.5).abs() < 1e-12,
            "se = std/√n = 3.5355/1.4142"
        );
        // RM: seed 0 misses (3,3) by 2 at ω = (0.5, 0.5), the lacking-region preference.
        assert_eq!(rep.seeds[0].rm_interpolation, Some(2.0));
        assert!((rep.seeds[0].rm_all.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(rep.seeds[1].rm_all, Some(0.0));
        assert_eq!(rep.hv_optimal, Some(9.0));
        assert!((rep.mean_optimal_distance.unwrap().mean - 1.0 / 3.0).abs() < 1e-12);
        // Only ω = (0.5, 0.5) is in the lacking region: seed 0 misses (3,3) by 2, seed 1 by 0.
        assert_eq!(
            rep.mean_optimal_distance_where(PreferenceKind::Interpolation),
            Some(1.0)
        );
        assert_eq!(
            rep.mean_optimal_distance_where(PreferenceKind::Extrapolation),
            Some(0.0)
        );
        assert_eq!(rep.kind_counts["interpolation"], 1);
        let md = rep.to_markdown();
        assert!(md.contains("HV / optimal"), "{md}");
        assert_eq!(rep.mean_returns()[1], vec![2.5, 2.5]);
        // Both seeds' returns rise with ω0 and fall with ω1 (objective 1 rises with ω1).
        assert_eq!(rep.seeds[0].spearman, vec![Some(1.0), Some(1.0)]);
        assert_eq!(rep.mean_spearman(), Some(1.0));
        // The end preferences are on the optimum in both seeds.
        assert_eq!(rep.mean_end_distance(), Some(0.0));
        assert!(md.contains("Spearman(ω0, G0)"), "{md}");
        // A planner that ignores ω: constant returns → ρ = 0, ends a fraction of the span off.
        let flat = vec![vec![2.0, 2.0]; 3];
        let rep = build_report(
            setup(vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]]),
            vec![(0, flat)],
        )
        .unwrap();
        assert_eq!(rep.mean_spearman(), Some(0.0));
        // (0,4) vs (2,2): √8 over the span diagonal √32 = 0.5.
        assert!((rep.mean_end_distance().unwrap() - 0.5).abs() < 1e-12);
        // An old results file (no following fields) is rescored when read back.
        let mut json = serde_json::to_value(&rep).unwrap();
        json.as_object_mut().unwrap().remove("spearman");
        json["seeds"][0].as_object_mut().unwrap().remove("spearman");
        let mut back: EvalReport = serde_json::from_value(json).unwrap();
        assert!(back.spearman.is_empty());
        back.score_preference_following().unwrap();
        assert_eq!(back.mean_spearman(), Some(0.0));
    }

    #[test]
    fn spearman_inside_the_data_range_ignores_the_extrapolated_preferences() {
        // The data covers ω0 ∈ [0.25, 0.75]: five grid points inside, two on each side.
        let prefs: Vec<Vec<f64>> = [0.0, 0.1, 0.3, 0.4, 0.5, 0.6, 0.7, 0.9, 1.0]
            .iter()
            .map(|&w| vec![w, 1.0 - w])
            .collect();
        // Follows ω inside the range; outside it returns what it does at the far end of the
        // range's other side, so over the whole grid the order is broken.
        let returns: Vec<Vec<f64>> = prefs
            .iter()
            .map(|p| {
                let w = if (0.25..=0.75).contains(&p[0]) {
                    p[0]
                } else {
                    1.0 - p[0]
                };
                vec![w, 1.0 - w]
            })
            .collect();
        let without_front = |prefs: Vec<Vec<f64>>| EvalSetup {
            optimal: None,
            ..setup(prefs)
        };
        let rep = build_report(without_front(prefs), vec![(0, returns)]).unwrap();
        assert_eq!(
            rep.kinds
                .iter()
                .filter(|k| **k == PreferenceKind::Extrapolation)
                .count(),
            4
        );
        assert_eq!(rep.seeds[0].spearman_supported, vec![Some(1.0), Some(1.0)]);
        assert_eq!(rep.mean_spearman_supported(), Some(1.0));
        assert!(rep.mean_spearman().unwrap() < 0.5, "{:?}", rep.spearman);
        assert!(rep
            .to_markdown()
            .contains("Spearman(ω0, G0) inside the data's ω range (a) ↑ | 1.000 ± 0.000"));
        // Fewer than two preferences inside the range: undefined, not an error.
        let two_outside = vec![vec![0.0, 1.0], vec![1.0, 0.0]];
        let rep = build_report(without_front(two_outside.clone()), vec![(0, two_outside)]).unwrap();
        assert_eq!(rep.mean_spearman_supported(), None);
    }

    #[test]
    fn eum_cardinality_and_igd_by_hand() {
        let prefs = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
        let r0 = vec![vec![0.0, 4.0], vec![2.0, 2.0], vec![4.0, 0.0]];
        let r1 = vec![vec![0.0, 4.0], vec![3.0, 3.0], vec![4.0, 0.0]];
        let rep = build_report(setup(prefs.clone()), vec![(0, r0.clone()), (1, r1)]).unwrap();
        // Seed 0: best utility 4 at ω = (0, 1) and (1, 0), 2 at (0.5, 0.5): 10/3. Seed 1:
        // 4, 3, 4: 11/3.
        assert!((rep.seeds[0].eum.unwrap() - 10.0 / 3.0).abs() < 1e-12);
        assert!((rep.seeds[1].eum.unwrap() - 11.0 / 3.0).abs() < 1e-12);
        assert!((rep.eum.unwrap().mean - 3.5).abs() < 1e-12);
        assert_eq!(rep.eum_weights, Some(3));
        assert_eq!(rep.seeds[0].cardinality, Some(3));
        assert_eq!(rep.cardinality.unwrap().mean, 3.0);
        // Against the exact front (0,4), (3,3), (4,0): seed 0 misses (3,3) by √2.
        assert_eq!(rep.igd_reference, Some(IgdReference::OptimalFront));
        assert!((rep.seeds[0].igd.unwrap() - 2f64.sqrt() / 3.0).abs() < 1e-12);
        assert_eq!(rep.seeds[1].igd, Some(0.0));
        assert!((rep.igd.unwrap().mean - 2f64.sqrt() / 6.0).abs() < 1e-12);
        let md = rep.to_markdown();
        assert!(
            md.contains("EUM ↑ (weights: the 3 evaluated preferences) | 3.5000e0")
                && md.contains("IGD ↓ (reference: the exact optimal front")
                && md.contains("cardinality (distinct non-dominated returns) ↑ | 3.00 ± 0.00")
                && md.contains("HV reference [0, 0]"),
            "{md}"
        );
        // Without a known front the training data's front is the reference: (1, 1) is √2
        // from (2, 2). Dominated returns do not count: (0.9, 0.9) would be nearer.
        let mut four = prefs.clone();
        four.push(vec![0.25, 0.75]);
        let no_front = EvalSetup {
            optimal: None,
            ..setup(four)
        };
        let mut with_dominated = r0.clone();
        with_dominated.push(vec![0.9, 0.9]);
        let rep = build_report(no_front.clone(), vec![(0, with_dominated)]).unwrap();
        assert_eq!(rep.igd_reference, Some(IgdReference::DatasetFront));
        assert!((rep.igd.unwrap().mean - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(rep.seeds[0].cardinality, Some(3));
        // Neither: no IGD, said so.
        let neither = EvalSetup {
            dataset_front: Vec::new(),
            ..no_front
        };
        let rep = build_report(
            EvalSetup {
                prefs: prefs.clone(),
                ..neither
            },
            vec![(0, r0)],
        )
        .unwrap();
        assert_eq!(
            (rep.igd, rep.igd_reference, rep.seeds[0].igd),
            (None, None, None)
        );
        assert!(rep.eum.is_some());
        assert!(rep
            .to_markdown()
            .contains("| IGD ↓ | n/a (no reference front) |"));
        // A results file from before these indicators (and train_steps) loads, and gets them
        // back from its returns.
        let full = build_report(
            setup(prefs),
            vec![(0, vec![vec![0.0, 4.0], vec![2.0, 2.0], vec![4.0, 0.0]])],
        )
        .unwrap();
        let mut json = serde_json::to_value(&full).unwrap();
        for k in [
            "eum",
            "eum_weights",
            "cardinality",
            "igd",
            "igd_reference",
            "utility",
            "mul",
            "utility_reference",
            "utility_complete",
            "mul_complete",
            "utility_complete_reference",
        ] {
            json.as_object_mut().unwrap().remove(k).unwrap();
        }
        for k in [
            "eum",
            "cardinality",
            "igd",
            "utility",
            "utility_summary",
            "mul",
            "utility_complete",
            "utility_complete_summary",
            "mul_complete",
        ] {
            json["seeds"][0].as_object_mut().unwrap().remove(k).unwrap();
        }
        for k in ["train_steps", "rm_reference_front"] {
            json["setup"].as_object_mut().unwrap().remove(k).unwrap();
        }
        let mut old: EvalReport = serde_json::from_value(json).unwrap();
        assert_eq!(
            (old.eum, old.igd, old.seeds[0].cardinality),
            (None, None, None)
        );
        assert_eq!(
            (old.utility, old.mul, &old.seeds[0].utility),
            (None, None, &None)
        );
        old.score_indicators().unwrap();
        // Everything comes back from the returns but the utility against the complete
        // data, whose front the old file does not hold.
        let mut expected = full.clone();
        expected.setup.rm_reference_front = None;
        expected.utility_complete = None;
        expected.mul_complete = None;
        expected.utility_complete_reference = None;
        for s in &mut expected.seeds {
            (
                s.utility_complete,
                s.utility_complete_summary,
                s.mul_complete,
            ) = (None, None, None);
        }
        assert!(full.utility_complete.is_some() && old.utility.is_some());
        assert_eq!(
            serde_json::to_value(&old).unwrap(),
            serde_json::to_value(&expected).unwrap()
        );
        // A file that holds the complete data's front gets that too.
        let mut json = serde_json::to_value(&full).unwrap();
        for k in [
            "utility_complete",
            "mul_complete",
            "utility_complete_reference",
        ] {
            json.as_object_mut().unwrap().remove(k).unwrap();
        }
        let mut with_front: EvalReport = serde_json::from_value(json).unwrap();
        assert!(with_front.setup.rm_reference_prefs.is_empty());
        with_front.score_indicators().unwrap();
        assert_eq!(
            serde_json::to_value(&with_front).unwrap(),
            serde_json::to_value(&full).unwrap()
        );
    }

    #[test]
    fn utility_and_mul_by_hand() {
        let prefs = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
        let r0 = vec![vec![0.0, 4.0], vec![2.0, 2.0], vec![4.0, 0.0]];
        let r1 = vec![vec![0.0, 4.0], vec![3.0, 3.0], vec![4.0, 0.0]];
        let rep = build_report(setup(prefs.clone()), vec![(0, r0.clone()), (1, r1)]).unwrap();
        // The complete data's front is recorded: its three returns are all non-dominated.
        assert_eq!(
            rep.setup.rm_reference_front.as_deref(),
            Some(&rep.setup.rm_reference_returns[..])
        );
        // Against the training data's front, the single point (1, 1): the best for every ω
        // is 1, so U is the scalarised return itself: 4, 2, 4 (seed 0) and 4, 3, 4.
        assert_eq!(rep.utility_reference, Some(UtilityReference::DatasetFront));
        assert_eq!(
            rep.seeds[0].utility,
            Some(vec![Some(4.0), Some(2.0), Some(4.0)])
        );
        let u0 = rep.seeds[0].utility_summary.unwrap();
        assert!((u0.mean - 10.0 / 3.0).abs() < 1e-12);
        // np.percentile([2, 4, 4], 10): index 0.2 → 2 + 0.2 · 2.
        assert!((u0.p10 - 2.4).abs() < 1e-12);
        assert_eq!(
            (u0.min, u0.share_below_0_9, u0.share_below_0_5),
            (2.0, 0.0, 0.0)
        );
        // MUL: the data's best (1 for every ω) minus the returns' best (4, 2, 4): −1 at most.
        assert_eq!(rep.seeds[0].mul, Some(-1.0));
        // Against the complete data's front (0, 4), (3, 3), (4, 0): seed 0 reaches 1, 2/3, 1.
        assert_eq!(
            rep.utility_complete_reference,
            Some(UtilityReference::CompleteDatasetFront)
        );
        let c0 = rep.seeds[0].utility_complete.clone().unwrap();
        assert_eq!((c0[0], c0[2]), (Some(1.0), Some(1.0)));
        assert!((c0[1].unwrap() - 2.0 / 3.0).abs() < 1e-15);
        let s0 = rep.seeds[0].utility_complete_summary.unwrap();
        assert!((s0.p10 - (2.0 / 3.0 + 0.2 / 3.0)).abs() < 1e-12);
        assert_eq!((s0.share_below_0_9, s0.share_below_0_5), (1.0 / 3.0, 0.0));
        assert_eq!(rep.seeds[0].mul_complete, Some(1.0));
        // Seed 1 is the complete front itself: U = 1 everywhere, nothing lost.
        let s1 = rep.seeds[1].utility_complete_summary.unwrap();
        assert_eq!((s1.mean, s1.p10, s1.min), (1.0, 1.0, 1.0));
        assert_eq!(rep.seeds[1].mul_complete, Some(0.0));
        // Over the two seeds.
        let c = rep.utility_complete.unwrap();
        assert!((c.mean.mean - (8.0 / 9.0 + 1.0) / 2.0).abs() < 1e-12);
        assert_eq!(c.min.n, 2);
        assert!((c.min.mean - 5.0 / 6.0).abs() < 1e-12);
        assert!((c.share_below_0_9.mean - 1.0 / 6.0).abs() < 1e-12);
        assert_eq!(rep.mul_complete.unwrap().mean, 0.5);
        // Seed 1 against the data's (1, 1): 1 minus 4, 3, 4 → −2; with seed 0's −1, −1.5.
        assert_eq!(rep.seeds[1].mul, Some(-2.0));
        assert_eq!(rep.mul.unwrap().mean, -1.5);
        let md = rep.to_markdown();
        for row in [
            "| mean U ↑ (vs training data's front) | 3.500 ± 0.167 |",
            "| U at the worst 10 % of preferences (p10) ↑ (vs complete data's front) |",
            "| share of preferences with U < 0.9 ↓ (vs complete data's front) | 0.167 ± 0.167 |",
            "| MUL ↓ (vs complete data's front; weights: the 3 evaluated preferences) | 5.0000e-1 ± 5.00e-1 |",
            "F the training data's non-dominated returns in the rows \"vs training data's \
             front\", the complete dataset's non-dominated returns (the RM reference) in the \
             rows \"vs complete data's front\";",
        ] {
            assert!(md.contains(row), "{row} not in\n{md}");
        }
        assert!(!md.contains("undefined"), "{md}");
        // The HV reference point is the z of U: with z = (−1, −1) the seed-0 return (2, 2)
        // at ω = (0.5, 0.5) scores (3) / (2) against the data's (1, 1).
        let shifted = EvalSetup {
            hv_reference: vec![-1.0, -1.0],
            ..setup(prefs.clone())
        };
        let rep = build_report(shifted, vec![(0, r0.clone())]).unwrap();
        assert_eq!(rep.seeds[0].utility.as_ref().unwrap()[1], Some(1.5));
        // MUL does not depend on z.
        assert_eq!(rep.seeds[0].mul, Some(-1.0));
        // Where the data's front is not above z for some ω, U is undefined there, left out
        // of the summary, and the summary says so.
        let below = EvalSetup {
            dataset_front: vec![vec![1.0, -1.0]],
            rm_reference_returns: Vec::new(),
            rm_reference_prefs: Vec::new(),
            rm_reference_name: None,
            ..setup(prefs.clone())
        };
        let rep = build_report(below, vec![(0, r0)]).unwrap();
        // ω = (0, 1): the best of (1, −1) is −1; ω = (0.5, 0.5): 0; ω = (1, 0): 1.
        assert_eq!(rep.seeds[0].utility, Some(vec![None, None, Some(4.0)]));
        let u = rep.seeds[0].utility_summary.unwrap();
        assert_eq!((u.defined, u.undefined, u.mean), (1, 2, 4.0));
        assert_eq!(rep.utility_complete_reference, None);
        assert!(rep
            .to_markdown()
            .contains("left out for 2 (seed, preference, front) combinations"));
        // MUL is defined anyway: losses −1 − 4, 0 − 2, 1 − 4.
        assert_eq!(rep.seeds[0].mul, Some(-2.0));
        // No data front recorded: no utility, no MUL, no reference named.
        let none = EvalSetup {
            dataset_front: Vec::new(),
            ..setup(prefs)
        };
        let rep = build_report(none, vec![(0, vec![vec![1.0, 1.0]; 3])]).unwrap();
        assert_eq!(
            (
                rep.utility,
                rep.mul,
                rep.utility_reference,
                &rep.seeds[0].utility
            ),
            (None, None, None, &None)
        );
        assert!(rep.utility_complete.is_some());
    }

    #[test]
    fn mean_se() {
        let m = MeanSe::of(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(m.mean, 2.0);
        assert!((m.se - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(MeanSe::of(&[5.0]).unwrap().se, 0.0);
        assert!(MeanSe::of(&[]).is_none());
    }
}
