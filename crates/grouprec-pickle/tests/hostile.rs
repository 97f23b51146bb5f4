//! Hostile and malformed input: forbidden globals, refused opcodes, every structural error,
//! allocation bombs, deep nesting, cycles, and mutated/truncated pickles — each must be an
//! error (never a panic, a hang or a huge allocation).

use grouprec_pickle::{
    AllowList, DecodeOptions, GlobalKind, PickleError, Value, from_bytes, from_bytes_with,
    from_bytes_with_options,
};

fn err(bytes: &[u8]) -> PickleError {
    match from_bytes(bytes) {
        Ok(value) => panic!("expected an error, decoded {value:?}"),
        Err(e) => e,
    }
}

fn assert_forbidden(bytes: &[u8], module: &str, name: &str) {
    match err(bytes) {
        PickleError::ForbiddenGlobal { module: m, name: n, .. } if m == module && n == name => {}
        other => panic!("expected {module}.{name} to be forbidden, got {other}"),
    }
}

/// Python 3.11, classes whose `__reduce__` returns a dangerous callable:
/// ```python
/// class System:
///     def __reduce__(self): return (os.system, ('echo pwned',))
/// class Eval:
///     def __reduce__(self): return (eval, ('1+1',))
/// class Popen:
///     def __reduce__(self): return (subprocess.Popen, (['id'],))
/// pickle.dumps(X(), protocol)
/// ```
/// `os.system` is `posix.system` on Linux; protocol 2 maps `builtins` to `__builtin__` and
/// `subprocess` to `commands` (fix_imports), protocol 4 uses STACK_GLOBAL.
const SYSTEM_2: &[u8] =
    b"\x80\x02cposix\x0asystem\x0aq\x00X\x0a\x00\x00\x00echo pwnedq\x01\x85q\x02Rq\x03.";
const SYSTEM_4: &[u8] =
    b"\x80\x04\x95%\x00\x00\x00\x00\x00\x00\x00\x8c\x05posix\x94\x8c\x06system\x94\x93\x94\x8c\x0a\
    echo pwned\x94\x85\x94R\x94.";
const EVAL_2: &[u8] =
    b"\x80\x02c__builtin__\x0aeval\x0aq\x00X\x03\x00\x00\x001+1q\x01\x85q\x02Rq\x03.";
const EVAL_4: &[u8] =
    b"\x80\x04\x95\x1f\x00\x00\x00\x00\x00\x00\x00\x8c\x08builtins\x94\x8c\x04eval\x94\x93\x94\x8c\
    \x031+1\x94\x85\x94R\x94.";
const POPEN_2: &[u8] =
    b"\x80\x02ccommands\x0aPopen\x0aq\x00]q\x01X\x02\x00\x00\x00idq\x02a\x85q\x03Rq\x04.";
const POPEN_4: &[u8] =
    b"\x80\x04\x95$\x00\x00\x00\x00\x00\x00\x00\x8c\x0asubprocess\x94\x8c\x05Popen\x94\x93\x94]\
    \x94\x8c\x02id\x94a\x85\x94R\x94.";

#[test]
fn dangerous_globals_are_refused_by_name() {
    // The classic protocol-0 exploit: GLOBAL os.system, MARK, STRING, TUPLE, REDUCE.
    let classic = b"cos\nsystem\n(S'echo pwned'\ntR.";
    let e = err(classic);
    assert!(matches!(&e, PickleError::ForbiddenGlobal { offset: 0, .. }), "{e}");
    assert!(e.to_string().contains("`os.system`"), "{e}");
    // os.system through STACK_GLOBAL.
    assert_forbidden(b"\x80\x04\x8c\x02os\x8c\x06system\x93\x8c\x04echo\x85R.", "os", "system");
    assert_forbidden(SYSTEM_2, "posix", "system");
    assert_forbidden(SYSTEM_4, "posix", "system");
    assert_forbidden(EVAL_2, "__builtin__", "eval");
    assert_forbidden(EVAL_4, "builtins", "eval");
    assert_forbidden(POPEN_2, "commands", "Popen");
    assert_forbidden(POPEN_4, "subprocess", "Popen");
    // INST names its class inline.
    assert_forbidden(b"(S'echo'\nios\nsystem\n.", "os", "system");
    // A global is refused even if never called.
    assert_forbidden(b"\x80\x02cbuiltins\ngetattr\n.", "builtins", "getattr");
    assert_forbidden(b"\x80\x02ccopyreg\n__newobj__\n.", "copyreg", "__newobj__");
}

