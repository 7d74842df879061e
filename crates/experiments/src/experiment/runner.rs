//! Running an experiment's cells: their states, the parallel runner, the records it
//! writes.

use super::*;

/// Where a cell stands (see [`ExperimentConfig::cell_state`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CellState {
    /// Nothing trained yet.
    Pending,
    /// A checkpoint but no evaluation: the next run resumes it.
    Started,
    /// Evaluated with the configuration the experiment file gives now.
    Finished,
    /// Evaluated, but with another configuration (what differs); the runner refuses it.
    Changed(String),
    /// Trained as the file says, but evaluated with other sampler settings (what
    /// differs): the runner evaluates it again from its checkpoint.
    Resample(String),
}

impl CellState {
    /// One word for listings.
    pub fn word(&self) -> &'static str {
        match self {
            CellState::Pending => "pending",
            CellState::Started => "started",
            CellState::Finished => "finished",
            CellState::Changed(_) => "changed",
            CellState::Resample(_) => "re-evaluate",
        }
    }
}

/// What happened to a cell in [`run`].
#[derive(Debug)]
pub enum CellOutcome {
    /// Finished in an earlier run; left alone.
    AlreadyDone,
    /// Trained (or resumed) and evaluated now, in this many seconds.
    Done(f64),
    /// Failed; the others went on.
    Failed(ExperimentError),
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Cells in parallel, each on the process's libtorch thread count (`tch::set_num_threads`).
    pub jobs: usize,
    /// Only these cell indices (all when empty).
    pub only: Vec<usize>,
    /// Device.
    pub device: Device,
    /// Device name recorded with the results.
    pub device_name: String,
}

