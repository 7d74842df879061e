//! HV and IGD against pymoo (what morl-baselines calls), EUM, cardinality and MUL against
//! morl-baselines' own numpy definitions, and the per-preference utility and its 10th
//! percentile against numpy (`np.percentile`), on the same seeded point sets.
//!
//! The interpreter is `$DIFFMORL_PYTHON` (set by `scripts/setup.sh` through
//! `.cargo/config.toml`), else `.venv/bin/python` at the workspace root; it needs numpy
//! and pymoo (`scripts/setup.sh` installs both). Without such an interpreter the test is
//! skipped with a message saying why.

use std::path::{Path, PathBuf};
use std::process::Command;

use diffmorl_metrics::{
    cardinality, expected_utility, hypervolume, igd, maximum_utility_loss, multi_policy_metrics,
    utility_per_preference, utility_summary,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DIFFMORL_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    venv.exists().then_some(venv)
}

/// What the Python side computes for each case: pymoo's HV (as morl-baselines'
/// `hypervolume` calls it, negated for maximisation) and IGD, morl-baselines'
/// `expected_utility` (mean over weights of the max of np.dot), its `cardinality` of
/// `filter_pareto_dominated` (transcribed: strictly non-dominated, duplicates removed) and
/// its `maximum_utility_loss` (transcribed), and U(ω) = ω·(G − z) / max_p ω·(p − z) of the
/// `returns` at the weights against the reference front with z the HV reference, with
/// numpy's mean, `np.percentile(U, 10)` and minimum of the defined values.
/// (crates/py/tests/test_morl_baselines.py checks against morl-baselines' module itself.)
const SCRIPT: &str = r#"
import json, sys
import numpy as np
from pymoo.indicators.hv import HV
from pymoo.indicators.igd import IGD

def filter_pareto_dominated(c):
    c = np.array(c)
    if len(c) < 2:
        return c
    uniques, indcs, invs, counts = np.unique(c, return_index=True, return_inverse=True, return_counts=True, axis=0)
    res_eq = np.all(c[:, None, None] <= c, axis=-1).squeeze()
    res_g = np.all(c[:, None, None] < c, axis=-1).squeeze()
    c1 = np.sum(res_eq, axis=-1) == counts[invs]
    c2 = np.any(~res_g, axis=-1)
    keep = np.zeros(len(c), dtype=bool)
    keep[indcs] = 1
    return c[np.logical_and(c1, c2) & keep]

out = []
for case in json.load(sys.stdin):
    pts = np.array(case["points"], dtype=float)
    ref = np.array(case["reference_front"], dtype=float)
    w = np.array(case["weights"], dtype=float)
    hv_ref = np.array(case["hv_reference"], dtype=float)
    filtered = filter_pareto_dominated(pts)
    eum = float(np.mean([np.max([np.dot(x, p) for p in filtered]) for x in w]))
    mul = float(np.max([np.max([np.dot(x, r) for r in ref]) - np.max([np.dot(x, p) for p in filtered]) for x in w]))
    g = np.array(case["returns"], dtype=float)
    den = np.array([np.max([np.dot(x, p - hv_ref) for p in ref]) for x in w])
    num = np.array([np.dot(x, r - hv_ref) for x, r in zip(w, g)])
    ok = den > 0
    u = num[ok] / den[ok]
    out.append({
        "hv": float(HV(ref_point=hv_ref * -1)(pts * -1)),
        "igd_all": float(IGD(ref)(pts)),
        "igd_front": float(IGD(ref)(filtered)),
        "eum": eum,
        "cardinality": int(len(filtered)),
        "mul": mul,
        "utility": [float(a / b) if b > 0 else None for a, b in zip(num, den)],
        "utility_mean": float(np.mean(u)) if len(u) else None,
        "utility_p10": float(np.percentile(u, 10)) if len(u) else None,
        "utility_min": float(np.min(u)) if len(u) else None,
    })
print(json.dumps(out))
"#;

fn close(a: f64, b: f64, what: &str) {
    let tol = 1e-9 * a.abs().max(b.abs()).max(1.0);
    assert!((a - b).abs() <= tol, "{what}: ours {a}, Python {b}");
}