/// `pickle.dumps({'ch': Ch(...), ...}, 2)` of the chumpy/scipy stand-ins (see
/// `numpy_objects.rs`) with a narrowed allow-list, and a numpy array with none.
#[test]
fn custom_allow_lists_narrow_what_decodes() {
    let array = b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n.";
    let e = from_bytes_with(array, &AllowList::empty()).expect_err("empty allow-list");
    assert!(matches!(e, PickleError::ForbiddenGlobal { .. }), "{e}");
    let no_chumpy = AllowList::default().without_kind(GlobalKind::ChumpyCh);
    let ch = b"\x80\x02cchumpy.ch\nCh\n)\x81}b.";
    assert!(from_bytes(ch).is_err(), "a Ch without `x` is malformed");
    let e = from_bytes_with(ch, &no_chumpy).expect_err("chumpy refused");
    assert!(e.to_string().contains("`chumpy.ch.Ch`"), "{e}");
    // Plain data needs no globals at all.
    assert_eq!(from_bytes_with(b"\x80\x02K\x05.", &AllowList::empty()).ok(), Some(Value::Int(5)));
}

#[test]
fn calls_of_anything_but_allow_listed_callables_are_refused() {
    let cases: &[(&str, &[u8])] = &[
        // REDUCE on a str, on a list.
        ("REDUCE on a str", b"\x80\x02X\x01\0\0\0a)R."),
        ("REDUCE on a list", b"\x80\x02])R."),
        // Allow-listed classes are not callable: numpy.ndarray(...), chumpy.ch.Ch(...),
        // object().
        ("REDUCE on numpy.ndarray", b"\x80\x02cnumpy\nndarray\nK\x03\x85R."),
        ("REDUCE on chumpy.ch.Ch", b"\x80\x02cchumpy.ch\nCh\n)R."),
        ("REDUCE on object", b"\x80\x02c__builtin__\nobject\n)R."),
        // _reconstruct of something other than ndarray.
        ("_reconstruct of set", b"\x80\x02cnumpy.core.multiarray\n_reconstruct\nc__builtin__\nset\nK\x00\x85U\x01b\x87R."),
        // copy_reg._reconstructor of a non-class, with a base other than object, with state.
        ("_reconstructor of dtype", b"\x80\x02ccopy_reg\n_reconstructor\ncnumpy\ndtype\nc__builtin__\nobject\nN\x87R."),
        ("_reconstructor with base set", b"\x80\x02ccopy_reg\n_reconstructor\ncchumpy.ch\nCh\nc__builtin__\nset\nN\x87R."),
        ("_reconstructor with base state", b"\x80\x02ccopy_reg\n_reconstructor\ncchumpy.ch\nCh\nc__builtin__\nobject\n]\x87R."),
        // NEWOBJ of a callable that is not a class here, of a str, with arguments.
        ("NEWOBJ of numpy.dtype", b"\x80\x02cnumpy\ndtype\n)\x81."),
        ("NEWOBJ of a str", b"\x80\x02X\x01\0\0\0a)\x81."),
        ("NEWOBJ with arguments", b"\x80\x02cchumpy.ch\nCh\nK\x01\x85\x81."),
        ("NEWOBJ_EX with kwargs", b"\x80\x04cchumpy.ch\nCh\n)}K\x01K\x02s\x92."),
        // BUILD on plain data.
        ("BUILD on a list", b"\x80\x02]}b."),
        ("BUILD on an int", b"\x80\x02K\x01}b."),
        ("BUILD of a csc_matrix with a list state", b"\x80\x02cscipy.sparse._csc\ncsc_matrix\n)\x81]b."),
        // REDUCE arguments must be a tuple.
        ("REDUCE with list arguments", b"\x80\x02c__builtin__\nset\n]R."),
        // _codecs.encode with another encoding / of characters outside latin-1.
        ("_codecs.encode utf-8", b"\x80\x02c_codecs\nencode\nX\x01\0\0\0aX\x05\0\0\0utf-8\x86R."),
        ("_codecs.encode of non-latin-1", b"\x80\x02c_codecs\nencode\nX\x03\0\0\0\xe2\x82\xacX\x06\0\0\0latin1\x86R."),
    ];
    for (name, bytes) in cases {
        match from_bytes(bytes) {
            Err(PickleError::Unsupported { .. } | PickleError::Invalid { .. }) => {}
            other => panic!("{name}: expected a refusal, got {other:?}"),
        }
    }
}

