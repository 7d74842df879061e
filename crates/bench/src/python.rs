//! The Python reference loops the benchmarks compare with.

use std::path::Path;

use crate::BenchError;

/// Runs `benchmarks/mujoco_python_loop.py` with `args` and returns its JSON `results` object.
pub(crate) fn mujoco_loop(python: &Path, args: &[String]) -> Result<serde_json::Value, BenchError> {
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benchmarks/mujoco_python_loop.py");
    let dir = tempfile::tempdir().map_err(|e| BenchError::io("a temporary folder", e))?;
    let json = dir.path().join("python.json");
    let out = std::process::Command::new(python)
        .arg("-B")
        .arg(&script)
        .args(args)
        .arg("--json")
        .arg(&json)
        // MuJoCo writes MUJOCO_LOG.TXT into the working directory on warnings.
        .current_dir(dir.path())
        .output()
        .map_err(|e| BenchError::Python(format!("running {}: {e}", python.display())))?;
    if !out.status.success() {
        return Err(BenchError::Python(
            String::from_utf8_lossy(&out.stderr).into_owned(),
        ));
    }
    let bytes = std::fs::read(&json).map_err(|e| BenchError::io(json.display(), e))?;
    let v: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| BenchError::Python(format!("{}: {e}", json.display())))?;
    Ok(v["results"].clone())
}

/// The median seconds of `reps` calls of Python's `pickle.load` on `pkl`.
pub(crate) fn pickle_load_seconds(
    python: &Path,
    pkl: &Path,
    reps: usize,
) -> Result<f64, BenchError> {
    let script = "import pickle,sys,time\nts=[]\nfor _ in range(int(sys.argv[2])):\n    t=time.perf_counter(); pickle.load(open(sys.argv[1],'rb')); ts.append(time.perf_counter()-t)\nts.sort(); print(ts[len(ts)//2])";
    let out = std::process::Command::new(python)
        .arg("-c")
        .arg(script)
        .arg(pkl)
        .arg(reps.to_string())
        .output()
        .map_err(|e| BenchError::Python(format!("running {}: {e}", python.display())))?;
    if !out.status.success() {
        return Err(BenchError::Python(
            String::from_utf8_lossy(&out.stderr).trim().to_string(),
        ));
    }
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .map_err(|e| BenchError::Python(format!("pickle.load timing: {e}")))
}
