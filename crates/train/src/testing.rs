//! What every method's tests share: the resume check of `ARCHITECTURE.md`'s "adding a
//! method" checklist. Test support: it panics on failure instead of returning errors.

use std::fmt::Display;
use std::path::Path;

use diffmorl_data::Dataset;

use crate::checkpoint::{TrainOutcome, TrainProgress};
use crate::run::TrainRequest;

/// Trains `full` straight into `dir/straight`; trains `half` into `dir/halves`, checks that
/// a second new run there is refused with a pointer to `--resume`, and resumes it to `full`.
/// Returns the bytes of the two final checkpoints, which a method that resumes bit for bit
/// writes equal.
pub fn straight_and_resumed<C, E: Display>(
    train: impl Fn(&TrainRequest<'_, C>, &mut dyn FnMut(&TrainProgress)) -> Result<TrainOutcome, E>,
    full: &C,
    half: &C,
    dataset: &Dataset,
    dir: &Path,
) -> (Vec<u8>, Vec<u8>) {
    let (straight, halves) = (dir.join("straight"), dir.join("halves"));
    let run = |config: &C, run_dir: &Path, resume: bool| {
        let request = TrainRequest::new(config, dataset, run_dir)
            .named("d")
            .resume(resume);
        train(&request, &mut |_| {})
    };
    let expect = |r: Result<TrainOutcome, E>| {
        if let Err(e) = r {
            panic!("{e}");
        }
    };
    expect(run(full, &straight, false));
    expect(run(half, &halves, false));
    match run(half, &halves, false) {
        Ok(_) => panic!("a second new run in {} was not refused", halves.display()),
        Err(e) => assert!(e.to_string().contains("--resume"), "{e}"),
    }
    expect(run(full, &halves, true));
    let read = |d: &Path| std::fs::read(d.join("checkpoint.safetensors")).unwrap();
    (read(&straight), read(&halves))
}