#[test]
fn refused_opcodes() {
    let cases: &[(&str, &[u8])] = &[
        ("PERSID", b"P1\n."),
        ("BINPERSID", b"\x80\x02K\x01Q."),
        ("EXT1", b"\x80\x02\x82\x01."),
        ("EXT2", b"\x80\x02\x83\x01\x00."),
        ("EXT4", b"\x80\x02\x84\x01\x00\x00\x00."),
        ("NEXT_BUFFER", b"\x80\x05\x97."),
        ("READONLY_BUFFER", b"\x80\x05\x98."),
    ];
    for (name, bytes) in cases {
        match from_bytes(bytes) {
            Err(PickleError::Unsupported { opcode, .. }) if opcode == *name => {}
            other => panic!("{name}: {other:?}"),
        }
    }
}

#[test]
fn unknown_opcode_names_byte_and_offset() {
    let e = err(b"\x80\x02\xff.");
    assert!(matches!(e, PickleError::UnknownOpcode { opcode: 0xff, offset: 2 }), "{e}");
    assert_eq!(e.to_string(), "unknown opcode 0xff at byte 2");
    assert!(matches!(
        err(b"\x80\x02K\x01\x99."),
        PickleError::UnknownOpcode { opcode: 0x99, offset: 4 }
    ));
}

#[test]
fn memo_misses() {
    let e = err(b"\x80\x02h\x05.");
    assert!(matches!(e, PickleError::MemoMissing { opcode: "BINGET", offset: 2, index: 5 }), "{e}");
    assert!(matches!(err(b"g7\n."), PickleError::MemoMissing { index: 7, .. }));
    assert!(matches!(
        err(b"\x80\x02j\x00\x01\x00\x00."),
        PickleError::MemoMissing { index: 256, .. }
    ));
    // A memo entry stored by PUT is found, a negative index is refused.
    assert!(matches!(err(b"K\x01p-1\n."), PickleError::Invalid { opcode: "PUT", .. }));
}

#[test]
fn stack_underflow_and_mark_mismatch() {
    let underflows: &[(&str, &[u8])] = &[
        ("STOP", b"\x80\x02."),
        ("APPEND", b"\x80\x02]a."),
        ("TUPLE2", b"\x80\x02K\x01(\x86."),
        ("DUP", b"\x80\x02(2."),
        ("BINPUT", b"\x80\x02K\x01(q\x00."),
        ("REDUCE", b"\x80\x02R."),
        ("BUILD", b"\x80\x02K\x01b."),
        ("SETITEM", b"\x80\x02}K\x01(K\x02s."),
        ("STACK_GLOBAL", b"\x80\x04\x8c\x01a\x93."),
        ("NEWOBJ", b"\x80\x02)\x81."),
        ("OBJ", b"\x80\x02(o."),
        ("POP", b"\x80\x020."),
    ];
    for (name, bytes) in underflows {
        match from_bytes(bytes) {
            Err(PickleError::StackUnderflow { opcode, .. }) if opcode == *name => {}
            other => panic!("{name}: {other:?}"),
        }
    }
    let e = err(b"\x80\x02K\x01(\x86.");
    assert_eq!(
        e.to_string(),
        "stack underflow: TUPLE2 at byte 5 needs 2 value(s) above the last MARK, found 0"
    );
    for (name, bytes) in [
        ("APPENDS", &b"\x80\x02]K\x01e."[..]),
        ("TUPLE", b"\x80\x02K\x01t."),
        ("LIST", b"\x80\x02l."),
        ("DICT", b"\x80\x02d."),
        ("SETITEMS", b"\x80\x02}u."),
        ("ADDITEMS", b"\x80\x04\x8f\x90."),
        ("FROZENSET", b"\x80\x04\x91."),
        ("POP_MARK", b"\x80\x021."),
        ("OBJ", b"\x80\x02o."),
        ("INST", b"i__builtin__\nset\n."),
    ] {
        match from_bytes(bytes) {
            Err(PickleError::MissingMark { opcode, .. }) if opcode == name => {}
            other => panic!("{name}: {other:?}"),
        }
    }
    // Container operations on the wrong type.
    for bytes in [
        &b"\x80\x02}K\x01a."[..],
        b"\x80\x02]K\x01K\x02s.",
        b"\x80\x04]K\x01(K\x02\x90.",
        b"\x80\x02(K\x01d.",
    ] {
        assert!(
            matches!(
                from_bytes(bytes),
                Err(PickleError::Unsupported { .. } | PickleError::Invalid { .. })
            ),
            "{bytes:?}"
        );
    }
}

