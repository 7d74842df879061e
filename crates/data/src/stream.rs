//! Writing a dataset while its trajectories arrive, with memory bounded independently of
//! their number: `dataset generate` of D4MORL's 50 000 trajectories (about 6 GB in memory)
//! streams to disk instead.
//!
//! A [`TrajectorySink`] receives trajectories in order; [`DatasetBuilder`] is the in-memory
//! one. [`write_streamed`] opens the file sink for a path's format, hands it to a producer
//! and finishes the file atomically. The bytes equal those [`crate::save`] writes for the
//! same trajectories:
//! - `.pkl`: the D4MORL list is written element by element through the pickle writer,
//!   which holds one trajectory at a time;
//! - `.safetensors`: safetensors puts a header with every tensor's size before the data,
//!   so each tensor is spilled to its own temporary file next to the destination and the
//!   file is assembled from them at the end (the disk briefly holds the dataset twice).

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use diffmorl_core::io::refuse_existing;
use diffmorl_core::tensorfile::{write_safetensors, ElementType, TensorData, TensorEntry};
use diffmorl_core::{write_atomic, OverwritePolicy};

use crate::dataset::{check_trajectory, DatasetBuilder, DatasetMeta, TrajectoryRef};
use crate::pickle::PickleWriter;
use crate::{d4morl, native, DataError, Format};

/// Where trajectories go, one after another.
pub trait TrajectorySink {
    /// Appends one trajectory after checking it as [`DatasetBuilder::push`] does.
    fn push(&mut self, t: TrajectoryRef<'_>) -> Result<(), DataError>;
    /// Number of trajectories appended so far.
    fn len(&self) -> usize;
    /// True if nothing was appended yet.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl TrajectorySink for DatasetBuilder {
    fn push(&mut self, t: TrajectoryRef<'_>) -> Result<(), DataError> {
        DatasetBuilder::push(self, t)
    }
    fn len(&self) -> usize {
        DatasetBuilder::len(self)
    }
}

/// What [`write_streamed`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    /// Trajectories in the file.
    pub trajectories: usize,
    /// Steps over all of them.
    pub steps: usize,
}

fn io_err(path: &Path) -> impl Fn(io::Error) -> DataError + '_ {
    move |source| DataError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes the dataset that `produce` pushes into the sink it is given to `path` (format by
/// extension), atomically: on an error from `produce` or the file system nothing is left at
/// `path` and the temporary files are removed. An empty dataset is an error, as for
/// [`crate::save`].
pub fn write_streamed(
    path: &Path,
    meta: &DatasetMeta,
    policy: OverwritePolicy,
    produce: impl FnOnce(&mut dyn TrajectorySink) -> Result<(), DataError>,
) -> Result<Written, DataError> {
    match Format::from_path(path)? {
        Format::D4morlPickle => write_pickle(path, meta, policy, produce),
        Format::Native => write_native(path, meta, policy, produce),
    }
}

struct PickleSink<'a, W: Write> {
    out: PickleWriter<W>,
    meta: &'a DatasetMeta,
    path: &'a Path,
    written: Written,
}

impl<W: Write> TrajectorySink for PickleSink<'_, W> {
    fn push(&mut self, t: TrajectoryRef<'_>) -> Result<(), DataError> {
        check_trajectory(self.meta, self.written.trajectories, &t)?;
        self.written.steps += t.len();
        self.written.trajectories += 1;
        self.out
            .write_value(&d4morl::trajectory_value(self.meta, t))
            .map_err(io_err(self.path))
    }
    fn len(&self) -> usize {
        self.written.trajectories
    }
}

/// An error of the producer, carried out of `write_atomic`'s closure (which speaks
/// `io::Error`) unchanged.
enum Failure {
    Io(io::Error),
    Data(DataError),
}

impl From<io::Error> for Failure {
    fn from(e: io::Error) -> Self {
        Failure::Io(e)
    }
}

fn write_pickle(
    path: &Path,
    meta: &DatasetMeta,
    policy: OverwritePolicy,
    produce: impl FnOnce(&mut dyn TrajectorySink) -> Result<(), DataError>,
) -> Result<Written, DataError> {
    let mut written = Written {
        trajectories: 0,
        steps: 0,
    };
    let result = write_atomic(path, policy, |w| -> Result<(), Failure> {
        let mut out = PickleWriter::new(w)?;
        out.begin_list()?;
        let mut sink = PickleSink {
            out,
            meta,
            path,
            written,
        };
        produce(&mut sink).map_err(Failure::Data)?;
        if sink.is_empty() {
            return Err(Failure::Data(DataError::Empty {
                path: Some(path.to_path_buf()),
            }));
        }
        written = sink.written;
        sink.out.end_list()?;
        sink.out.finish()?;
        Ok(())
    });
    match result {
        Ok(()) => Ok(written),
        Err(Failure::Data(e)) => Err(e),
        Err(Failure::Io(e)) => Err(io_err(path)(e)),
    }
}

