//! Plain Python data through every opcode family: pickles written by Python 2.7 and
//! Python 3.11 (`pickle.dumps`, pasted as byte literals; the generating Python is in the
//! comments), plus hand-assembled ones for opcodes Python never writes.

use grouprec_pickle::{PickleError, Value, from_bytes};

fn s(text: &str) -> Value {
    Value::Str(text.to_owned())
}

fn decode(bytes: &[u8]) -> Value {
    from_bytes(bytes).unwrap_or_else(|e| panic!("{e}"))
}

/// Python 2.7:
/// ```python
/// data = {'int': 1, 'neg': -5, 'big': 2**40, 'f': 1.5, 's': 'caf\xe9\n\'q',
///         'u': u'\u20ac\\ x\n', 'l': [1, 2], 't': (1, None, True, False),
///         'nested': {'k': [[]]}, 'long': 12345678901L, 'neglong': -3L}
/// pickle.dumps(data, protocol)
/// ```
/// Protocol 0 is all text opcodes (MARK DICT PUT STRING UNICODE INT LONG FLOAT LIST APPEND
/// TUPLE SETITEM, booleans as `I01`/`I00`); protocol 1 the binary ones (EMPTY_DICT BINPUT
/// SHORT_BINSTRING BININT1 BININT BINFLOAT BINUNICODE EMPTY_LIST APPENDS SETITEMS); protocol 2
/// adds PROTO LONG1 NEWTRUE NEWFALSE.
const PY2_PROTOCOL_0: &[u8] =
    b"(dp0\x0aS'int'\x0ap1\x0aI1\x0asS'big'\x0ap2\x0aI1099511627776\x0asS'neglong'\x0ap3\x0aL-3L\
    \x0asS'nested'\x0ap4\x0a(dp5\x0aS'k'\x0ap6\x0a(lp7\x0a(lp8\x0aassS'f'\x0ap9\x0aF1.5\x0asS'ne\
    g'\x0ap10\x0aI-5\x0asS'l'\x0ap11\x0a(lp12\x0aI1\x0aaI2\x0aasS'long'\x0ap13\x0aL12345678901L\
    \x0asS's'\x0ap14\x0aS\"caf\\xe9\\n'q\"\x0ap15\x0asS'u'\x0ap16\x0aV\\u20ac\\u005c x\\u000a\
    \x0ap17\x0asS't'\x0ap18\x0a(I1\x0aNI01\x0aI00\x0atp19\x0as.";
const PY2_PROTOCOL_1: &[u8] =
    b"}q\x00(U\x03intq\x01K\x01U\x03bigq\x02I1099511627776\x0aU\x07neglongq\x03L-3L\x0aU\x06nested\
    q\x04}q\x05U\x01kq\x06]q\x07]q\x08asU\x01fq\x09G?\xf8\x00\x00\x00\x00\x00\x00U\x03negq\x0aJ\
    \xfb\xff\xff\xffU\x01lq\x0b]q\x0c(K\x01K\x02eU\x04longq\x0dL12345678901L\x0aU\x01sq\x0eU\x07\
    caf\xe9\x0a'qq\x0fU\x01uq\x10X\x07\x00\x00\x00\xe2\x82\xac\\ x\x0aq\x11U\x01tq\x12(K\x01NI01\
    \x0aI00\x0atq\x13u.";
const PY2_PROTOCOL_2: &[u8] =
    b"\x80\x02}q\x00(U\x03intq\x01K\x01U\x03bigq\x02I1099511627776\x0aU\x07neglongq\x03\x8a\x01\
    \xfdU\x06nestedq\x04}q\x05U\x01kq\x06]q\x07]q\x08asU\x01fq\x09G?\xf8\x00\x00\x00\x00\x00\x00\
    U\x03negq\x0aJ\xfb\xff\xff\xffU\x01lq\x0b]q\x0c(K\x01K\x02eU\x04longq\x0d\x8a\x055\x1c\xdc\
    \xdf\x02U\x01sq\x0eU\x07caf\xe9\x0a'qq\x0fU\x01uq\x10X\x07\x00\x00\x00\xe2\x82\xac\\ x\x0aq\
    \x11U\x01tq\x12(K\x01N\x88\x89tq\x13u.";

