//! Why a checkpoint's keys do not fit a model, said before any tensor is read: the keys
//! missing, unexpected or of the wrong shape, the closest keys on the other side, and the
//! likely cause (a wrapper prefix, another architecture, a head-only file).

use std::collections::{BTreeMap, HashMap};
use std::fmt;

use super::{CheckpointError, Resolved};

/// What the model needs, for [`Resolved::check_keys`].
#[derive(Clone, Copy)]
pub struct Expected<'a> {
    /// Every key the model loads (official spelling, after renaming) with its PyTorch shape.
    pub shapes: &'a [(String, Vec<usize>)],
    /// File keys allowed to stay unused (BatchNorm counters, the official SMPL buffers, a
    /// classifier dropped on backbone-only loads).
    pub ignorable: &'a dyn Fn(&str) -> bool,
    /// Only file keys under this prefix are the model's business (backbone-only loads: the
    /// head's keys of a full checkpoint are skipped); `None` = every key.
    pub scope: Option<&'a str>,
}

impl fmt::Debug for Expected<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Expected")
            .field("keys", &self.shapes.len())
            .field("scope", &self.scope)
            .finish_non_exhaustive()
    }
}

/// What a successful [`Resolved::check_keys`] saw.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct KeyCheck {
    /// Model keys found with the right shape.
    pub matched: usize,
    /// File keys left unused because they may be, sorted.
    pub ignored: Vec<String>,
    /// File keys outside [`Expected::scope`].
    pub outside_scope: usize,
}

/// A key whose shape differs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WrongShape {
    /// The key.
    pub key: String,
    /// The model's shape.
    pub model: Vec<usize>,
    /// The file's shape.
    pub file: Vec<usize>,
}

/// Keys that do not match, and what probably caused it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Mismatch {
    /// Model keys the file lacks, sorted.
    pub missing: Vec<String>,
    /// File keys the model does not have, sorted.
    pub unexpected: Vec<String>,
    /// Keys present on both sides with other shapes.
    pub wrong_shape: Vec<WrongShape>,
    /// Keys the model needs.
    pub expected: usize,
    /// For the first missing keys: the closest file key.
    pub closest_in_file: Vec<(String, String)>,
    /// For the first unexpected keys: the closest model key.
    pub closest_in_model: Vec<(String, String)>,
    /// The likely cause, when one is recognised.
    pub cause: Option<String>,
}

/// Keys listed by name in a [`Mismatch`] message, per category.
const SHOWN: usize = 5;

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the weights do not match the model: {} of its {} keys missing, {} unexpected, {} with \
             other shapes",
            self.missing.len(),
            self.expected,
            self.unexpected.len(),
            self.wrong_shape.len()
        )?;
        if let Some(cause) = &self.cause {
            write!(f, "\n  likely cause: {cause}")?;
        }
        let more = |n: usize| {
            if n > SHOWN { format!(" … and {} more", n - SHOWN) } else { String::new() }
        };
        if !self.missing.is_empty() {
            let shown: Vec<String> = self
                .missing
                .iter()
                .take(SHOWN)
                .map(|k| match self.closest_in_file.iter().find(|(m, _)| m == k) {
                    Some((_, c)) => format!("{k} (closest in the file: {c})"),
                    None => k.clone(),
                })
                .collect();
            write!(f, "\n  missing: {}{}", shown.join(", "), more(self.missing.len()))?;
        }
        if !self.unexpected.is_empty() {
            let shown: Vec<String> = self
                .unexpected
                .iter()
                .take(SHOWN)
                .map(|k| match self.closest_in_model.iter().find(|(u, _)| u == k) {
                    Some((_, c)) => format!("{k} (closest in the model: {c})"),
                    None => k.clone(),
                })
                .collect();
            write!(f, "\n  unexpected: {}{}", shown.join(", "), more(self.unexpected.len()))?;
        }
        if !self.wrong_shape.is_empty() {
            let shown: Vec<String> = self
                .wrong_shape
                .iter()
                .take(SHOWN)
                .map(|w| format!("{}: model {:?}, file {:?}", w.key, w.model, w.file))
                .collect();
            write!(f, "\n  other shapes: {}{}", shown.join("; "), more(self.wrong_shape.len()))?;
        }
        Ok(())
    }
}

impl Resolved {
    /// Compares the keys and shapes with what the model needs, before any data is read: `Ok`
    /// when every needed key is present with its shape and every other file key (in scope) is
    /// ignorable; otherwise a [`Mismatch`] with the closest keys and the likely cause.
    pub fn check_keys(&self, expected: &Expected<'_>) -> Result<KeyCheck, CheckpointError> {
        let in_scope = |k: &str| expected.scope.is_none_or(|s| k.starts_with(s));
        let model: BTreeMap<&str, &[usize]> =
            expected.shapes.iter().map(|(k, s)| (k.as_str(), s.as_slice())).collect();
        let mut check = KeyCheck::default();
        let mut mismatch = Mismatch { expected: model.len(), ..Mismatch::default() };
        for (key, shape) in &model {
            match self.tensors.get(*key) {
                None => mismatch.missing.push((*key).to_owned()),
                Some(t) if t.shape.as_slice() != *shape => mismatch.wrong_shape.push(WrongShape {
                    key: (*key).to_owned(),
                    model: shape.to_vec(),
                    file: t.shape.clone(),
                }),
                Some(_) => check.matched += 1,
            }
        }
        for key in self.tensors.keys() {
            if model.contains_key(key.as_str()) {
                continue;
            }
            if !in_scope(key) {
                check.outside_scope += 1;
            } else if (expected.ignorable)(key) {
                check.ignored.push(key.clone());
            } else {
                mismatch.unexpected.push(key.clone());
            }
        }
        if mismatch.missing.is_empty()
            && mismatch.unexpected.is_empty()
            && mismatch.wrong_shape.is_empty()
        {
            return Ok(check);
        }
        let model_keys: Vec<&str> = model.keys().copied().collect();
        let file_keys: Vec<&str> = self.tensors.keys().map(String::as_str).collect();
        mismatch.closest_in_file = mismatch
            .missing
            .iter()
            .take(SHOWN)
            .filter_map(|k| closest(k, &file_keys).map(|c| (k.clone(), c.to_owned())))
            .collect();
        mismatch.closest_in_model = mismatch
            .unexpected
            .iter()
            .take(SHOWN)
            .filter_map(|k| closest(k, &model_keys).map(|c| (k.clone(), c.to_owned())))
            .collect();
        mismatch.cause = likely_cause(&mismatch, check.matched);
        Err(CheckpointError::Mismatch { path: self.path.clone(), mismatch: Box::new(mismatch) })
    }
}

