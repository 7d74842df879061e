//! MODULI (Yuan et al., ICML 2025), a diffusion planner conditioned on normalised returns (`diffmorl_baselines::moduli`).

use diffmorl_baselines::moduli::{self as method, ModuliConfig};

use super::fns::{opened, MethodFns};

/// MODULI (`--algo moduli`).
pub static MODULI: MethodFns<ModuliConfig> = MethodFns {
    name: "moduli",
    label: "MODULI",
    has_sampler: false,
    sampling_keys: &[],
    train: method::train,
    load: |run, device, _| {
        let p = method::Moduli::load(run, device)?;
        let data = p.meta().data.clone();
        Ok(opened(p, data))
    },
};