#[test]
fn absurd_lengths_and_truncated_arguments() {
    let truncated: &[(&str, &[u8])] = &[
        ("BINUNICODE", b"\x80\x02X\xff\xff\xff\xffab."),
        ("BINUNICODE8", b"\x80\x04\x8d\xff\xff\xff\xff\xff\xff\xff\xffab."),
        ("BINBYTES8", b"\x80\x04\x8e\x00\x00\x00\x00\x00\x00\x00\x80ab."),
        ("BYTEARRAY8", b"\x80\x05\x96\xff\xff\xff\xff\xff\xff\xff\x7f."),
        ("BINBYTES", b"\x80\x03B\x00\x00\x00\x10."),
        ("SHORT_BINBYTES", b"\x80\x03C\xff."),
        ("SHORT_BINUNICODE", b"\x80\x04\x8c\x05abc"),
        ("BINSTRING", b"T\xff\xff\xff\x7f."),
        ("LONG4", b"\x80\x02\x8b\xff\xff\xff\x7f\x01."),
        ("FRAME", b"\x80\x04\x95\xff\xff\xff\xff\xff\xff\xff\xffK\x01."),
        ("BININT", b"\x80\x02J\x01\x02"),
        ("BINFLOAT", b"\x80\x02G\x01\x02\x03"),
        ("PROTO", b"\x80"),
        ("INT", b"I12"),
        ("GLOBAL", b"cos\nsys"),
        ("LONG_BINGET", b"\x80\x02j\x01"),
    ];
    for (name, bytes) in truncated {
        match from_bytes(bytes) {
            Err(PickleError::Truncated { opcode, .. }) if opcode == *name => {}
            other => panic!("{name}: {other:?}"),
        }
    }
    let e = err(b"\x80\x02X\xff\xff\xff\xffab.");
    assert_eq!(
        e.to_string(),
        "pickle truncated: BINUNICODE at byte 2 needs 4294967295 more byte(s), only 3 left"
    );
    // Negative lengths are invalid, not huge.
    assert!(matches!(err(b"T\xff\xff\xff\xff."), PickleError::Invalid { opcode: "BINSTRING", .. }));
    assert!(matches!(
        err(b"\x80\x02\x8b\xfe\xff\xff\xff."),
        PickleError::Invalid { opcode: "LONG4", .. }
    ));
}

#[test]
fn missing_stop() {
    assert!(matches!(err(b""), PickleError::MissingStop { offset: 0 }));
    let e = err(b"\x80\x02K\x01");
    assert!(matches!(e, PickleError::MissingStop { offset: 4 }), "{e}");
    assert_eq!(e.to_string(), "pickle ends at byte 4 without a STOP opcode");
}

#[test]
fn malformed_arguments() {
    let cases: &[(&str, &[u8])] = &[
        ("BINUNICODE", b"\x80\x02X\x01\0\0\0\xff."),
        // A lone surrogate (Python writes these with 'surrogatepass'); Rust strings cannot
        // hold it.
        ("BINUNICODE", b"\x80\x02X\x03\0\0\0\xed\xa0\x80."),
        ("INT", b"I99999999999999999999\n."),
        ("INT", b"Ione\n."),
        ("LONG", b"L99999999999999999999L\n."),
        ("FLOAT", b"Fx\n."),
        ("STRING", b"Sabc\n."),
        ("UNICODE", b"V\\u12\n."),
        ("GLOBAL", b"c\xff\nx\n."),
        ("STACK_GLOBAL", b"\x80\x04K\x01K\x02\x93."),
        ("DICT", b"(K\x01d."),
    ];
    for (name, bytes) in cases {
        match from_bytes(bytes) {
            Err(PickleError::Invalid { opcode, .. }) if opcode == *name => {}
            other => panic!("{name} {bytes:?}: {other:?}"),
        }
    }
    // Integers beyond 64 bits: 2**64 as LONG1.
    let e = err(b"\x80\x02\x8a\x09\0\0\0\0\0\0\0\0\x01.");
    assert!(matches!(e, PickleError::Unsupported { opcode: "LONG1", .. }), "{e}");
}

