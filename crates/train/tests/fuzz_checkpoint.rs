//! Mutation fuzzing of the checkpoint loader (`--run DIR` and `--resume` read a file a user
//! may have damaged or been sent): a valid checkpoint is damaged in seeded random ways and
//! loading it, and copying its weights into a network, must give an `Ok` or an `Err`, never
//! a panic. Cases per run: `DIFFMORL_FUZZ_CASES` (default 1000).

use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_train::checkpoint::{save, Checkpoint, CheckpointParts};
use tch::{nn, Device, Kind};

fn cases() -> usize {
    std::env::var("DIFFMORL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// A small xorshift generator (seeded below), so this test needs no random-number crate.
fn next(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

fn mutate(bytes: &[u8], state: &mut u64) -> Vec<u8> {
    let mut out = bytes.to_vec();
    for _ in 0..1 + next(state) % 4 {
        if out.is_empty() {
            out.push(next(state) as u8);
            continue;
        }
        let at = (next(state) % out.len() as u64) as usize;
        let room = (out.len() - at).clamp(1, 16) as u64;
        match next(state) % 5 {
            0 => out[at] ^= 1 << (next(state) % 8),
            1 => out[at] = next(state) as u8,
            2 => out.truncate(at),
            3 => {
                let len = 1 + (next(state) % room) as usize;
                let chunk = out[at..(at + len).min(out.len())].to_vec();
                let to = (next(state) % (out.len() as u64 + 1)) as usize;
                out.splice(to..to, chunk);
            }
            _ => {
                let len = 1 + (next(state) % room) as usize;
                out.drain(at..(at + len).min(out.len()));
            }
        }
    }
    out
}

#[test]
fn the_checkpoint_loader_never_panics_on_damaged_checkpoints() {
    let dir = tempfile::tempdir().unwrap();
    let vs = nn::VarStore::new(Device::Cpu);
    let layer = vs.root() / "layer";
    let _w = layer.var("weight", &[3, 2], nn::Init::Const(0.5));
    let _b = layer.var("bias", &[3], nn::Init::Const(-1.0));
    let adam = Adam::new(trainable_by_name(&vs, &[]), 1e-3);
    let meta = serde_json::json!({"algo": "fuzz", "config": {"train_steps": 3}});
    save(
        dir.path(),
        &CheckpointParts {
            step: 3,
            meta: &meta,
            model: &vs,
            ema: None,
            adam: &adam,
        },
    )
    .unwrap();
    let file = dir.path().join("checkpoint.safetensors");
    let seed = std::fs::read(&file).unwrap();
    let loaded: Checkpoint<serde_json::Value> = Checkpoint::load(dir.path()).unwrap();
    assert_eq!(loaded.step, 3);

    let case_dir = dir.path().join("case");
    std::fs::create_dir_all(&case_dir).unwrap();
    let case = case_dir.join("checkpoint.safetensors");
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let (mut read, mut refused) = (0, 0);
    for k in 0..cases() {
        let bytes = mutate(&seed, &mut state);
        std::fs::write(&case, &bytes).unwrap();
        let outcome = std::panic::catch_unwind(|| {
            let Ok(c) = Checkpoint::<serde_json::Value>::load(&case_dir) else {
                return false;
            };
            let mut target = nn::VarStore::new(Device::Cpu);
            let layer = target.root() / "layer";
            let _w = layer.var("weight", &[3, 2], nn::Init::Const(0.0));
            let _b = layer.var("bias", &[3], nn::Init::Const(0.0));
            let ok = c.load_into("model", &mut target).is_ok();
            // What was copied in is what the file holds, finite or not; reading it works.
            let _ = target.variables()["layer.bias"]
                .sum(Kind::Float)
                .double_value(&[]);
            ok
        });
        match outcome {
            Ok(true) => read += 1,
            Ok(false) => refused += 1,
            Err(_) => {
                let keep =
                    std::env::temp_dir().join(format!("diffmorl-fuzz-checkpoint-{k}.safetensors"));
                std::fs::write(&keep, &bytes).unwrap();
                panic!("case {k} panicked; its input is {}", keep.display());
            }
        }
    }
    assert!(refused > 0, "no damaged checkpoint was refused");
    eprintln!("checkpoint: {read} damaged files loaded, {refused} refused");
}
