//! The pickle virtual machine: reads opcodes, keeps the stack, the MARK stack and the memo,
//! and builds the object graph in an arena of [`Node`]s.
//!
//! Nothing the input names is executed: globals resolve through the [`AllowList`] to a
//! [`GlobalKind`], and REDUCE / NEWOBJ / BUILD on one dispatch to the fixed recipes below.
//! Every read is bounds-checked, every length prefix is compared with what is left, and
//! the only allocations not bounded by a constant factor of the input size (array data
//! decoded from a string that may be memoized and reused, copies of whole containers into
//! sets or bytes) are charged to a [`Budget`].

use std::borrow::Cow;
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasher, RandomState};

use crate::PickleError;
use crate::allow::{AllowList, GlobalKind};
use crate::ndarray::{Dtype, NdArray};
use crate::node::{self, DictNode, DtypeNode, Id, KeyRef, Node};
use crate::opcodes as op;
use crate::text;

/// Bytes the decoder may still allocate for data that can be amplified by sharing.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Budget {
    limit: u64,
    used: u64,
}

impl Budget {
    pub(crate) fn new(limit: u64) -> Self {
        Self { limit, used: 0 }
    }

    /// Records `bytes` more, failing once the total exceeds the limit.
    pub(crate) fn charge(&mut self, bytes: u64) -> Result<(), PickleError> {
        self.used = self.used.saturating_add(bytes);
        if self.used > self.limit {
            return Err(PickleError::BudgetExceeded { limit: self.limit });
        }
        Ok(())
    }
}

/// Where the machine is: the opcode being executed and its offset, for errors.
#[derive(Debug, Clone, Copy)]
struct At {
    offset: usize,
    opcode: &'static str,
}

impl At {
    fn invalid(self, reason: impl Into<String>) -> PickleError {
        PickleError::Invalid { opcode: self.opcode, offset: self.offset, reason: reason.into() }
    }

    fn unsupported(self, reason: impl Into<String>) -> PickleError {
        PickleError::Unsupported { opcode: self.opcode, offset: self.offset, reason: reason.into() }
    }
}

/// What a finished run leaves: the object graph and the root object.
#[derive(Debug)]
pub(crate) struct Decoded {
    pub(crate) arena: Vec<Node>,
    pub(crate) root: Id,
    pub(crate) budget: Budget,
}

/// Most arguments any allow-listed callable takes (`_frombuffer`'s four).
const MAX_CALL_ARGS: usize = 4;

/// Most dimensions of an array (numpy 2 allows 64).
const MAX_NDIM: usize = 64;

/// Longest numpy type string (`'f8'`, `'<M8[ns]'`); anything longer is not a dtype.
const MAX_TYPESTR: usize = 32;

/// Arena slots of the singletons (Python's `None`, `False`, `True` are unique objects too).
const NONE_ID: Id = 0;
const FALSE_ID: Id = 1;
const TRUE_ID: Id = 2;

#[derive(Debug)]
pub(crate) struct Machine<'a> {
    input: &'a [u8],
    pos: usize,
    at: At,
    allow: &'a AllowList,
    arena: Vec<Node>,
    stack: Vec<Id>,
    /// Stack lengths at each MARK; the last one is the "fence" no pop may cross.
    marks: Vec<usize>,
    memo: HashMap<u64, Id>,
    budget: Budget,
    /// Hashes dict keys (randomly seeded, so crafted collisions cannot be planned).
    hasher: RandomState,
    /// Shared nodes for BININT1 values, as CPython shares small ints.
    small_ints: Vec<Option<Id>>,
    /// Text nodes already checked to be latin-1 by `_codecs.encode`, so that encoding one
    /// memoized string many times scans it once.
    latin1_checked: HashSet<Id>,
}

impl<'a> Machine<'a> {
    pub(crate) fn new(input: &'a [u8], allow: &'a AllowList, budget: Budget) -> Self {
        Self {
            input,
            pos: 0,
            at: At { offset: 0, opcode: "start" },
            allow,
            arena: vec![Node::None, Node::Bool(false), Node::Bool(true)],
            stack: Vec::new(),
            marks: Vec::new(),
            memo: HashMap::new(),
            budget,
            hasher: RandomState::new(),
            small_ints: vec![None; 256],
            latin1_checked: HashSet::new(),
        }
    }

    /// Runs until STOP and returns the graph with the object STOP pops as its root.
    pub(crate) fn run(mut self) -> Result<Decoded, PickleError> {
        loop {
            let offset = self.pos;
            let Some(&opcode) = self.input.get(offset) else {
                return Err(PickleError::MissingStop { offset });
            };
            self.pos += 1;
            self.at = At { offset, opcode: op::name(opcode) };
            if opcode == op::STOP {
                let root = self.pop()?;
                return Ok(Decoded { arena: self.arena, root, budget: self.budget });
            }
            self.step(opcode)?;
        }
    }

    // ----- reading the input -------------------------------------------------------------

    fn remaining(&self) -> usize {
        self.input.len() - self.pos
    }

