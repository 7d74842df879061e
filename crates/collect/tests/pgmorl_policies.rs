//! PGMORL policy files: loading, validation, the policy arithmetic (checked against an
//! independent numpy implementation) and the recorded objectives' hypervolume (checked
//! against the paper's "Dataset" column of Table 1).
//!
//! The real policy files are in the workplace's read-only `shared/pgmorl/` (present in
//! CI, not on users' machines; `DIFFMORL_SHARED` overrides the location). Tests that need
//! them say so and return when it is absent; the malformed-file tests always run.

use std::path::{Path, PathBuf};
use std::process::Command;

use diffmorl_collect::pgmorl::{PgmorlPolicies, HIDDEN};
use safetensors::tensor::TensorView;
use safetensors::Dtype;

/// `$DIFFMORL_PGMORL`, the folder of PGMORL's `<env>.safetensors` files (the tests that
/// need it are ignored unless run with `--ignored`, as scripts/test.sh does where it is set).
fn pgmorl_dir() -> PathBuf {
    let dir =
        PathBuf::from(std::env::var_os("DIFFMORL_PGMORL").expect("DIFFMORL_PGMORL is not set"));
    assert!(
        dir.is_dir(),
        "DIFFMORL_PGMORL={} is not a folder",
        dir.display()
    );
    dir
}

const TASKS: [(&str, usize, usize, usize, usize); 6] = [
    ("MO-HalfCheetah-v2", 234, 17, 6, 2),
    ("MO-Hopper-v2", 96, 11, 3, 2),
    ("MO-Hopper-v3", 2445, 11, 3, 3),
    ("MO-Walker2d-v2", 365, 17, 6, 2),
    ("MO-Ant-v2", 70, 27, 8, 2),
    ("MO-Swimmer-v2", 174, 8, 2, 2),
];

#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn the_six_policy_files_load_with_their_dimensions() {
    let dir = pgmorl_dir();
    for (id, n, obs, act, obj) in TASKS {
        let p = PgmorlPolicies::load(&dir.join(format!("{id}.safetensors"))).unwrap();
        assert_eq!(
            (p.len(), p.obs_dim(), p.act_dim(), p.n_objectives()),
            (n, obs, act, obj),
            "{id}"
        );
        assert_eq!(p.env_id.as_deref(), Some(id));
        // Every policy is its own nearest policy.
        for k in [0, n / 2, n - 1] {
            let w = p.normalised_objectives(k).to_vec();
            let nearest = p.nearest(&w);
            assert_eq!(p.normalised_objectives(nearest), &w[..], "{id} policy {k}");
        }
        let b = p.preference_bounds().unwrap();
        for k in 0..n {
            assert!(b.contains(p.normalised_objectives(k)));
        }
    }
}

#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn recorded_objectives_have_the_papers_dataset_hypervolume() {
    let dir = pgmorl_dir();
    // Paper Table 1, "Dataset" column (the behaviour policies' HV estimated from the
    // dataset), its scale and the relative tolerance: 0.2 % (the paper prints three
    // digits), 2 % for Hopper-3obj, whose generated data is 1.6 % away from the paper's value.
    let paper = [
        ("MO-Ant-v2", 6.39, 1e6, 0.002),
        ("MO-HalfCheetah-v2", 5.79, 1e6, 0.002),
        ("MO-Hopper-v2", 2.09, 1e7, 0.002),
        ("MO-Hopper-v3", 3.82, 1e10, 0.02),
        ("MO-Swimmer-v2", 3.26, 1e4, 0.002),
        ("MO-Walker2d-v2", 5.22, 1e6, 0.002),
    ];
    for (id, value, scale, tol) in paper {
        let p = PgmorlPolicies::load(&dir.join(format!("{id}.safetensors"))).unwrap();
        let objs: Vec<Vec<f64>> = (0..p.len()).map(|k| p.objectives(k).to_vec()).collect();
        let hv = diffmorl_metrics::hypervolume(&objs, &vec![0.0; p.n_objectives()]).unwrap();
        eprintln!(
            "{id}: HV(objs) = {:.4} × {scale:e} (paper {value}, {:+.2} %)",
            hv / scale,
            100.0 * (hv / scale / value - 1.0)
        );
        assert!(
            (hv / scale / value - 1.0).abs() <= tol,
            "{id}: HV of objs {:.4} × {scale:e}, paper {value}",
            hv / scale
        );
    }
}

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DIFFMORL_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    venv.exists().then_some(venv)
}