#[test]
fn python2_data_at_protocols_0_1_2() {
    for (protocol, bytes) in [(0, PY2_PROTOCOL_0), (1, PY2_PROTOCOL_1), (2, PY2_PROTOCOL_2)] {
        let value = decode(bytes);
        let get =
            |key: &str| value.get(key).unwrap_or_else(|| panic!("protocol {protocol}: {key}"));
        assert_eq!(value.as_dict().map(<[_]>::len), Some(11), "protocol {protocol}");
        assert_eq!(get("int"), &Value::Int(1));
        assert_eq!(get("neg"), &Value::Int(-5));
        assert_eq!(get("big"), &Value::Int(1 << 40));
        assert_eq!(get("long"), &Value::Int(12_345_678_901));
        assert_eq!(get("neglong"), &Value::Int(-3));
        assert_eq!(get("f"), &Value::Float(1.5));
        // A Python 2 `str` is read as latin-1 text (Python 3's `encoding='latin1'`).
        assert_eq!(get("s"), &s("caf\u{e9}\n'q"));
        assert_eq!(get("u"), &s("\u{20ac}\\ x\n"));
        assert_eq!(get("l"), &Value::List(vec![Value::Int(1), Value::Int(2)]));
        assert_eq!(
            get("t"),
            &Value::Tuple(vec![Value::Int(1), Value::None, Value::Bool(true), Value::Bool(false)])
        );
        assert_eq!(
            get("nested"),
            &Value::Dict(vec![(s("k"), Value::List(vec![Value::List(vec![])]))])
        );
    }
}

/// Python 3.11:
/// ```python
/// data = {'long': 2**40, 'neglong': -(2**40), 'big2': 60000, 'neg': -70000,
///         'bytes': b'\x00\xff', 'tuple1': (1,), 'tuple3': (1, 2, 3), 'text': 'h\u00e9\u20ac'}
/// pickle.dumps(data, protocol)
/// ```
/// Protocol 2 writes the bytes as `_codecs.encode('\x00\xff', 'latin1')`, protocol 3 as
/// SHORT_BINBYTES.
const PY3_PROTOCOL_2: &[u8] =
    b"\x80\x02}q\x00(X\x04\x00\x00\x00longq\x01\x8a\x06\x00\x00\x00\x00\x00\x01X\x07\x00\x00\x00ne\
    glongq\x02\x8a\x06\x00\x00\x00\x00\x00\xffX\x04\x00\x00\x00big2q\x03M`\xeaX\x03\x00\x00\x00n\
    egq\x04J\x90\xee\xfe\xffX\x05\x00\x00\x00bytesq\x05c_codecs\x0aencode\x0aq\x06X\x03\x00\x00\
    \x00\x00\xc3\xbfq\x07X\x06\x00\x00\x00latin1q\x08\x86q\x09Rq\x0aX\x06\x00\x00\x00tuple1q\x0b\
    K\x01\x85q\x0cX\x06\x00\x00\x00tuple3q\x0dK\x01K\x02K\x03\x87q\x0eX\x04\x00\x00\x00textq\x0f\
    X\x06\x00\x00\x00h\xc3\xa9\xe2\x82\xacq\x10u.";
const PY3_PROTOCOL_3: &[u8] =
    b"\x80\x03}q\x00(X\x04\x00\x00\x00longq\x01\x8a\x06\x00\x00\x00\x00\x00\x01X\x07\x00\x00\x00ne\
    glongq\x02\x8a\x06\x00\x00\x00\x00\x00\xffX\x04\x00\x00\x00big2q\x03M`\xeaX\x03\x00\x00\x00n\
    egq\x04J\x90\xee\xfe\xffX\x05\x00\x00\x00bytesq\x05C\x02\x00\xffq\x06X\x06\x00\x00\x00tuple1\
    q\x07K\x01\x85q\x08X\x06\x00\x00\x00tuple3q\x09K\x01K\x02K\x03\x87q\x0aX\x04\x00\x00\x00text\
    q\x0bX\x06\x00\x00\x00h\xc3\xa9\xe2\x82\xacq\x0cu.";

