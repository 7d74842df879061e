//! MODULI (Yuan et al., ICML 2025), a diffusion planner conditioned on normalised returns (`diffmorl_baselines::moduli`).

use diffmorl_baselines::moduli::{self as method, ModuliConfig};
use diffmorl_baselines::BaselineError;

use super::standard::StandardMethod;

/// MODULI (`--algo moduli`).
pub static MODULI: StandardMethod<ModuliConfig, BaselineError> = StandardMethod {
    name: "moduli",
    label: "MODULI",
    train: method::train,
    load: |run, device| {
        let p = method::Moduli::load(run, device)?;
        let data = p.meta().data.clone();
        Ok((Box::new(p), data))
    },
};
