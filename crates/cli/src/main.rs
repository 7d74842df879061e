//! `diffmorl`: the command line. A thin layer: every command parses its arguments,
//! calls one library function and prints or writes the result.

mod bench_cmd;
mod busy;
mod case_study_cmd;
mod dataset_cmd;
mod demo_cmd;
mod diagnose_cmd;
mod experiment_cmd;
mod metrics_cmd;
mod run_cmd;

use clap::{Parser, Subcommand};

/// Offline multi-objective RL with preference-conditioned diffusion planners.
#[derive(Parser)]
#[command(name = "diffmorl", version, about, long_about = None)]
struct Cli {
    /// libtorch threads for training and planning (default 1, or `OMP_NUM_THREADS` where
    /// set). More train faster on an idle machine (2 on 2 cores: about 1.5×) but several
    /// times slower where other work holds cores, because waiting threads spin on them
    /// (BENCHMARKS.md); and the count changes results in their last digits, so compare
    /// runs made with the same one. `experiment run --jobs N` gives every cell this many.
    #[arg(long, global = true, value_parser = clap::value_parser!(i32).range(1..=1024))]
    threads: Option<i32>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Hypervolume, sparsity, expected utility, IGD and front size of a set of return vectors.
    Metrics(metrics_cmd::MetricsArgs),
    /// Dataset tools: stats, convert, make-incomplete, collect.
    #[command(subcommand)]
    Dataset(dataset_cmd::DatasetCommand),
    /// List the environment ids.
    Envs,
    /// List the methods `train --algo` knows, with their names in the tables, or one
    /// method's configuration keys.
    Methods(MethodsArgs),
    /// The end-to-end demo: collect → make incomplete → train (mixup vs none) → evaluate → compare.
    Demo(demo_cmd::DemoArgs),
    /// Throughput benchmarks (dataset loading, training, planning, environments).
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
    /// Case studies of the paper (grid navigation, Fig. 2).
    #[command(subcommand)]
    CaseStudy(case_study_cmd::CaseStudy),
    /// Train a planner on a dataset.
    Train(run_cmd::TrainArgs),
    /// Evaluate a trained planner over a preference grid (HV, SP, RM, plots).
    Eval(run_cmd::EvalArgs),
    /// Distil a trained DiffMORL planner into one that plans in 1–2 network evaluations.
    Distill(run_cmd::DistillArgs),
    /// Experiments: datasets × algorithms × seeds from one TOML file (run, prepare, list, slurm).
    #[command(subcommand)]
    Experiment(experiment_cmd::ExperimentCommand),
    /// Tables (Markdown, CSV) and Pareto figures from finished experiment cells.
    Report(experiment_cmd::ReportArgs),
    /// The paper's numbers and claims beside ours: one Markdown page from the cells and a
    /// table of the paper's values.
    PaperComparison(experiment_cmd::PaperComparisonArgs),
    /// Diagnostics of a trained agent (MO-LQR first action, noise levels, action error on a dataset).
    #[command(subcommand)]
    Diagnose(diagnose_cmd::DiagnoseCommand),
}

/// `diffmorl methods`.
#[derive(clap::Args)]
struct MethodsArgs {
    /// Print this method's configuration keys instead, as a Markdown table of their values
    /// under `--preset cpu` and `--preset paper` (◆ where they differ); every key is one
    /// `train --set key=value` takes.
    #[arg(long, value_name = "ALGO")]
    keys: Option<String>,
    /// With `--keys`: override a key in both presets first, as `train --set` does (e.g.
    /// `--set network.kind=dit` lists the DiT's keys).
    #[arg(long = "set", value_name = "KEY=VALUE", requires = "keys")]
    set: Vec<String>,
}

fn run(cli: Cli) -> anyhow::Result<()> {
    // One thread unless asked for more: throughput then falls no more than the share of
    // cores other work takes, and the numbers do not depend on the machine's core count.
    match (cli.threads, std::env::var_os("OMP_NUM_THREADS")) {
        (Some(t), _) => tch::set_num_threads(t),
        // libtorch reads it; OpenMP would warn about a bad value and run on every core.
        (None, Some(v)) => check_omp_num_threads(&v.to_string_lossy())?,
        (None, None) => tch::set_num_threads(1),
    }
    match cli.command {
        Command::Metrics(a) => metrics_cmd::run(a),
        Command::Dataset(c) => dataset_cmd::run(c),
        Command::Bench(c) => bench_cmd::run(c),
        Command::CaseStudy(c) => case_study_cmd::run(c),
        Command::Demo(a) => demo_cmd::demo_cmd(a),
        Command::Train(a) => run_cmd::train_cmd(a),
        Command::Eval(a) => run_cmd::eval_cmd(a).map(|_| ()),
        Command::Distill(a) => run_cmd::distill_cmd(a),
        Command::Experiment(c) => experiment_cmd::run(c),
        Command::Report(a) => experiment_cmd::report_cmd(a),
        Command::PaperComparison(a) => experiment_cmd::paper_comparison_cmd(a),
        Command::Diagnose(c) => diagnose_cmd::run(c),
        Command::Methods(MethodsArgs { keys: None, .. }) => {
            for a in diffmorl_experiments::Algorithm::all() {
                println!("{:<10} {}", a.algo(), a.label());
            }
            Ok(())
        }
        Command::Methods(MethodsArgs {
            keys: Some(name),
            set,
        }) => {
            let keys = diffmorl_experiments::Algorithm::parse(&name)?.config_keys(&set)?;
            print!("{}", diffmorl_experiments::method::config_key_table(&keys));
            Ok(())
        }
        Command::Envs => {
            for id in diffmorl_envs::env_ids() {
                let env = diffmorl_envs::make_env(id)?;
                let s = env.spec();
                println!(
                    "{id:<18} obs {:>3}  act {:>2}  objectives {} [{}]  max steps {}",
                    s.obs_dim,
                    s.act_dim,
                    s.n_objectives,
                    s.objective_names.join(", "),
                    s.max_episode_steps
                );
            }
            Ok(())
        }
    }
}

