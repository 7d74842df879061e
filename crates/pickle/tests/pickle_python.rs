//! The pickle reader and writer against real Python + numpy.
//!
//! Python → Rust: `tests/fixtures/make_pickles.py` writes D4MORL-layout pickles
//! (protocols 2–5, float64/float32, plain dicts and `defaultdict`s, framed, unframed
//! and `pickletools.optimize`d) and a catch-all "misc" object in protocols 0–5, each
//! with an exact JSON sidecar; every value read here must match it bit for bit.
//!
//! Rust → Python: `PickleWriter` streams a dataset and a catch-all object;
//! `tests/fixtures/check_rust_pickle.py` loads them with `pickle` + numpy under
//! `-W error` and checks types, dtypes, shapes and every value.
//!
//! The interpreter is `$DIFFMORL_PYTHON` (set by `scripts/setup.sh` through
//! `.cargo/config.toml`), else `.venv/bin/python` at the workspace root.

use std::path::{Path, PathBuf};
use std::process::Command;

use diffmorl_pickle::{
    read_pickle, read_pickle_file, write_pickle, ArrayData, Limits, NdArray, PickleWriter, Value,
};
use serde_json::{json, Value as Json};

fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("DIFFMORL_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    if venv.exists() {
        return venv;
    }
    panic!(
        "no Python with numpy for the pickle tests: run scripts/setup.sh (it creates .venv with numpy \
         and sets DIFFMORL_PYTHON), or set DIFFMORL_PYTHON to an interpreter that has numpy"
    );
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn run_python(args: &[&std::ffi::OsStr]) {
    // -B: no __pycache__ in the source tree; -W error: numpy must load our pickles
    // without so much as a warning.
    let out = Command::new(python())
        .arg("-B")
        .arg("-W")
        .arg("error")
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run {}: {e} (run scripts/setup.sh)",
                python().display()
            )
        });
    assert!(
        out.status.success(),
        "python {:?} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        args,
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn hex(bytes: impl IntoIterator<Item = u8>) -> String {
    bytes.into_iter().map(|b| format!("{b:02x}")).collect()
}

/// The tagged encoding of `tests/fixtures/tagged.py`, from our side.
fn tagged(v: &Value) -> Json {
    match v {
        Value::None => json!({"t": "none"}),
        Value::Bool(b) => json!({"t": "bool", "v": b}),
        Value::Int(i) => json!({"t": "int", "v": i}),
        Value::Float(f) => json!({"t": "float", "bits": hex(f.to_be_bytes())}),
        Value::Str(s) => json!({"t": "str", "v": s}),
        Value::Bytes(b) => json!({"t": "bytes", "hex": hex(b.iter().copied())}),
        Value::List(items) => {
            json!({"t": "list", "v": items.iter().map(tagged).collect::<Vec<_>>()})
        }
        Value::Tuple(items) => {
            json!({"t": "tuple", "v": items.iter().map(tagged).collect::<Vec<_>>()})
        }
        Value::Dict(pairs) => json!({
            "t": "dict",
            "v": pairs.iter().map(|(k, x)| json!([tagged(k), tagged(x)])).collect::<Vec<_>>()
        }),
        Value::Array(a) => {
            let (dtype, bytes): (&str, Vec<u8>) = match &a.data {
                ArrayData::F64(v) => ("f8", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                ArrayData::F32(v) => ("f4", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                ArrayData::Bool(v) => ("b1", v.iter().map(|&x| u8::from(x)).collect()),
                ArrayData::I64(v) => ("i8", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                ArrayData::I32(v) => ("i4", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                ArrayData::U8(v) => ("u1", v.clone()),
            };
            json!({"t": "array", "dtype": dtype, "shape": a.shape, "hex": hex(bytes)})
        }
    }
}

/// Path of the first difference between two tagged encodings.
fn first_difference(a: &Json, b: &Json, path: &str) -> Option<String> {
    match (a, b) {
        (Json::Object(x), Json::Object(y)) => {
            if x.len() != y.len() || x.keys().any(|k| !y.contains_key(k)) {
                return Some(format!("{path}: {a} vs {b}"));
            }
            x.iter()
                .find_map(|(k, xv)| first_difference(xv, &y[k], &format!("{path}.{k}")))
        }
        (Json::Array(x), Json::Array(y)) => {
            if x.len() != y.len() {
                return Some(format!("{path}: length {} vs {}", x.len(), y.len()));
            }
            x.iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (xv, yv))| first_difference(xv, yv, &format!("{path}[{i}]")))
        }
        _ if a == b => None,
        _ => {
            let show = |j: &Json| {
                let s = j.to_string();
                if s.len() > 200 {
                    format!("{}...", &s[..200])
                } else {
                    s
                }
            };
            Some(format!("{path}: {} vs {}", show(a), show(b)))
        }
    }
}

fn generate_fixtures() -> (tempfile::TempDir, Vec<String>) {
    let dir = tempfile::tempdir().expect("temp dir");
    run_python(&[
        fixture("make_pickles.py").as_os_str(),
        dir.path().as_os_str(),
    ]);
    let manifest: Json =
        serde_json::from_slice(&std::fs::read(dir.path().join("manifest.json")).expect("manifest"))
            .expect("manifest json");
    let files = manifest["files"]
        .as_array()
        .expect("files")
        .iter()
        .map(|f| f.as_str().expect("name").to_string())
        .collect();
    (dir, files)
}

fn expected(dir: &Path, name: &str) -> Json {
    let side = std::fs::read(dir.join(format!("{name}.json"))).expect("sidecar");
    let mut j: Json = serde_json::from_slice(&side).expect("sidecar json");
    j["value"].take()
}

#[test]
fn python_pickles_read_exactly() {
    let (dir, files) = generate_fixtures();
    for f in [
        "d4morl_p2_f8.pkl",
        "d4morl_p5_f4.pkl",
        "d4morl_p4_defaultdict.pkl",
        "misc_p0.pkl",
    ] {
        assert!(
            files.iter().any(|x| x == f),
            "fixture script did not write {f}"
        );
    }
    for name in &files {
        let path = dir.path().join(name);
        let value = read_pickle_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        if let Some(d) = first_difference(&tagged(&value), &expected(dir.path(), name), "value") {
            panic!("{name}: read value differs from Python's: {d}");
        }
        // The streaming entry point agrees with the file one.
        let bytes = std::fs::read(&path).expect("read");
        let again = read_pickle(bytes.as_slice(), &Limits::default()).expect("read_pickle");
        assert_eq!(
            tagged(&again),
            tagged(&value),
            "{name}: read_pickle differs from read_pickle_file"
        );
    }
}

/// The D4MORL structure itself, checked field by field (beyond exact equality).
#[test]
fn d4morl_layout_is_usable() {
    let (dir, files) = generate_fixtures();
    for name in files.iter().filter(|f| f.starts_with("d4morl_")) {
        let value = read_pickle_file(&dir.path().join(name)).expect("read");
        let trajs = value
            .as_list()
            .unwrap_or_else(|| panic!("{name}: top level is not a list"));
        assert_eq!(trajs.len(), 6, "{name}");
        for (i, t) in trajs.iter().enumerate() {
            let get = |k: &str| {
                t.get(k)
                    .and_then(Value::as_array)
                    .unwrap_or_else(|| panic!("{name} traj {i}: no array {k}"))
            };
            let obs = get("observations");
            let steps = obs.shape[0];
            assert_eq!(obs.shape, vec![steps, 11], "{name}");
            assert_eq!(get("next_observations").shape, vec![steps, 11]);
            assert_eq!(get("actions").shape, vec![steps, 3]);
            assert_eq!(get("raw_rewards").shape, vec![steps, 2]);
            let term = get("terminals").as_bool_slice().expect("bool terminals");
            assert_eq!(term.len(), steps);
            assert!(term[steps - 1] && term[..steps - 1].iter().all(|&x| !x));
            let pref = get("preference").to_f64_vec();
            assert!(
                pref.chunks(2).all(|row| row == &pref[..2]),
                "{name}: preference rows differ"
            );
            let f32_file = name.contains("_f4");
            assert_eq!(obs.as_f32_slice().is_some(), f32_file, "{name}: dtype");
            assert_eq!(obs.as_f64_slice().is_some(), !f32_file, "{name}: dtype");
        }
    }
}

/// A catch-all object covering every Value variant and every writer code path.
fn catch_all() -> Value {
    let s = |x: &str| Value::Str(x.to_string());
    let big: Vec<f64> = (0..20_000).map(|i| (i as f64).sin() * 1e3).collect();
    Value::Dict(vec![
        (s("none"), Value::None),
        (
            s("bools"),
            Value::List(vec![Value::Bool(true), Value::Bool(false)]),
        ),
        (
            s("ints"),
            Value::List(
                [
                    0,
                    1,
                    -1,
                    255,
                    256,
                    65535,
                    65536,
                    -65536,
                    i32::MAX as i64,
                    i32::MIN as i64,
                    1 << 31,
                    i64::MAX,
                    i64::MIN,
                    -(1 << 40),
                ]
                .into_iter()
                .map(Value::Int)
                .collect(),
            ),
        ),
        (
            s("floats"),
            Value::List(
                [
                    0.0,
                    -0.0,
                    1.5,
                    f64::MIN_POSITIVE,
                    5e-324,
                    f64::MAX,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NAN,
                    0.1,
                ]
                .into_iter()
                .map(Value::Float)
                .collect(),
            ),
        ),
        (
            s("strings"),
            Value::List(vec![
                s(""),
                s("é ü ß 日本語 😀"),
                s("new\nline"),
                s(&"y".repeat(70_000)),
            ]),
        ),
        (
            s("bytes"),
            Value::List(vec![
                Value::Bytes(vec![]),
                Value::Bytes(vec![0, 255]),
                Value::Bytes(vec![7; 300]),
                Value::Bytes(vec![9; 70_000]),
            ]),
        ),
        (
            s("tuples"),
            Value::List(
                (0..6)
                    .map(|n| Value::Tuple((0..n).map(Value::Int).collect()))
                    .collect(),
            ),
        ),
        (
            s("long_list"),
            Value::List((0..2500).map(Value::Int).collect()),
        ),
        (s("one_item_list"), Value::List(vec![Value::Int(1)])),
        (
            s("long_dict"),
            Value::Dict(
                (0..1001)
                    .map(|i| (Value::Int(i), s(&format!("v{i}"))))
                    .collect(),
            ),
        ),
        (
            s("nested"),
            Value::List(vec![
                Value::List(vec![Value::List(vec![])]),
                Value::Dict(vec![]),
            ]),
        ),
        (Value::Int(7), s("int key")),
        (Value::Tuple(vec![Value::Int(1), s("a")]), s("tuple key")),
        (
            s("f8"),
            Value::Array(
                NdArray::new(
                    vec![2, 3],
                    ArrayData::F64(vec![1.0, -2.0, 3.5, f64::NAN, -0.0, 1e-300]),
                )
                .unwrap(),
            ),
        ),
        (
            s("f8_big"),
            Value::Array(NdArray::new(vec![100, 200], ArrayData::F64(big)).unwrap()),
        ),
        (
            s("f4"),
            Value::Array(NdArray::new(vec![3], ArrayData::F32(vec![0.1, -1.0, f32::MAX])).unwrap()),
        ),
        (
            s("bool"),
            Value::Array(
                NdArray::new(vec![2, 2], ArrayData::Bool(vec![true, false, false, true])).unwrap(),
            ),
        ),
        (
            s("i8"),
            Value::Array(NdArray::new(vec![2], ArrayData::I64(vec![i64::MIN, i64::MAX])).unwrap()),
        ),
        (
            s("i4"),
            Value::Array(NdArray::new(vec![1, 2], ArrayData::I32(vec![-5, 5])).unwrap()),
        ),
        (
            s("u1"),
            Value::Array(NdArray::new(vec![3], ArrayData::U8(vec![0, 128, 255])).unwrap()),
        ),
        (
            s("u1_big"),
            Value::Array(NdArray::new(vec![70_000], ArrayData::U8(vec![3; 70_000])).unwrap()),
        ),
        (
            s("zero_d"),
            Value::Array(NdArray::new(vec![], ArrayData::F64(vec![2.5])).unwrap()),
        ),
        (
            s("empty"),
            Value::Array(NdArray::new(vec![0, 5], ArrayData::F64(vec![])).unwrap()),
        ),
        (
            s("big_shape"),
            Value::Array(NdArray::new(vec![1, 1, 1, 1, 1], ArrayData::I32(vec![42])).unwrap()),
        ),
    ])
}

fn d4morl_trajectory(i: usize) -> Value {
    let t = 1 + (i * 37) % 120;
    let f = |cols: usize, salt: f64| {
        let data: Vec<f64> = (0..t * cols)
            .map(|k| (k as f64 * 0.37 + salt + i as f64).cos())
            .collect();
        Value::Array(NdArray::new(vec![t, cols], ArrayData::F64(data)).unwrap())
    };
    let w0 = (i % 11) as f64 / 10.0;
    let pref: Vec<f64> = (0..t).flat_map(|_| [w0, 1.0 - w0]).collect();
    let mut term = vec![false; t];
    term[t - 1] = true;
    Value::Dict(vec![
        (Value::Str("observations".into()), f(11, 0.0)),
        (Value::Str("actions".into()), f(3, 1.0)),
        (Value::Str("next_observations".into()), f(11, 2.0)),
        (
            Value::Str("preference".into()),
            Value::Array(NdArray::new(vec![t, 2], ArrayData::F64(pref)).unwrap()),
        ),
        (
            Value::Str("terminals".into()),
            Value::Array(NdArray::new(vec![t], ArrayData::Bool(term)).unwrap()),
        ),
        (Value::Str("raw_rewards".into()), f(2, 3.0)),
    ])
}

fn check_with_python(pkl: &Path, value: &Value, d4morl: bool) {
    let side = pkl.with_extension("json");
    std::fs::write(
        &side,
        serde_json::to_vec(&json!({"value": tagged(value)})).unwrap(),
    )
    .unwrap();
    let mut args = vec![
        fixture("check_rust_pickle.py").into_os_string(),
        pkl.into(),
        side.into(),
    ];
    if d4morl {
        args.push("--d4morl".into());
    }
    let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    run_python(&refs);
}

#[test]
fn rust_written_dataset_loads_in_python() {
    let dir = tempfile::tempdir().unwrap();
    // 1 234 trajectories: more than one APPENDS batch of 1000, streamed one at a time.
    let n = 1234;
    for framing in [true, false] {
        let path = dir.path().join(format!("rust_d4morl_{framing}.pkl"));
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut w = PickleWriter::with_framing(file, framing).unwrap();
        w.begin_list().unwrap();
        for i in 0..n {
            w.write_value(&d4morl_trajectory(i)).unwrap();
        }
        w.end_list().unwrap();
        w.finish().unwrap();
        let expect = Value::List((0..n).map(d4morl_trajectory).collect());
        assert_eq!(
            read_pickle_file(&path).unwrap(),
            expect,
            "our own reader, framing={framing}"
        );
        check_with_python(&path, &expect, true);
    }
}

#[test]
fn rust_written_values_load_in_python() {
    let dir = tempfile::tempdir().unwrap();
    let value = catch_all();
    let path = dir.path().join("rust_misc.pkl");
    write_pickle(std::fs::File::create(&path).unwrap(), &value).unwrap();
    let back = read_pickle_file(&path).unwrap();
    assert_eq!(
        tagged(&back),
        tagged(&value),
        "round trip through our reader"
    );
    check_with_python(&path, &value, false);

    // Nested streaming lists and an empty one.
    let path = dir.path().join("rust_nested.pkl");
    let mut w = PickleWriter::new(std::fs::File::create(&path).unwrap()).unwrap();
    w.begin_list().unwrap();
    w.begin_list().unwrap();
    w.end_list().unwrap();
    w.begin_list().unwrap();
    for i in 0..1001 {
        w.write_value(&Value::Int(i)).unwrap();
    }
    w.end_list().unwrap();
    w.write_value(&value).unwrap();
    w.end_list().unwrap();
    w.finish().unwrap();
    let expect = Value::List(vec![
        Value::List(vec![]),
        Value::List((0..1001).map(Value::Int).collect()),
        value,
    ]);
    assert_eq!(tagged(&read_pickle_file(&path).unwrap()), tagged(&expect));
    check_with_python(&path, &expect, false);
}

/// Writes `script` (Python, with `out` the output path) and runs it.
fn python_writes(script: &str, out: &Path) {
    let file = out.with_extension("py");
    std::fs::write(&file, script).unwrap();
    run_python(&[file.as_os_str(), out.as_os_str()]);
}

const TRAJECTORIES_PY: &str = r#"
import pickle, sys
import numpy as np

def traj(t, seed):
    r = np.random.default_rng(seed)
    return {
        "observations": r.normal(size=(t, 2)),
        "actions": r.normal(size=(t, 2)),
        "next_observations": r.normal(size=(t, 2)),
        "raw_rewards": r.normal(size=(t, 2)),
        "preference": np.tile([0.3, 0.7], (t, 1)),
        "terminals": np.ones(t, dtype=bool),
    }

LENGTHS = [1, 1]
with open(sys.argv[1], "wb") as f:
    pickle.dump([traj(t, i) for i, t in enumerate(LENGTHS)], f, protocol=4)
"#;

/// CPython pickles the 1-byte `terminals` of two one-step trajectories as one bytes
/// object (single bytes are cached) that the second array reaches through the memo; the
/// reader accepts it, and each trajectory gets its own copy.
#[test]
fn arrays_sharing_a_small_buffer_through_the_memo_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("one-step.pkl");
    python_writes(TRAJECTORIES_PY, &out);
    let d = diffmorl_data::d4morl::read(&out).unwrap();
    assert_eq!(d.len(), 2);
    for i in 0..2 {
        assert_eq!(d.trajectory(i).terminals, [true]);
    }
}

/// A length-0 trajectory gets the same message from a pickle as from a native file.
#[test]
fn an_empty_trajectory_gets_the_same_message_from_a_pickle_and_a_native_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("empty.pkl");
    python_writes(&TRAJECTORIES_PY.replace("[1, 1]", "[3, 0, 2]"), &out);
    let e = diffmorl_data::d4morl::read(&out).unwrap_err().to_string();
    assert!(
        e.ends_with(
            "trajectory 1, field 'terminals': trajectory has 0 steps (expected at least 1)"
        ),
        "{e}"
    );
    assert!(!e.contains("already"), "{e}");
}
