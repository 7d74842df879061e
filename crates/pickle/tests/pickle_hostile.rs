//! The pickle reader against malformed and hostile input: it must return an error
//! (naming the opcode and byte offset) or a value, never panic, never run anything and
//! never allocate without bound.
//!
//! A counting global allocator records the largest single allocation made anywhere in
//! this test binary; every test checks it stayed far below what the hostile length
//! fields claim.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use diffmorl_pickle::{
    read_pickle, write_pickle, ArrayData, Limits, NdArray, PickleError, PickleWriter, Value,
};

struct CountingAlloc;

static LARGEST_ALLOC: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator; only records sizes.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST_ALLOC.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST_ALLOC.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST_ALLOC.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// No test here legitimately needs a single allocation anywhere near this.
const ALLOC_CEILING: usize = 64 << 20;

fn assert_no_huge_allocation() {
    let largest = LARGEST_ALLOC.load(Ordering::Relaxed);
    assert!(
        largest < ALLOC_CEILING,
        "largest single allocation was {largest} bytes (ceiling {ALLOC_CEILING})"
    );
}

// Small pickles written by CPython 3.11 + numpy 2.4 (hex), so this test needs no Python.
/// `np.arange(6.).reshape(2, 3)`, protocol 2 (`_codecs.encode` bytes).
const P2_ARRAY: &str = "8002636e756d70792e5f636f72652e6d756c746961727261790a5f7265636f6e7374727563740a7100636e756d70790a6e6461727261790a71014b00857102635f636f646563730a656e636f64650a7103580100000062710458060000006c6174696e317105867106527107877108527109284b014b024b0386710a636e756d70790a64747970650a710b58020000006638710c898887710d52710e284b0358010000003c710f4e4e4e4affffffff4affffffff4b007471106289680358310000000000000000000000000000000000c3b03f000000000000004000000000000008400000000000001040000000000000144071116805867112527113747114622e";
/// The same array in Fortran order, protocol 5 (`_frombuffer`, BYTEARRAY8).
const P5_FORTRAN: &str = "800595a6000000000000008c136e756d70792e5f636f72652e6e756d65726963948c0b5f66726f6d6275666665729493942896300000000000000000000000000000000000000000000840000000000000f03f000000000000104000000000000000400000000000001440948c056e756d7079948c0564747970659493948c02663894898887945294284b038c013c944e4e4e4affffffff4affffffff4b007494624b024b0386948c014694749452942e";
/// `[defaultdict(list, observations=(2,2) f8, terminals=[False, True])]`, protocol 2.
const P2_DEFAULTDICT: &str = "80025d710063636f6c6c656374696f6e730a64656661756c74646963740a7101635f5f6275696c74696e5f5f0a6c6973740a710285710352710428580c0000006f62736572766174696f6e737105636e756d70792e5f636f72652e6d756c746961727261790a5f7265636f6e7374727563740a7106636e756d70790a6e6461727261790a71074b00857108635f636f646563730a656e636f64650a7109580100000062710a58060000006c6174696e31710b86710c52710d87710e52710f284b014b024b02867110636e756d70790a64747970650a71115802000000663871128988877113527114284b0358010000003c71154e4e4e4affffffff4affffffff4b007471166289680958210000000000000000000000000000000000c3b03f000000000000004000000000000008407117680b86711852711974711a6258090000007465726d696e616c73711b680668074b0085711c680d87711d52711e284b014b0285711f68115802000000623171208988877121527122284b0358010000007c71234e4e4e4affffffff4affffffff4b0074712462896809580200000000017125680b8671265271277471286275612e";
/// `[d, dict(d)]` for the defaultdict above (arrays shared via the memo), protocol 4.
const P4_DEFAULTDICT: &str = "80049552010000000000005d94288c0b636f6c6c656374696f6e73948c0b64656661756c74646963749493948c086275696c74696e73948c046c69737494939485945294288c0c6f62736572766174696f6e73948c166e756d70792e5f636f72652e6d756c74696172726179948c0c5f7265636f6e7374727563749493948c056e756d7079948c076e6461727261799493944b0085944301629487945294284b014b024b028694680d8c0564747970659493948c02663894898887945294284b038c013c944e4e4e4affffffff4affffffff4b007494628943200000000000000000000000000000f03f00000000000000400000000000000840947494628c097465726d696e616c7394680c680f4b008594681187945294284b014b02859468168c02623194898887945294284b038c017c944e4e4e4affffffff4affffffff4b00749462894302000194749462757d942868096813681e682175652e";
/// `[1, -2, 3.5, 'é', b'\x00\xff', (1, (2,)), {'k': None, 'b': True}, 2**40]`, protocol 0.
const P0_MIXED: &str = "286c70300a49310a61492d320a6146332e350a6156e90a70310a61635f636f646563730a656e636f64650a70320a28565c7530303030ff0a70330a566c6174696e310a70340a7470350a5270360a612849310a2849320a7470370a7470380a61286470390a566b0a7031300a4e7356620a7031310a4930310a73614c313039393531313632373737364c0a612e";

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