    /// The next `len` bytes; a `len` beyond the end (a truncated file or an absurd length
    /// prefix) is an error before anything is allocated.
    fn take(&mut self, len: u64) -> Result<&'a [u8], PickleError> {
        let available = self.remaining();
        let n = usize::try_from(len).ok().filter(|&n| n <= available).ok_or(
            PickleError::Truncated {
                offset: self.at.offset,
                opcode: self.at.opcode,
                needed: len,
                available,
            },
        )?;
        let bytes = &self.input[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], PickleError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N as u64)?);
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, PickleError> {
        Ok(self.array::<1>()?[0])
    }

    fn u16(&mut self) -> Result<u16, PickleError> {
        self.array().map(u16::from_le_bytes)
    }

    fn u32(&mut self) -> Result<u32, PickleError> {
        self.array().map(u32::from_le_bytes)
    }

    fn i32(&mut self) -> Result<i32, PickleError> {
        self.array().map(i32::from_le_bytes)
    }

    fn u64(&mut self) -> Result<u64, PickleError> {
        self.array().map(u64::from_le_bytes)
    }

    /// A signed 32-bit length prefix (BINSTRING, LONG4), which must not be negative.
    fn signed_len(&mut self) -> Result<u64, PickleError> {
        let len = self.i32()?;
        u64::try_from(len).map_err(|_| self.at.invalid(format!("negative length {len}")))
    }

    /// The text up to the next newline (protocol-0 arguments), without the newline.
    fn line(&mut self) -> Result<&'a [u8], PickleError> {
        let rest = &self.input[self.pos..];
        let end = rest.iter().position(|&b| b == b'\n').ok_or(PickleError::Truncated {
            offset: self.at.offset,
            opcode: self.at.opcode,
            needed: rest.len() as u64 + 1,
            available: rest.len(),
        })?;
        self.pos += end + 1;
        Ok(&rest[..end])
    }

    fn utf8_line(&mut self) -> Result<&'a str, PickleError> {
        let line = self.line()?;
        std::str::from_utf8(line).map_err(|_| self.at.invalid("name is not valid UTF-8"))
    }

    fn utf8(&self, bytes: &[u8]) -> Result<String, PickleError> {
        std::str::from_utf8(bytes).map(str::to_owned).map_err(|e| {
            self.at.invalid(format!(
                "text is not valid UTF-8 ({e}); lone surrogates are not supported"
            ))
        })
    }

    /// A memo index written as decimal text (GET, PUT).
    fn text_index(&mut self) -> Result<u64, PickleError> {
        let line = self.line()?;
        let index = text::parse_int(line).map_err(|e| self.at.invalid(e))?;
        u64::try_from(index).map_err(|_| self.at.invalid(format!("negative memo index {index}")))
    }

    // ----- the stack ---------------------------------------------------------------------

    fn fence(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    fn underflow(&self, needed: usize) -> PickleError {
        PickleError::StackUnderflow {
            opcode: self.at.opcode,
            offset: self.at.offset,
            needed,
            found: self.stack.len() - self.fence(),
        }
    }

    fn push(&mut self, node: Node) -> Id {
        let id = self.arena.len();
        self.arena.push(node);
        self.stack.push(id);
        id
    }

    fn pop(&mut self) -> Result<Id, PickleError> {
        if self.stack.len() <= self.fence() {
            return Err(self.underflow(1));
        }
        self.stack.pop().ok_or_else(|| self.underflow(1))
    }

    /// The top `n` values in stack order.
    fn pop_n(&mut self, n: usize) -> Result<Vec<Id>, PickleError> {
        if self.stack.len() < self.fence() + n {
            return Err(self.underflow(n));
        }
        Ok(self.stack.split_off(self.stack.len() - n))
    }

    fn top(&self) -> Result<Id, PickleError> {
        if self.stack.len() <= self.fence() {
            return Err(self.underflow(1));
        }
        self.stack.last().copied().ok_or_else(|| self.underflow(1))
    }

    /// Everything above the last MARK, removing the MARK.
    fn pop_mark(&mut self) -> Result<Vec<Id>, PickleError> {
        let mark = self
            .marks
            .pop()
            .ok_or(PickleError::MissingMark { opcode: self.at.opcode, offset: self.at.offset })?;
        Ok(self.stack.split_off(mark))
    }

    fn memo_get(&mut self, index: u64) -> Result<(), PickleError> {
        let id = *self.memo.get(&index).ok_or(PickleError::MemoMissing {
            opcode: self.at.opcode,
            offset: self.at.offset,
            index,
        })?;
        self.stack.push(id);
        Ok(())
    }

    fn memo_put(&mut self, index: u64) -> Result<(), PickleError> {
        let top = self.top()?;
        self.memo.insert(index, top);
        Ok(())
    }

    fn node(&self, id: Id) -> &Node {
        node_at(&self.arena, id)
    }

    // ----- opcodes -----------------------------------------------------------------------

    fn step(&mut self, opcode: u8) -> Result<(), PickleError> {
        match opcode {
            op::PROTO => {
                let version = self.u8()?;
                if version > op::HIGHEST_PROTOCOL {
                    return Err(self.at.unsupported(format!("pickle protocol {version}")));
                }
            }
            op::FRAME => {
                // Frames only group opcodes for buffered reading; check the announced size.
                let len = self.u64()?;
                if len > self.remaining() as u64 {
                    return Err(PickleError::Truncated {
                        offset: self.at.offset,
                        opcode: self.at.opcode,
                        needed: len,
                        available: self.remaining(),
                    });
                }
            }
            op::MARK => self.marks.push(self.stack.len()),
            op::POP => {
                // As in CPython: an empty frame right after a MARK pops the MARK itself.
                if self.marks.last() == Some(&self.stack.len()) {
                    self.marks.pop();
                } else {
                    self.pop()?;
                }
            }
            op::POP_MARK => {
                self.pop_mark()?;
            }
            op::DUP => {
                let top = self.top()?;
                self.stack.push(top);
            }

            // Scalars.
            op::NONE => self.stack.push(NONE_ID),
            op::NEWTRUE => self.stack.push(TRUE_ID),
            op::NEWFALSE => self.stack.push(FALSE_ID),
            op::INT => {
                let line = self.line()?;
                // Python 2.2 wrote booleans as INT 00 / 01.
                match line {
                    b"00" => self.stack.push(FALSE_ID),
                    b"01" => self.stack.push(TRUE_ID),
                    _ => {
                        let value = text::parse_int(line).map_err(|e| self.at.invalid(e))?;
                        self.push(Node::Int(value));
                    }
                }
            }
            op::BININT => {
                let value = self.i32()?;
                self.push(Node::Int(i64::from(value)));
            }
            op::BININT1 => {
                let value = self.u8()?;
                match self.small_ints[usize::from(value)] {
                    Some(id) => self.stack.push(id),
                    None => {
                        let id = self.push(Node::Int(i64::from(value)));
                        self.small_ints[usize::from(value)] = Some(id);
                    }
                }
            }
            op::BININT2 => {
                let value = self.u16()?;
                self.push(Node::Int(i64::from(value)));
            }
            op::LONG => {
                let line = self.line()?;
                let value = text::parse_long(line).map_err(|e| self.at.invalid(e))?;
                self.push(Node::Int(value));
            }
            op::LONG1 | op::LONG4 => {
                let len =
                    if opcode == op::LONG1 { u64::from(self.u8()?) } else { self.signed_len()? };
                let bytes = self.take(len)?;
                let value = decode_long(bytes)
                    .ok_or_else(|| self.at.unsupported("integer does not fit in 64 bits"))?;
                self.push(Node::Int(value));
            }
            op::FLOAT => {
                let line = self.line()?;
                let value = text::parse_float(line).map_err(|e| self.at.invalid(e))?;
                self.push(Node::Float(value));
            }
            op::BINFLOAT => {
                // The one big-endian number of the format.
                let value = f64::from_be_bytes(self.array()?);
                self.push(Node::Float(value));
            }

            // Strings and bytes.
            op::STRING => {
                let line = self.line()?;
                let bytes = text::decode_quoted_string(line).map_err(|e| self.at.invalid(e))?;
                self.push(Node::Latin1(bytes));
            }
            op::BINSTRING | op::SHORT_BINSTRING => {
                let len = if opcode == op::SHORT_BINSTRING {
                    u64::from(self.u8()?)
                } else {
                    self.signed_len()?
                };
                let bytes = self.take(len)?.to_vec();
                self.push(Node::Latin1(bytes));
            }
            op::UNICODE => {
                let line = self.line()?;
                let text = text::decode_raw_unicode_escape(line).map_err(|e| self.at.invalid(e))?;
                self.push(Node::Str(text));
            }
            op::SHORT_BINUNICODE | op::BINUNICODE | op::BINUNICODE8 => {
                let len = match opcode {
                    op::SHORT_BINUNICODE => u64::from(self.u8()?),
                    op::BINUNICODE => u64::from(self.u32()?),
                    _ => self.u64()?,
                };
                let bytes = self.take(len)?;
                let text = self.utf8(bytes)?;
                self.push(Node::Str(text));
            }
            op::SHORT_BINBYTES | op::BINBYTES | op::BINBYTES8 | op::BYTEARRAY8 => {
                let len = match opcode {
                    op::SHORT_BINBYTES => u64::from(self.u8()?),
                    op::BINBYTES => u64::from(self.u32()?),
                    _ => self.u64()?,
                };
                let bytes = self.take(len)?.to_vec();
                self.push(Node::Bytes(bytes));
            }

            // Containers.
            op::EMPTY_LIST => {
                self.push(Node::List(Vec::new()));
            }
            op::EMPTY_TUPLE => {
                self.push(Node::Tuple(Vec::new()));
            }
            op::EMPTY_DICT => {
                self.push(Node::Dict(Box::default()));
            }
            op::EMPTY_SET => {
                self.push(Node::Set(Vec::new()));
            }
            op::LIST => {
                let items = self.pop_mark()?;
                self.push(Node::List(items));
            }
            op::TUPLE => {
                let items = self.pop_mark()?;
                self.push(Node::Tuple(items));
            }
            op::TUPLE1 | op::TUPLE2 | op::TUPLE3 => {
                let items = self.pop_n(usize::from(opcode - op::TUPLE1) + 1)?;
                self.push(Node::Tuple(items));
            }
            op::FROZENSET => {
                let items = self.pop_mark()?;
                self.push(Node::Set(items));
            }
            op::DICT => {
                let items = self.pop_mark()?;
                let dict = self.push(Node::Dict(Box::default()));
                self.set_items(dict, &items)?;
            }
            op::APPEND => {
                let value = self.pop()?;
                let list = self.top()?;
                self.extend(list, &[value])?;
            }
            op::APPENDS => {
                let items = self.pop_mark()?;
                let list = self.top()?;
                self.extend(list, &items)?;
            }
            op::ADDITEMS => {
                let items = self.pop_mark()?;
                let set = self.top()?;
                match &mut self.arena[set] {
                    Node::Set(elements) => elements.extend(items),
                    other => {
                        let found = other.describe();
                        return Err(self.at.unsupported(format!("adding items to a {found}")));
                    }
                }
            }
            op::SETITEM => {
                let pair = self.pop_n(2)?;
                let dict = self.top()?;
                self.set_items(dict, &pair)?;
            }
            op::SETITEMS => {
                let items = self.pop_mark()?;
                let dict = self.top()?;
                self.set_items(dict, &items)?;
            }

            // The memo.
            op::GET => {
                let index = self.text_index()?;
                self.memo_get(index)?;
            }
            op::BINGET => {
                let index = self.u8()?;
                self.memo_get(u64::from(index))?;
            }
            op::LONG_BINGET => {
                let index = self.u32()?;
                self.memo_get(u64::from(index))?;
            }
            op::PUT => {
                let index = self.text_index()?;
                self.memo_put(index)?;
            }
            op::BINPUT => {
                let index = self.u8()?;
                self.memo_put(u64::from(index))?;
            }
            op::LONG_BINPUT => {
                let index = self.u32()?;
                self.memo_put(u64::from(index))?;
            }
            op::MEMOIZE => {
                let index = self.memo.len() as u64;
                self.memo_put(index)?;
            }

            // Globals and objects.
            op::GLOBAL => {
                let module = self.utf8_line()?;
                let name = self.utf8_line()?;
                let node = self.resolve(module, name)?;
                self.push(node);
            }
            op::STACK_GLOBAL => {
                let parts = self.pop_n(2)?;
                let (Some(module), Some(name)) =
                    (node::text_of(&self.arena, parts[0]), node::text_of(&self.arena, parts[1]))
                else {
                    return Err(self.at.invalid("module and name must be strings"));
                };
                let (module, name) = (module.into_owned(), name.into_owned());
                let node = self.resolve(&module, &name)?;
                self.push(node);
            }
            op::REDUCE => {
                let args = self.pop()?;
                let callable = self.pop()?;
                let args = self.call_args(args)?;
                let node = self.call(callable, &args)?;
                self.push(node);
            }
            op::INST => {
                let module = self.utf8_line()?;
                let name = self.utf8_line()?;
                let class_node = self.resolve(module, name)?;
                let args = self.pop_mark()?;
                let class = self.arena.len();
                self.arena.push(class_node);
                let node = self.call(class, &args)?;
                self.push(node);
            }
            op::OBJ => {
                let items = self.pop_mark()?;
                let Some((&class, args)) = items.split_first() else {
                    return Err(self.underflow(1));
                };
                let node = self.call(class, args)?;
                self.push(node);
            }
            op::NEWOBJ => {
                let args = self.pop()?;
                let class = self.pop()?;
                let args = self.call_args(args)?;
                let node = self.instantiate(class, &args)?;
                self.push(node);
            }
            op::NEWOBJ_EX => {
                let kwargs = self.pop()?;
                let args = self.pop()?;
                let class = self.pop()?;
                if !matches!(self.node(kwargs), Node::Dict(d) if d.entries.is_empty()) {
                    return Err(self.at.unsupported("keyword arguments to a constructor"));
                }
                let args = self.call_args(args)?;
                let node = self.instantiate(class, &args)?;
                self.push(node);
            }
            op::BUILD => {
                let state = self.pop()?;
                let object = self.top()?;
                self.build(object, state)?;
            }

            // Refused by design.
            op::PERSID | op::BINPERSID => {
                return Err(self.at.unsupported(
                    "persistent ids refer to objects outside the pickle (e.g. torch storages)",
                ));
            }
            op::EXT1 | op::EXT2 | op::EXT4 => {
                return Err(self.at.unsupported("extension-registry codes name arbitrary globals"));
            }
            op::NEXT_BUFFER | op::READONLY_BUFFER => {
                return Err(self
                    .at
                    .unsupported("out-of-band buffers (protocol 5) are not supported"));
            }
            _ => return Err(PickleError::UnknownOpcode { opcode, offset: self.at.offset }),
        }
        Ok(())
    }

    /// Resolves `module.name` through the allow-list.
    fn resolve(&self, module: &str, name: &str) -> Result<Node, PickleError> {
        match self.allow.lookup(module, name) {
            Some(kind) => Ok(Node::Global { kind, name: format!("{module}.{name}").into() }),
            None => Err(PickleError::ForbiddenGlobal {
                module: module.to_owned(),
                name: name.to_owned(),
                offset: self.at.offset,
            }),
        }
    }

    /// The arguments of a REDUCE / NEWOBJ call. No allow-listed callable takes more than
    /// [`MAX_CALL_ARGS`], so longer tuples are refused before being copied (a memoized huge
    /// tuple passed to many calls would otherwise cost a copy each time).
    fn call_args(&self, id: Id) -> Result<Vec<Id>, PickleError> {
        match self.node(id) {
            Node::Tuple(items) if items.len() <= MAX_CALL_ARGS => Ok(items.clone()),
            Node::Tuple(items) => {
                Err(self.at.unsupported(format!("a call with {} arguments", items.len())))
            }
            other => Err(self
                .at
                .invalid(format!("call arguments must be a tuple, found {}", other.describe()))),
        }
    }

    fn extend(&mut self, list: Id, items: &[Id]) -> Result<(), PickleError> {
        match &mut self.arena[list] {
            Node::List(elements) => {
                elements.extend_from_slice(items);
                Ok(())
            }
            other => {
                let found = other.describe();
                Err(self.at.unsupported(format!("appending to a {found} (only lists are rebuilt)")))
            }
        }
    }

    /// `dict[k] = v` for each `k, v` pair of `items`.
    fn set_items(&mut self, dict: Id, items: &[Id]) -> Result<(), PickleError> {
        if !items.len().is_multiple_of(2) {
            return Err(self
                .at
                .invalid(format!("odd number of items ({}) for a dict", items.len())));
        }
        // Take the dict out so that keys can be read from the arena while it is updated (a
        // dict used as its own key then simply is not deduplicated).
        let mut entries = match std::mem::replace(&mut self.arena[dict], Node::Taken) {
            Node::Dict(entries) => entries,
            other => {
                let found = other.describe();
                self.arena[dict] = other;
                return Err(self.at.unsupported(format!("setting items of a {found}")));
            }
        };
        for pair in items.chunks_exact(2) {
            insert(&self.arena, &self.hasher, &mut entries, pair[0], pair[1]);
        }
        self.arena[dict] = Node::Dict(entries);
        Ok(())
    }

    // ----- calls -------------------------------------------------------------------------

    /// REDUCE, INST and OBJ: `callable(*args)`.
    fn call(&mut self, callable: Id, args: &[Id]) -> Result<Node, PickleError> {
        let at = self.at;
        let arena = &self.arena;
        let Some((kind, name)) = global_of(arena, callable) else {
            let found = node_at(arena, callable).describe();
            return Err(
                at.unsupported(format!("calling a {found}: only allow-listed callables run"))
            );
        };
        let name = name.to_owned();
        let arity = |range: std::ops::RangeInclusive<usize>| {
            if range.contains(&args.len()) {
                Ok(())
            } else {
                Err(at.invalid(format!("{name} called with {} argument(s)", args.len())))
            }
        };
        match kind {
            GlobalKind::NdarrayReconstruct => {
                arity(3..=3)?;
                match global_of(arena, args[0]) {
                    Some((GlobalKind::NdarrayClass, _)) => Ok(Node::PendingArray),
                    _ => Err(at.unsupported(format!(
                        "{name} of a {} (only numpy.ndarray is rebuilt)",
                        node::describe(arena, args[0])
                    ))),
                }
            }
            GlobalKind::Dtype => {
                arity(1..=3)?;
                let typestr = node::text_of(arena, args[0])
                    .filter(|t| t.len() <= MAX_TYPESTR)
                    .ok_or_else(|| at.invalid("the dtype type string must be a short str"))?;
                Ok(Node::Dtype(DtypeNode::parse(&typestr)))
            }
            GlobalKind::Scalar => {
                arity(2..=2)?;
                let (dtype, big_endian) = dtype_of(arena, at, args[0])?;
                let bytes = bytes_of(arena, &mut self.budget, at, args[1])?;
                let array = NdArray::from_raw(dtype, big_endian, Vec::new(), false, &bytes)
                    .map_err(|e| at.invalid(e))?;
                Ok(Node::Scalar(Box::new(array)))
            }
            GlobalKind::FromBuffer => {
                arity(4..=4)?;
                let (dtype, big_endian) = dtype_of(arena, at, args[1])?;
                let shape = shape_of(arena, at, args[2])?;
                let fortran_order = match node::text_of(arena, args[3]).as_deref() {
                    Some("C") => false,
                    Some("F") => true,
                    _ => return Err(at.invalid("_frombuffer order must be 'C' or 'F'")),
                };
                let layout = Layout { dtype, big_endian, shape, fortran_order };
                let array = decode_array(arena, &mut self.budget, at, layout, args[0])?;
                Ok(Node::Array(Box::new(array)))
            }
            GlobalKind::CodecsEncode => {
                arity(1..=2)?;
                if let Some(&encoding) = args.get(1) {
                    check_latin1_encoding(arena, at, encoding)?;
                } else {
                    return Err(at.unsupported("_codecs.encode without an encoding (UTF-8)"));
                }
                match node_at(arena, args[0]) {
                    Node::Str(s) => {
                        if !self.latin1_checked.contains(&args[0]) {
                            if !text::is_latin1(s) {
                                return Err(at.invalid("text has characters outside latin-1"));
                            }
                            self.latin1_checked.insert(args[0]);
                        }
                        Ok(Node::EncodedStr(args[0]))
                    }
                    Node::Latin1(_) => Ok(Node::EncodedStr(args[0])),
                    other => Err(at.invalid(format!("_codecs.encode of a {}", other.describe()))),
                }
            }
            GlobalKind::Bytes | GlobalKind::ByteArray => {
                arity(0..=2)?;
                let bytes = match args {
                    [] => Vec::new(),
                    [text, encoding] => {
                        check_latin1_encoding(arena, at, *encoding)?;
                        bytes_of(arena, &mut self.budget, at, *text)?.into_owned()
                    }
                    [source] => match node_at(arena, *source) {
                        Node::List(items) | Node::Tuple(items) => {
                            self.budget.charge(items.len() as u64)?;
                            items
                                .iter()
                                .map(|&i| node::int_of(arena, i).and_then(|v| u8::try_from(v).ok()))
                                .collect::<Option<Vec<u8>>>()
                                .ok_or_else(|| {
                                    at.invalid(format!("{name} of a list that is not bytes"))
                                })?
                        }
                        _ => {
                            let bytes = bytes_of(arena, &mut self.budget, at, *source)?;
                            self.budget.charge(bytes.len() as u64)?;
                            bytes.into_owned()
                        }
                    },
                    _ => {
                        return Err(
                            at.invalid(format!("{name} called with {} arguments", args.len()))
                        );
                    }
                };
                Ok(Node::Bytes(bytes))
            }
            GlobalKind::Set | GlobalKind::FrozenSet => {
                arity(0..=1)?;
                let items = match args.first().map(|&a| node_at(arena, a)) {
                    None => Vec::new(),
                    Some(Node::List(items) | Node::Tuple(items) | Node::Set(items)) => {
                        items.clone()
                    }
                    Some(other) => {
                        return Err(at.invalid(format!("{name} of a {}", other.describe())));
                    }
                };
                self.budget.charge(8 * items.len() as u64)?;
                Ok(Node::Set(items))
            }
            GlobalKind::OrderedDict => {
                arity(0..=1)?;
                let mut dict = DictNode::default();
                if let Some(&source) = args.first() {
                    let (Node::List(pairs) | Node::Tuple(pairs)) = node_at(arena, source) else {
                        return Err(
                            at.invalid(format!("{name} of a {}", node::describe(arena, source)))
                        );
                    };
                    self.budget.charge(16 * pairs.len() as u64)?;
                    for &pair in pairs {
                        match node_at(arena, pair) {
                            Node::Tuple(kv) | Node::List(kv) if kv.len() == 2 => {
                                insert(arena, &self.hasher, &mut dict, kv[0], kv[1]);
                            }
                            _ => return Err(at.invalid(format!("{name} items must be pairs"))),
                        }
                    }
                }
                Ok(Node::Dict(Box::new(dict)))
            }
            GlobalKind::Reconstructor => {
                arity(3..=3)?;
                let class = match global_of(arena, args[0]) {
                    Some((
                        kind @ (GlobalKind::SparseCsc
                        | GlobalKind::SparseCsr
                        | GlobalKind::ChumpyCh),
                        _,
                    )) => kind,
                    _ => {
                        return Err(at.unsupported(format!(
                            "{name} of a {} (only allow-listed classes are rebuilt)",
                            node::describe(arena, args[0])
                        )));
                    }
                };
                if !matches!(global_of(arena, args[1]), Some((GlobalKind::Object, _))) {
                    return Err(at.unsupported(format!(
                        "{name} with base {} (only object is supported)",
                        node::describe(arena, args[1])
                    )));
                }
                if !matches!(node_at(arena, args[2]), Node::None) {
                    return Err(at.unsupported(format!("{name} with a base state")));
                }
                Ok(Node::Object { kind: class, state: None })
            }
            GlobalKind::NdarrayClass
            | GlobalKind::SparseCsc
            | GlobalKind::SparseCsr
            | GlobalKind::ChumpyCh
            | GlobalKind::Object => Err(at.unsupported(format!("calling {name} directly"))),
        }
    }

    /// NEWOBJ and NEWOBJ_EX: `cls.__new__(cls, *args)`.
    fn instantiate(&self, class: Id, args: &[Id]) -> Result<Node, PickleError> {
        let Some((kind, name)) = global_of(&self.arena, class) else {
            let found = self.node(class).describe();
            return Err(self.at.unsupported(format!("instantiating a {found}")));
        };
        if !args.is_empty() {
            return Err(self.at.unsupported(format!("{name}.__new__ with arguments")));
        }
        match kind {
            GlobalKind::SparseCsc | GlobalKind::SparseCsr | GlobalKind::ChumpyCh => {
                Ok(Node::Object { kind, state: None })
            }
            GlobalKind::Set | GlobalKind::FrozenSet => Ok(Node::Set(Vec::new())),
            GlobalKind::OrderedDict => Ok(Node::Dict(Box::default())),
            _ => Err(self.at.unsupported(format!("instantiating {name}"))),
        }
    }

    /// BUILD: `object.__setstate__(state)` for the objects that have one here.
    fn build(&mut self, object: Id, state: Id) -> Result<(), PickleError> {
        let at = self.at;
        if matches!(self.node(state), Node::None) {
            // `__reduce__` with a None state never emits BUILD; tolerate it as a no-op.
            return Ok(());
        }
        match self.node(object) {
            Node::PendingArray => {
                let array = array_from_state(&self.arena, &mut self.budget, at, state)?;
                self.arena[object] = Node::Array(Box::new(array));
            }
            Node::Dtype(_) => {
                let big_endian = dtype_state_is_big_endian(&self.arena, at, state)?;
                if let Node::Dtype(dtype) = &mut self.arena[object] {
                    dtype.big_endian = big_endian;
                }
            }
            // A second BUILD replaces the state, as a second `__setstate__` would.
            Node::Object { kind, .. } => {
                if !matches!(self.node(state), Node::Dict(_)) {
                    return Err(at.unsupported(format!(
                        "{} state that is a {} (expected a dict)",
                        kind.describe(),
                        node::describe(&self.arena, state)
                    )));
                }
                let kind = *kind;
                self.arena[object] = Node::Object { kind, state: Some(state) };
            }
            // An OrderedDict's (empty) instance `__dict__`.
            Node::Dict(_) if matches!(self.node(state), Node::Dict(d) if d.entries.is_empty()) => {}
            other => {
                return Err(
                    at.unsupported(format!("BUILD on a {} (not allow-listed)", other.describe()))
                );
            }
        }
        Ok(())
    }
}