/// The candidate closest to `key` by edit distance (ties: the first in order).
fn closest<'a>(key: &str, candidates: &[&'a str]) -> Option<&'a str> {
    let mut best: Option<(usize, &str)> = None;
    for &c in candidates {
        let bound = best.map_or(usize::MAX, |(d, _)| d);
        if c.len().abs_diff(key.len()) >= bound {
            continue;
        }
        let d = levenshtein(key.as_bytes(), c.as_bytes());
        if d < bound {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

fn levenshtein(a: &[u8], b: &[u8]) -> usize {
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, &ca) in a.iter().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (diag + usize::from(ca != cb)).min(row[j] + 1).min(row[j + 1] + 1);
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// Prefixes of `key` that end at a `.` (and the empty prefix), with the rest.
fn splits(key: &str) -> impl Iterator<Item = (&str, &str)> {
    std::iter::once(0)
        .chain(key.match_indices('.').map(|(i, _)| i + 1))
        .filter(move |&i| i < key.len())
        .map(move |i| key.split_at(i))
}

/// Recognises the usual causes: a prefix on one side (wrapper, sub-module), the same keys at
/// another size, a partial dict, another architecture.
fn likely_cause(m: &Mismatch, matched: usize) -> Option<String> {
    // Prefix pairs (file prefix → model prefix) that turn unexpected keys into missing ones.
    if !m.missing.is_empty() && !m.unexpected.is_empty() {
        let mut by_rest: HashMap<&str, Vec<&str>> = HashMap::new();
        for k in &m.missing {
            for (prefix, rest) in splits(k) {
                by_rest.entry(rest).or_default().push(prefix);
            }
        }
        let mut votes: HashMap<(&str, &str), usize> = HashMap::new();
        for k in &m.unexpected {
            for (file_prefix, rest) in splits(k) {
                for &model_prefix in by_rest.get(rest).into_iter().flatten() {
                    if file_prefix != model_prefix {
                        *votes.entry((file_prefix, model_prefix)).or_default() += 1;
                    }
                }
            }
        }
        let best = votes.into_iter().max_by(|a, b| {
            a.1.cmp(&b.1)
                .then_with(|| (b.0.0.len() + b.0.1.len()).cmp(&(a.0.0.len() + a.0.1.len())))
        });
        if let Some(((file_prefix, model_prefix), n)) = best
            && 2 * n >= m.missing.len().min(m.unexpected.len())
        {
            let fix = match (file_prefix.is_empty(), model_prefix.is_empty()) {
                (false, true) => format!(
                    "the file's keys carry the prefix `{file_prefix}`: strip it with `--strip-prefix {file_prefix}` (config: strip_prefix = \"{file_prefix}\")"
                ),
                (true, false) => format!(
                    "the model's keys carry the prefix `{model_prefix}` the file's lack: add it with `--add-prefix {model_prefix}` (config: add_prefix = \"{model_prefix}\")"
                ),
                _ => format!(
                    "the file says `{file_prefix}` where the model says `{model_prefix}`: `--strip-prefix {file_prefix} --add-prefix {model_prefix}`"
                ),
            };
            return Some(format!("{fix} ({n} keys match that way)"));
        }
    }
    if m.missing.is_empty() && m.unexpected.is_empty() {
        let w = &m.wrong_shape[0];
        return Some(format!(
            "same keys, other sizes: the file is another size or width of this architecture \
             (`{}` is {:?} in the file, {:?} in the model)",
            w.key, w.file, w.model
        ));
    }
    if m.missing.is_empty() {
        let shapes = if m.wrong_shape.is_empty() {
            String::new()
        } else {
            format!(" and {} keys of other shapes", m.wrong_shape.len())
        };
        return Some(format!(
            "the file has {} keys the model lacks{shapes}: another model kind or configuration \
             (e.g. the SMPL head's file read as the joint model), or a file with extra parts",
            m.unexpected.len()
        ));
    }
    if m.unexpected.is_empty() {
        return Some(format!(
            "the file holds only part of the model ({matched} of its {} keys): a partial state \
             dict, e.g. a backbone-only or head-only file",
            m.expected
        ));
    }
    if 2 * matched < m.expected {
        return Some(format!(
            "only {matched} of the model's {} keys are in the file: a checkpoint of another \
             architecture or model kind",
            m.expected
        ));
    }
    None
}
