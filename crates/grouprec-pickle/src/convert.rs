//! Turns the machine's object graph into a tree of [`Value`]s.
//!
//! A graph can share a node many times (memo GETs) and can contain cycles; a tree can do
//! neither. Before building anything, one pass over the reachable graph (iterative, so
//! input-controlled depth cannot overflow the stack) computes a topological order, rejects
//! cycles, measures the nesting depth, counts how many times each node will be copied and
//! charges those copies to the budget. Only then is the tree built, recursively but to a
//! depth already known to be within the limit; each node's last copy moves the data out of
//! the arena instead of cloning it.

use std::collections::HashMap;

use crate::machine::{Budget, Decoded};
use crate::node::{DictNode, Id, Node};
use crate::sparse::{SparseFormat, SparseMatrix};
use crate::{GlobalKind, NdArray, PickleError, Value, text};

/// Converts a finished run into its value tree.
pub(crate) fn to_value(decoded: Decoded, max_depth: usize) -> Result<Value, PickleError> {
    let Decoded { arena, root, mut budget } = decoded;
    let copies = plan(&arena, root, max_depth, &mut budget)?;
    Emitter { arena, remaining: copies }.emit(root)
}

/// Heap bytes one copy of `node` allocates when emitted: its own payload plus the slots of
/// its children (the children's payloads are counted at the children).
fn copy_cost(arena: &[Node], node: &Node) -> u64 {
    let slot = std::mem::size_of::<Value>() as u64;
    let bytes = match node {
        Node::Str(s) => s.len(),
        // Latin-1 text takes up to two UTF-8 bytes per character.
        Node::Latin1(b) => 2 * b.len(),
        Node::Bytes(b) => b.len(),
        Node::EncodedStr(src) => match &arena[*src] {
            Node::Str(s) => s.len(),
            Node::Latin1(b) => b.len(),
            _ => 0,
        },
        Node::List(items) | Node::Tuple(items) | Node::Set(items) => {
            return items.len() as u64 * slot;
        }
        Node::Dict(dict) => return 2 * dict.entries.len() as u64 * slot,
        Node::Array(a) | Node::Scalar(a) => a.len() * a.dtype.storage_size() + 8 * a.shape.len(),
        Node::Object { .. } => std::mem::size_of::<SparseMatrix>(),
        _ => 0,
    };
    bytes as u64
}

/// Refuses nodes that are not data once the machine has stopped.
fn check_convertible(node: &Node) -> Result<(), PickleError> {
    let reason = match node {
        Node::PendingArray => "a numpy array never received its state (no BUILD)".to_owned(),
        Node::Global { name, .. } => {
            format!("the global {name} is used as a value (classes and functions are not data)")
        }
        Node::Object { kind, state: None } => {
            format!("a {} object never received its state (no BUILD)", kind.describe())
        }
        Node::Dtype(dtype) => match &dtype.elem {
            Ok(_) => return Ok(()),
            Err(typestr) => format!("numpy dtype '{typestr}' is not supported"),
        },
        Node::Taken => "internal error: value consumed twice".to_owned(),
        _ => return Ok(()),
    };
    Err(PickleError::Malformed(reason))
}