/// `l = []; l.append(l); pickle.dumps(l, 2)`.
const CYCLE: &[u8] = b"\x80\x02]q\x00h\x00a.";

#[test]
fn reference_cycles_are_refused() {
    assert!(matches!(err(CYCLE), PickleError::Cycle { .. }));
    // d = {}; d['self'] = d
    assert!(matches!(err(b"\x80\x02}q\x00X\x04\0\0\0selfh\x00s."), PickleError::Cycle { .. }));
    // A chumpy object whose state contains itself.
    let ch = b"\x80\x02cchumpy.ch\nCh\n)\x81q\x00}X\x01\0\0\0xh\x00sb.";
    assert!(matches!(err(ch), PickleError::Cycle { .. }));
}

fn nested_lists(depth: usize) -> Vec<u8> {
    // [[[...]]]: EMPTY_LIST `depth` times, then APPEND `depth - 1` times.
    let mut bytes = b"\x80\x02".to_vec();
    bytes.extend(std::iter::repeat_n(b']', depth));
    bytes.extend(std::iter::repeat_n(b'a', depth - 1));
    bytes.push(b'.');
    bytes
}

#[test]
fn nesting_depth_is_capped() {
    let limit = DecodeOptions::DEFAULT_MAX_DEPTH;
    assert!(from_bytes(&nested_lists(limit + 1)).is_ok());
    assert!(matches!(
        from_bytes(&nested_lists(limit + 2)),
        Err(PickleError::TooDeep { limit: 256 })
    ));
    // A million levels: refused without recursion.
    assert!(matches!(from_bytes(&nested_lists(1_000_000)), Err(PickleError::TooDeep { .. })));
    let options = DecodeOptions { max_depth: 1000, ..DecodeOptions::default() };
    assert!(from_bytes_with_options(&nested_lists(900), &options).is_ok());
}

/// A "billion laughs" pickle: a 1 kB string, then 40 times `t = (t, t)` through the memo. It
/// is 1.3 kB, but its value tree would hold 2^40 copies of the string.
#[test]
fn shared_references_cannot_blow_up_the_tree() {
    let mut bytes = b"\x80\x02X\xe8\x03\0\0".to_vec();
    bytes.extend([b'x'; 1000]);
    bytes.extend(b"q\x00");
    for _ in 0..40 {
        bytes.extend(b"h\x00h\x00\x86q\x00");
    }
    bytes.push(b'.');
    assert!(matches!(from_bytes(&bytes), Err(PickleError::BudgetExceeded { .. })));
    // A few levels are fine.
    let mut small = b"\x80\x02X\x01\0\0\0xq\x00".to_vec();
    for _ in 0..4 {
        small.extend(b"h\x00h\x00\x86q\x00");
    }
    small.push(b'.');
    assert!(from_bytes(&small).is_ok());
}