fn global_of(arena: &[Node], id: Id) -> Option<(GlobalKind, &str)> {
    match &arena[id] {
        Node::Global { kind, name } => Some((*kind, name)),
        _ => None,
    }
}

/// Ids only come from `push` or the singletons, so they are always in range.
fn node_at(arena: &[Node], id: Id) -> &Node {
    &arena[id]
}

/// `dict[key] = value`, replacing the value of an equal key.
fn insert(arena: &[Node], hasher: &RandomState, dict: &mut DictNode, key: Id, value: Id) {
    if let Some(key_ref) = KeyRef::of(arena, key) {
        let hash = hasher.hash_one(&key_ref);
        match dict.index.get(&hash) {
            Some(&pos) if KeyRef::of(arena, dict.entries[pos].0).as_ref() == Some(&key_ref) => {
                dict.entries[pos].1 = value;
                return;
            }
            // A 64-bit hash collision between different keys: keep both, unindexed.
            Some(_) => {}
            None => {
                dict.index.insert(hash, dict.entries.len());
            }
        }
    }
    dict.entries.push((key, value));
}

/// Decodes a protocol-2 LONG1/LONG4 payload (little-endian two's complement) if it fits.
fn decode_long(bytes: &[u8]) -> Option<i64> {
    let Some(&last) = bytes.last() else {
        return Some(0);
    };
    let negative = last & 0x80 != 0;
    let fill = if negative { 0xff } else { 0x00 };
    if bytes.len() > 8 {
        // Longer encodings fit only if the extra bytes are pure sign extension.
        if bytes[8..].iter().any(|&b| b != fill) || ((bytes[7] & 0x80 != 0) != negative) {
            return None;
        }
    }
    let mut buf = [fill; 8];
    let n = bytes.len().min(8);
    buf[..n].copy_from_slice(&bytes[..n]);
    Some(i64::from_le_bytes(buf))
}