fn rust_written(framing: bool) -> Vec<u8> {
    let arr = |shape: Vec<usize>, data: ArrayData| {
        Value::Array(NdArray::new(shape, data).expect("shape"))
    };
    let traj = Value::Dict(vec![
        (
            Value::Str("observations".into()),
            arr(vec![2, 2], ArrayData::F64(vec![0.5, -1.0, 2.0, 1e9])),
        ),
        (
            Value::Str("terminals".into()),
            arr(vec![2], ArrayData::Bool(vec![false, true])),
        ),
        (
            Value::Str("ids".into()),
            arr(vec![3], ArrayData::I32(vec![1, -2, 3])),
        ),
        (
            Value::Str("meta".into()),
            Value::Tuple(vec![Value::Int(-70_000), Value::Float(0.25), Value::None]),
        ),
    ]);
    let mut w = PickleWriter::with_framing(Vec::new(), framing).expect("writer");
    w.begin_list().expect("list");
    w.write_value(&traj).expect("value");
    w.write_value(&traj).expect("value");
    w.end_list().expect("end");
    w.finish().expect("finish")
}

fn valid_pickles() -> Vec<(&'static str, Vec<u8>)> {
    vec![
        ("p2 array", unhex(P2_ARRAY)),
        ("p5 fortran", unhex(P5_FORTRAN)),
        ("p2 defaultdict", unhex(P2_DEFAULTDICT)),
        ("p4 defaultdict", unhex(P4_DEFAULTDICT)),
        ("p0 mixed", unhex(P0_MIXED)),
        ("rust framed", rust_written(true)),
        ("rust unframed", rust_written(false)),
    ]
}

/// Reads with the limits `read_pickle_file` would use for this input.
fn read_sized(b: &[u8]) -> Result<Value, PickleError> {
    read_pickle(b, &Limits::for_input_len(b.len() as u64))
}

/// Reads as an unknown-length stream with default limits.
fn read_stream(b: &[u8]) -> Result<Value, PickleError> {
    read_pickle(b, &Limits::default())
}

fn err_of(b: &[u8]) -> PickleError {
    match read_sized(b) {
        Ok(v) => panic!("expected an error, got {v:?}"),
        Err(e) => e,
    }
}

/// Deterministic xorshift64* generator (no dependency, reproducible failures).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

// ------------------------------------------------------------------ builders

fn global(module: &str, name: &str) -> Vec<u8> {
    [b"c", module.as_bytes(), b"\n", name.as_bytes(), b"\n"].concat()
}

fn binunicode(s: &str) -> Vec<u8> {
    [&[b'X'][..], &(s.len() as u32).to_le_bytes(), s.as_bytes()].concat()
}

fn binint(v: i32) -> Vec<u8> {
    [&[b'J'][..], &v.to_le_bytes()].concat()
}

/// A protocol-2 `numpy.dtype(code)` with BUILD state (3, order, None, None, None, -1, -1, 0).
fn dtype(code: &str, order: &str) -> Vec<u8> {
    [
        global("numpy", "dtype"),
        binunicode(code),
        vec![0x89, 0x88, 0x87, b'R', b'(', b'K', 3],
        binunicode(order),
        b"NNN".to_vec(),
        binint(-1),
        binint(-1),
        vec![b'K', 0, b't', b'b'],
    ]
    .concat()
}

