//! MODT(P), the multi-objective Decision Transformer of PEDA (`diffmorl_baselines::modt`).

use diffmorl_baselines::modt::{self as method, ModtConfig};

use super::fns::{opened, MethodFns};

/// MODT(P) (`--algo modt`).
pub static MODT: MethodFns<ModtConfig> = MethodFns {
    name: "modt",
    label: "MODT(P)",
    has_sampler: false,
    sampling_keys: &[],
    train: method::train,
    load: |run, device, _| {
        let p = method::Modt::load(run, device)?;
        let data = p.meta().data.clone();
        Ok(opened(p, data))
    },
};
