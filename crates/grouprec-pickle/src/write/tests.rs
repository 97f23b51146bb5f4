//! The writer against CPython 3.11: every expected pickle below was written by
//! `pickle.Pickler(f, protocol=2)` (`fast = True` for [`Memo::Off`]) on the value each test
//! builds, numpy 2.4 for the arrays (its `numpy._core.multiarray` spelled `numpy.core.multiarray`
//! as numpy 1 and the reference files write it), and copied here as hex.

use super::*;

fn hex(lines: &[&str]) -> Vec<u8> {
    let text: String = lines.concat();
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).expect("hex"))
        .collect()
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn pickle(value: &Py, memo: Memo) -> Vec<u8> {
    to_bytes(value, memo).expect("pickles")
}

/// `{'a': [1, 2.5, -7000000000], 3: (None, True), 'b': b'\x00\xff', 'e': b'', 'one': [1],
/// 'd1': {'k': 'v'}, 't0': (), 't1': ('x',), 't4': (1, 2, 3, 4), 'n': [255, 256, 65535, 65536,
/// -1, 2**31, -2**31, 2**63-1, -2**63, 0x1950a86a20f9469cfc6c], 'f': [0.1, -0.0], 's': 'é€'}`
fn composite() -> Py {
    let ints = [255, 256, 65535, 65536, -1, 1 << 31, -(1 << 31), i64::MAX, i64::MIN];
    let mut n: Vec<Py> = ints.iter().map(|&i| Py::Int(i)).collect();
    n.push(Py::BigInt(0x1950a86a20f9469cfc6c));
    Py::Dict(vec![
        (Py::str("a"), Py::List(vec![Py::Int(1), Py::Float(2.5), Py::Int(-7_000_000_000)])),
        (Py::Int(3), Py::Tuple(vec![Py::None, Py::Bool(true)])),
        (Py::str("b"), Py::Bytes(vec![0, 0xff])),
        (Py::str("e"), Py::Bytes(vec![])),
        (Py::str("one"), Py::List(vec![Py::Int(1)])),
        (Py::str("d1"), Py::Dict(vec![(Py::str("k"), Py::str("v"))])),
        (Py::str("t0"), Py::Tuple(vec![])),
        (Py::str("t1"), Py::Tuple(vec![Py::str("x")])),
        (Py::str("t4"), Py::Tuple((1..=4).map(Py::Int).collect())),
        (Py::str("n"), Py::List(n)),
        (Py::str("f"), Py::List(vec![Py::Float(0.1), Py::Float(-0.0)])),
        (Py::str("s"), Py::str("é€")),
    ])
}

#[test]
fn plain_values_as_cpython_writes_them() {
    assert_eq!(pickle(&composite(), Memo::Python), hex(COMPOSITE_MEMO));
}

#[test]
fn plain_values_as_cpython_writes_them_without_memo() {
    assert_eq!(pickle(&composite(), Memo::Off), hex(COMPOSITE_FAST));
}

/// `s = 'shared'; l = [7]; [s, s, l, l, s]`
#[test]
fn a_shared_object_is_memoized_once() {
    let s = Py::shared(Py::str("shared"));
    let l = Py::shared(Py::List(vec![Py::Int(7)]));
    let value = Py::List(vec![s.clone(), s.clone(), l.clone(), l, s]);
    assert_eq!(pickle(&value, Memo::Python), hex(SHARED_MEMO));
    assert_eq!(pickle(&value, Memo::Off), hex(SHARED_FAST));
}

/// `{'l': list(range(2001)), 'd': {i: i for i in range(1000)},
/// 'o': collections.OrderedDict((i, i) for i in range(1001))}`: C's `_pickle` batches a list
/// as 1,000 + 1,000 + 1 (`MARK`…`APPENDS` each), a dict of exactly 1,000 with a trailing empty
/// `MARK SETITEMS`, and a reduced object's items as `pickle.py` does (1,000, then `SETITEM`).
#[test]
fn items_go_in_batches_of_a_thousand() {
    let ordered = Reduce::call(Py::global("collections", "OrderedDict"), vec![])
        .with_dict_items((0..1001).map(|i| (Py::Int(i), Py::Int(i))).collect())
        .into_py();
    let value = Py::Dict(vec![
        (Py::str("l"), Py::List((0..2001).map(Py::Int).collect())),
        (Py::str("d"), Py::Dict((0..1000).map(|i| (Py::Int(i), Py::Int(i))).collect())),
        (Py::str("o"), ordered),
    ]);
    assert_eq!(
        sha256_hex(&pickle(&value, Memo::Off)),
        "239ac7c16ef934ef715feeba098f42a67b80a845baf309479a8c123e3dd3c636"
    );
}