fn check_latin1_encoding(arena: &[Node], at: At, id: Id) -> Result<(), PickleError> {
    let encoding =
        node::text_of(arena, id).ok_or_else(|| at.invalid("the encoding must be a str"))?;
    match encoding.to_ascii_lowercase().as_str() {
        "latin1" | "latin-1" | "latin_1" | "iso-8859-1" | "iso8859-1" | "l1" => Ok(()),
        other => {
            Err(at.unsupported(format!("encoding {other:?} (only latin-1 is used for bytes)")))
        }
    }
}

/// The raw bytes of a bytes-like node: `bytes`, a Python 2 `str`, `_codecs.encode(...)` of a
/// str, or a latin-1 str (numpy accepts text data). Conversions that copy are charged.
fn bytes_of<'n>(
    arena: &'n [Node],
    budget: &mut Budget,
    at: At,
    id: Id,
) -> Result<Cow<'n, [u8]>, PickleError> {
    let from_text = |s: &str, budget: &mut Budget| -> Result<Cow<'n, [u8]>, PickleError> {
        if !text::is_latin1(s) {
            return Err(at.invalid("data text has characters outside latin-1"));
        }
        budget.charge(s.len() as u64)?;
        Ok(Cow::Owned(text::latin1_bytes(s)))
    };
    match &arena[id] {
        Node::Bytes(b) | Node::Latin1(b) => Ok(Cow::Borrowed(b)),
        Node::EncodedStr(src) => match &arena[*src] {
            Node::Latin1(b) => Ok(Cow::Borrowed(b)),
            // `_codecs.encode` checked the text already.
            Node::Str(s) => {
                budget.charge(s.len() as u64)?;
                Ok(Cow::Owned(text::latin1_bytes(s)))
            }
            other => Err(at.invalid(format!("encoded {}", other.describe()))),
        },
        Node::Str(s) => from_text(s, budget),
        Node::List(_) => {
            Err(at.unsupported("object arrays (data given as a list) are not supported"))
        }
        other => Err(at.invalid(format!("expected bytes, found a {}", other.describe()))),
    }
}

