//! `diffmorl bench …`: throughput measurements (not tests). Numbers in BENCHMARKS.md come
//! from these commands.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};
use diffmorl_core::OverwritePolicy;
use diffmorl_data::fragments::{FragmentConfig, FragmentSampler, Normaliser, StateScaling};
use diffmorl_diffusion::{NoiseRng, SampleOptions};
use diffmorl_nets::Condition;
use diffmorl_planner::optim::Adam;
use diffmorl_planner::train::{batch_tensors, build_model};
use diffmorl_planner::{parse_device, PlannerConfig};
use tch::{nn::VarStore, Kind, Tensor};

/// Benchmarks.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// Load speed of a D4MORL pickle (ours, and Python's pickle.load) and of the native file.
    Dataset(DatasetBench),
    /// Training steps/s of the DiffMORL network (full step: fragments, mixup, loss, Adam, EMA).
    Train(NetBench),
    /// Planner decisions/s: one guided DDIM plan for a batch of preferences.
    Planner(NetBench),
    /// Environment steps/s of the built-in tasks, one copy and 500 copies.
    Env,
}

/// Options of `bench dataset`.
#[derive(Args)]
pub struct DatasetBench {
    /// Trajectories in the synthetic D4MORL-layout pickle.
    #[arg(long, default_value_t = 5000)]
    trajectories: usize,
    /// Steps per trajectory.
    #[arg(long, default_value_t = 500)]
    steps: usize,
    /// Python interpreter with numpy for the pickle.load comparison (default: $DIFFMORL_PYTHON).
    #[arg(long)]
    python: Option<PathBuf>,
    /// Repetitions (the median is reported).
    #[arg(long, default_value_t = 3)]
    reps: usize,
}

/// Options of `bench train` / `bench planner`.
#[derive(Args)]
pub struct NetBench {
    /// Network size: cpu (dim 32, mults 1,2,4) or paper (dim 128, mults 1,4,8).
    #[arg(long, default_value = "cpu")]
    size: String,
    /// Batch: training batch before mixup (default 256) or preferences planned (default 501).
    #[arg(long)]
    batch: Option<usize>,
    /// Timed repetitions (after one warm-up).
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// libtorch intra-op threads (default: libtorch's choice).
    #[arg(long)]
    threads: Option<i32>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs a benchmark.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Dataset(a) => dataset(a),
        BenchCommand::Train(a) => net(a, true),
        BenchCommand::Planner(a) => net(a, false),
        BenchCommand::Env => env(),
    }
}

