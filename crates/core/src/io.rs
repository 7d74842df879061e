//! Safe file output: never a half-written file, never a silent overwrite.
//!
//! Every file diffmorl produces (datasets, checkpoints, results) goes through
//! [`write_atomic`]: the bytes are written to a temporary file in the destination's
//! directory, flushed to disk, and renamed over the destination in one step, so a crash
//! or an error leaves either the old file or the new one, never a truncated mix.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// What to do when the destination already exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverwritePolicy {
    /// Refuse with an error (the default for results and datasets).
    Refuse,
    /// Replace the old file (checkpoints, or when the user said `--force`).
    Replace,
}

fn temp_path(dest: &Path) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let unique = format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    );
    dest.with_file_name(unique)
}

/// Whether process `pid` is running. Without a way to tell (no `/proc`), every process
/// counts as running, so nothing is removed.
fn process_alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

/// Removes the temporary files of `dest` (`.NAME.PID.NANOS.tmp`, see `temp_path`) that a
/// process which has since died left behind (killed while writing, say), and says so on
/// stderr. Files of running processes, this one included, are left alone.
fn remove_stale_temporaries(dest: &Path) {
    let Some(name) = dest.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let dir = match dest.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let prefix = format!(".{name}.");
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file
            .strip_prefix(&prefix)
            .and_then(|r| r.strip_suffix(".tmp"))
        else {
            continue;
        };
        let Some(pid) = rest.split('.').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        let path = entry.path();
        let size = entry.metadata().map(|m| m.len()).unwrap_or(0);
        if fs::remove_file(&path).is_ok() {
            eprintln!(
                "removed {} ({size} bytes), a temporary file of {} left by process {pid}, which is no longer running",
                path.display(),
                dest.display()
            );
        }
    }
}

/// The error [`write_atomic`] gives when `dest` exists and `policy` refuses to replace it,
/// for writers that want to fail before long work rather than at its end.
pub fn refuse_existing(dest: &Path, policy: OverwritePolicy) -> io::Result<()> {
    if policy == OverwritePolicy::Refuse && dest.exists() {
        return Err(io::Error::new(
            io::ErrorKind::AlreadyExists,
            format!(
                "{} already exists; refusing to overwrite it (choose another path or pass --force)",
                dest.display()
            ),
        ));
    }
    Ok(())
}

