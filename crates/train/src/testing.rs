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

/// `config` (a method's configuration as JSON) in the flat layout runs were written in
/// before the shared settings were nested (`train.steps` → `train_steps`, `data.augmentation`
/// → `augmentation`; [`diffmorl_core::config::NESTED_KEYS`]), to test that such runs still
/// load.
pub fn flat_layout(config: &mut serde_json::Value) {
    let obj = config.as_object_mut().expect("a configuration is a table");
    for (flat, nested) in diffmorl_core::config::NESTED_KEYS {
        let (section, key) = nested.split_once('.').expect("dotted");
        if let Some(v) = obj
            .get_mut(section)
            .and_then(|s| s.as_object_mut())
            .and_then(|s| s.remove(key))
        {
            obj.insert(flat.to_string(), v);
        }
    }
    for section in ["train", "data"] {
        if obj
            .get(section)
            .is_some_and(|s| s.as_object().is_some_and(|o| o.is_empty()))
        {
            obj.remove(section);
        }
    }
}

/// Rewrites the run's `config.json` and its checkpoint's configuration (in the `meta` of
/// the safetensors header; the tensors' bytes are kept) by `edit`, as an older version of
/// diffmorl would have written them.
pub fn rewrite_recorded_config(run_dir: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let config_path = run_dir.join("config.json");
    let mut config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&config_path).unwrap()).unwrap();
    edit(&mut config);
    std::fs::write(&config_path, serde_json::to_vec_pretty(&config).unwrap()).unwrap();

    let path = run_dir.join(crate::checkpoint::CHECKPOINT_FILE);
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let meta = header["__metadata__"]["meta"].as_str().unwrap().to_string();
    let mut meta: serde_json::Value = serde_json::from_str(&meta).unwrap();
    edit(&mut meta["config"]);
    header["__metadata__"]["meta"] = serde_json::Value::String(meta.to_string());
    let mut text = serde_json::to_vec(&header).unwrap();
    // The tensors start at an 8-byte boundary, as safetensors writes them.
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    std::fs::write(&path, out).unwrap();
}