/// `[str(i) for i in range(300)] + [b'x', b'y']`: `LONG_BINPUT` and `LONG_BINGET` past 255.
#[test]
fn memo_indices_past_255_are_long() {
    let mut items: Vec<Py> = (0..300).map(|i| Py::Str(i.to_string())).collect();
    items.extend([Py::Bytes(b"x".to_vec()), Py::Bytes(b"y".to_vec())]);
    let bytes = pickle(&Py::List(items), Memo::Python);
    assert_eq!(
        sha256_hex(&bytes),
        "fcdf05ba74cc9ee41833fe6293a8d4ace62a67d9f8c20e9dd6bfca9df47477e3"
    );
}

/// `class C: pass; c = C(); c.x = 1;
/// [collections.OrderedDict([('a', 1), ('b', 2)]), {5}, c]`
#[test]
fn reduce_newobj_dict_items_and_build() {
    let ordered = Reduce::call(Py::global("collections", "OrderedDict"), vec![])
        .with_dict_items(vec![(Py::str("a"), Py::Int(1)), (Py::str("b"), Py::Int(2))])
        .into_py();
    let set =
        Reduce::call(Py::global("__builtin__", "set"), vec![Py::List(vec![Py::Int(5)])]).into_py();
    let object = Reduce::new_object(Py::global("__main__", "C"), vec![])
        .with_state(Py::Dict(vec![(Py::str("x"), Py::Int(1))]))
        .into_py();
    assert_eq!(pickle(&Py::List(vec![ordered, set, object]), Memo::Python), hex(NEWOBJ));
}

/// `{'w': [st, st]}` with a `persistent_id` returning the constant `('storage', 'k')` for `st`.
#[test]
fn persistent_ids() {
    let pid = Py::shared(Py::Tuple(vec![Py::str("storage"), Py::str("k")]));
    let storage = Py::PersistentId(Box::new(pid));
    let value = Py::Dict(vec![(Py::str("w"), Py::List(vec![storage.clone(), storage]))]);
    assert_eq!(pickle(&value, Memo::Python), hex(PID));
}

/// `a = np.arange(6, dtype='<f8').reshape(2, 3)`,
/// `b = np.asfortranarray(np.arange(6, dtype='<u4').reshape(2, 3))`,
/// `[a, b, a.copy(), np.array([1, 2], dtype='u1')]`.
#[test]
fn numpy_arrays_share_what_numpy_shares() {
    let mut np = Numpy::new(DtypeFlags::Bools);
    let a: Vec<f64> = (0..6).map(f64::from).collect();
    let fortran: Vec<u8> = [0u32, 3, 1, 4, 2, 5].iter().flat_map(|v| v.to_le_bytes()).collect();
    let value = Py::List(vec![
        np.f64_array(&[2, 3], &a),
        np.array("u4", &[2, 3], true, fortran),
        np.f64_array(&[2, 3], &a),
        np.array("u1", &[2], false, vec![1, 2]),
    ]);
    assert_eq!(pickle(&value, Memo::Python), hex(NUMPY));
}

#[test]
fn the_reader_reads_what_the_writer_writes() {
    let mut np = Numpy::new(DtypeFlags::Ints);
    let value = Py::Dict(vec![
        (Py::str("arr"), np.f64_array(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5])),
        (Py::str("f32"), np.f32_array(&[2], &[0.5, 1.5])),
        (Py::str("empty"), np.f64_array(&[0, 3], &[])),
        (Py::str("big"), Py::Int(-7_000_000_000)),
    ]);
    for memo in [Memo::Python, Memo::Off] {
        let decoded = crate::from_bytes(&pickle(&value, memo)).expect("decodes");
        let arr = decoded.get("arr").and_then(|v| v.as_array()).expect("array");
        assert_eq!(arr.shape(), [2, 3]);
        assert_eq!(arr.to_f64_vec_row_major().expect("f64"), [1.0, 2.0, 3.0, 4.0, 5.0, -6.5]);
        let f = decoded.get("f32").and_then(|v| v.as_array()).expect("f32");
        assert_eq!(f.to_f64_vec_row_major().expect("f64"), [0.5, 1.5]);
        assert_eq!(decoded.get("empty").and_then(|v| v.as_array()).map(|a| a.len()), Some(0));
        assert_eq!(decoded.get("big").and_then(|v| v.as_i64()), Some(-7_000_000_000));
    }
}

