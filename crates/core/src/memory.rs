//! Checks that a count the user chose fits in memory before anything is allocated, so
//! that a huge value is an error naming it instead of an aborted process (a failed
//! allocation aborts in Rust) or a machine that swaps until the process is killed.

/// The memory this process may still take, in bytes: `MemAvailable` of `/proc/meminfo`,
/// lowered to what is left under the address-space limit (`ulimit -v`) and a cgroup v2
/// memory limit where the process runs under one; `None` where the system says nothing.
pub fn available_bytes() -> Option<u64> {
    let limits = [
        meminfo_kib("/proc/meminfo", "MemAvailable:").map(|k| k.saturating_mul(1024)),
        address_space_left(),
        cgroup_left(),
    ];
    limits.into_iter().flatten().min()
}

/// A `kB` field of a `/proc` file (`/proc/meminfo`, `/proc/self/status`).
fn meminfo_kib(path: &str, field: &str) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The soft `RLIMIT_AS` less the address space already mapped (`VmSize`).
fn address_space_left() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut limit = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes one rlimit struct we own.
        if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut limit) } != 0
            || limit.rlim_cur == libc::RLIM_INFINITY
        {
            return None;
        }
        let mapped = meminfo_kib("/proc/self/status", "VmSize:")?.saturating_mul(1024);
        // `rlim_t` is u64 on Linux but not on every Unix.
        #[allow(clippy::unnecessary_cast)]
        let limit = limit.rlim_cur as u64;
        Some(limit.saturating_sub(mapped))
    }
    #[cfg(not(unix))]
    None
}

/// A cgroup v2 `memory.max` less `memory.current`, for the process's own cgroup.
fn cgroup_left() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = text.lines().find_map(|l| l.strip_prefix("0::"))?;
    let dir = std::path::Path::new("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).ok();
    let max: u64 = read("memory.max")?.trim().parse().ok()?; // "max" (no limit) fails here
    let current: u64 = read("memory.current")?.trim().parse().ok()?;
    Some(max.saturating_sub(current))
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

/// The dimensions of a task that a method's memory grows with, besides its configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskShape {
    /// Observation dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Objectives.
    pub n_objectives: usize,
    /// Steps of the longest training trajectory (a sequence model embeds each timestep).
    pub longest_trajectory: usize,
}

/// The error of a sequence length (`key = length`) longer than every trajectory of the
/// data, for [`crate::config::RunConfig::check_task`].
pub fn longer_than_the_data(key: &str, length: usize, task: &TaskShape) -> Option<String> {
    (length > task.longest_trajectory).then(|| {
        format!(
            "{key} = {length} is longer than the longest trajectory of the data ({} steps): \
             every fragment would be mostly padding; choose {key} <= {}",
            task.longest_trajectory, task.longest_trajectory
        )
    })
}

/// Bytes of a float32.
pub const F32: u128 = 4;

/// Bytes each trained float32 parameter takes: the weight, its gradient, Adam's two
/// moments and the exponential moving average.
pub const TRAINED_PARAMETER_BYTES: u128 = 5 * F32;

/// The product of `sizes`, saturating instead of overflowing (a huge key must give a huge
/// estimate, never a wrapped small one).
pub fn product(sizes: &[usize]) -> u128 {
    sizes
        .iter()
        .fold(1u128, |acc, &s| acc.saturating_mul(s as u128))
}

/// An estimate of the memory a job takes, part by part, each part naming the
/// configuration keys it grows with, so that a configuration that cannot fit is refused
/// by the key that makes it too large, before anything is allocated. The parts count the
/// largest tensors (parameters with their optimiser state, the activations a training
/// step keeps for its backward pass, tables of the diffusion schedule), so the estimate
/// is below what a job really takes: it refuses what cannot fit, not everything that
/// will not.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Footprint {
    parts: Vec<(String, u128)>,
}

impl Footprint {
    /// An empty estimate.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `bytes` that grow with `keys` (e.g. `"batch_size = 64, horizon = 4"`).
    pub fn add(&mut self, keys: impl Into<String>, bytes: u128) -> &mut Self {
        self.parts.push((keys.into(), bytes));
        self
    }

    /// The whole estimate in bytes (saturating).
    pub fn bytes(&self) -> u128 {
        self.parts
            .iter()
            .fold(0u128, |acc, (_, b)| acc.saturating_add(*b))
    }

    /// The keys of the largest part.
    pub fn largest(&self) -> Option<&str> {
        self.parts
            .iter()
            .max_by_key(|(_, b)| *b)
            .map(|(k, _)| k.as_str())
    }

    /// Refuses the estimate when it does not fit in the memory available now; the error
    /// names `job` and the keys of the largest part.
    pub fn check(&self, job: &str) -> Result<(), TooLarge> {
        check_fits(
            || match self.largest() {
                Some(keys) => format!("{job} (mostly for {keys})"),
                None => job.to_string(),
            },
            self.bytes(),
            1,
        )
    }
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

    /// `ulimit -v` lowers what is available to what is left under it (a child process, as
    /// the limit is inherited and cannot be raised again).
    #[cfg(target_os = "linux")]
    #[test]
    fn the_address_space_limit_lowers_the_available_memory() {
        if std::env::var_os("DIFFMORL_MEMORY_CHILD").is_some() {
            let left = available_bytes().unwrap();
            assert!(left < 4 << 30, "{left} bytes left under a 4 GB limit");
            return;
        }
        let exe = std::env::current_exe().unwrap();
        let o = std::process::Command::new("sh")
            .arg("-c")
            .arg("ulimit -v 4000000; exec \"$0\" --exact memory::tests::the_address_space_limit_lowers_the_available_memory --nocapture")
            .arg(&exe)
            .env("DIFFMORL_MEMORY_CHILD", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
        assert!(String::from_utf8_lossy(&o.stdout).contains("1 passed"));
    }

    #[test]
    fn a_footprint_names_the_keys_of_its_largest_part_and_never_wraps() {
        let mut f = Footprint::new();
        f.add("dim = 32", 1 << 20).add(
            "batch_size = 1000000000, horizon = 4",
            product(&[1_000_000_000, 4, 4096]) * F32,
        );
        let e = f.check("training X").unwrap_err().to_string();
        assert!(
            e.contains("training X (mostly for batch_size = 1000000000, horizon = 4)"),
            "{e}"
        );
        assert_eq!(product(&[usize::MAX, usize::MAX, usize::MAX]), u128::MAX);
        let mut small = Footprint::new();
        small.add("dim = 32", 1 << 20);
        small.check("training X").unwrap();
        assert_eq!(small.bytes(), 1 << 20);
    }
}