/// Runs the cells of `cfg` into `out` (see the module docs for resuming), `opts.jobs` at a
/// time; `log` gets one line per event. Returns every selected cell's outcome.
pub fn run(
    cfg: &ExperimentConfig,
    out: &Path,
    opts: &RunOptions,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Vec<(Cell, CellOutcome)>, ExperimentError> {
    let cells = cfg.cells();
    for &i in &opts.only {
        if i >= cells.len() {
            return Err(ExperimentError::bad_value(
                "cell",
                format!(
                    "cell {i} does not exist ({} has {} cells, 0..{})",
                    cfg.name,
                    cells.len(),
                    cells.len()
                ),
            ));
        }
    }
    let selected: Vec<Cell> = cells
        .into_iter()
        .filter(|c| opts.only.is_empty() || opts.only.contains(&c.index))
        .collect();
    std::fs::create_dir_all(out).map_err(ExperimentError::io(out))?;
    // A dataset whose recipe changed since its data was made is refused before anything
    // else, finished cells or not: their results answer the old recipe.
    let names: std::collections::BTreeSet<&str> =
        selected.iter().map(|c| c.dataset.as_str()).collect();
    for name in names {
        super::data::check_recorded_spec(cfg.dataset(name), out)?;
    }
    // Data first, once per dataset that a pending cell needs.
    let mut prepared = std::collections::BTreeMap::new();
    for c in &selected {
        let needs_data =
            !c.is_finished(out) || matches!(cfg.cell_state(c, out), Ok(CellState::Resample(_)));
        if needs_data && !prepared.contains_key(&c.dataset) {
            let p = prepare_dataset(cfg.dataset(&c.dataset), out, log)?;
            prepared.insert(c.dataset.clone(), p);
        }
    }
    // After the data: a configuration whose datasets conflict with the prepared ones is refused
    // there and not recorded.
    record_config(cfg, out, log)?;
    // Every cell uses the process's libtorch thread count (the CLI's `--threads`, 1 by
    // default), whatever `jobs` is: a cell's numbers then do not depend on how many ran
    // beside it or on the machine's core count.
    let jobs = opts.jobs.max(1);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<CellOutcome>>> =
        Mutex::new((0..selected.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(selected.len()) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(cell) = selected.get(k) else { break };
                let start = std::time::Instant::now();
                let attempt = match cfg.cell_state(cell, out) {
                    Ok(CellState::Finished) => None,
                    Ok(CellState::Changed(what)) => Some(Err(ExperimentError::CellChanged {
                        index: cell.index,
                        cell: format!("{} / {} / seed {}", cell.dataset, cell.label, cell.seed),
                        what,
                        dir: cell.dir(out),
                    })),
                    Ok(CellState::Resample(what)) => Some(reevaluate_cell(
                        cfg,
                        cell,
                        &prepared[&cell.dataset],
                        out,
                        opts,
                        log,
                        &what,
                    )),
                    Ok(CellState::Pending | CellState::Started) => Some(run_cell(
                        cfg,
                        cell,
                        &prepared[&cell.dataset],
                        out,
                        opts,
                        log,
                    )),
                    Err(e) => Some(Err(e)),
                };
                let outcome = match attempt {
                    None => CellOutcome::AlreadyDone,
                    Some(Ok(())) => CellOutcome::Done(start.elapsed().as_secs_f64()),
                    Some(Err(e)) => {
                        log(&format!("cell {} failed: {e}", cell.index));
                        CellOutcome::Failed(e)
                    }
                };
                results.lock().unwrap_or_else(|e| e.into_inner())[k] = Some(outcome);
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    Ok(selected
        .into_iter()
        .zip(results)
        .map(|(c, r)| (c, r.expect("every cell ran")))
        .collect())
}

/// Writes `cfg` to `out/experiment.json`, the configuration that the directory's cells were
/// last run with. When the file holds another configuration (the TOML was edited between runs:
/// a seed or an algorithm added, say), the earlier one is first kept as
/// `experiment.previous-<k>.json` with the first free `k`, so that the history of a results
/// directory stays readable. The cells themselves are protected separately: each one checks its
/// own configuration ([`ExperimentConfig::cell_state`]).
pub fn record_config(
    cfg: &ExperimentConfig,
    out: &Path,
    log: &(dyn Fn(&str) + Sync),
) -> Result<(), ExperimentError> {
    let path = out.join("experiment.json");
    let io_err = |p: &Path, e: std::io::Error| ExperimentError::io(p)(e);
    let json = serde_json::to_vec_pretty(cfg).expect("plain data");
    match std::fs::read(&path) {
        Ok(old) if old == json => return Ok(()),
        Ok(old) => {
            let mut k = 1;
            let kept = loop {
                let candidate = out.join(format!("experiment.previous-{k}.json"));
                match diffmorl_core::io::write_bytes_atomic(
                    &candidate,
                    OverwritePolicy::Refuse,
                    &old,
                ) {
                    Ok(()) => break candidate,
                    Err(_) if candidate.exists() => k += 1,
                    Err(e) => return Err(io_err(&candidate, e)),
                }
            };
            log(&format!(
                "the configuration of {} changed since {} was written; the earlier one is kept \
                 as {}",
                cfg.name,
                path.display(),
                kept.display()
            ));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err(&path, e)),
    }
    diffmorl_core::io::write_bytes_atomic(&path, OverwritePolicy::Replace, &json)
        .map_err(|e| io_err(&path, e))
}

/// One writer per cell: a second runner on the same output folder (or a Slurm array task
/// given the same cell) is refused on that cell, while different cells of one folder still
/// run side by side, as the tasks of a Slurm array do.
fn lock_cell(dir: &Path) -> Result<(), ExperimentError> {
    std::fs::create_dir_all(dir).map_err(ExperimentError::io(dir))?;
    diffmorl_core::io::lock_dir(dir).map_err(ExperimentError::io(dir))
}

/// Trains (resuming a checkpoint if one is there) and evaluates one cell.
pub(super) fn run_cell(
    cfg: &ExperimentConfig,
    cell: &Cell,
    data: &PreparedData,
    out: &Path,
    opts: &RunOptions,
    log: &(dyn Fn(&str) + Sync),
) -> Result<(), ExperimentError> {
    let dir = cell.dir(out);
    lock_cell(&dir)?;
    let run_dir = dir.join("run");
    let choice = cfg.cell_config(cell);
    let dataset = runs::load_dataset(&cell.env, &data.train)?;
    let resume = run_dir.join("checkpoint.safetensors").exists();
    log(&format!(
        "cell {} [{} · {} · seed {}]: {} {}",
        cell.index,
        cell.dataset,
        cell.label,
        cell.seed,
        if resume { "resuming" } else { "training" },
        cell.algo.label()
    ));
    let mut last_report = std::time::Instant::now();
    let dataset_name = data.train.display().to_string();
    let request = runs::TrainRequest {
        config: &choice,
        dataset: &dataset,
        dataset_name: &dataset_name,
        run_dir: &run_dir,
        resume,
        device: opts.device,
    };
    let outcome = runs::train_run(cell.algo, &request, &mut |p| {
        if last_report.elapsed().as_secs_f64() >= 30.0 || p.step == p.total {
            last_report = std::time::Instant::now();
            log(&format!(
                "cell {}: step {}/{} loss {:.5} {:.1} steps/s",
                cell.index, p.step, p.total, p.loss, p.steps_per_sec
            ));
        }
    })?;
    let trained = Trained {
        train_steps: outcome.step,
        final_loss: outcome.final_loss,
        train_steps_per_sec: outcome.steps_per_sec,
    };
    evaluate_cell(cfg, cell, data, out, opts, log, trained)
}

/// What a cell's training left for its record.
struct Trained {
    train_steps: usize,
    final_loss: f64,
    train_steps_per_sec: f64,
}

/// Evaluates a trained cell with the sampler settings the file gives now and writes its
/// `eval/` and, last, `cell.json`.
fn evaluate_cell(
    cfg: &ExperimentConfig,
    cell: &Cell,
    data: &PreparedData,
    out: &Path,
    opts: &RunOptions,
    log: &(dyn Fn(&str) + Sync),
    trained: Trained,
) -> Result<(), ExperimentError> {
    let dir = cell.dir(out);
    let run_dir = dir.join("run");
    let wanted = runs::resolve_config(cell.algo, &cfg.cell_config(cell))?;
    let sampling = cfg.cell_sampling(cell, &wanted)?;
    let mut spec = cfg.eval.clone();
    spec.seed = cell.seed;
    spec.label = Some(cell.label.clone());
    if spec.reference.is_none() {
        spec.reference = data.complete.clone();
    }
    let mut loaded = runs::load_agent(&run_dir, opts.device, &sampling)?;
    let start = std::time::Instant::now();
    let report = runs::evaluate(
        &mut loaded,
        &run_dir,
        &spec,
        &opts.device_name,
        &mut |_, _| {},
        &mut |_, _| {},
    )?;
    let eval_secs = start.elapsed().as_secs_f64();
    // A partial evaluation of an interrupted earlier attempt is replaced: it never
    // reached cell.json, so nothing finished is overwritten.
    diffmorl_eval::write_results(&dir.join("eval"), &report, true)?;
    let record = CellRecord {
        cell: cell.clone(),
        train_steps: trained.train_steps,
        final_loss: trained.final_loss,
        train_steps_per_sec: trained.train_steps_per_sec,
        eval_seconds: eval_secs,
        hv: report.hv.mean,
        hv_reference: Some(report.setup.hv_reference.clone()),
        sp: report.sp.mean,
        dataset: Some(cfg.dataset(&cell.dataset).clone()),
    };
    let json = serde_json::to_vec_pretty(&record).expect("plain data");
    let cell_json = dir.join("cell.json");
    diffmorl_core::write_atomic(&cell_json, OverwritePolicy::Refuse, |w| {
        std::io::Write::write_all(w, &json)
    })
    .map_err(ExperimentError::io(&cell_json))?;
    log(&format!(
        "cell {} done: HV {:.4e}, SP {:.4e} (eval {eval_secs:.0} s)",
        cell.index, report.hv.mean, report.sp.mean
    ));
    Ok(())
}

/// Evaluates a finished cell again from its checkpoint, because the sampler settings the
/// file gives now differ from the ones its evaluation used (`what`). The earlier
/// evaluation is kept: `cell.json` becomes `cell.previous-<k>.json` and `eval/` becomes
/// `eval.previous-<k>/`, with the first free `k`. Without a checkpoint (results copied
/// without it) the cell is refused as changed.
fn reevaluate_cell(
    cfg: &ExperimentConfig,
    cell: &Cell,
    data: &PreparedData,
    out: &Path,
    opts: &RunOptions,
    log: &(dyn Fn(&str) + Sync),
    what: &str,
) -> Result<(), ExperimentError> {
    let dir = cell.dir(out);
    lock_cell(&dir)?;
    if !dir.join("run/checkpoint.safetensors").exists() {
        return Err(ExperimentError::CellChanged {
            index: cell.index,
            cell: format!("{} / {} / seed {}", cell.dataset, cell.label, cell.seed),
            what: format!(
                "{what}; only sampler settings differ, but the run's checkpoint is not there to \
                 evaluate it again"
            ),
            dir,
        });
    }
    let cell_json = dir.join("cell.json");
    let previous: CellRecord = std::fs::read(&cell_json)
        .map_err(ExperimentError::io(&cell_json))
        .and_then(|b| {
            serde_json::from_slice(&b).map_err(|e| ExperimentError::file(&cell_json, e))
        })?;
    let k = (1..)
        .find(|k| {
            !dir.join(format!("cell.previous-{k}.json")).exists()
                && !dir.join(format!("eval.previous-{k}")).exists()
        })
        .expect("a free index");
    // cell.json first: interrupted after it, the cell reads as started and its next run
    // evaluates it (its training is complete).
    for (from, to) in [
        (
            cell_json.clone(),
            dir.join(format!("cell.previous-{k}.json")),
        ),
        (dir.join("eval"), dir.join(format!("eval.previous-{k}"))),
    ] {
        std::fs::rename(&from, &to).map_err(ExperimentError::io(&from))?;
    }
    log(&format!(
        "cell {} [{} · {} · seed {}]: evaluating again ({what}); the earlier evaluation is kept \
         as eval.previous-{k}",
        cell.index, cell.dataset, cell.label, cell.seed
    ));
    let trained = Trained {
        train_steps: previous.train_steps,
        final_loss: previous.final_loss,
        train_steps_per_sec: previous.train_steps_per_sec,
    };
    evaluate_cell(cfg, cell, data, out, opts, log, trained)
}

/// What `cell.json` holds: the cell and a summary of its run (the full results are in
/// `eval/results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    /// The cell.
    pub cell: Cell,
    /// Training steps done.
    pub train_steps: usize,
    /// Final logged loss.
    pub final_loss: f64,
    /// Training speed.
    pub train_steps_per_sec: f64,
    /// Evaluation wall time.
    pub eval_seconds: f64,
    /// Hypervolume (mean over the cell's evaluation seeds).
    pub hv: f64,
    /// The reference point of `hv` (absent in cells finished before it was recorded:
    /// `eval/results.json` holds it as `setup.hv_reference`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hv_reference: Option<Vec<f64>>,
    /// Sparsity (mean over the cell's evaluation seeds).
    pub sp: f64,
    /// The specification of the dataset the cell was trained and evaluated on (absent in
    /// cells finished before it was recorded: their dataset's `data/<name>.json` stands
    /// in).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<DatasetSpec>,
}