/// Checks the reachable graph (convertible nodes, no cycle, depth within `max_depth`),
/// charges every copy beyond the first (which moves out of the arena) to `budget`, and returns how many times each node
/// will be emitted (its number of paths from the root).
fn plan(
    arena: &[Node],
    root: Id,
    max_depth: usize,
    budget: &mut Budget,
) -> Result<Vec<u64>, PickleError> {
    // Reachable nodes and their in-degree (references from reachable nodes).
    let mut indegree = vec![0u32; arena.len()];
    let mut seen = vec![false; arena.len()];
    let mut reachable = 0usize;
    let mut todo = vec![root];
    seen[root] = true;
    while let Some(id) = todo.pop() {
        reachable += 1;
        check_convertible(&arena[id])?;
        let mut overflow = false;
        arena[id].for_each_child(|child| {
            match indegree[child].checked_add(1) {
                Some(n) => indegree[child] = n,
                None => overflow = true,
            }
            if !seen[child] {
                seen[child] = true;
                todo.push(child);
            }
        });
        if overflow {
            return Err(PickleError::Malformed("an object is referenced over 2^32 times".into()));
        }
    }

    // Kahn's algorithm from the root: a node is ready once all its parents are done, so its
    // path count and depth are final when it is popped.
    let mut paths = vec![0u64; arena.len()];
    let mut depth = vec![0usize; arena.len()];
    paths[root] = 1;
    let mut ready = Vec::new();
    if indegree[root] == 0 {
        ready.push(root);
    }
    let mut done = 0usize;
    let mut extra = 0u64;
    while let Some(id) = ready.pop() {
        done += 1;
        let (count, level) = (paths[id], depth[id]);
        if level > max_depth {
            return Err(PickleError::TooDeep { limit: max_depth });
        }
        // An encoded string's bytes are made from another node's text, so even its first
        // copy is not paid for by the input (many `_codecs.encode` calls can share one
        // memoized text): charge every copy of it.
        let copies = if matches!(arena[id], Node::EncodedStr(_)) { count } else { count - 1 };
        extra = extra.saturating_add(copies.saturating_mul(copy_cost(arena, &arena[id])));
        arena[id].for_each_child(|child| {
            paths[child] = paths[child].saturating_add(count);
            depth[child] = depth[child].max(level + 1);
            indegree[child] -= 1;
            if indegree[child] == 0 {
                ready.push(child);
            }
        });
    }
    if done < reachable {
        let on_cycle = (0..arena.len()).find(|&id| seen[id] && indegree[id] > 0).unwrap_or(root);
        return Err(PickleError::Cycle { what: arena[on_cycle].describe() });
    }
    budget.charge(extra)?;
    Ok(paths)
}

/// Builds the tree, each node `remaining[id]` times.
struct Emitter {
    arena: Vec<Node>,
    remaining: Vec<u64>,
}

impl Emitter {
    /// Moves a node out on its last emission, copies it before.
    fn fetch(&mut self, id: Id) -> Node {
        self.remaining[id] = self.remaining[id].saturating_sub(1);
        if self.remaining[id] == 0 {
            return std::mem::replace(&mut self.arena[id], Node::Taken);
        }
        match &self.arena[id] {
            // The key index is only needed while the machine runs.
            Node::Dict(dict) => Node::Dict(Box::new(DictNode {
                entries: dict.entries.clone(),
                index: HashMap::new(),
            })),
            other => other.clone(),
        }
    }

    fn emit_all(&mut self, ids: Vec<Id>) -> Result<Vec<Value>, PickleError> {
        ids.into_iter().map(|id| self.emit(id)).collect()
    }