#[test]
fn python3_data_at_protocols_2_and_3() {
    for bytes in [PY3_PROTOCOL_2, PY3_PROTOCOL_3] {
        let value = decode(bytes);
        assert_eq!(value.get("long"), Some(&Value::Int(1 << 40)));
        assert_eq!(value.get("neglong"), Some(&Value::Int(-(1 << 40))));
        assert_eq!(value.get("big2"), Some(&Value::Int(60_000)));
        assert_eq!(value.get("neg"), Some(&Value::Int(-70_000)));
        assert_eq!(value.get("bytes"), Some(&Value::Bytes(vec![0, 255])));
        assert_eq!(value.get("tuple1"), Some(&Value::Tuple(vec![Value::Int(1)])));
        assert_eq!(
            value.get("tuple3").and_then(Value::as_list),
            Some(&[Value::Int(1), Value::Int(2), Value::Int(3)][..])
        );
        assert_eq!(value.get("text").and_then(Value::as_str), Some("h\u{e9}\u{20ac}"));
    }
}

/// Python 3.11:
/// ```python
/// data = {'set': {1, 2}, 'frozen': frozenset([3]),
///         'od': collections.OrderedDict([('a', 1), ('b', 2)]),
///         'empty_bytes': b'', 'ba': bytearray(b'xy')}
/// pickle.dumps(data, protocol)
/// ```
/// Protocol 2 goes through the allow-listed `__builtin__.set` / `frozenset` / `bytes` /
/// `bytearray`, `collections.OrderedDict` and `_codecs.encode`; protocol 4 uses FRAME,
/// MEMOIZE, SHORT_BINUNICODE, STACK_GLOBAL, EMPTY_SET, ADDITEMS, FROZENSET; protocol 5 adds
/// BYTEARRAY8.
const CONTAINERS_2: &[u8] =
    b"\x80\x02}q\x00(X\x03\x00\x00\x00setq\x01c__builtin__\x0aset\x0aq\x02]q\x03(K\x01K\x02e\x85q\
    \x04Rq\x05X\x06\x00\x00\x00frozenq\x06c__builtin__\x0afrozenset\x0aq\x07]q\x08K\x03a\x85q\
    \x09Rq\x0aX\x02\x00\x00\x00odq\x0bccollections\x0aOrderedDict\x0aq\x0c)Rq\x0d(X\x01\x00\x00\
    \x00aq\x0eK\x01X\x01\x00\x00\x00bq\x0fK\x02uX\x0b\x00\x00\x00empty_bytesq\x10c__builtin__\
    \x0abytes\x0aq\x11)Rq\x12X\x02\x00\x00\x00baq\x13c__builtin__\x0abytearray\x0aq\x14c_codecs\
    \x0aencode\x0aq\x15X\x02\x00\x00\x00xyq\x16X\x06\x00\x00\x00latin1q\x17\x86q\x18Rq\x19\x85q\
    \x1aRq\x1bu.";
const CONTAINERS_4: &[u8] =
    b"\x80\x04\x95\x8d\x00\x00\x00\x00\x00\x00\x00}\x94(\x8c\x03set\x94\x8f\x94(K\x01K\x02\x90\x8c\
    \x06frozen\x94(K\x03\x91\x94\x8c\x02od\x94\x8c\x0bcollections\x94\x8c\x0bOrderedDict\x94\x93\
    \x94)R\x94(\x8c\x01a\x94K\x01\x8c\x01b\x94K\x02u\x8c\x0bempty_bytes\x94C\x00\x94\x8c\x02ba\
    \x94\x8c\x08builtins\x94\x8c\x09bytearray\x94\x93\x94C\x02xy\x94\x85\x94R\x94u.";
const CONTAINERS_5: &[u8] =
    b"\x80\x05\x95w\x00\x00\x00\x00\x00\x00\x00}\x94(\x8c\x03set\x94\x8f\x94(K\x01K\x02\x90\x8c\
    \x06frozen\x94(K\x03\x91\x94\x8c\x02od\x94\x8c\x0bcollections\x94\x8c\x0bOrderedDict\x94\x93\
    \x94)R\x94(\x8c\x01a\x94K\x01\x8c\x01b\x94K\x02u\x8c\x0bempty_bytes\x94C\x00\x94\x8c\x02ba\
    \x94\x96\x02\x00\x00\x00\x00\x00\x00\x00xy\x94u.";

