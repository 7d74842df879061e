//! The interface every trainable method implements, and the handle ([`Algorithm`]) by
//! which the command line, the experiment runner, the demo and the report name one.
//!
//! A method is one type implementing [`Method`]: its `--algo` name, its label in the
//! tables, how its configuration resolves, how it trains into a run directory and how a
//! run directory opens as an [`Agent`]. The methods are listed once, in
//! [`crate::methods::REGISTRY`]; nothing else matches on the method, so adding one is its
//! own file plus one registry line (the checklist is in `ARCHITECTURE.md`).

use std::fmt;
use std::hash::{Hash, Hasher};
use std::path::Path;

use diffmorl_core::config::RunConfig;
use diffmorl_data::TrainingData;
use diffmorl_eval::Agent;
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use tch::Device;

use crate::runs::{ConfigChoice, SamplingOverrides};
use crate::ExperimentError;

/// What a method is asked to train: the configuration as chosen (preset, config file,
/// overrides), the data and the run directory. [`Method::train`] resolves the choice and
/// hands the crate's `train` the same request with the resolved configuration
/// ([`diffmorl_train::TrainRequest::with_config`]).
pub type TrainRequest<'a> = diffmorl_train::TrainRequest<'a, ConfigChoice>;

/// A run directory opened for evaluation by its method.
pub struct OpenedRun {
    /// The policy or planner.
    pub agent: Box<dyn Agent>,
    /// Its training data's description (task, lacking region, behaviour front).
    pub data: TrainingData,
    /// The sampler settings in use, recorded with the results (`null` for methods
    /// without a sampler).
    pub sampling: serde_json::Value,
}

/// A method this toolkit trains and evaluates.
pub trait Method: Send + Sync + 'static {
    /// The `--algo` name, also the `algo` its checkpoints record.
    fn name(&self) -> &'static str;

    /// The name of the paper's tables (`BC(P)`, `DiffMORL`, …).
    fn label(&self) -> &'static str;

    /// The resolved configuration as JSON (what the run's `config.json` will hold); the
    /// experiment runner compares it with a finished cell's to tell whether it changed.
    fn resolve_config(&self, choice: &ConfigChoice) -> Result<serde_json::Value, ExperimentError>;

    /// The memory training the configuration takes on a task of `task`'s dimensions
    /// ([`RunConfig::footprint`]); training refuses it when it cannot fit.
    fn footprint(
        &self,
        choice: &ConfigChoice,
        task: &diffmorl_core::memory::TaskShape,
    ) -> Result<diffmorl_core::memory::Footprint, ExperimentError>;

    /// Trains into `request.run_dir`, reporting progress.
    fn train(
        &self,
        request: &TrainRequest<'_>,
        on_progress: &mut dyn FnMut(&TrainProgress),
    ) -> Result<TrainOutcome, ExperimentError>;

    /// The configuration keys that only the sampler reads, at planning time (none by
    /// default). Each must be a key of [`SamplingOverrides`] and of the sampling settings
    /// an evaluation records. A finished experiment cell whose configuration differs from
    /// the file's only in these is re-evaluated from its checkpoint, not retrained.
    fn sampling_keys(&self) -> &'static [&'static str] {
        &[]
    }

    /// Opens a run directory (or checkpoint file) this method wrote. `sampling` replaces
    /// sampler settings; methods without a sampler refuse a non-empty one (see
    /// [`refuse_sampling`]).
    fn load(
        &self,
        run: &Path,
        device: Device,
        sampling: &SamplingOverrides,
    ) -> Result<OpenedRun, ExperimentError>;
}

/// Resolves configuration type `C` from a preset (or file) and overrides: the same three
/// steps for every method.
pub fn resolve<C: RunConfig>(choice: &ConfigChoice) -> Result<C, ExperimentError>
where
    ExperimentError: From<C::Error>,
{
    let base = match &choice.file {
        Some(f) => C::from_file(f)?,
        None => C::preset(choice.preset.as_deref().unwrap_or("cpu"))?,
    };
    Ok(base.with_overrides(&choice.overrides)?)
}

/// [`resolve`], as the JSON that [`Method::resolve_config`] returns.
pub fn resolve_json<C: RunConfig>(
    choice: &ConfigChoice,
) -> Result<serde_json::Value, ExperimentError>
where
    ExperimentError: From<C::Error>,
{
    Ok(serde_json::to_value(resolve::<C>(choice)?).expect("plain data"))
}