/// One 1 MiB memoized bytes object decoded into 150 arrays (what `pickle.dumps` writes for a
/// list of stand-ins reducing to `_reconstruct` with states that share one `bytes`): 150 MiB
/// of arrays from a 1 MiB file exceeds the default budget (128 MiB + 8 x 1 MiB) and is
/// refused while the machine runs.
#[test]
fn shared_array_data_cannot_blow_up_memory() {
    let mut bytes = b"\x80\x03B\x00\x00\x10\x00".to_vec();
    bytes.extend(vec![0u8; 1 << 20]);
    bytes.extend(b"q\x00cnumpy\ndtype\nX\x02\0\0\0f8\x89\x88\x87Rq\x01](");
    for _ in 0..150 {
        // _reconstruct(ndarray, (0,), b'b') ; BUILD (1, (131072,), dtype, False, b)
        bytes
            .extend(b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x00\x85C\x01b\x87R");
        bytes.extend(b"(K\x01J\x00\x00\x02\x00\x85h\x01\x89h\x00tb");
    }
    bytes.extend(b"e.");
    assert!(matches!(from_bytes(&bytes), Err(PickleError::BudgetExceeded { .. })));
    // With a budget sized for it, the same file decodes.
    let options = DecodeOptions { budget_base: 1 << 30, ..DecodeOptions::default() };
    let value = from_bytes_with_options(&bytes, &options).expect("large budget");
    assert_eq!(value.as_list().map(<[Value]>::len), Some(150));
}

/// The same large list copied into many sets.
#[test]
fn shared_lists_cannot_blow_up_through_set() {
    let mut bytes = b"\x80\x02](".to_vec();
    bytes.extend(std::iter::repeat_n(&b"N"[..], 100_000).flatten());
    bytes.extend(b"eq\x00](");
    for _ in 0..2000 {
        bytes.extend(b"c__builtin__\nset\nh\x00\x85R");
    }
    bytes.extend(b"e.");
    assert!(matches!(from_bytes(&bytes), Err(PickleError::BudgetExceeded { .. })));
}

/// Deterministic xorshift mutations (flipped bytes, truncations, inserted opcodes) of real
/// pickles: decoding must return (Ok or Err) without panicking.
#[test]
fn mutated_pickles_never_panic() {
    let seeds: &[&[u8]] = &[CYCLE, SYSTEM_4, EVAL_2, b"\x80\x02}q\x00(X\x01\0\0\0aK\x01u.", b"\x80\x02cnumpy._core.multiarray\x0a_reconstruct\x0aq\x00cnumpy\x0andarray\x0aq\x01K\x00\x85q\
    \x02c_codecs\x0aencode\x0aq\x03X\x01\x00\x00\x00bq\x04X\x06\x00\x00\x00latin1q\x05\x86q\x06R\
    q\x07\x87q\x08Rq\x09(K\x01K\x03\x85q\x0acnumpy\x0adtype\x0aq\x0bX\x02\x00\x00\x00f8q\x0c\x89\
    \x88\x87q\x0dRq\x0e(K\x03X\x01\x00\x00\x00<q\x0fNNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tq\
    \x10b\x89h\x03X\x1b\x00\x00\x00\x00\x00\x00\x00\x00\x00\xc3\xa0?\x00\x00\x00\x00\x00\x00\xc3\
    \xb4\xc2\xbf\x00\x00\x00\x00\x00\x00\x08@q\x11h\x05\x86q\x12Rq\x13tq\x14b.", b"\x80\x02}q\x00(X\x02\x00\x00\x00chq\x01cchumpy.ch\x0aCh\x0aq\x02)\x81q\x03}q\x04(X\x01\x00\
    \x00\x00xq\x05cnumpy._core.multiarray\x0a_reconstruct\x0aq\x06cnumpy\x0andarray\x0aq\x07K\
    \x00\x85q\x08c_codecs\x0aencode\x0aq\x09X\x01\x00\x00\x00bq\x0aX\x06\x00\x00\x00latin1q\x0b\
    \x86q\x0cRq\x0d\x87q\x0eRq\x0f(K\x01K\x01K\x02\x86q\x10cnumpy\x0adtype\x0aq\x11X\x02\x00\x00\
    \x00f8q\x12\x89\x88\x87q\x13Rq\x14(K\x03X\x01\x00\x00\x00<q\x15NNNJ\xff\xff\xff\xffJ\xff\xff\
    \xff\xffK\x00tq\x16b\x89h\x09X\x11\x00\x00\x00\x00\x00\x00\x00\x00\x00\xc3\xb0?\x00\x00\x00\
    \x00\x00\x00\x00@q\x17h\x0b\x86q\x18Rq\x19tq\x1abX\x0b\x00\x00\x00_dirty_varsq\x1bc__builtin\
    __\x0aset\x0aq\x1c]q\x1d\x85q\x1eRq\x1fubX\x05\x00\x00\x00againq h\x03X\x03\x00\x00\x00csrq!\
    cscipy.sparse._csr\x0acsr_matrix\x0aq\")\x81q#}q$(X\x06\x00\x00\x00_shapeq%K\x02K\x03\x86q&X\
    \x08\x00\x00\x00maxprintq'K2X\x06\x00\x00\x00indptrq(h\x06h\x07K\x00\x85q)h\x0d\x87q*Rq+(K\
    \x01K\x03\x85q,h\x11X\x02\x00\x00\x00i8q-\x89\x88\x87q.Rq/(K\x03h\x15NNNJ\xff\xff\xff\xffJ\
    \xff\xff\xff\xffK\x00tq0b\x89h\x09X\x18\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x01\x00\
    \x00\x00\x00\x00\x00\x00\x03\x00\x00\x00\x00\x00\x00\x00q1h\x0b\x86q2Rq3tq4bX\x07\x00\x00\
    \x00indicesq5h\x06h\x07K\x00\x85q6h\x0d\x87q7Rq8(K\x01K\x03\x85q9h/\x89h\x09X\x18\x00\x00\
    \x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x02\x00\x00\x00\x00\x00\
    \x00\x00q:h\x0b\x86q;Rq<tq=bX\x04\x00\x00\x00dataq>h\x06h\x07K\x00\x85q?h\x0d\x87q@RqA(K\x01\
    K\x03\x85qBh\x11X\x02\x00\x00\x00f4qC\x89\x88\x87qDRqE(K\x03h\x15NNNJ\xff\xff\xff\xffJ\xff\
    \xff\xff\xffK\x00tqFb\x89h\x09X\x0f\x00\x00\x00\x00\x00\xc2\xa0@\x00\x00\xc3\x80@\x00\x00\
    \xc3\xa0@qGh\x0b\x86qHRqItqJbubu."];
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut decoded = 0usize;
    for seed in seeds {
        // Every prefix.
        for cut in 0..seed.len() {
            assert!(from_bytes(&seed[..cut]).is_err(), "prefix {cut} of {seed:?}");
        }
        for _ in 0..3000 {
            let mut bytes = seed.to_vec();
            for _ in 0..=(next() % 3) {
                let at = (next() % bytes.len() as u64) as usize;
                match next() % 3 {
                    0 => bytes[at] = next() as u8,
                    1 => bytes.insert(at, next() as u8),
                    _ => {
                        bytes.remove(at);
                    }
                }
            }
            if from_bytes(&bytes).is_ok() {
                decoded += 1;
            }
        }
    }
    // Some mutations leave a valid pickle; most do not.
    assert!(decoded < 6 * 3000, "{decoded}");
}

/// A 1 MiB latin-1 text encoded 100 000 times through the memo and thrown away (POP): the
/// text is checked once, not once per call (which would scan 100 GB).
#[test]
fn repeated_encoding_of_one_text_is_cheap() {
    let mut bytes = b"\x80\x02c_codecs\nencode\nq\x00X\x00\x00\x10\x00".to_vec();
    bytes.extend(std::iter::repeat_n(&b"\xc3\xa9"[..], 1 << 19).flatten());
    bytes.extend(b"q\x01X\x06\0\0\0latin1q\x02");
    for _ in 0..100_000 {
        bytes.extend(b"h\x00h\x01h\x02\x86R0");
    }
    bytes.extend(b"N.");
    assert_eq!(from_bytes(&bytes).ok(), Some(Value::None));
}

/// The same text encoded into 2 000 list items: each item's bytes would be a new 1 MiB copy,
/// so the encodings are charged even though each is used once.
#[test]
fn encoded_copies_of_one_text_are_charged() {
    let mut bytes = b"\x80\x02c_codecs\nencode\nq\x00X\x00\x00\x10\x00".to_vec();
    bytes.extend(vec![b'a'; 1 << 20]);
    bytes.extend(b"q\x01X\x06\0\0\0latin1q\x02](");
    for _ in 0..2000 {
        bytes.extend(b"h\x00h\x01h\x02\x86R");
    }
    bytes.extend(b"e.");
    assert!(matches!(from_bytes(&bytes), Err(PickleError::BudgetExceeded { .. })));
}

#[test]
fn oversized_call_arguments_are_refused_before_copying() {
    // set(*(None,) * 5): no allow-listed callable takes five arguments.
    let e = err(b"\x80\x02c__builtin__\nset\n(NNNNNtR.");
    assert!(matches!(e, PickleError::Unsupported { opcode: "REDUCE", .. }), "{e}");
    // A 65-dimensional shape, and a dtype "type string" of 1000 characters.
    let mut frombuffer = b"\x80\x02cnumpy.core.numeric\n_frombuffer\n(C\x08\0\0\0\0\0\0\0\0cnumpy\ndtype\nX\x02\0\0\0f8\x89\x88\x87R(".to_vec();
    frombuffer.extend(std::iter::repeat_n(&b"K\x01"[..], 65).flatten());
    frombuffer.extend(b"tX\x01\0\0\0CtR.");
    assert!(err(&frombuffer).to_string().contains("65 dimensions"));
    let mut dtype = b"\x80\x02cnumpy\ndtype\nX\xe8\x03\0\0".to_vec();
    dtype.extend([b'f'; 1000]);
    dtype.extend(b"\x85R.");
    assert!(matches!(err(&dtype), PickleError::Invalid { opcode: "REDUCE", .. }));
}
