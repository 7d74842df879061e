//! CQL(P), conservative Q-learning conditioned on the preference (`diffmorl_baselines::cql`).

use diffmorl_baselines::cql::{self as method, CqlConfig};

use super::fns::{opened, MethodFns};

/// CQL(P) (`--algo cql`).
pub static CQL: MethodFns<CqlConfig> = MethodFns {
    name: "cql",
    label: "CQL(P)",
    has_sampler: false,
    sampling_keys: &[],
    train: method::train,
    load: |run, device, _| {
        let p = method::CqlPolicy::load(run, device)?;
        let data = p.meta().data.clone();
        Ok(opened(p, data))
    },
};