/// The element type and byte order of a dtype node.
fn dtype_of(arena: &[Node], at: At, id: Id) -> Result<(Dtype, bool), PickleError> {
    match &arena[id] {
        Node::Dtype(DtypeNode { elem: Ok(dtype), big_endian }) => Ok((*dtype, *big_endian)),
        Node::Dtype(DtypeNode { elem: Err(typestr), .. }) if typestr.starts_with('O') => {
            Err(at.unsupported("object arrays (numpy dtype 'O') are not supported"))
        }
        Node::Dtype(DtypeNode { elem: Err(typestr), .. }) => Err(at.unsupported(format!(
            "numpy dtype '{typestr}' (only bool, int, uint and float types are rebuilt)"
        ))),
        other => Err(at.invalid(format!("expected a numpy dtype, found a {}", other.describe()))),
    }
}

/// A shape tuple of non-negative ints.
fn shape_of(arena: &[Node], at: At, id: Id) -> Result<Vec<usize>, PickleError> {
    let (Node::Tuple(dims) | Node::List(dims)) = &arena[id] else {
        return Err(at.invalid(format!(
            "array shape must be a tuple, found a {}",
            node::describe(arena, id)
        )));
    };
    if dims.len() > MAX_NDIM {
        return Err(at.unsupported(format!("arrays of {} dimensions", dims.len())));
    }
    dims.iter()
        .map(|&d| node::int_of(arena, d).and_then(|d| usize::try_from(d).ok()))
        .collect::<Option<Vec<usize>>>()
        .ok_or_else(|| at.invalid("array shape entries must be non-negative ints"))
}

