//! Making (or finding) an experiment's datasets under `OUT/data`.

use super::*;

/// The prepared files of a dataset: what cells train on and, for an incomplete variant,
/// the complete data for Return Mismatch.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedData {
    /// Training data.
    pub train: PathBuf,
    /// Complete data (Return Mismatch reference), for incomplete variants.
    pub complete: Option<PathBuf>,
}

/// The specification recorded with dataset `name`'s prepared data (`out/data/<name>.json`),
/// if it has been prepared.
pub(super) fn recorded_spec(
    name: &str,
    out: &Path,
) -> Result<Option<serde_json::Value>, ExperimentError> {
    let record = out.join("data").join(format!("{name}.json"));
    match std::fs::read(&record) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| ExperimentError::file(&record, e)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ExperimentError::io(&record)(e)),
    }
}

/// The keys in which two dataset specifications differ, as `key: A then, B now` (nested
/// keys joined with dots); empty when they are the same.
pub(super) fn spec_differences(then: &serde_json::Value, now: &serde_json::Value) -> Vec<String> {
    diffmorl_core::config::json_differences(then, now)
}

/// Refuses dataset `spec` when `out/data` holds data made from another specification of
/// the same name (the cells trained on it answer that other question).
pub fn check_recorded_spec(spec: &DatasetSpec, out: &Path) -> Result<(), ExperimentError> {
    let Some(had) = recorded_spec(&spec.name, out)? else {
        return Ok(());
    };
    let now = serde_json::to_value(spec).expect("plain data");
    let differences = spec_differences(&had, &now);
    if differences.is_empty() {
        return Ok(());
    }
    let record = out.join("data").join(format!("{}.json", spec.name));
    Err(ExperimentError::DatasetChanged {
        dataset: spec.name.clone(),
        record,
        differences: differences.join("; "),
    })
}

/// Makes (or finds) the files of dataset `spec` under `out/data`. A dataset already there
/// is reused only if it was made from the same specification (`<name>.json` records it).
pub fn prepare_dataset(
    spec: &DatasetSpec,
    out: &Path,
    log: &(dyn Fn(&str) + Sync),
) -> Result<PreparedData, ExperimentError> {
    let dir = out.join("data");
    std::fs::create_dir_all(&dir).map_err(ExperimentError::io(&dir))?;
    let record = dir.join(format!("{}.json", spec.name));
    let want = serde_json::to_string_pretty(spec).expect("plain data");
    let complete_path = dir.join(format!("{}-complete.safetensors", spec.name));
    let train_path = dir.join(format!("{}.safetensors", spec.name));
    let prepared = PreparedData {
        train: train_path.clone(),
        complete: spec.incomplete.as_ref().map(|_| complete_path.clone()),
    };
    if record.exists() {
        check_recorded_spec(spec, out)?;
        if train_path.exists() && prepared.complete.as_ref().is_none_or(|p| p.exists()) {
            return Ok(prepared);
        }
    }
    let complete = match (&spec.source, same_source_data(spec, &dir)) {
        (_, Some((other, path))) => {
            log(&format!(
                "dataset {}: the same source as dataset {other}, so its data is reused ({})",
                spec.name,
                path.display()
            ));
            runs::load_dataset(&spec.env, &path)?
        }
        (DataSource::File { path }, None) => runs::load_dataset(&spec.env, path)?,
        (
            DataSource::Generate {
                quality,
                preferences,
                trajectories,
                seed,
                policies,
            },
            None,
        ) => generate(
            &spec.env,
            quality,
            preferences,
            *trajectories,
            *seed,
            policies,
            log,
        )?,
        (
            DataSource::Collect {
                trajectories,
                seed,
                noise,
                preferences,
            },
            None,
        ) => {
            let n = diffmorl_envs::make_env(&spec.env)?.spec().n_objectives;
            let kind = preferences.parse().map_err(|e: String| {
                ExperimentError::bad_value("preferences", format!("preferences: {e}"))
            })?;
            let sampler = PreferenceSampler::new(kind, PreferenceBounds::simplex(n))?;
            let policy = diffmorl_envs::behaviour_policy(&spec.env, *noise)?;
            log(&format!(
                "collecting {trajectories} trajectories of {} for dataset {}",
                spec.env, spec.name
            ));
            diffmorl_collect::collect(
                &diffmorl_collect::CollectConfig::new(&spec.env, *trajectories, *seed, sampler),
                policy.as_ref(),
                None,
                &|_| {},
            )?
        }
    };
    let write = |d: &Dataset, p: &Path| -> Result<(), ExperimentError> {
        Ok(diffmorl_data::save(d, p, OverwritePolicy::Replace)?)
    };
    match &spec.incomplete {
        Some(inc) => {
            let region = LackingRegion::new(
                inc.centres.clone(),
                inc.radii.clone(),
                complete.meta().n_objectives,
            )?;
            let kept = diffmorl_data::make_incomplete(&complete, &region)?;
            log(&format!(
                "dataset {}: {} of {} trajectories kept outside the lacking region",
                spec.name,
                kept.len(),
                complete.len()
            ));
            write(&complete, &complete_path)?;
            write(&kept, &train_path)?;
        }
        None => write(&complete, &train_path)?,
    }
    diffmorl_core::write_atomic(&record, OverwritePolicy::Replace, |w| {
        std::io::Write::write_all(w, want.as_bytes())
    })
    .map_err(|e: std::io::Error| ExperimentError::io(&record)(e))?;
    Ok(prepared)
}