    fn emit(&mut self, id: Id) -> Result<Value, PickleError> {
        Ok(match self.fetch(id) {
            Node::None => Value::None,
            Node::Bool(b) => Value::Bool(b),
            Node::Int(i) => Value::Int(i),
            Node::Float(f) => Value::Float(f),
            Node::Str(s) => Value::Str(s),
            Node::Latin1(b) => Value::Str(text::latin1_to_string(&b)),
            Node::Bytes(b) => Value::Bytes(b),
            Node::EncodedStr(src) => {
                let bytes = match &self.arena[src] {
                    Node::Str(s) => text::latin1_bytes(s),
                    Node::Latin1(b) => b.clone(),
                    other => {
                        return Err(PickleError::Malformed(format!(
                            "encoded {}",
                            other.describe()
                        )));
                    }
                };
                // This read was one of the text node's counted uses.
                self.remaining[src] = self.remaining[src].saturating_sub(1);
                if self.remaining[src] == 0 {
                    self.arena[src] = Node::Taken;
                }
                Value::Bytes(bytes)
            }
            Node::List(items) => Value::List(self.emit_all(items)?),
            Node::Tuple(items) => Value::Tuple(self.emit_all(items)?),
            Node::Set(items) => Value::Set(self.emit_all(items)?),
            Node::Dict(dict) => {
                let mut pairs = Vec::with_capacity(dict.entries.len());
                for (k, v) in dict.entries {
                    pairs.push((self.emit(k)?, self.emit(v)?));
                }
                Value::Dict(pairs)
            }
            Node::Dtype(dtype) => match dtype.elem {
                Ok(d) => Value::Dtype(d),
                Err(typestr) => {
                    return Err(PickleError::Malformed(format!("numpy dtype '{typestr}'")));
                }
            },
            Node::Array(a) => Value::Array(*a),
            Node::Scalar(a) => Value::Scalar(*a),
            Node::Object { kind, state: Some(state) } => {
                let state = self.emit(state)?;
                object_from_state(kind, state)?
            }
            other @ (Node::Global { .. }
            | Node::PendingArray
            | Node::Object { .. }
            | Node::Taken) => {
                // `plan` rejected these already.
                check_convertible(&other)?;
                return Err(PickleError::Malformed(format!("unexpected {}", other.describe())));
            }
        })
    }
}

/// The value of an allow-listed object from the state dict its BUILD received.
fn object_from_state(kind: GlobalKind, state: Value) -> Result<Value, PickleError> {
    if !matches!(kind, GlobalKind::ChumpyCh | GlobalKind::SparseCsc | GlobalKind::SparseCsr) {
        return Err(PickleError::Malformed(format!("{} object with a state", kind.describe())));
    }
    let class = kind.describe();
    let Value::Dict(pairs) = state else {
        return Err(PickleError::Malformed(format!(
            "{class} state is a {}, expected a dict",
            state.type_name()
        )));
    };
    let mut fields: HashMap<String, Value> = HashMap::new();
    for (key, value) in pairs {
        if let Value::Str(key) = key {
            fields.insert(key, value);
        }
    }
    let mut array = |name: &str| -> Result<NdArray, PickleError> {
        match fields.remove(name) {
            Some(Value::Array(a)) => Ok(a),
            Some(other) => Err(PickleError::Malformed(format!(
                "{class} state entry `{name}` is a {}, expected an ndarray",
                other.type_name()
            ))),
            None => Err(PickleError::Malformed(format!("{class} state has no `{name}` entry"))),
        }
    };
    if kind == GlobalKind::ChumpyCh {
        return Ok(Value::Chumpy(array("x")?));
    }
    let data = array("data")?;
    let index = |values: NdArray, name: &str| {
        values.to_i64_vec_row_major().map_err(|_| {
            PickleError::Malformed(format!(
                "{class} `{name}` is a {}, expected integers",
                values.type_name()
            ))
        })
    };
    let indices = index(array("indices")?, "indices")?;
    let indptr = index(array("indptr")?, "indptr")?;
    // scipy stores the shape as `_shape` (older versions: `shape`).
    let shape = fields.remove("_shape").or_else(|| fields.remove("shape"));
    let shape = match shape.as_ref().and_then(Value::as_list) {
        Some([rows, cols]) => match (rows.as_i64(), cols.as_i64()) {
            (Some(r), Some(c)) => usize::try_from(r).ok().zip(usize::try_from(c).ok()),
            _ => None,
        },
        _ => None,
    }
    .ok_or_else(|| PickleError::Malformed(format!("{class} state has no valid `_shape`")))?;
    let format = if kind == GlobalKind::SparseCsc { SparseFormat::Csc } else { SparseFormat::Csr };
    Ok(Value::Sparse(Box::new(SparseMatrix {
        format,
        shape: [shape.0, shape.1],
        data,
        indices,
        indptr,
    })))
}