/// The native format's tensors, each spilled to a file while trajectories arrive.
struct SpillSink<'a> {
    meta: &'a DatasetMeta,
    dir: &'a Path,
    files: [BufWriter<File>; 7],
    written: Written,
}

/// The spill files, in the order of the native format's tensors.
const SPILLED: [(&str, ElementType); 7] = [
    ("offsets", ElementType::I64),
    ("preferences", ElementType::F64),
    ("observations", ElementType::F32),
    ("next_observations", ElementType::F32),
    ("actions", ElementType::F32),
    ("raw_rewards", ElementType::F64),
    ("terminals", ElementType::U8),
];

impl SpillSink<'_> {
    /// Appends `values` to spill file `k` as little-endian bytes.
    fn write<const N: usize, T: Copy>(
        &mut self,
        k: usize,
        values: &[T],
        bytes: fn(T) -> [u8; N],
    ) -> io::Result<()> {
        let buf: Vec<u8> = values.iter().flat_map(|&x| bytes(x)).collect();
        self.files[k].write_all(&buf)
    }

    fn append(&mut self, t: &TrajectoryRef<'_>) -> io::Result<()> {
        let end = (self.written.steps + t.len()) as i64;
        self.write(0, &[end], i64::to_le_bytes)?;
        self.write(1, t.preference, f64::to_le_bytes)?;
        self.write(2, t.observations, f32::to_le_bytes)?;
        self.write(3, t.next_observations, f32::to_le_bytes)?;
        self.write(4, t.actions, f32::to_le_bytes)?;
        self.write(5, t.raw_rewards, f64::to_le_bytes)?;
        self.write(6, t.terminals, |b: bool| [b as u8])
    }
}

impl TrajectorySink for SpillSink<'_> {
    fn push(&mut self, t: TrajectoryRef<'_>) -> Result<(), DataError> {
        check_trajectory(self.meta, self.written.trajectories, &t)?;
        self.append(&t).map_err(io_err(self.dir))?;
        self.written.steps += t.len();
        self.written.trajectories += 1;
        Ok(())
    }
    fn len(&self) -> usize {
        self.written.trajectories
    }
}

/// Removes the spill folder however the write ends.
struct SpillDir(PathBuf);

impl Drop for SpillDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

fn write_native(
    path: &Path,
    meta: &DatasetMeta,
    policy: OverwritePolicy,
    produce: impl FnOnce(&mut dyn TrajectorySink) -> Result<(), DataError>,
) -> Result<Written, DataError> {
    // Checked before the (long) generation; write_atomic checks it again at the end.
    refuse_existing(path, policy).map_err(io_err(path))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(parent).map_err(io_err(parent))?;
    let dir = SpillDir(parent.join(format!(".{name}.spill-{}", std::process::id())));
    let _ = fs::remove_dir_all(&dir.0);
    fs::create_dir(&dir.0).map_err(io_err(&dir.0))?;
    let open = |k: usize| -> Result<BufWriter<File>, DataError> {
        let p = dir.0.join(SPILLED[k].0);
        let f = File::create(&p).map_err(io_err(&p))?;
        Ok(BufWriter::with_capacity(1 << 20, f))
    };
    let files = [
        open(0)?,
        open(1)?,
        open(2)?,
        open(3)?,
        open(4)?,
        open(5)?,
        open(6)?,
    ];
    let mut sink = SpillSink {
        meta,
        dir: &dir.0,
        files,
        written: Written {
            trajectories: 0,
            steps: 0,
        },
    };
    // offsets starts with 0.
    sink.write(0, &[0i64], i64::to_le_bytes)
        .map_err(io_err(&dir.0))?;
    produce(&mut sink)?;
    if sink.is_empty() {
        return Err(DataError::Empty {
            path: Some(path.to_path_buf()),
        });
    }
    let written = sink.written;
    for f in sink.files {
        f.into_inner().map_err(|e| io_err(&dir.0)(e.into_error()))?;
    }
    let (m, n) = (written.trajectories, written.steps);
    let shapes: [Vec<usize>; 7] = [
        vec![m + 1],
        vec![m, meta.n_objectives],
        vec![n, meta.obs_dim],
        vec![n, meta.obs_dim],
        vec![n, meta.act_dim],
        vec![n, meta.n_objectives],
        vec![n],
    ];
    let paths: Vec<PathBuf> = SPILLED.iter().map(|(t, _)| dir.0.join(t)).collect();
    let tensors: Vec<TensorEntry<'_>> = SPILLED
        .iter()
        .zip(shapes)
        .zip(&paths)
        .map(|(((tensor, element), shape), file)| {
            let values = shape.iter().product();
            TensorEntry::new(
                *tensor,
                shape,
                TensorData::File {
                    element: *element,
                    values,
                    path: file,
                },
            )
        })
        .collect();
    write_safetensors(path, policy, &tensors, &native::metadata(meta)).map_err(io_err(path))?;
    Ok(written)
}