/// What an array's state says about its elements, apart from the data itself.
struct Layout {
    dtype: Dtype,
    big_endian: bool,
    shape: Vec<usize>,
    fortran_order: bool,
}

/// Decodes the elements of an array from the bytes-like node `data`, charging their storage.
fn decode_array(
    arena: &[Node],
    budget: &mut Budget,
    at: At,
    layout: Layout,
    data: Id,
) -> Result<NdArray, PickleError> {
    let Layout { dtype, big_endian, shape, fortran_order } = layout;
    let bytes = bytes_of(arena, budget, at, data)?;
    let elements = (bytes.len() / dtype.itemsize()) as u64;
    budget.charge(elements.saturating_mul(dtype.storage_size() as u64))?;
    NdArray::from_raw(dtype, big_endian, shape, fortran_order, &bytes).map_err(|e| at.invalid(e))
}

/// `ndarray.__setstate__((version, shape, dtype, is_fortran, data))` (the version is absent
/// in the oldest 4-tuple form).
fn array_from_state(
    arena: &[Node],
    budget: &mut Budget,
    at: At,
    state: Id,
) -> Result<NdArray, PickleError> {
    let items = match &arena[state] {
        Node::Tuple(items) => items.as_slice(),
        other => {
            return Err(
                at.invalid(format!("ndarray state must be a tuple, found a {}", other.describe()))
            );
        }
    };
    let fields = match items.len() {
        5 => &items[1..],
        4 => items,
        n => return Err(at.invalid(format!("ndarray state has {n} items, expected 4 or 5"))),
    };
    let shape = shape_of(arena, at, fields[0])?;
    let (dtype, big_endian) = dtype_of(arena, at, fields[1])?;
    let fortran_order = node::int_of(arena, fields[2])
        .ok_or_else(|| at.invalid("ndarray is_fortran flag must be a bool"))?
        != 0;
    let layout = Layout { dtype, big_endian, shape, fortran_order };
    decode_array(arena, budget, at, layout, fields[3])
}

