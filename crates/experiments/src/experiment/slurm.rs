//! The Slurm job array of an experiment.

use super::*;

/// A Slurm job-array script that runs every cell of the experiment in `config` as one
/// array task (`diffmorl experiment run CONFIG --out OUT --cell $SLURM_ARRAY_TASK_ID`),
/// with the same outputs as a local run. `extra` lines (e.g. `#SBATCH --gres=gpu:1`) go
/// into the header. The tasks' logs go to `OUT/slurm/`, which must exist before the array
/// is submitted (Slurm opens `--output` before the script runs; `diffmorl experiment
/// slurm` makes it).
pub fn slurm_script(
    cfg: &ExperimentConfig,
    config: &Path,
    out: &Path,
    device: &str,
    extra: &[String],
) -> String {
    let n = cfg.cells().len();
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=diffmorl-{}\n", slug(&cfg.name));
    s += &format!("#SBATCH --array=0-{}\n", n.saturating_sub(1));
    s += &format!("#SBATCH --output={}/slurm/%A_%a.log\n", out.display());
    for line in extra {
        s += line;
        s += "\n";
    }
    s += &format!(
        "# {n} cells of experiment '{}' ({} datasets × {} algorithms × {} seeds).\n",
        cfg.name,
        cfg.datasets.len(),
        cfg.algorithms.len(),
        cfg.seeds.len()
    );
    s += "# Prepare the datasets once before submitting, so that array tasks do not race:\n";
    s += &format!(
        "#   diffmorl experiment prepare {} --out {}\n",
        config.display(),
        out.display()
    );
    s += "# Finished cells are skipped, so resubmitting the script redoes only what failed.\n";
    s += "set -euo pipefail\n";
    s += &format!("mkdir -p {}/slurm\n", out.display());
    s += &format!(
        "diffmorl experiment run {} --out {} --device {device} --cell \"$SLURM_ARRAY_TASK_ID\"\n",
        config.display(),
        out.display()
    );
    s
}
