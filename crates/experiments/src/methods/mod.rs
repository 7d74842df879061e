//! Every method, each in its own file, listed once in [`REGISTRY`].
//!
//! To add a method: write its file here implementing [`crate::method::Method`] and add
//! one line to [`REGISTRY`] (the full checklist is in `ARCHITECTURE.md`).

use crate::method::Method;

#[cfg(test)]
mod constant;
mod cql;
mod diffmorl;
mod fns;
mod mlp_policy;
mod modt;
mod moduli;

/// The methods' list, written once: [`REGISTRY`] is it, and under `cfg(test)` it ends
/// with the test method of `constant.rs`.
macro_rules! registry {
    ($($test_only:expr),*) => {
        &[
            &modt::MODT,
            &mlp_policy::MORVS,
            &mlp_policy::BC,
            &cql::CQL,
            &moduli::MODULI,
            &diffmorl::DIFFMORL,
            &mlp_policy::BC_PLAIN,
            $($test_only),*
        ]
    };
}

/// Every method, in the order of the paper's tables (baselines, then DiffMORL), then the
/// sanity baselines; the report orders its columns by this list.
#[cfg(not(test))]
pub static REGISTRY: &[&dyn Method] = registry!();

/// Every method, and the test method that shows a method is one file and this line.
#[cfg(test)]
pub static REGISTRY: &[&dyn Method] = registry!(&constant::CONSTANT);