/// A protocol-2 `_reconstruct` array pickle with the given parts.
fn array_pickle(shape: &[i64], dtype_part: &[u8], fortran: bool, raw: &[u8]) -> Vec<u8> {
    let mut p = vec![0x80, 2];
    p.extend(global("numpy.core.multiarray", "_reconstruct"));
    p.extend(global("numpy", "ndarray"));
    p.extend([b'K', 0, 0x85, b'C', 1, b'b', 0x87, b'R']);
    p.extend([b'(', b'K', 1, b'(']);
    for &d in shape {
        p.push(0x8a); // LONG1 with 8 bytes, so any i64 fits
        p.push(8);
        p.extend(d.to_le_bytes());
    }
    p.push(b't');
    p.extend(dtype_part);
    p.push(if fortran { 0x88 } else { 0x89 });
    p.push(b'B');
    p.extend((raw.len() as u32).to_le_bytes());
    p.extend(raw);
    p.extend([b't', b'b', b'.']);
    p
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

// ------------------------------------------------------------------ tests

#[test]
fn valid_fixtures_read() {
    let arr = read_sized(&unhex(P2_ARRAY)).expect("p2 array");
    let a = arr.as_array().expect("array");
    assert_eq!(a.shape, vec![2, 3]);
    assert_eq!(a.as_f64_slice(), Some(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0][..]));
    let f = read_sized(&unhex(P5_FORTRAN)).expect("p5 fortran");
    assert_eq!(
        f, arr,
        "Fortran-order protocol-5 array must read as the same C-order array"
    );
    let dd = read_sized(&unhex(P4_DEFAULTDICT)).expect("p4");
    let l = dd.as_list().expect("list");
    assert_eq!(l.len(), 2);
    assert_eq!(l[0], l[1], "shared arrays are copied into both dicts");
    assert_eq!(
        l[0].get("terminals")
            .and_then(Value::as_array)
            .and_then(NdArray::as_bool_slice),
        Some(&[false, true][..])
    );
    let mixed = read_sized(&unhex(P0_MIXED)).expect("p0");
    assert_eq!(
        mixed,
        Value::List(vec![
            Value::Int(1),
            Value::Int(-2),
            Value::Float(3.5),
            Value::Str("é".into()),
            Value::Bytes(vec![0, 255]),
            Value::Tuple(vec![Value::Int(1), Value::Tuple(vec![Value::Int(2)])]),
            Value::Dict(vec![
                (Value::Str("k".into()), Value::None),
                (Value::Str("b".into()), Value::Bool(true))
            ]),
            Value::Int(1 << 40),
        ])
    );
    for (name, p) in valid_pickles() {
        let a = read_sized(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        let b = read_stream(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(a, b, "{name}");
    }
    assert_no_huge_allocation();
}

#[test]
fn truncation_at_every_offset_is_an_error() {
    for (name, p) in valid_pickles() {
        for cut in 0..p.len() {
            let part = &p[..cut];
            for (how, r) in [("sized", read_sized(part)), ("stream", read_stream(part))] {
                match r {
                    Ok(v) => panic!("{name}: prefix of {cut} bytes read ({how}) as {v:?}"),
                    Err(PickleError::Truncated { offset, .. }) => {
                        assert!(
                            offset <= cut as u64,
                            "{name}: truncation offset {offset} beyond {cut}"
                        )
                    }
                    // A length field claiming more than the (cut) input holds.
                    Err(PickleError::LimitExceeded { .. }) if how == "sized" => {}
                    Err(e) => panic!("{name}: prefix of {cut} bytes ({how}): unexpected error {e}"),
                }
            }
        }
    }
    let e = err_of(b"\x80\x04\x95\x05\x00\x00\x00\x00\x00\x00\x00X\x10\x00\x00\x00abc");
    let msg = e.to_string();
    assert!(
        msg.contains("BINUNICODE") && msg.contains("byte 11"),
        "{msg}"
    );
    let e = read_stream(b"\x80\x04X\x10\x00\x00\x00abc").unwrap_err();
    assert!(
        matches!(
            e,
            PickleError::Truncated {
                opcode: "BINUNICODE",
                opcode_offset: 2,
                offset: 10
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .contains("file ends inside BINUNICODE at byte 10"),
        "{e}"
    );
    assert_no_huge_allocation();
}

#[test]
fn random_byte_flips_never_panic() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let pickles = valid_pickles();
    let (mut ok, mut err) = (0usize, 0usize);
    for iter in 0..21_000 {
        let (_, base) = &pickles[iter % pickles.len()];
        let mut p = base.clone();
        match rng.below(4) {
            // Overwrite 1-4 bytes with random values.
            0 | 1 => {
                for _ in 0..1 + rng.below(4) {
                    let i = rng.below(p.len());
                    p[i] = rng.next() as u8;
                }
            }
            // Write a huge little-endian length somewhere.
            2 => {
                let i = rng.below(p.len().saturating_sub(8).max(1));
                let huge = (1u64 << (30 + rng.below(34))).to_le_bytes();
                let n = (p.len() - i).min(8);
                p[i..i + n].copy_from_slice(&huge[..n]);
            }
            // Insert or delete a byte.
            _ => {
                let i = rng.below(p.len());
                if rng.below(2) == 0 {
                    p.insert(i, rng.next() as u8);
                } else {
                    p.remove(i);
                }
            }
        }
        for r in [read_sized(&p), read_stream(&p)] {
            match r {
                Ok(_) => ok += 1,
                Err(e) => {
                    // Every message names a byte offset within (or just past) the input.
                    assert!(
                        e.offset() <= p.len() as u64 + 1,
                        "offset {} beyond input: {e}",
                        e.offset()
                    );
                    assert!(e.to_string().contains("byte"), "{e}");
                    err += 1;
                }
            }
        }
    }
    assert!(
        err > 10_000 && ok > 0,
        "suspicious split: {ok} ok / {err} errors"
    );
    assert_no_huge_allocation();
}

#[test]
fn random_garbage_never_panics() {
    let mut rng = Rng(42);
    // Bias towards real opcodes so the machine gets deep into its states.
    let ops = b"(.012FIJKLMNPRSTUVXabcdeghijlmopqrstuG)]}\x80\x81\x82\x85\x86\x87\x88\x89\x8a\x8b\x8c\x8d\x8e\x8f\x90\x91\x92\x93\x94\x95\x96\x97\x98BC";
    for _ in 0..20_000 {
        let len = rng.below(120);
        let p: Vec<u8> = (0..len)
            .map(|_| {
                if rng.below(3) == 0 {
                    rng.next() as u8
                } else {
                    ops[rng.below(ops.len())]
                }
            })
            .collect();
        let _ = read_sized(&p);
        let _ = read_stream(&p);
    }
    assert_no_huge_allocation();
}

#[test]
fn huge_length_claims_are_refused_before_allocating() {
    let huge = 1u64 << 60;
    let mut cases: Vec<(&str, Vec<u8>)> = Vec::new();
    for (name, code) in [
        ("BINBYTES8", 0x8e),
        ("BYTEARRAY8", 0x96),
        ("BINUNICODE8", 0x8d),
        ("FRAME", 0x95),
    ] {
        cases.push((
            name,
            [&[0x80, 5, code][..], &huge.to_le_bytes(), b"abc."].concat(),
        ));
    }
    for (name, code) in [
        ("BINBYTES", b'B'),
        ("BINUNICODE", b'X'),
        ("BINSTRING", b'T'),
    ] {
        cases.push((
            name,
            [&[0x80, 4, code][..], &0x7fff_ffffu32.to_le_bytes(), b"abc."].concat(),
        ));
    }
    cases.push((
        "LONG4",
        [&[0x80, 4, 0x8b][..], &0x7fff_ffffu32.to_le_bytes(), b"abc."].concat(),
    ));
    for (name, p) in &cases {
        let e = err_of(p);
        assert!(
            matches!(e, PickleError::LimitExceeded { offset: 2, .. }),
            "{name}: {e:?}"
        );
        assert!(
            e.to_string().contains(name) && e.to_string().contains("byte 2"),
            "{name}: {e}"
        );
        // As an unknown-length stream: refused by the byte budget, or read in bounded
        // steps until the input runs out.
        match read_stream(p) {
            Err(PickleError::LimitExceeded { .. }) | Err(PickleError::Truncated { .. }) => {}
            // FRAME lengths are only checked against known input sizes; the rest of the
            // pickle (3 bytes + STOP) is then read normally and fails on its own.
            Err(PickleError::Malformed { .. }) if *name == "FRAME" => {}
            other => panic!("{name} as a stream: {other:?}"),
        }
    }
    // A large claim within the default budget on a short stream: grows in bounded steps.
    let p = [&[0x80, 5, 0x8e][..], &(1u64 << 35).to_le_bytes(), b"short"].concat();
    assert!(matches!(
        read_stream(&p),
        Err(PickleError::Truncated {
            opcode: "BINBYTES8",
            ..
        })
    ));
    // An endless stream cannot get past a tight byte budget.
    let limits = Limits {
        max_total_bytes: 1 << 20,
        ..Limits::default()
    };
    let endless = std::io::Read::chain(
        &[0x80u8, 5, 0x8e, 0, 0, 0, 0x40, 0, 0, 0, 0][..],
        std::io::repeat(0),
    );
    assert!(matches!(
        read_pickle(endless, &limits),
        Err(PickleError::LimitExceeded { .. })
    ));
    assert_no_huge_allocation();
}

#[test]
fn deep_nesting_is_bounded() {
    let n = 100_000;
    // 100 000 nested lists: [[[...]]]
    let mut p = vec![0x80, 2];
    p.extend(std::iter::repeat_n(b']', n));
    p.extend(std::iter::repeat_n(b'a', n - 1));
    p.push(b'.');
    let e = err_of(&p);
    assert!(
        matches!(e, PickleError::LimitExceeded { what, .. } if what.contains("depth")),
        "{e}"
    );
    // EMPTY_LIST + MARK repeated: the MARK stack is bounded.
    let mut p = vec![0x80, 2];
    for _ in 0..n {
        p.extend([b']', b'(']);
    }
    p.push(b'.');
    let e = err_of(&p);
    assert!(
        matches!(e, PickleError::LimitExceeded { what, .. } if what.contains("MARK")),
        "{e}"
    );
    // Nested tuples and dicts.
    let mut p = vec![0x80, 2, b'N'];
    p.extend(std::iter::repeat_n(0x85, n));
    p.push(b'.');
    assert!(matches!(err_of(&p), PickleError::LimitExceeded { .. }));
    let mut p = vec![0x80, 2];
    for _ in 0..n {
        p.extend([b'}', b'K', 1]);
    }
    p.push(b'N');
    p.extend(std::iter::repeat_n(b's', n));
    p.push(b'.');
    assert!(matches!(err_of(&p), PickleError::LimitExceeded { .. }));
    // Within the limit, nesting works (and a custom limit applies).
    let mut p = vec![0x80, 2];
    p.extend(std::iter::repeat_n(b']', 200));
    p.extend(std::iter::repeat_n(b'a', 199));
    p.push(b'.');
    assert!(read_sized(&p).is_ok());
    let tight = Limits {
        max_depth: 50,
        ..Limits::for_input_len(p.len() as u64)
    };
    assert!(matches!(
        read_pickle(&p[..], &tight),
        Err(PickleError::LimitExceeded { .. })
    ));
    assert_no_huge_allocation();
}

#[test]
fn memo_abuse_is_bounded() {
    // GET of a key never stored.
    let e = err_of(b"\x80\x02h\x05.");
    assert!(
        matches!(e, PickleError::Malformed { offset: 2, .. }),
        "{e:?}"
    );
    let e = err_of(b"\x80\x02j\xff\xff\xff\xff.");
    assert!(e.to_string().contains("memo key 4294967295"), "{e}");
    // A huge key is stored sparsely (no 4-billion-entry table) and works.
    let v = read_sized(b"\x80\x02K\x07r\xff\xff\xff\xff0j\xff\xff\xff\xff.").expect("sparse memo");
    assert_eq!(v, Value::Int(7));
    // PUT on an empty stack.
    assert!(matches!(
        err_of(b"\x80\x04\x94."),
        PickleError::Malformed { .. }
    ));
    // More memo entries than allowed.
    let mut p = vec![0x80, 4, b'N'];
    p.extend(std::iter::repeat_n(0x94, 2000));
    p.push(b'.');
    let limits = Limits {
        max_memo: 1000,
        ..Limits::for_input_len(p.len() as u64)
    };
    let e = read_pickle(&p[..], &limits).unwrap_err();
    assert!(
        matches!(
            e,
            PickleError::LimitExceeded {
                what: "memo entries",
                ..
            }
        ),
        "{e:?}"
    );
    // "Billion laughs": ten references to a list of ten references to ..., nine levels
    // deep: 10^9 elements from ~400 bytes. The copies are bounded by the input size.
    let mut p = vec![0x80, 2, b'(', b'K', 1];
    p.extend(std::iter::repeat_n(b'2', 9));
    p.extend([b'l', b'q', 0]);
    for level in 1..10u8 {
        p.push(b'(');
        p.extend(std::iter::repeat_n([b'h', level - 1], 10).flatten());
        p.extend([b'l', b'q', level]);
    }
    p.push(b'.');
    for limits in [Limits::for_input_len(p.len() as u64), Limits::default()] {
        let e = read_pickle(&p[..], &limits).unwrap_err();
        assert!(matches!(e, PickleError::LimitExceeded { .. }), "{e:?}");
        assert!(e.to_string().contains("shared"), "{e}");
    }
    // A container that contains itself.
    let e = err_of(b"\x80\x02]q\x00h\x00a.");
    assert!(e.to_string().contains("recursive"), "{e}");
    assert_no_huge_allocation();
}

#[test]
fn forbidden_globals_are_refused_where_they_appear() {
    let evil = [
        ("os", "system"),
        ("posix", "system"),
        ("nt", "system"),
        ("builtins", "eval"),
        ("builtins", "exec"),
        ("builtins", "getattr"),
        ("builtins", "__import__"),
        ("__builtin__", "eval"),
        ("subprocess", "Popen"),
        ("subprocess", "check_output"),
        ("numpy", "load"),
        ("numpy.core.multiarray", "frombuffer"),
        ("numpy.testing._private.utils", "runstring"),
        ("torch._utils", "_rebuild_tensor"),
        ("copyreg", "_reconstructor"),
        ("pickle", "loads"),
    ];
    for (m, n) in evil {
        // GLOBAL, then a REDUCE that would run it.
        let mut p = vec![0x80, 2];
        p.extend(global(m, n));
        p.extend(binunicode("echo pwned"));
        p.extend([0x85, b'R', b'.']);
        let e = err_of(&p);
        let PickleError::ForbiddenGlobal {
            module,
            name,
            opcode,
            offset,
        } = &e
        else {
            panic!("{m}.{n}: {e:?}")
        };
        assert_eq!(
            (module.as_str(), name.as_str(), *opcode, *offset),
            (m, n, "GLOBAL", 2)
        );
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("{m}.{n}")) && msg.contains("byte 2"),
            "{msg}"
        );

        // STACK_GLOBAL (protocol 4).
        let mut p = vec![0x80, 4, 0x8c, m.len() as u8];
        p.extend(m.as_bytes());
        p.push(0x8c);
        p.push(n.len() as u8);
        p.extend(n.as_bytes());
        let at = p.len() as u64;
        p.extend([0x93, b')', b'R', b'.']);
        let e = err_of(&p);
        assert!(
            matches!(&e, PickleError::ForbiddenGlobal { opcode: "STACK_GLOBAL", offset, .. } if *offset == at),
            "{m}.{n}: {e:?}"
        );

        // INST (protocol 0).
        let mut p = b"(S'ls'\ni".to_vec();
        p.extend([m.as_bytes(), b"\n", n.as_bytes(), b"\n."].concat());
        let e = err_of(&p);
        assert!(
            matches!(
                &e,
                PickleError::ForbiddenGlobal {
                    opcode: "INST",
                    offset: 7,
                    ..
                }
            ),
            "{e:?}"
        );
    }
    assert_no_huge_allocation();
}

#[test]
fn calls_outside_the_whitelist_are_refused() {
    let cases: Vec<(&str, Vec<u8>)> = vec![
        // A whitelisted name used as a callable it is not whitelisted as.
        (
            "builtins.list(x)",
            [
                &[0x80, 2][..],
                &global("builtins", "list"),
                b"K\x01\x85\x85R.",
            ]
            .concat(),
        ),
        (
            "numpy.ndarray(...)",
            [&[0x80, 2][..], &global("numpy", "ndarray"), b"K\x01\x85R."].concat(),
        ),
        (
            "set()",
            [&[0x80, 2][..], &global("builtins", "set"), b")R."].concat(),
        ),
        // _reconstruct of something other than ndarray.
        (
            "_reconstruct(OrderedDict)",
            [
                &[0x80, 2][..],
                &global("numpy.core.multiarray", "_reconstruct"),
                &global("collections", "OrderedDict"),
                b"K\x00\x85C\x01b\x87R.",
            ]
            .concat(),
        ),
        // REDUCE on a non-global.
        (
            "'abc'()",
            [&[0x80, 2][..], &binunicode("abc"), b")R."].concat(),
        ),
        ("5()", b"\x80\x02K\x05)R.".to_vec()),
        // defaultdict with a non-builtin factory.
        (
            "defaultdict(numpy.dtype)",
            [
                &[0x80, 2][..],
                &global("collections", "defaultdict"),
                &global("numpy", "dtype"),
                b"\x85R.",
            ]
            .concat(),
        ),
        // _codecs.encode with another codec.
        (
            "_codecs.encode(rot13)",
            [
                &[0x80, 2][..],
                &global("_codecs", "encode"),
                &binunicode("x"),
                &binunicode("rot13"),
                b"\x86R.",
            ]
            .concat(),
        ),
        // NEWOBJ of a class outside the dict-likes.
        (
            "NEWOBJ list",
            [&[0x80, 2][..], &global("builtins", "list"), b")\x81."].concat(),
        ),
    ];
    for (name, p) in cases {
        let e = err_of(&p);
        assert!(
            matches!(e, PickleError::ForbiddenCall { .. }),
            "{name}: {e:?}"
        );
        assert!(e.to_string().contains("byte"), "{name}: {e}");
    }
    // The harmless ones are data.
    let od = [
        &[0x80, 2][..],
        &global("collections", "OrderedDict"),
        b")R",
        &binunicode("a"),
        b"K\x01s.",
    ]
    .concat();
    assert_eq!(
        read_sized(&od).unwrap(),
        Value::Dict(vec![(Value::Str("a".into()), Value::Int(1))])
    );
    let b = [&[0x80, 2][..], &global("__builtin__", "bytes"), b")R."].concat();
    assert_eq!(read_sized(&b).unwrap(), Value::Bytes(vec![]));
    assert_no_huge_allocation();
}

#[test]
fn array_structure_errors() {
    let f8 = dtype("f8", "<");
    // Valid, then the same with one byte missing / extra.
    let good = array_pickle(
        &[2, 3],
        &f8,
        false,
        &f64_bytes(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
    );
    let a = read_sized(&good).expect("valid array");
    assert_eq!(a.as_array().map(|a| a.shape.clone()), Some(vec![2, 3]));
    let fortran = array_pickle(
        &[2, 3],
        &f8,
        true,
        &f64_bytes(&[1.0, 4.0, 2.0, 5.0, 3.0, 6.0]),
    );
    assert_eq!(read_sized(&fortran).unwrap(), a, "Fortran flag is honoured");
    for raw_len in [47usize, 49, 0] {
        let p = array_pickle(&[2, 3], &f8, false, &vec![0u8; raw_len]);
        let e = err_of(&p);
        assert!(
            matches!(
                e,
                PickleError::Malformed {
                    opcode: "BUILD",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains("needs 48"), "{e}");
    }
    // Shapes that overflow or are negative.
    let e = err_of(&array_pickle(&[1 << 40, 1 << 40], &f8, false, &[]));
    assert!(e.to_string().contains("shape"), "{e}");
    let e = err_of(&array_pickle(&[-1], &f8, false, &[]));
    assert!(e.to_string().contains("negative"), "{e}");
    // Unknown or unsupported dtypes.
    for code in ["x8", "c16", "O8", "U5", "V8", "M8", "f9", ""] {
        let e = err_of(&array_pickle(&[1], &dtype(code, "<"), false, &[0; 8]));
        assert!(
            matches!(
                e,
                PickleError::Malformed {
                    opcode: "REDUCE",
                    ..
                }
            ),
            "{code}: {e:?}"
        );
        assert!(e.to_string().contains("dtype"), "{code}: {e}");
    }
    // Bad byte order, structured dtype state.
    let e = err_of(&array_pickle(&[1], &dtype("f8", "!"), false, &[0; 8]));
    assert!(e.to_string().contains("byte order"), "{e}");
    let structured = [
        global("numpy", "dtype"),
        binunicode("f8"),
        vec![0x89, 0x88, 0x87, b'R', b'(', b'K', 3],
        binunicode("<"),
        b"N)NJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb".to_vec(),
    ]
    .concat();
    let e = err_of(&array_pickle(&[1], &structured, false, &[0; 8]));
    assert!(e.to_string().contains("structured"), "{e}");
    // Big-endian data is converted.
    let be: Vec<u8> = [1.5f64, -2.0]
        .iter()
        .flat_map(|x| x.to_be_bytes())
        .collect();
    let v = read_sized(&array_pickle(&[2], &dtype("f8", ">"), false, &be)).unwrap();
    assert_eq!(
        v.as_array().and_then(NdArray::as_f64_slice),
        Some(&[1.5, -2.0][..])
    );
    // BUILD on things that have no state.
    for p in [&b"\x80\x02]}b."[..], b"\x80\x02K\x01Nb.", b"\x80\x02]]b."] {
        let e = err_of(p);
        assert!(e.to_string().contains("BUILD on"), "{e}");
    }
    // Array state with the wrong arity, and with a non-bytes payload.
    let mut p = vec![0x80, 2];
    p.extend(global("numpy.core.multiarray", "_reconstruct"));
    p.extend(global("numpy", "ndarray"));
    p.extend(b"K\x00\x85C\x01b\x87RK\x01\x85b.");
    assert!(err_of(&p).to_string().contains("state has 1 items"));
    let mut p = vec![0x80, 2];
    p.extend(global("numpy.core.multiarray", "_reconstruct"));
    p.extend(global("numpy", "ndarray"));
    p.extend(b"K\x00\x85C\x01b\x87R(K\x01K\x01\x85");
    p.extend(&f8);
    p.extend(b"\x89]tb.");
    assert!(err_of(&p).to_string().contains("object arrays"));
    // An array without its BUILD.
    let mut p = vec![0x80, 2];
    p.extend(global("numpy.core.multiarray", "_reconstruct"));
    p.extend(global("numpy", "ndarray"));
    p.extend(b"K\x00\x85C\x01b\x87R.");
    assert!(err_of(&p).to_string().contains("before BUILD"));
    // A bare global or dtype is not data.
    assert!(
        err_of(&[&[0x80, 2][..], &global("numpy", "ndarray"), b"."].concat())
            .to_string()
            .contains("global")
    );
    assert_no_huge_allocation();
}

#[test]
fn unsupported_opcodes_are_named() {
    let cases: [(&[u8], &str, u64); 13] = [
        (b"\x80\x02Pid\n.", "PERSID", 2),
        (b"\x80\x02NQ.", "BINPERSID", 3),
        (b"\x80\x02\x82\x01.", "EXT1", 2),
        (b"\x80\x02\x83\x01\x00.", "EXT2", 2),
        (b"\x80\x02\x84\x01\x00\x00\x00.", "EXT4", 2),
        (b"\x80\x05\x97.", "NEXT_BUFFER", 2),
        (b"\x80\x02(NNo.", "OBJ", 5),
        (b"\x80\x04\x8f.", "EMPTY_SET", 2),
        (b"\x80\x04(\x91.", "FROZENSET", 3),
        (b"\x80\x02\xff.", "unknown opcode", 2),
        (b"\x80\x02Z.", "unknown opcode", 2),
        (b"\x80\x06N.", "PROTO", 0),
        (
            b"\x80\x02K\x01K\x02\x8a\x09\x01\x00\x00\x00\x00\x00\x00\x00\x01.",
            "LONG1",
            6,
        ),
    ];
    for (p, name, offset) in cases {
        let e = err_of(p);
        let msg = e.to_string();
        assert!(msg.contains(name), "{name}: {msg}");
        assert_eq!(e.offset(), offset, "{name}: {msg}");
    }
    // Stack misuse.
    for p in [
        &b"\x80\x02a."[..],
        b"\x80\x02e.",
        b"\x80\x02t.",
        b"\x80\x02\x85.",
        b"\x80\x02R.",
        b"\x80\x02.",
        b"\x80\x02}(K\x01u.",
    ] {
        assert!(matches!(err_of(p), PickleError::Malformed { .. }), "{p:?}");
    }
    // Invalid UTF-8 in a str.
    assert!(err_of(b"\x80\x04\x8c\x02\xff\xfe.")
        .to_string()
        .contains("UTF-8"));
    assert_no_huge_allocation();
}

#[test]
fn round_trip_and_writer_misuse() {
    let v = Value::List(vec![
        Value::Dict(vec![(Value::Str("x".into()), Value::Int(1))]),
        Value::None,
    ]);
    let mut bytes = Vec::new();
    write_pickle(&mut bytes, &v).unwrap();
    assert_eq!(read_sized(&bytes).unwrap(), v);
    // Trailing bytes after STOP are left alone (as pickle.load does).
    bytes.extend(b"garbage");
    assert_eq!(read_sized(&bytes).unwrap(), v);

    let mut w = PickleWriter::new(Vec::new()).unwrap();
    assert!(w.end_list().is_err());
    w.write_value(&Value::None).unwrap();
    assert!(
        w.write_value(&Value::None).is_err(),
        "second top-level value"
    );
    assert!(
        PickleWriter::new(Vec::new()).unwrap().finish().is_err(),
        "nothing written"
    );
    let mut w = PickleWriter::new(Vec::new()).unwrap();
    w.begin_list().unwrap();
    assert!(w.finish().is_err(), "open list");
    let bad = Value::Array(NdArray {
        shape: vec![3],
        data: ArrayData::F64(vec![1.0]),
    });
    assert!(
        write_pickle(Vec::new(), &bad).is_err(),
        "shape/data mismatch"
    );
    assert_no_huge_allocation();
}