fn dataset(a: DatasetBench) -> anyhow::Result<()> {
    use diffmorl_data::pickle::bench::{write_synthetic_d4morl, SyntheticSpec};
    let dir = tempfile_dir()?;
    let pkl = dir.join("bench.pkl");
    let spec = SyntheticSpec {
        trajectories: a.trajectories,
        steps: a.steps,
        obs_dim: 17,
        act_dim: 6,
        n_obj: 2,
    };
    write_synthetic_d4morl(&pkl, spec, 1).with_context(|| pkl.display().to_string())?;
    let bytes = std::fs::metadata(&pkl)?.len() as f64;
    let mb = bytes / 1e6;
    println!(
        "synthetic D4MORL pickle: {} trajectories × {} steps (HalfCheetah dims 17/6/2), {mb:.0} MB",
        a.trajectories, a.steps
    );
    let reps = a.reps.max(1);
    let time = |f: &mut dyn FnMut() -> anyhow::Result<()>| -> anyhow::Result<f64> {
        let mut t = Vec::new();
        for _ in 0..reps {
            let s = Instant::now();
            f()?;
            t.push(s.elapsed().as_secs_f64());
        }
        Ok(median(t))
    };
    let raw = time(&mut || {
        diffmorl_data::pickle::read_pickle_file(&pkl)
            .map(drop)
            .map_err(Into::into)
    })?;
    let full = time(&mut || {
        diffmorl_data::d4morl::read(&pkl)
            .map(drop)
            .map_err(Into::into)
    })?;
    let d = diffmorl_data::d4morl::read(&pkl)?;
    let native = dir.join("bench.safetensors");
    diffmorl_data::native::write(&d, &native, OverwritePolicy::Replace)?;
    let native_mb = std::fs::metadata(&native)?.len() as f64 / 1e6;
    let nat = time(&mut || {
        diffmorl_data::native::read(&native)
            .map(drop)
            .map_err(Into::into)
    })?;
    println!("| what | seconds (median of {reps}) | MB/s of its file |\n|---|---|---|");
    println!(
        "| diffmorl: pickle → values (reader only) | {raw:.3} | {:.0} |",
        mb / raw
    );
    println!(
        "| diffmorl: pickle → validated Dataset | {full:.3} | {:.0} |",
        mb / full
    );
    println!(
        "| diffmorl: native ({native_mb:.0} MB) → validated Dataset | {nat:.3} | {:.0} |",
        native_mb / nat
    );
    let py = a
        .python
        .or_else(|| std::env::var_os("DIFFMORL_PYTHON").map(PathBuf::from));
    if let Some(py) = py {
        let script = "import pickle,sys,time\nts=[]\nfor _ in range(int(sys.argv[2])):\n    t=time.perf_counter(); pickle.load(open(sys.argv[1],'rb')); ts.append(time.perf_counter()-t)\nts.sort(); print(ts[len(ts)//2])";
        let out = std::process::Command::new(&py)
            .arg("-c")
            .arg(script)
            .arg(&pkl)
            .arg(reps.to_string())
            .output()?;
        if out.status.success() {
            let s: f64 = String::from_utf8_lossy(&out.stdout)
                .trim()
                .parse()
                .unwrap_or(f64::NAN);
            println!(
                "| Python {}: pickle.load (numpy arrays) | {s:.3} | {:.0} |",
                py.display(),
                mb / s
            );
        } else {
            println!(
                "(Python comparison failed: {})",
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn tempfile_dir() -> anyhow::Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("diffmorl-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// A synthetic HalfCheetah-shaped dataset (17 obs, 6 act, 2 objectives) for timing.
fn synthetic_dataset(n_traj: usize, steps: usize) -> anyhow::Result<diffmorl_data::Dataset> {
    use diffmorl_data::{DatasetBuilder, DatasetMeta, TrajectoryRef};
    let mut b = DatasetBuilder::new(DatasetMeta::new(17, 6, 2));
    for i in 0..n_traj {
        let w = i as f64 / (n_traj - 1).max(1) as f64;
        let obs: Vec<f32> = (0..steps * 17)
            .map(|k| ((k * 7 + i) % 13) as f32 * 0.1)
            .collect();
        let act: Vec<f32> = (0..steps * 6)
            .map(|k| ((k + i) % 5) as f32 * 0.2 - 0.4)
            .collect();
        let rew: Vec<f64> = (0..steps).flat_map(|_| [w, 1.0 - w]).collect();
        let mut term = vec![false; steps];
        term[steps - 1] = true;
        b.push(TrajectoryRef {
            preference: &[w, 1.0 - w],
            observations: &obs,
            next_observations: &obs,
            actions: &act,
            raw_rewards: &rew,
            terminals: &term,
        })?;
    }
    Ok(b.finish()?)
}

fn net(a: NetBench, training: bool) -> anyhow::Result<()> {
    if let Some(t) = a.threads {
        tch::set_num_threads(t);
    }
    let device = parse_device(&a.device)?;
    let cfg = PlannerConfig::preset(&a.size)?;
    let (o, u, n) = (17usize, 6usize, 2usize);
    let vs = VarStore::new(device);
    let (unet, diffusion) = build_model(&cfg, o, u, n, &vs)?;
    let params = diffmorl_nets::num_parameters(&vs);
    let reps = a.reps.max(1);
    if training {
        let batch = a.batch.unwrap_or(cfg.batch_size);
        let data = synthetic_dataset(64, 200)?;
        let norm = Normaliser::fit(&data, StateScaling::MinMax);
        let sampler = FragmentSampler::new(
            &data,
            &norm,
            FragmentConfig {
                horizon: cfg.horizon,
                return_label: cfg.return_label,
            },
        )?;
        let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        named.sort_by(|x, y| x.0.cmp(&y.0));
        let mut adam = Adam::new(named, cfg.learning_rate);
        let mut ema = diffmorl_diffusion::Ema::new(&vs, cfg.ema.clone())?;
        let mut times = Vec::new();
        for step in 0..=reps {
            let t0 = Instant::now();
            let mut rng = diffmorl_core::SeedStream::new(0, "bench").rng(step as u64);
            let b = cfg
                .augmentation
                .apply(sampler.sample(batch, &mut rng), step, &mut rng);
            let (x, mask, cond) = batch_tensors(&b, device);
            let mut noise = NoiseRng::new(step as u64, device);
            let cond = diffusion.drop_return_condition(&cond, &mut noise);
            let loss = diffusion.loss(&unet, &x, &cond, &mask, &mut noise)?;
            adam.zero_grad();
            loss.backward();
            adam.step();
            ema.step(step + 10_000, &vs)?;
            let _ = loss.double_value(&[]);
            if step > 0 {
                times.push(t0.elapsed().as_secs_f64());
            }
        }
        let t = median(times);
        println!(
            "train step | size {} ({params} params) | batch {batch} (+{} mixup) × horizon {} × 23 channels | {:.1} ms/step | {:.2} steps/s | device {}",
            a.size,
            batch / 2,
            cfg.horizon,
            t * 1e3,
            1.0 / t,
            a.device
        );
    } else {
        let b = a.batch.unwrap_or(501) as i64;
        let opts = SampleOptions {
            sampler: cfg.sampler,
            guidance: Some(cfg.guidance),
            temperature: cfg.temperature,
            ..SampleOptions::default()
        };
        let cond = Condition {
            preference: Tensor::rand([b, n as i64], (Kind::Float, device)),
            weighted_return: Tensor::rand([b, n as i64], (Kind::Float, device)),
            return_mask: Tensor::ones([b], (Kind::Float, device)),
        };
        let state = Tensor::rand([b, o as i64], (Kind::Float, device)) * 2.0 - 1.0;
        let mut rng = NoiseRng::new(0, device);
        let mut times = Vec::new();
        for r in 0..=reps {
            let t0 = Instant::now();
            let x = diffusion.sample(&unet, &cond, &state, cfg.horizon as i64, &opts, &mut rng)?;
            let _ = Vec::<f32>::try_from(
                &x.select(1, 0)
                    .narrow(1, o as i64, u as i64)
                    .to_device(tch::Device::Cpu)
                    .contiguous()
                    .view(-1),
            )?;
            if r > 0 {
                times.push(t0.elapsed().as_secs_f64());
            }
        }
        let t = median(times);
        println!(
            "planner | size {} ({params} params) | {b} preferences (batch {} with guidance) × {:?} | {:.1} ms/plan | {:.0} decisions/s | device {}",
            a.size,
            2 * b,
            cfg.sampler,
            t * 1e3,
            b as f64 / t,
            a.device
        );
    }
    Ok(())
}

fn env() -> anyhow::Result<()> {
    println!("| env | 1 copy: steps/s | 500 copies (VecEnv): steps/s |\n|---|---|---|");
    for id in diffmorl_envs::env_ids() {
        let mut e = diffmorl_envs::make_env(id)?;
        let spec = e.spec().clone();
        let act = vec![0.1; spec.act_dim];
        let n = 200_000;
        let t0 = Instant::now();
        let mut steps = 0;
        e.reset(0);
        while steps < n {
            let s = e.step(&act);
            steps += 1;
            if s.terminated || s.truncated {
                e.reset(steps as u64);
            }
        }
        let single = n as f64 / t0.elapsed().as_secs_f64();
        let mut v = diffmorl_envs::VecEnv::new(id, 500)?;
        let acts = vec![0.1; 500 * spec.act_dim];
        let t0 = Instant::now();
        let mut total = 0usize;
        for r in 0..20u64 {
            v.reset(&(0..500).map(|i| r * 500 + i).collect::<Vec<_>>());
            while !v.all_done() {
                total += v.n_running();
                v.step(&acts);
            }
        }
        let batched = total as f64 / t0.elapsed().as_secs_f64();
        println!("| {id} | {single:.3e} | {batched:.3e} |");
    }
    Ok(())
}