/// Writes a file atomically. `write` receives a buffered writer on a temporary file next
/// to `dest`; on success the temporary file is synced and renamed to `dest`; on any error
/// (from `write` or from the file system) it is removed and `dest` is left untouched.
pub fn write_atomic<E, F>(dest: &Path, policy: OverwritePolicy, write: F) -> Result<(), E>
where
    E: From<io::Error>,
    F: FnOnce(&mut io::BufWriter<fs::File>) -> Result<(), E>,
{
    refuse_existing(dest, policy)?;
    if let Some(dir) = dest.parent() {
        if !dir.as_os_str().is_empty() && !dir.exists() {
            fs::create_dir_all(dir)?;
        }
    }
    remove_stale_temporaries(dest);
    let tmp = temp_path(dest);
    let result = (|| -> Result<(), E> {
        let file = fs::File::create(&tmp)?;
        let mut buf = io::BufWriter::with_capacity(1 << 20, file);
        write(&mut buf)?;
        buf.flush()?;
        let file = buf.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        fs::rename(&tmp, dest)?;
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `dest` atomically (see [`write_atomic`]).
pub fn write_bytes_atomic(dest: &Path, policy: OverwritePolicy, bytes: &[u8]) -> io::Result<()> {
    write_atomic(dest, policy, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_refuses_to_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/out.txt");
        write_bytes_atomic(&p, OverwritePolicy::Refuse, b"one").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"one");
        let err = write_bytes_atomic(&p, OverwritePolicy::Refuse, b"two").unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::AlreadyExists);
        assert_eq!(fs::read(&p).unwrap(), b"one");
        write_bytes_atomic(&p, OverwritePolicy::Replace, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
    }

    #[test]
    fn failed_write_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.bin");
        let r: io::Result<()> = write_atomic(&p, OverwritePolicy::Refuse, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert!(!p.exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            0,
            "temp file removed"
        );
    }
}

/// The name of the lock file [`lock_dir`] keeps in a directory.
pub const LOCK_FILE: &str = ".diffmorl.lock";

/// What a job's output directory held before the job started, so that a job refused or
/// failed before it wrote anything worth keeping takes back what it made: the files named
/// that it created, and the directory when it created it and nothing else is left there.
#[derive(Debug, Clone)]
pub struct MadeHere {
    dir: PathBuf,
    made_dir: bool,
    made_files: Vec<&'static str>,
}

impl MadeHere {
    /// Notes which of `files` (names inside `dir`) and whether `dir` exist now.
    pub fn before(dir: &Path, files: &[&'static str]) -> Self {
        Self {
            dir: dir.to_path_buf(),
            made_dir: !dir.exists(),
            made_files: files
                .iter()
                .copied()
                .filter(|f| !dir.join(f).exists())
                .collect(),
        }
    }

    /// Runs `job`. When it fails, by an error or a panic (libtorch's failed allocations are
    /// panics), before `done` (the file whose presence means its work is kept, e.g. a
    /// checkpoint) exists, removes what it made; a panic then goes on unwinding.
    pub fn clean_up_after<T, E>(
        &self,
        done: &str,
        job: impl FnOnce() -> Result<T, E>,
    ) -> Result<T, E> {
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
        if !matches!(result, Ok(Ok(_))) && !self.dir.join(done).exists() {
            self.remove();
        }
        result.unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    }

    /// Removes the files and the directory the job made (best effort: the job's own error
    /// is the one to report).
    fn remove(&self) {
        for f in &self.made_files {
            let _ = fs::remove_file(self.dir.join(f));
        }
        if self.made_dir {
            let _ = fs::remove_dir(&self.dir);
        }
    }
}

/// Locks `dir` (an existing directory) for writing by this process until it exits: an
/// exclusive advisory lock on `dir/.diffmorl.lock`, which records the holder's process id.
/// A second diffmorl process that asks for the same directory (two `train` runs into one
/// `--out`, two experiment runners on one output folder) gets an error naming the holder
/// (the caller adds the directory), instead of both writing into it. The operating system drops the lock
/// when the holder exits, however it ends (`kill -9` included), so a stale lock file
/// blocks nothing. Asking again for a directory this process already holds succeeds.
pub fn lock_dir(dir: &Path) -> io::Result<()> {
    use std::collections::BTreeMap;
    use std::sync::Mutex;
    // The open lock files of this process, by directory: kept open (and so locked) until
    // the process exits.
    static HELD: Mutex<BTreeMap<PathBuf, fs::File>> = Mutex::new(BTreeMap::new());
    let key = fs::canonicalize(dir)?;
    let mut held = HELD.lock().unwrap_or_else(|e| e.into_inner());
    if held.contains_key(&key) {
        return Ok(());
    }
    let path = key.join(LOCK_FILE);
    let mut file = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(fs::TryLockError::WouldBlock) => {
            let holder = fs::read_to_string(&path).unwrap_or_default();
            let holder = holder.trim();
            let who = if holder.is_empty() {
                "another diffmorl process".to_string()
            } else {
                format!("another diffmorl process (pid {holder})")
            };
            return Err(io::Error::new(
                io::ErrorKind::WouldBlock,
                format!("in use by {who}; wait for it to finish or choose another directory"),
            ));
        }
        Err(fs::TryLockError::Error(e)) => return Err(e),
    }
    file.set_len(0)?;
    write!(file, "{}", std::process::id())?;
    held.insert(key, file);
    Ok(())
}

#[cfg(test)]
mod stale_tests {
    use super::*;

    #[test]
    fn temporaries_of_dead_processes_are_removed_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("data.safetensors");
        // A pid no process has (above the kernel's maximum), and this process's own.
        let dead = dir.path().join(".data.safetensors.4294967294.123.tmp");
        let live = dir
            .path()
            .join(format!(".data.safetensors.{}.456.tmp", std::process::id()));
        let other = dir.path().join(".other.safetensors.4294967294.1.tmp");
        for f in [&dead, &live, &other] {
            fs::write(f, b"partial").unwrap();
        }
        write_bytes_atomic(&dest, OverwritePolicy::Refuse, b"done").unwrap();
        assert_eq!(fs::read(&dest).unwrap(), b"done");
        if Path::new("/proc").is_dir() {
            assert!(!dead.exists());
        }
        assert!(live.exists(), "a running process's file is kept");
        assert!(other.exists(), "another output's file is kept");
    }
}

#[cfg(test)]
mod lock_tests {
    use super::*;

    #[test]
    fn a_directory_locked_by_this_process_can_be_asked_for_again() {
        let dir = tempfile::tempdir().unwrap();
        lock_dir(dir.path()).unwrap();
        lock_dir(dir.path()).unwrap();
        let pid = fs::read_to_string(dir.path().join(LOCK_FILE)).unwrap();
        assert_eq!(pid, std::process::id().to_string());
    }

    #[test]
    fn another_open_file_description_cannot_take_a_held_lock() {
        // What a second process meets: the held lock refuses another open of the file.
        let dir = tempfile::tempdir().unwrap();
        lock_dir(dir.path()).unwrap();
        let other = fs::File::open(dir.path().join(LOCK_FILE)).unwrap();
        assert!(matches!(
            other.try_lock(),
            Err(fs::TryLockError::WouldBlock)
        ));
    }

    #[test]
    fn a_missing_directory_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(lock_dir(&dir.path().join("absent")).is_err());
    }
}