/// The complete data of another dataset already prepared in `dir` from the same environment
/// and generated or collected source as `spec` (they differ only in their lacking region):
/// its name and file. Generation and collection are deterministic given their seed, so this
/// is the data `spec` would make, without making it again (Fig. 4's four radii share one
/// MO-Walker2d set). File sources are read anyway, so they are not matched.
pub(super) fn same_source_data(spec: &DatasetSpec, dir: &Path) -> Option<(String, PathBuf)> {
    if matches!(spec.source, DataSource::File { .. }) {
        return None;
    }
    let mut records: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    records.sort();
    records.into_iter().find_map(|record| {
        let other: DatasetSpec = serde_json::from_slice(&std::fs::read(&record).ok()?).ok()?;
        if other.name == spec.name || other.env != spec.env || other.source != spec.source {
            return None;
        }
        // The record is written after the data, so the file is whole if the record exists.
        let file = match other.incomplete {
            Some(_) => dir.join(format!("{}-complete.safetensors", other.name)),
            None => dir.join(format!("{}.safetensors", other.name)),
        };
        file.exists().then_some((other.name, file))
    })
}

pub(super) fn generate(
    env: &str,
    quality: &str,
    preferences: &str,
    trajectories: usize,
    seed: u64,
    policies: &Option<PathBuf>,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Dataset, ExperimentError> {
    use diffmorl_collect::pgmorl::{GenerateConfig, PgmorlPolicies};
    let file = match policies {
        Some(p) => p.clone(),
        None => diffmorl_collect::pgmorl::policy_file_from_env(env).ok_or_else(|| {
            ExperimentError::NoPolicyFile {
                env: env.to_string(),
            }
        })?,
    };
    let policies = PgmorlPolicies::load(&file)?;
    let cfg = GenerateConfig {
        env_id: env.to_string(),
        quality: quality
            .parse()
            .map_err(|m| ExperimentError::bad_value("quality", m))?,
        preferences: preferences
            .parse()
            .map_err(|m| ExperimentError::bad_value("preferences", m))?,
        n_trajectories: trajectories,
        seed,
    };
    log(&format!(
        "generating {trajectories} {quality}-{preferences} trajectories of {env} from {}",
        file.display()
    ));
    Ok(diffmorl_collect::pgmorl::generate(
        &cfg,
        &policies,
        &|_| {},
    )?)
}