/// The error of a method without a sampler that was given sampler settings.
pub fn refuse_sampling(
    method: &dyn Method,
    run: &Path,
    sampling: &SamplingOverrides,
) -> Result<(), ExperimentError> {
    if *sampling == SamplingOverrides::default() {
        return Ok(());
    }
    Err(ExperimentError::NoSampler {
        run: run.to_path_buf(),
        algo: method.name().to_string(),
    })
}

/// A registered method, by handle: compares, hashes and serialises as its `--algo` name
/// (the strings experiment files and `cell.json` hold).
#[derive(Clone, Copy)]
pub struct Algorithm(&'static dyn Method);

impl Algorithm {
    /// Every registered method, in the order of the paper's tables (baselines, then
    /// DiffMORL).
    pub fn all() -> impl Iterator<Item = Algorithm> {
        crate::methods::REGISTRY.iter().map(|m| Algorithm(*m))
    }

    /// The `--algo` names of every registered method.
    pub fn names() -> Vec<&'static str> {
        Self::all().map(Algorithm::algo).collect()
    }

    /// The method called `name`, or an error listing the valid names.
    pub fn parse(name: &str) -> Result<Self, ExperimentError> {
        Self::all()
            .find(|a| a.algo() == name)
            .ok_or_else(|| ExperimentError::UnknownAlgorithm {
                name: name.to_string(),
                known: Self::names().join(", "),
            })
    }

    /// The `--algo` name (also the `algo` of its checkpoints).
    pub fn algo(self) -> &'static str {
        self.0.name()
    }

    /// The name of the paper's tables.
    pub fn label(self) -> &'static str {
        self.0.label()
    }

    /// The method itself.
    pub fn method(self) -> &'static dyn Method {
        self.0
    }

    /// Every configuration key with its value under the `cpu` and `paper` presets, each
    /// with `overrides` applied (`--set` syntax; a variant chosen there, such as
    /// `network.kind=dit`, shows its own keys), sorted by key (nested tables as dotted
    /// keys, e.g. `augmentation.kind`): what `diffmorl methods --keys` prints.
    pub fn config_keys(self, overrides: &[String]) -> Result<Vec<ConfigKey>, ExperimentError> {
        let preset = |name: &str| {
            self.0.resolve_config(&ConfigChoice {
                preset: Some(name.to_string()),
                file: None,
                overrides: overrides.to_vec(),
            })
        };
        let (cpu, paper) = (flatten(&preset("cpu")?), flatten(&preset("paper")?));
        // A key only one preset has (an optional table set in one of them) is listed too.
        let mut keys: Vec<String> = cpu.iter().chain(&paper).map(|(k, _)| k.clone()).collect();
        keys.sort();
        keys.dedup();
        let value = |list: &[(String, String)], key: &str| {
            list.iter()
                .find(|(k, _)| k == key)
                .map_or_else(|| UNSET.to_string(), |(_, v)| v.clone())
        };
        Ok(keys
            .into_iter()
            .map(|key| ConfigKey {
                cpu: value(&cpu, &key),
                paper: value(&paper, &key),
                key,
            })
            .collect())
    }
}

/// The value of a key that a preset leaves out of its configuration.
pub const UNSET: &str = "(unset)";

/// One configuration key of a method and its value in each preset ([`Algorithm::config_keys`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigKey {
    /// The key as `--set` takes it (`learning_rate`, `augmentation.kind`).
    pub key: String,
    /// Its value under `--preset cpu`, as `--set` takes it ([`UNSET`] where the preset
    /// leaves the key out, which means the behaviour of configurations written before it).
    pub cpu: String,
    /// Its value under `--preset paper`.
    pub paper: String,
}

/// The keys as a Markdown table, `key | cpu | paper`, the rows where the presets differ
/// marked in the last column.
pub fn config_key_table(keys: &[ConfigKey]) -> String {
    let mut out = String::from("| key | `cpu` preset | `paper` preset |\n|---|---|---|\n");
    let cell = |v: &str| {
        if v == UNSET {
            v.to_string()
        } else {
            format!("`{v}`")
        }
    };
    for k in keys {
        let mark = if k.cpu == k.paper { "" } else { " ◆" };
        out.push_str(&format!(
            "| `{}` | {} | {}{mark} |\n",
            k.key,
            cell(&k.cpu),
            cell(&k.paper)
        ));
    }
    out
}