#[test]
fn sets_ordered_dicts_and_bytes_at_protocols_2_4_5() {
    for bytes in [CONTAINERS_2, CONTAINERS_4, CONTAINERS_5] {
        let value = decode(bytes);
        assert_eq!(value.get("set"), Some(&Value::Set(vec![Value::Int(1), Value::Int(2)])));
        assert_eq!(value.get("frozen"), Some(&Value::Set(vec![Value::Int(3)])));
        assert_eq!(
            value.get("od"),
            Some(&Value::Dict(vec![(s("a"), Value::Int(1)), (s("b"), Value::Int(2))]))
        );
        assert_eq!(value.get("empty_bytes"), Some(&Value::Bytes(vec![])));
        assert_eq!(value.get("ba").and_then(Value::as_bytes), Some(&b"xy"[..]));
    }
}

/// Python 3.11, 300 distinct strings and a repeat:
/// `strings = ['s%d' % i for i in range(300)]; pickle.dumps(strings + [strings[299]], 2)`.
/// Memo slots above 255 use LONG_BINPUT, the repeat LONG_BINGET. Assembled here rather than
/// pasted (8 kB); the bytes are identical to Python's.
fn long_memo_pickle() -> Vec<u8> {
    let mut bytes = b"\x80\x02]q\x00(".to_vec();
    for i in 0u32..300 {
        let text = format!("s{i}");
        bytes.push(b'X');
        bytes.extend((text.len() as u32).to_le_bytes());
        bytes.extend(text.bytes());
        let slot = i + 1;
        match u8::try_from(slot) {
            Ok(slot) => bytes.extend([b'q', slot]),
            Err(_) => {
                bytes.push(b'r');
                bytes.extend(slot.to_le_bytes());
            }
        }
    }
    bytes.push(b'j');
    bytes.extend(300u32.to_le_bytes());
    bytes.extend(b"e.");
    bytes
}

#[test]
fn long_memo_indices() {
    let bytes = long_memo_pickle();
    assert_eq!(bytes.len(), 3338);
    let value = decode(&bytes);
    let items = value.as_list().expect("a list");
    assert_eq!(items.len(), 301);
    assert_eq!(items[0], s("s0"));
    assert_eq!(items[299], s("s299"));
    assert_eq!(items[300], s("s299"));
}

/// `shared = [1, 2]; pickle.dumps({'a': shared, 'b': shared}, 2)`: `b` is a BINGET of the list.
const SHARED_LIST: &[u8] =
    b"\x80\x02}q\x00(X\x01\x00\x00\x00aq\x01]q\x02(K\x01K\x02eX\x01\x00\x00\x00bq\x03h\x02u.";

#[test]
fn memo_references_become_equal_copies() {
    let value = decode(SHARED_LIST);
    let expected = Value::List(vec![Value::Int(1), Value::Int(2)]);
    assert_eq!(value.get("a"), Some(&expected));
    assert_eq!(value.get("b"), Some(&expected));
}