/// `dtype.__setstate__((version, byteorder, subarray, names, fields, elsize, alignment,
/// flags[, metadata]))`: returns whether the byte order is big-endian, refusing structured
/// and subarray dtypes.
fn dtype_state_is_big_endian(arena: &[Node], at: At, state: Id) -> Result<bool, PickleError> {
    let Node::Tuple(items) = &arena[state] else {
        return Err(at.invalid(format!(
            "dtype state must be a tuple, found a {}",
            node::describe(arena, state)
        )));
    };
    let order = items
        .get(1)
        .and_then(|&id| node::text_of(arena, id))
        .ok_or_else(|| at.invalid("dtype state has no byte-order string"))?;
    for (index, what) in [(2, "subarray"), (3, "structured (named-field)")] {
        if items.get(index).is_some_and(|&id| !matches!(arena[id], Node::None)) {
            return Err(at.unsupported(format!("{what} numpy dtypes")));
        }
    }
    match &*order {
        // '=' is native order: every platform this runs on is little-endian.
        "<" | "|" | "=" => Ok(false),
        ">" => Ok(true),
        other => Err(at.invalid(format!("unknown dtype byte order {other:?}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_payloads() {
        assert_eq!(decode_long(&[]), Some(0));
        assert_eq!(decode_long(&[0xff]), Some(-1));
        assert_eq!(decode_long(&[0x80]), Some(-128));
        assert_eq!(decode_long(&[0xff, 0x00]), Some(255));
        assert_eq!(decode_long(&[0xff, 0xff, 0xff, 0xff, 0x00]), Some(4_294_967_295));
        assert_eq!(decode_long(&[0, 0, 0, 0, 0, 0, 0, 0x80]), Some(i64::MIN));
        assert_eq!(
            decode_long(&[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f, 0x00]),
            Some(i64::MAX)
        );
        // 2**63 and -(2**63) - 1 do not fit.
        assert_eq!(decode_long(&[0, 0, 0, 0, 0, 0, 0, 0x80, 0x00]), None);
        assert_eq!(decode_long(&[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f, 0xff]), None);
        assert_eq!(decode_long(&[0, 0, 0, 0, 0, 0, 0, 0, 1]), None);
    }
}