/// Output piped into a reader that stops early (`diffmorl experiment list … | head`) ends
/// the process quietly, as for other Unix tools, instead of panicking in `println!`: Rust
/// ignores SIGPIPE by default, which turns the closed pipe into a write error.
fn exit_quietly_on_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: restores the default disposition of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The error line of a failed libtorch allocation, kept by the panic hook for `main`.
static FAILED_ALLOCATION: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

/// libtorch's failed allocations reach Rust as panics (`tch` unwraps its errors). The hook
/// keeps their one-line error quietly, so that the panic unwinds through the code that
/// cleans up after a failed run (`runs::train_run`) and `main` reports it as every other
/// error. Any other panic is a bug and keeps the default report.
fn report_failed_allocations_as_errors() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        match failed_allocation(message) {
            Some(line) => {
                let mut kept = FAILED_ALLOCATION.lock().unwrap_or_else(|e| e.into_inner());
                kept.get_or_insert(line);
            }
            None => default(info),
        }
    }));
}

/// The one-line error for a panic message of a failed libtorch allocation.
fn failed_allocation(message: &str) -> Option<String> {
    const MARKERS: [&str; 3] = [
        "can't allocate memory",
        "CUDA out of memory",
        "DefaultCPUAllocator",
    ];
    let line = message
        .lines()
        .find(|l| MARKERS.iter().any(|m| l.contains(m)))?;
    // From the allocator's own words on: what tch wraps around them says nothing more.
    let start = MARKERS
        .iter()
        .filter_map(|m| line.find(m))
        .min()
        .unwrap_or(0);
    // tch writes the C++ backtrace after the message, with its line breaks escaped.
    let cause = line[start..]
        .split("\\n")
        .next()
        .unwrap_or("")
        .trim_end_matches(['"', ')', ' ']);
    Some(format!(
        "libtorch could not allocate memory ({cause}); ask for less (a configuration's \
         batch_size, horizon or widths, eval's --batch) or use a machine with more memory"
    ))
}

fn main() {
    exit_quietly_on_closed_pipe();
    report_failed_allocations_as_errors();
    let cli = Cli::try_parse().unwrap_or_else(|e| exit_on_parse_error(e));
    let result = std::panic::catch_unwind(|| run(cli)).unwrap_or_else(|panic| {
        let kept = FAILED_ALLOCATION
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        match kept {
            Some(line) => Err(anyhow::anyhow!(line)),
            None => std::panic::resume_unwind(panic),
        }
    });
    if let Err(e) = result {
        // One line: the cause chain joined, each cause once.
        eprintln!("error: {}", diffmorl_core::error_message(e.as_ref()));
        std::process::exit(1);
    }
}

/// Exits on a command line clap refused. A bad value (a number out of range, one that
/// does not parse) is one line, as every other error of this tool; help, version and
/// usage errors (a missing or unknown argument, whose usage block is the useful part)
/// print as clap writes them.
fn exit_on_parse_error(e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::InvalidValue | ErrorKind::ValueValidation
    ) {
        let text = e.render().to_string();
        if let Some(line) = text.lines().find(|l| l.starts_with("error: ")) {
            eprintln!("{line}");
            std::process::exit(2);
        }
    }
    e.exit()
}

/// `OMP_NUM_THREADS` as OpenMP takes it: positive whole numbers, comma-separated (one per
/// nesting level). Anything else is refused instead of run on OpenMP's default.
fn check_omp_num_threads(value: &str) -> anyhow::Result<()> {
    let ok = !value.trim().is_empty()
        && value
            .split(',')
            .all(|n| n.trim().parse::<u32>().is_ok_and(|n| n >= 1));
    if ok {
        return Ok(());
    }
    anyhow::bail!(
        "OMP_NUM_THREADS = '{value}': expected a positive whole number (or unset it and pass --threads N)"
    )
}

#[cfg(test)]
mod tests {
    use super::failed_allocation;

    #[test]
    fn a_failed_libtorch_allocation_becomes_one_line_and_other_panics_do_not() {
        let tch = "called `Result::unwrap()` on an `Err` value: Torch(\"[enforce fail at alloc_cpu.cpp:117] \
                   data. DefaultCPUAllocator: not enough memory: you tried to allocate 80000000000 bytes.\\nframe #0: c10::ThrowEnforceNotMet\")";
        let line = failed_allocation(tch).unwrap();
        assert!(
            line.starts_with("libtorch could not allocate memory (DefaultCPUAllocator: not enough memory: you tried to allocate 80000000000 bytes.)"),
            "{line}"
        );
        assert!(!line.contains('\n'));
        assert!(failed_allocation("CUDA out of memory. Tried to allocate 2.00 GiB").is_some());
        assert_eq!(failed_allocation("index out of bounds: the len is 3"), None);
    }
}