/// `(dotted key, value)` for every leaf of a resolved configuration, sorted; arrays
/// are values (`[1, 2, 4]`), strings unquoted, `null` as `null`.
fn flatten(value: &serde_json::Value) -> Vec<(String, String)> {
    diffmorl_core::config::json_leaves(value)
        .into_iter()
        .map(|(key, v)| match v {
            serde_json::Value::String(s) => (key, s.clone()),
            other => (key, other.to_string().replace(',', ", ")),
        })
        .collect()
}

impl PartialEq for Algorithm {
    fn eq(&self, other: &Self) -> bool {
        self.algo() == other.algo()
    }
}

impl Eq for Algorithm {}

impl Hash for Algorithm {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.algo().hash(state);
    }
}

impl fmt::Debug for Algorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Algorithm({})", self.algo())
    }
}

impl Serialize for Algorithm {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.algo())
    }
}

impl<'de> Deserialize<'de> for Algorithm {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Algorithm::parse(&name).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_registered_method_has_a_unique_name_and_label_and_round_trips() {
        let names = Algorithm::names();
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(
            unique.len(),
            names.len(),
            "duplicate --algo names: {names:?}"
        );
        let labels: std::collections::HashSet<_> = Algorithm::all().map(|a| a.label()).collect();
        assert_eq!(labels.len(), names.len());
        for a in Algorithm::all() {
            let json = serde_json::to_string(&a).unwrap();
            assert_eq!(json, format!("\"{}\"", a.algo()));
            let back: Algorithm = serde_json::from_str(&json).unwrap();
            assert_eq!(back, a);
            assert_eq!(Algorithm::parse(a.algo()).unwrap(), a);
        }
    }

    #[test]
    fn an_unknown_name_is_refused_with_the_valid_ones() {
        let e = Algorithm::parse("ppo").unwrap_err().to_string();
        assert!(e.contains("unknown algorithm 'ppo'"), "{e}");
        for n in Algorithm::names() {
            assert!(e.contains(n), "{e} lacks {n}");
        }
        let e = serde_json::from_str::<Algorithm>("\"ppo\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown algorithm 'ppo'"), "{e}");
    }

    #[test]
    fn the_table_order_is_the_papers() {
        // The paper's columns keep its order among the registry's names (a new method may
        // stand anywhere), and every name is one method's.
        let names = Algorithm::names();
        let paper = ["modt", "morvs", "bc", "cql", "moduli", "diffmorl"];
        let positions: Vec<usize> = paper
            .iter()
            .map(|p| names.iter().position(|n| n == p).expect(p))
            .collect();
        assert!(positions.windows(2).all(|w| w[0] < w[1]), "{names:?}");
        let mut unique = names.to_vec();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "{names:?}");
    }

    #[test]
    fn every_key_and_value_of_the_key_table_is_one_set_accepts() {
        let diffmorl = Algorithm::parse("diffmorl")
            .unwrap()
            .config_keys(&[])
            .unwrap();
        let lr = diffmorl.iter().find(|k| k.key == "learning_rate").unwrap();
        assert_eq!((lr.cpu.as_str(), lr.paper.as_str()), ("0.001", "0.0002"));
        assert!(diffmorl.iter().any(|k| k.key == "data.augmentation.kind"));
        // The U-Net is the default and is written only when set; a chosen DiT shows its keys.
        assert!(!diffmorl.iter().any(|k| k.key.starts_with("network.")));
        let dit = Algorithm::parse("diffmorl")
            .unwrap()
            .config_keys(&["network.kind=dit".into()])
            .unwrap();
        for key in ["network.kind", "network.d_model", "network.depth"] {
            assert!(dit.iter().any(|k| k.key == key), "{key}: {dit:?}");
        }
        let table = config_key_table(&diffmorl);
        assert!(
            table.contains("| `learning_rate` | `0.001` | `0.0002` ◆ |"),
            "{table}"
        );
        for algo in Algorithm::all() {
            let keys = algo.config_keys(&[]).unwrap();
            assert!(keys.len() > 3, "{algo:?}: {keys:?}");
            let choice = |overrides: Vec<String>| ConfigChoice {
                preset: Some("cpu".into()),
                file: None,
                overrides,
            };
            let cpu = algo.method().resolve_config(&choice(vec![])).unwrap();
            // Setting a key to the value the table prints leaves the configuration as it
            // was: the printed keys and values are ones `--set` takes.
            for k in keys.iter().filter(|k| k.cpu != UNSET) {
                let set = format!("{}={}", k.key, k.cpu);
                let resolved = algo.method().resolve_config(&choice(vec![set.clone()]));
                assert_eq!(resolved.unwrap(), cpu, "{algo:?}: --set {set}");
            }
        }
    }
}
