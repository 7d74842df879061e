//! Checks that a count the user chose fits in memory before anything is allocated, so
//! that a huge value is an error naming it instead of an aborted process (a failed
//! allocation aborts in Rust) or a machine that swaps until the process is killed.

/// `MemAvailable` of `/proc/meminfo` in bytes, where the system has it.
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// An amount of memory that does not fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what} needs about {need_gib:.1} GiB, more than the {available_gib:.1} GiB available")]
pub struct TooLarge {
    /// What was asked for, with its count (e.g. "a grid of 1000000000000 preferences").
    pub what: String,
    /// GiB needed.
    pub need_gib: f64,
    /// GiB available now.
    pub available_gib: f64,
}

/// Refuses `count` items of `bytes_each` bytes when they would not fit in the memory
/// available now (no check where the system does not say). `what` names the request in
/// the error. The product is computed without overflow.
pub fn check_fits(
    what: impl FnOnce() -> String,
    count: u128,
    bytes_each: u128,
) -> Result<(), TooLarge> {
    let need = count.saturating_mul(bytes_each);
    let available = match available_bytes() {
        Some(a) => a as u128,
        // Without /proc/meminfo, still refuse what no 64-bit address space holds.
        None => u64::MAX as u128,
    };
    if need > available {
        let gib = |b: u128| b as f64 / (1u64 << 30) as f64;
        return Err(TooLarge {
            what: what(),
            need_gib: gib(need),
            available_gib: gib(available),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_beyond_memory_are_refused_by_name_and_small_ones_pass() {
        let e = check_fits(
            || "a grid of 10^12 preferences".into(),
            1_000_000_000_000,
            40,
        )
        .unwrap_err();
        assert!(e.to_string().contains("a grid of 10^12 preferences"), "{e}");
        assert!(e.need_gib > 1e4, "{e:?}");
        check_fits(|| "small".into(), 1000, 8).unwrap();
        // No overflow of the product.
        assert!(check_fits(|| "max".into(), u128::MAX, u128::MAX).is_err());
    }
}
