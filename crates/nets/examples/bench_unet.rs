//! Times the temporal U-Net (forward at batch 1002, Adam training step at batch 256, horizon 32,
//! 23 channels) for the CPU-sized and the paper-sized network, and prints one JSON line per
//! network in the format of `benchmarks/pytorch_unet.py`, so the two can be compared directly.
//!
//! ```text
//! cargo run --release -p diffmorl-nets --example bench_unet -- [small|paper|all] [--threads N] [--reps N] [--cuda]
//! cargo run --release -p diffmorl-nets --example bench_unet -- export FILE.safetensors [pc]
//! ```
//! `export` writes a randomly initialised network's weights, a batch of inputs (`input.*`) and
//! the network's output (`output.eps`) to one safetensors file, plus the config to `FILE.json`;
//! `python benchmarks/pytorch_unet.py --check FILE.safetensors` recomputes the output with the
//! PyTorch mirror, which shows the two implementations are the same network (and therefore
//! that their timings compare like with like).
//!
//! `diffmorl bench train` and `bench planner` time the whole training step and planner
//! instead; this example times the bare network, for the comparison with PyTorch.

use diffmorl_nets::bench::{random_inputs, time_unet, BenchOptions};
use diffmorl_nets::{ConditionMode, TemporalUnet, UnetConfig};
use tch::{nn, Device, Tensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("export") {
        let path = args.get(1).ok_or("export needs a FILE.safetensors")?;
        let pc = args.get(2).map(String::as_str) == Some("pc");
        return export(path, pc);
    }

    let mut which = "all".to_string();
    let mut opts = BenchOptions::default();
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--threads" => tch::set_num_threads(it.next().ok_or("--threads N")?.parse()?),
            "--reps" => opts.reps = it.next().ok_or("--reps N")?.parse()?,
            "--cuda" => opts.device = Device::Cuda(0),
            "small" | "paper" | "all" => which = arg.clone(),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let mut configs = Vec::new();
    if which != "paper" {
        configs.push(UnetConfig::default());
    }
    if which != "small" {
        configs.push(UnetConfig::paper());
    }
    for cfg in configs {
        let timing = time_unet(&cfg, &opts)?;
        let r = |ms: f64| (ms * 10.0).round() / 10.0;
        let line = serde_json::json!({
            "impl": "tch",
            "dim": cfg.dim,
            "mults": cfg.dim_mults,
            "params": timing.params,
            "forward_batch": timing.forward_batch,
            "forward_ms": r(timing.forward_ms),
            "forward_min_ms": r(timing.forward_min_ms),
            "train_batch": timing.train_batch,
            "train_step_ms": r(timing.train_step_ms),
            "train_step_min_ms": r(timing.train_step_min_ms),
            "threads": timing.threads,
            "device": format!("{:?}", opts.device),
        });
        println!("{line}");
    }
    Ok(())
}

/// Writes weights, inputs and output of a random network for the PyTorch cross-check.
fn export(path: &str, pc: bool) -> Result<(), Box<dyn std::error::Error>> {
    tch::manual_seed(0);
    let cfg = UnetConfig {
        condition_mode: if pc {
            ConditionMode::Pc
        } else {
            ConditionMode::Ipe
        },
        ..UnetConfig::default()
    };
    let vs = nn::VarStore::new(Device::Cpu);
    let net = TemporalUnet::new(&vs.root(), &cfg)?;
    // A non-zero null embedding, so the check covers the blocked rows too.
    tch::no_grad(|| {
        vs.root()
            .get("ret_null")
            .expect("return condition on")
            .copy_(&Tensor::randn([cfg.dim as i64], tch::kind::FLOAT_CPU))
    });
    let (x, t, cond) = random_inputs(&cfg, 8, Device::Cpu);
    let eps = tch::no_grad(|| net.try_forward(&x, &t, &cond))?;
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    named.extend([
        ("input.x".to_string(), x),
        ("input.t".to_string(), t),
        ("input.preference".to_string(), cond.preference),
        ("input.value".to_string(), cond.value),
        ("input.value_mask".to_string(), cond.value_mask),
        ("output.eps".to_string(), eps),
    ]);
    Tensor::write_safetensors(&named, path)?;
    std::fs::write(format!("{path}.json"), serde_json::to_string_pretty(&cfg)?)?;
    println!("wrote {path} ({} tensors) and {path}.json", named.len());
    Ok(())
}
