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

use std::collections::BTreeMap;

use diffmorl_core::{PreferenceKind, PreferenceRegion};
use diffmorl_metrics::{
    end_distances, hypervolume, multi_policy_metrics, non_dominated,
    return_mismatch_per_preference, sparsity_with_reference, spearman_per_objective,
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
    /// The training data's non-dominated returns (for plots).
    pub dataset_front: Vec<Vec<f64>>,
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
    setup: EvalSetup,
    runs: Vec<(u64, Vec<Vec<f64>>)>,
) -> Result<EvalReport, EvalError> {
    if runs.is_empty() {
        return Err(EvalError::Invalid("no evaluation runs".into()));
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

impl EvalReport {
    /// (Re)computes EUM, cardinality and IGD of every seed and their summary from the
    /// stored returns, preferences and fronts (see the [module](self) docs). Results files
    /// written before these indicators existed get them when read back through this.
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
        md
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
        for k in ["eum", "eum_weights", "cardinality", "igd", "igd_reference"] {
            json.as_object_mut().unwrap().remove(k).unwrap();
        }
        for k in ["eum", "cardinality", "igd"] {
            json["seeds"][0].as_object_mut().unwrap().remove(k).unwrap();
        }
        json["setup"]
            .as_object_mut()
            .unwrap()
            .remove("train_steps")
            .unwrap();
        let mut old: EvalReport = serde_json::from_value(json).unwrap();
        assert_eq!(
            (old.eum, old.igd, old.seeds[0].cardinality),
            (None, None, None)
        );
        old.score_indicators().unwrap();
        assert_eq!(
            serde_json::to_value(&old).unwrap(),
            serde_json::to_value(&full).unwrap()
        );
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
