//! Every method's memory estimate grows with every size key of its configuration, so that
//! each of the sizes that once aborted the process (exit 134), panicked inside libtorch
//! (101) or grew without output is refused by its key before anything is allocated, while
//! the cpu and paper presets stay far below a small machine's memory.

use diffmorl_core::memory::TaskShape;
use diffmorl_experiments::runs::ConfigChoice;
use diffmorl_experiments::Algorithm;

/// MO-Ant's dimensions, the largest of the D4MORL tasks, with its 500-step episodes.
const ANT: TaskShape = TaskShape {
    obs_dim: 27,
    act_dim: 8,
    n_objectives: 2,
    longest_trajectory: 500,
};

const GIB: u128 = 1 << 30;

fn choice(preset: &str, sets: &[&str]) -> ConfigChoice {
    ConfigChoice {
        preset: Some(preset.to_string()),
        file: None,
        overrides: sets.iter().map(|s| s.to_string()).collect(),
    }
}

#[test]
fn every_preset_of_every_method_is_estimated_below_a_few_gib() {
    for algo in Algorithm::all() {
        for preset in ["cpu", "paper"] {
            let f = algo.method().footprint(&choice(preset, &[]), &ANT).unwrap();
            assert!(f.bytes() > 0, "{} {preset}: empty estimate", algo.algo());
            assert!(
                f.bytes() < 4 * GIB,
                "{} {preset}: {:.2} GiB ({:?})",
                algo.algo(),
                f.bytes() as f64 / GIB as f64,
                f.largest()
            );
        }
    }
}

#[test]
fn every_size_that_once_aborted_is_estimated_beyond_a_tib_and_named() {
    let cases: &[(&str, &[&str], &str)] = &[
        (
            "diffmorl",
            &["batch_size=1000000000"],
            "batch_size = 1000000000",
        ),
        (
            "diffmorl",
            &["augmentation.kind=mixup", "augmentation.extra=1000000000"],
            "augmentation.extra = 1000000000",
        ),
        (
            "diffmorl",
            &["network.kind=dit", "network.d_model=100000"],
            "network.d_model = 100000",
        ),
        (
            "diffmorl",
            &["diffusion_steps=10000000000"],
            "diffusion_steps",
        ),
        ("diffmorl", &["horizon=1000000"], "horizon = 1000000"),
        ("diffmorl", &["dim=100000"], "dim = 100000"),
        (
            "diffmorl",
            &["action.kind=inverse_dynamics", "action.hidden=10000000"],
            "action.hidden = 10000000",
        ),
        (
            "bc",
            &["hidden=[10000000,10000000]"],
            "hidden = [10000000, 10000000]",
        ),
        (
            "morvs",
            &["batch_size=1000000000"],
            "batch_size = 1000000000",
        ),
        (
            "cql",
            &["cql_samples=1000000000"],
            "cql_samples = 1000000000",
        ),
        ("cql", &["hidden=[10000000,10000000]"], "hidden"),
        (
            "modt",
            &["context_len=100000", "eval_context=1"],
            "context_len = 100000",
        ),
        ("modt", &["embed_dim=1000000"], "embed_dim = 1000000"),
        ("moduli", &["d_model=1000000"], "d_model = 1000000"),
        ("moduli", &["horizon=1000000"], "horizon = 1000000"),
        (
            "moduli",
            &["invdyn_hidden=10000000"],
            "invdyn_hidden = 10000000",
        ),
        (
            "moduli",
            &[
                "slider.steps=10",
                "slider.d_model=1000000",
                "slider.n_heads=4",
            ],
            "slider.d_model = 1000000",
        ),
    ];
    for (algo, sets, key) in cases {
        let method = Algorithm::parse(algo).unwrap().method();
        let f = method
            .footprint(&choice("cpu", sets), &ANT)
            .unwrap_or_else(|e| panic!("{algo} {sets:?}: {e}"));
        assert!(
            f.bytes() > 1024 * GIB,
            "{algo} {sets:?}: only {:.1} GiB",
            f.bytes() as f64 / GIB as f64
        );
        let e = f
            .check(&format!("training {algo}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{algo} {sets:?}: {e}");
    }
}