#[test]
fn hand_assembled_opcodes() {
    let cases: &[(&str, &[u8], Value)] = &[
        // Opcodes Python only writes for huge objects.
        ("BINUNICODE8", b"\x80\x04\x8d\x02\0\0\0\0\0\0\0hi.", s("hi")),
        ("BINBYTES", b"\x80\x03B\x03\0\0\0abc.", Value::Bytes(b"abc".to_vec())),
        ("BINBYTES8", b"\x80\x04\x8e\x01\0\0\0\0\0\0\0z.", Value::Bytes(b"z".to_vec())),
        ("BYTEARRAY8", b"\x80\x05\x96\x01\0\0\0\0\0\0\0z.", Value::Bytes(b"z".to_vec())),
        ("LONG4", b"\x80\x02\x8b\x02\0\0\0\xff\x7f.", Value::Int(32767)),
        ("LONG1 empty", b"\x80\x02\x8a\x00.", Value::Int(0)),
        ("LONG", b"L-99L\n.", Value::Int(-99)),
        ("LONG without L (Python 3 protocol 0)", b"L7\n.", Value::Int(7)),
        ("FLOAT", b"F-2.5e-3\n.", Value::Float(-2.5e-3)),
        ("STRING in double quotes", b"S\"it's\"\n.", s("it's")),
        // DUP pushes the same list twice.
        ("DUP", b"\x80\x02]2\x86.", Value::Tuple(vec![Value::List(vec![]), Value::List(vec![])])),
        ("POP", b"\x80\x02K\x01K\x020.", Value::Int(1)),
        // POP right after a MARK discards the MARK (as CPython does).
        ("POP of a MARK", b"\x80\x02K\x01(0.", Value::Int(1)),
        ("POP_MARK", b"\x80\x02K\x01(K\x02K\x031.", Value::Int(1)),
        ("DICT", b"(S'a'\nI1\nd.", Value::Dict(vec![(s("a"), Value::Int(1))])),
        ("LIST", b"(I1\nI2\nl.", Value::List(vec![Value::Int(1), Value::Int(2)])),
        ("TUPLE", b"(I1\nt.", Value::Tuple(vec![Value::Int(1)])),
        ("EMPTY_TUPLE", b"\x80\x02).", Value::Tuple(vec![])),
        ("TUPLE2", b"\x80\x02K\x01K\x02\x86.", Value::Tuple(vec![Value::Int(1), Value::Int(2)])),
        // Text memo: [[], []] where the second list is `g1` (the same object).
        (
            "GET/PUT",
            b"(lp0\n(lp1\nag1\na.",
            Value::List(vec![Value::List(vec![]), Value::List(vec![])]),
        ),
        (
            "LONG_BINGET/LONG_BINPUT",
            b"\x80\x02Kdr\x05\x00\x01\x00j\x05\x00\x01\x00\x86.",
            Value::Tuple(vec![Value::Int(100), Value::Int(100)]),
        ),
        (
            "MEMOIZE",
            b"\x80\x04K\x07\x94h\x00\x86.",
            Value::Tuple(vec![Value::Int(7), Value::Int(7)]),
        ),
        ("FRAME", b"\x80\x04\x95\x03\0\0\0\0\0\0\0K\x05.", Value::Int(5)),
        // OBJ: class and arguments after a MARK.
        (
            "OBJ",
            b"(c__builtin__\nset\n(K\x01K\x02lo.",
            Value::Set(vec![Value::Int(1), Value::Int(2)]),
        ),
        // INST with an allow-listed callable.
        (
            "INST",
            b"((K\x01K\x02li__builtin__\nfrozenset\n.",
            Value::Set(vec![Value::Int(1), Value::Int(2)]),
        ),
        // NEWOBJ_EX of OrderedDict with no arguments, then SETITEM.
        (
            "NEWOBJ_EX",
            b"\x80\x04\x8c\x0bcollections\x8c\x0bOrderedDict\x93)}\x92K\x01K\x02s.",
            Value::Dict(vec![(Value::Int(1), Value::Int(2))]),
        ),
        ("NEWOBJ of set", b"\x80\x02c__builtin__\nset\n)\x81.", Value::Set(vec![])),
        // Setting an equal key twice keeps the first key and the last value; True == 1.
        (
            "duplicate keys",
            b"\x80\x02}(X\x01\0\0\0aK\x01X\x01\0\0\0aK\x02K\x01K\x03\x88K\x04u.",
            Value::Dict(vec![(s("a"), Value::Int(2)), (Value::Int(1), Value::Int(4))]),
        ),
        // A Python 2 str key and the same unicode key are one key.
        (
            "str and unicode keys",
            b"\x80\x02}(U\x01aK\x01X\x01\0\0\0aK\x02u.",
            Value::Dict(vec![(s("a"), Value::Int(2))]),
        ),
        // Bytes after STOP are ignored, as by Python.
        ("trailing data", b"\x80\x02K\x01.garbage", Value::Int(1)),
    ];
    for (name, bytes, expected) in cases {
        match from_bytes(bytes) {
            Ok(value) => assert_eq!(&value, expected, "{name}"),
            Err(e) => panic!("{name}: {e}"),
        }
    }
}

#[test]
fn protocols_above_5_are_refused() {
    let err = from_bytes(b"\x80\x06K\x01.").expect_err("protocol 6");
    assert!(matches!(err, PickleError::Unsupported { opcode: "PROTO", offset: 0, .. }), "{err}");
}