#[test]
fn one_pickler_keeps_its_memo_across_dumps() {
    let shared = Py::shared(Py::str("k"));
    let mut pickler = Pickler::new(Memo::Python);
    pickler.dump(&shared).expect("first");
    pickler.dump(&shared).expect("second");
    assert_eq!(pickler.into_bytes(), b"\x80\x02X\x01\x00\x00\x00kq\x00.\x80\x02h\x00.");
}

const COMPOSITE_MEMO: &[&str] = &[
    "80027d71002858010000006171015d7102284b014740040000000000008a05007ac45efe654b034e88867103",
    "5801000000627104635f636f646563730a656e636f64650a7105580300000000c3bf710658060000006c6174",
    "696e317107867108527109580100000065710a635f5f6275696c74696e5f5f0a62797465730a710b2952710c",
    "58030000006f6e65710d5d710e4b016158020000006431710f7d711058010000006b71115801000000767112",
    "73580200000074307113295802000000743171145801000000787115857116580200000074347117284b014b",
    "024b034b0474711858010000006e71195d711a284bff4d00014dffff4a000001004affffffff8a0500000080",
    "004a000000808a08ffffffffffffff7f8a0800000000000000808a0a6cfc9c46f9206aa85019655801000000",
    "66711b5d711c28473fb999999999999a47800000000000000065580100000073711d5805000000c3a9e282ac",
    "711e752e",
];
const COMPOSITE_FAST: &[&str] = &[
    "80027d285801000000615d284b014740040000000000008a05007ac45efe654b034e8886580100000062635f",
    "636f646563730a656e636f64650a580300000000c3bf58060000006c6174696e318652580100000065635f5f",
    "6275696c74696e5f5f0a62797465730a295258030000006f6e655d4b0161580200000064317d58010000006b",
    "580100000076735802000000743029580200000074315801000000788558020000007434284b014b024b034b",
    "047458010000006e5d284bff4d00014dffff4a000001004affffffff8a0500000080004a000000808a08ffff",
    "ffffffffff7f8a0800000000000000808a0a6cfc9c46f9206aa85019655801000000665d28473fb999999999",
    "999a478000000000000000655801000000735805000000c3a9e282ac752e",
];
const SHARED_MEMO: &[&str] =
    &["80025d7100285806000000736861726564710168015d71024b076168026801652e"];
const SHARED_FAST: &[&str] = &[
    "80025d28580600000073686172656458060000007368617265645d4b07615d4b076158060000007368617265",
    "64652e",
];
const NEWOBJ: &[&str] = &[
    "80025d71002863636f6c6c656374696f6e730a4f726465726564446963740a71012952710228580100000061",
    "71034b0158010000006271044b0275635f5f6275696c74696e5f5f0a7365740a71055d71064b056185710752",
    "7108635f5f6d61696e5f5f0a430a71092981710a7d710b580100000078710c4b017362652e",
];
const PID: &[&str] = &[
    "80027d710058010000007771015d710228580700000073746f72616765710358010000006b71048671055168",
    "055165732e",
];
const NUMPY: &[&str] = &[
    "80025d710028636e756d70792e636f72652e6d756c746961727261790a5f7265636f6e7374727563740a7101",
    "636e756d70790a6e6461727261790a71024b00857103635f636f646563730a656e636f64650a710458010000",
    "0062710558060000006c6174696e31710686710752710887710952710a284b014b024b0386710b636e756d70",
    "790a64747970650a710c58020000006638710d898887710e52710f284b0358010000003c71104e4e4e4affff",
    "ffff4affffffff4b007471116289680458310000000000000000000000000000000000c3b03f000000000000",
    "0040000000000000084000000000000010400000000000001440711268068671135271147471156268016802",
    "4b008571166808877117527118284b014b024b03867119680c58020000007534711a898887711b52711c284b",
    "0368104e4e4e4affffffff4affffffff4b0074711d6288680458180000000000000003000000010000000400",
    "00000200000005000000711e680686711f52712074712162680168024b008571226808877123527124284b01",
    "4b024b03867125680f89680458310000000000000000000000000000000000c3b03f00000000000000400000",
    "000000000840000000000000104000000000000014407126680686712752712874712962680168024b008571",
    "2a680887712b52712c284b014b0285712d680c58020000007531712e898887712f527130284b035801000000",
    "7c71314e4e4e4affffffff4affffffff4b007471326289680458020000000102713368068671345271357471",
    "3662652e",
];