#[test]
fn hv_and_igd_match_pymoo_eum_cardinality_and_mul_match_morl_baselines_utility_numpy() {
    let Some(python) = python() else {
        eprintln!("SKIPPED: no Python (run scripts/setup.sh or set DIFFMORL_PYTHON)");
        return;
    };
    let probe = Command::new(&python)
        .args(["-B", "-c", "import numpy, pymoo"])
        .output();
    match probe {
        Err(e) => {
            eprintln!("SKIPPED: cannot run {}: {e}", python.display());
            return;
        }
        Ok(o) if !o.status.success() => {
            eprintln!(
                "SKIPPED: {} has no numpy or pymoo (run scripts/setup.sh): {}",
                python.display(),
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return;
        }
        Ok(_) => {}
    }
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let mut cases = Vec::new();
    for d in [2usize, 3, 4] {
        for trial in 0..8 {
            let n = rng.random_range(1..60);
            // Integers give ties and duplicates; some points fall below the HV reference.
            let pts: Vec<Vec<f64>> = (0..n)
                .map(|_| {
                    (0..d)
                        .map(|_| {
                            if trial % 2 == 0 {
                                f64::from(rng.random_range(-2..8i32))
                            } else {
                                rng.random_range(-1.0..5.0)
                            }
                        })
                        .collect()
                })
                .collect();
            let reference_front: Vec<Vec<f64>> = (0..rng.random_range(1..40))
                .map(|_| (0..d).map(|_| rng.random_range(0.0..6.0)).collect())
                .collect();
            let weights: Vec<Vec<f64>> = (0..rng.random_range(1..30))
                .map(|_| {
                    let raw: Vec<f64> = (0..d).map(|_| rng.random_range(0.0..1.0)).collect();
                    let s: f64 = raw.iter().sum();
                    raw.into_iter().map(|v| v / s).collect()
                })
                .collect();
            let hv_reference: Vec<f64> = (0..d).map(|_| rng.random_range(-1.5..0.5)).collect();
            // One return per weight for the utility, some below the reference front.
            let returns: Vec<Vec<f64>> = (0..weights.len())
                .map(|_| (0..d).map(|_| rng.random_range(-1.0..6.0)).collect())
                .collect();
            cases.push(json!({
                "points": pts,
                "reference_front": reference_front,
                "weights": weights,
                "hv_reference": hv_reference,
                "returns": returns,
            }));
        }
    }
    let mut child = Command::new(&python)
        .args(["-B", "-c", SCRIPT])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start Python");
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin
            .write_all(serde_json::to_string(&cases).unwrap().as_bytes())
            .unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "Python failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let expected: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(expected.len(), cases.len());
    let rows = |v: &Value| -> Vec<Vec<f64>> { serde_json::from_value(v.clone()).unwrap() };
    for (i, (case, want)) in cases.iter().zip(&expected).enumerate() {
        let pts = rows(&case["points"]);
        let reference_front = rows(&case["reference_front"]);
        let weights = rows(&case["weights"]);
        let hv_reference: Vec<f64> = serde_json::from_value(case["hv_reference"].clone()).unwrap();
        let what = |m: &str| format!("case {i} ({} objectives): {m}", pts[0].len());
        let f = |k: &str| want[k].as_f64().unwrap();
        close(
            hypervolume(&pts, &hv_reference).unwrap(),
            f("hv"),
            &what("HV"),
        );
        close(
            igd(&reference_front, &pts).unwrap(),
            f("igd_all"),
            &what("IGD of all points"),
        );
        close(
            expected_utility(&pts, &weights).unwrap(),
            f("eum"),
            &what("EUM"),
        );
        assert_eq!(
            cardinality(&pts).unwrap() as u64,
            want["cardinality"].as_u64().unwrap(),
            "{}",
            what("cardinality")
        );
        let m = multi_policy_metrics(&pts, &weights, Some(&reference_front[..])).unwrap();
        close(m.igd.unwrap(), f("igd_front"), &what("IGD of the front"));
        close(m.eum, f("eum"), &what("EUM of the front"));
        assert_eq!(m.cardinality as u64, want["cardinality"].as_u64().unwrap());
        close(
            maximum_utility_loss(&pts, &reference_front, &weights).unwrap(),
            f("mul"),
            &what("MUL"),
        );
        let returns = rows(&case["returns"]);
        let u =
            utility_per_preference(&weights, &returns, &reference_front, &hv_reference).unwrap();
        let want_u = want["utility"].as_array().unwrap();
        assert_eq!(u.len(), want_u.len());
        for (a, b) in u.iter().zip(want_u) {
            match (a, b.as_f64()) {
                (Some(a), Some(b)) => close(*a, b, &what("U")),
                (None, None) => {}
                (a, b) => panic!("{}: ours {a:?}, Python {b:?}", what("U")),
            }
        }
        match utility_summary(&u) {
            Some(s) => {
                close(s.mean, f("utility_mean"), &what("mean U"));
                close(s.p10, f("utility_p10"), &what("p10 of U"));
                close(s.min, f("utility_min"), &what("min U"));
            }
            None => assert!(want["utility_p10"].is_null(), "{}", what("p10 of U")),
        }
    }
}