#[test]
#[ignore = "needs PGMORL's policy files: set DIFFMORL_PGMORL to their folder (scripts/test.sh then runs it)"]
fn actions_match_an_independent_numpy_implementation() {
    let dir = pgmorl_dir();
    let python = python().expect("no Python: run scripts/setup.sh (or set DIFFMORL_PYTHON)");
    let bench = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benchmarks");
    for (id, n, obs_dim, _, _) in TASKS {
        let file = dir.join(format!("{id}.safetensors"));
        let p = PgmorlPolicies::load(&file).unwrap();
        // Observations of every scale, including ones that saturate the ±10 clip.
        let obs: Vec<Vec<f64>> = (0..4)
            .map(|r| {
                (0..obs_dim)
                    .map(|k| ((k * 7 + r * 3) as f64 * 0.37).sin() * 10f64.powi(r as i32 - 1))
                    .collect()
            })
            .collect();
        let picks = [0, n / 3, n - 1];
        let script = format!(
            "import sys, json; sys.path.insert(0, {bench:?}); import mujoco_python_loop as m\n\
             s = m.PolicySet({file:?}); obs = json.loads(sys.argv[1])\n\
             print(json.dumps([[list(map(float, m.Policy(s, p)(m.np.array(o)))) for o in obs] for p in {picks:?}]))",
            bench = bench.display().to_string(),
            file = file.display().to_string(),
        );
        let out = Command::new(&python)
            .args(["-B", "-c", &script, &serde_json::to_string(&obs).unwrap()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let expected: Vec<Vec<Vec<f64>>> = serde_json::from_slice(&out.stdout).unwrap();
        for (pi, &k) in picks.iter().enumerate() {
            for (oi, o) in obs.iter().enumerate() {
                let a = p.action(k, o);
                for (x, y) in a.iter().zip(&expected[pi][oi]) {
                    assert!(
                        (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                        "{id} policy {k} obs {oi}: {a:?} vs {:?}",
                        expected[pi][oi]
                    );
                }
            }
        }
    }
}

/// A small valid policy file (2 policies, obs 3, act 2, 2 objectives) with one tensor
/// replaced or dropped.
fn policy_file(
    edit: impl Fn(&str, Vec<usize>, Vec<f64>) -> Option<(Vec<usize>, Vec<f64>)>,
) -> Vec<u8> {
    let (p, o, a) = (2usize, 3usize, 2usize);
    let tensors: Vec<(&str, Vec<usize>)> = vec![
        ("l0.weight", vec![p, HIDDEN, o]),
        ("l0.bias", vec![p, HIDDEN]),
        ("l1.weight", vec![p, HIDDEN, HIDDEN]),
        ("l1.bias", vec![p, HIDDEN]),
        ("mean.weight", vec![p, a, HIDDEN]),
        ("mean.bias", vec![p, a]),
        ("obs_mean", vec![p, o]),
        ("obs_var", vec![p, o]),
        ("objs", vec![p, 2]),
    ];
    let mut bufs: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (name, shape) in tensors {
        let len: usize = shape.iter().product();
        let values: Vec<f64> = (0..len).map(|i| 0.01 * (i % 17) as f64 + 0.5).collect();
        if let Some((shape, values)) = edit(name, shape, values) {
            let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            bufs.push((name.to_string(), shape, bytes));
        }
    }
    let views: Vec<(String, TensorView<'_>)> = bufs
        .iter()
        .map(|(n, s, b)| {
            (
                n.clone(),
                TensorView::new(Dtype::F64, s.clone(), b).unwrap(),
            )
        })
        .collect();
    safetensors::serialize(views, None).unwrap()
}

fn load_err(bytes: &[u8]) -> String {
    PgmorlPolicies::from_bytes(bytes, Path::new("policies.safetensors"))
        .expect_err("should be rejected")
        .to_string()
}

#[test]
fn a_valid_synthetic_file_loads_and_computes_the_documented_formula() {
    let bytes = policy_file(|_, s, v| Some((s, v)));
    let p = PgmorlPolicies::from_bytes(&bytes, Path::new("x")).unwrap();
    assert_eq!((p.len(), p.obs_dim(), p.act_dim()), (2, 3, 2));
    // Hand-rolled reference of mean(tanh(l1(tanh(l0(z))))) for policy 1.
    let val = |i: usize| 0.01 * (i % 17) as f64 + 0.5;
    let (o, h, a) = (3, HIDDEN, 2);
    let obs = [1.0, -2.0, 30.0];
    let z: Vec<f64> = (0..o)
        .map(|k| ((obs[k] - val(o + k)) / (val(o + k) + 1e-8).sqrt()).clamp(-10.0, 10.0))
        .collect();
    let h0: Vec<f64> = (0..h)
        .map(|i| (val(h + i) + (0..o).map(|k| val(h * o + i * o + k) * z[k]).sum::<f64>()).tanh())
        .collect();
    let h1: Vec<f64> = (0..h)
        .map(|i| (val(h + i) + (0..h).map(|k| val(h * h + i * h + k) * h0[k]).sum::<f64>()).tanh())
        .collect();
    let expected: Vec<f64> = (0..a)
        .map(|j| val(a + j) + (0..h).map(|k| val(a * h + j * h + k) * h1[k]).sum::<f64>())
        .collect();
    let got = p.action(1, &obs);
    for (x, y) in got.iter().zip(&expected) {
        assert!((x - y).abs() < 1e-12, "{got:?} vs {expected:?}");
    }
}

#[test]
fn malformed_files_name_the_file_and_the_tensor() {
    let e = load_err(b"not a safetensors file");
    assert!(
        e.contains("policies.safetensors") && e.contains("not a safetensors"),
        "{e}"
    );
    let full = policy_file(|_, s, v| Some((s, v)));
    let e = load_err(&full[..full.len() / 2]);
    assert!(e.contains("policies.safetensors"), "{e}");
    let e = load_err(&policy_file(|n, s, v| (n != "l1.bias").then_some((s, v))));
    assert!(e.contains("'l1.bias' is missing"), "{e}");
    let e = load_err(&policy_file(|n, s, v| {
        Some(if n == "mean.bias" {
            (vec![2, 3], vec![0.0; 6])
        } else {
            (s, v)
        })
    }));
    assert!(
        e.contains("'mean.bias'") && e.contains("[2, 3]") && e.contains("[2, 2]"),
        "{e}"
    );
    let e = load_err(&policy_file(|n, s, mut v| {
        if n == "obs_mean" {
            v[4] = f64::NAN;
        }
        Some((s, v))
    }));
    assert!(e.contains("'obs_mean'") && e.contains("non-finite"), "{e}");
    let e = load_err(&policy_file(|n, s, mut v| {
        if n == "obs_var" {
            v[1] = -1.0;
        }
        Some((s, v))
    }));
    assert!(e.contains("negative variance"), "{e}");
    let e = load_err(&policy_file(|n, s, v| {
        Some(if n == "objs" {
            (s, vec![1.0, -1.0, 2.0, 3.0])
        } else {
            (s, v)
        })
    }));
    assert!(e.contains("policy 0") && e.contains("positive sum"), "{e}");
}
