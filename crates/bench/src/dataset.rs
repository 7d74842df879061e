//! Loading speed of a D4MORL pickle (the reader alone and the validated dataset), of the
//! native file, and of Python's `pickle.load` on the same file.

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use diffmorl_core::OverwritePolicy;
use diffmorl_data::pickle::bench::{write_synthetic_d4morl, SyntheticSpec};
use serde::Serialize;

use crate::{median, BenchError};

/// What `bench dataset` loads.
#[derive(Debug, Clone)]
pub struct DatasetOptions {
    /// Trajectories in the synthetic D4MORL-layout pickle (HalfCheetah dimensions 17/6/2).
    pub trajectories: usize,
    /// Steps per trajectory.
    pub steps: usize,
    /// Timed repetitions; each figure is the median.
    pub reps: usize,
    /// Python interpreter with numpy for the `pickle.load` comparison (`None`: skipped).
    pub python: Option<PathBuf>,
}

/// Seconds (median) per load.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetReport {
    /// Trajectories × steps of the pickle.
    pub trajectories: usize,
    /// Steps per trajectory.
    pub steps: usize,
    /// Repetitions per figure.
    pub reps: usize,
    /// Size of the pickle in MB (10⁶ bytes).
    pub pickle_mb: f64,
    /// Size of the native file in MB.
    pub native_mb: f64,
    /// The pickle reader alone (pickle → values).
    pub pickle_values_s: f64,
    /// pickle → validated `Dataset`.
    pub pickle_dataset_s: f64,
    /// native file → validated `Dataset`.
    pub native_dataset_s: f64,
    /// Python's `pickle.load`: the interpreter and its seconds, or why it failed.
    pub python: Option<(PathBuf, Result<f64, String>)>,
}

/// Writes a synthetic D4MORL pickle into a temporary folder and times loading it.
pub fn dataset(opts: &DatasetOptions) -> Result<DatasetReport, BenchError> {
    let dir = tempfile::tempdir().map_err(|e| BenchError::io("a temporary folder", e))?;
    let pkl = dir.path().join("bench.pkl");
    let spec = SyntheticSpec {
        trajectories: opts.trajectories,
        steps: opts.steps,
        obs_dim: 17,
        act_dim: 6,
        n_obj: 2,
    };
    write_synthetic_d4morl(&pkl, spec, 1).map_err(|e| BenchError::io(pkl.display(), e))?;
    let size = |p: &std::path::Path| -> Result<f64, BenchError> {
        Ok(std::fs::metadata(p)
            .map_err(|e| BenchError::io(p.display(), e))?
            .len() as f64
            / 1e6)
    };
    let pickle_mb = size(&pkl)?;
    let reps = opts.reps.max(1);
    let time = |f: &mut dyn FnMut() -> Result<(), BenchError>| -> Result<f64, BenchError> {
        let mut t = Vec::new();
        for _ in 0..reps {
            let s = Instant::now();
            f()?;
            t.push(s.elapsed().as_secs_f64());
        }
        Ok(median(t))
    };
    let pickle_values_s = time(&mut || {
        diffmorl_data::pickle::read_pickle_file(&pkl)
            .map(drop)
            .map_err(|e| BenchError::io(pkl.display(), e))
    })?;
    let pickle_dataset_s = time(&mut || {
        diffmorl_data::d4morl::read(&pkl)
            .map(drop)
            .map_err(Into::into)
    })?;
    let d = diffmorl_data::d4morl::read(&pkl)?;
    let native = dir.path().join("bench.safetensors");
    diffmorl_data::native::write(&d, &native, OverwritePolicy::Replace)?;
    let native_mb = size(&native)?;
    let native_dataset_s = time(&mut || {
        diffmorl_data::native::read(&native)
            .map(drop)
            .map_err(Into::into)
    })?;
    let python = opts.python.as_ref().map(|py| {
        let t = crate::python::pickle_load_seconds(py, &pkl, reps).map_err(|e| e.to_string());
        (py.clone(), t)
    });
    Ok(DatasetReport {
        trajectories: opts.trajectories,
        steps: opts.steps,
        reps,
        pickle_mb,
        native_mb,
        pickle_values_s,
        pickle_dataset_s,
        native_dataset_s,
        python,
    })
}

impl fmt::Display for DatasetReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mb = self.pickle_mb;
        writeln!(
            f,
            "synthetic D4MORL pickle: {} trajectories × {} steps (HalfCheetah dims 17/6/2), {mb:.0} MB",
            self.trajectories, self.steps
        )?;
        writeln!(
            f,
            "| what | seconds (median of {}) | MB/s of its file |\n|---|---|---|",
            self.reps
        )?;
        let (raw, full, nat) = (
            self.pickle_values_s,
            self.pickle_dataset_s,
            self.native_dataset_s,
        );
        writeln!(
            f,
            "| diffmorl: pickle → values (reader only) | {raw:.3} | {:.0} |",
            mb / raw
        )?;
        writeln!(
            f,
            "| diffmorl: pickle → validated Dataset | {full:.3} | {:.0} |",
            mb / full
        )?;
        write!(
            f,
            "| diffmorl: native ({:.0} MB) → validated Dataset | {nat:.3} | {:.0} |",
            self.native_mb,
            self.native_mb / nat
        )?;
        match &self.python {
            Some((py, Ok(s))) => write!(
                f,
                "\n| Python {}: pickle.load (numpy arrays) | {s:.3} | {:.0} |",
                py.display(),
                mb / s
            ),
            Some((_, Err(e))) => write!(f, "\n(Python comparison failed: {e})"),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_pickle_loads_and_the_report_names_every_figure() {
        let r = dataset(&DatasetOptions {
            trajectories: 4,
            steps: 10,
            reps: 1,
            python: None,
        })
        .unwrap();
        assert!(r.pickle_mb > 0.0 && r.native_mb > 0.0);
        assert!(r.pickle_dataset_s > 0.0 && r.native_dataset_s > 0.0);
        let text = r.to_string();
        assert!(text.contains("4 trajectories × 10 steps"), "{text}");
        assert!(
            text.contains("| diffmorl: pickle → validated Dataset |"),
            "{text}"
        );
        assert!(!text.contains("Python"), "{text}");
    }
}
