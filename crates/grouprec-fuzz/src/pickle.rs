//! The pickle VM: raw bytes, and programs built from a grammar of opcodes.

use grouprec_pickle::{ArrayData, Value};

/// Decodes the bytes as a pickle and converts every array and sparse matrix it yields the way
/// the readers do (row-major `f64`, densified sparse), so that conversion is fuzzed too.
pub fn raw(bytes: &[u8]) {
    if let Ok(value) = grouprec_pickle::from_bytes(bytes) {
        walk(&value);
    }
}

/// Reads the bytes as choices in a grammar of well-formed opcodes (lengths that match their
/// payloads, allow-listed and forbidden globals, numpy reconstruction fragments) and decodes
/// the program that results. Raw bytes mostly die at the first malformed length; this
/// reaches the stack, memo, BUILD and REDUCE logic with valid framing.
pub fn grammar(bytes: &[u8]) {
    raw(&program(bytes));
}

fn walk(value: &Value) {
    // An explicit stack: the tree may be as deep as the decoder's depth cap.
    let mut stack = vec![value];
    while let Some(value) = stack.pop() {
        match value {
            Value::List(items) | Value::Tuple(items) | Value::Set(items) => stack.extend(items),
            Value::Dict(pairs) => {
                for (key, value) in pairs {
                    stack.push(key);
                    stack.push(value);
                }
            }
            Value::Array(array) | Value::Scalar(array) | Value::Chumpy(array) => {
                let _ = array.check();
                let _ = array.to_f64_vec_row_major();
                let _ = array.to_f32_vec_row_major();
                let _ = array.to_i64_vec_row_major();
                let _ = array.type_name();
                if let ArrayData::F64(_) = array.data {
                    let _ = array.as_f64_row_major();
                }
            }
            Value::Sparse(sparse) => {
                let _ = sparse.to_dense_row_major();
                let _ = sparse.type_name();
            }
            _ => {}
        }
    }
}

/// Globals the grammar names: every allow-listed kind, both numpy spellings, and a few that
/// must be refused.
const GLOBALS: &[(&str, &str)] = &[
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.numeric", "_frombuffer"),
    ("_codecs", "encode"),
    ("__builtin__", "set"),
    ("builtins", "frozenset"),
    ("builtins", "bytearray"),
    ("collections", "OrderedDict"),
    ("scipy.sparse._csc", "csc_matrix"),
    ("scipy.sparse._csr", "csr_matrix"),
    ("scipy.sparse.csc", "csc_matrix"),
    ("chumpy.ch", "Ch"),
    ("os", "system"),
    ("builtins", "eval"),
];

const TEXTS: &[&str] = &[
    "f8", "<f4", ">i8", "u1", "b1", "f2", "i4", "<", ">", "|", "latin1", "x", "data", "indices",
    "indptr", "_shape", "format", "shape", "C", "F", "\u{e9}", "",
];

/// A byte cursor that yields zeros once exhausted.
struct Choices<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Choices<'_> {
    fn byte(&mut self) -> u8 {
        let b = self.bytes.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }

    fn done(&self) -> bool {
        self.at >= self.bytes.len()
    }

    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.byte(), self.byte(), self.byte(), self.byte()])
    }

    /// A short payload taken from the input itself.
    fn payload(&mut self) -> Vec<u8> {
        let n = usize::from(self.byte() % 32);
        (0..n).map(|_| self.byte()).collect()
    }
}

fn program(bytes: &[u8]) -> Vec<u8> {
    let mut c = Choices { bytes, at: 0 };
    let mut out = vec![0x80, c.byte() % 6];
    // Bounded: every step consumes at least one byte.
    while !c.done() {
        let op = c.byte();
        match op % 40 {
            0 => out.push(b'('),
            1 => out.push(b'0'),
            2 => out.push(b'1'),
            3 => out.push(b'2'),
            4 => out.extend([b'K', c.byte()]),
            5 => {
                out.push(b'M');
                out.extend([c.byte(), c.byte()]);
            }
            6 => {
                out.push(b'J');
                out.extend(c.u32().to_le_bytes());
            }
            7 => out.push(b'N'),
            8 => out.push(0x88),
            9 => out.push(0x89),
            10 => {
                let text = TEXTS[usize::from(c.byte()) % TEXTS.len()].as_bytes();
                out.push(b'X');
                out.extend((text.len() as u32).to_le_bytes());
                out.extend(text);
            }
            11 => {
                let text = TEXTS[usize::from(c.byte()) % TEXTS.len()].as_bytes();
                out.push(0x8c);
                out.push(text.len() as u8);
                out.extend(text);
            }
            12 => {
                let payload = c.payload();
                out.push(b'C');
                out.push(payload.len() as u8);
                out.extend(payload);
            }
            13 => {
                let payload = c.payload();
                out.push(b'U');
                out.push(payload.len() as u8);
                out.extend(payload);
            }
            14 => {
                let payload = c.payload();
                out.push(b'B');
                out.extend((payload.len() as u32).to_le_bytes());
                out.extend(payload);
            }
            15 => {
                let (module, name) = GLOBALS[usize::from(c.byte()) % GLOBALS.len()];
                out.push(b'c');
                out.extend(module.as_bytes());
                out.push(b'\n');
                out.extend(name.as_bytes());
                out.push(b'\n');
            }
            16 => out.push(0x93),
            17 => out.push(b'R'),
            18 => out.push(b'b'),
            19 => out.push(0x81),
            20 => out.push(b')'),
            21 => out.push(0x85),
            22 => out.push(0x86),
            23 => out.push(0x87),
            24 => out.push(b't'),
            25 => out.push(b']'),
            26 => out.push(b'a'),
            27 => out.push(b'e'),
            28 => out.push(b'}'),
            29 => out.push(b's'),
            30 => out.push(b'u'),
            31 => out.push(b'd'),
            32 => out.extend([b'q', c.byte() % 8]),
            33 => out.extend([b'h', c.byte() % 8]),
            34 => out.push(0x94),
            35 => out.push(0x8f),
            36 => out.push(0x90),
            37 => {
                out.push(b'G');
                out.extend(f64::from_bits(u64::from(c.u32()) << 32).to_be_bytes());
            }
            38 => {
                // A LONG1 of up to 9 bytes (past 64 bits must be an error).
                let n = c.byte() % 10;
                out.extend([0x8a, n]);
                for _ in 0..n {
                    out.push(c.byte());
                }
            }
            _ => out.push(op),
        }
    }
    out.push(b'.');
    out
}
