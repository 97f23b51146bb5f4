//! The one line a failed command prints: the error and its causes, joined by `: `.
//!
//! Two things would otherwise break it: a cause whose text its parent's message already ends
//! with (thiserror's `"{path}: {source}"` with `source` as the error's source, printed again
//! by `{:#}`), and messages that span lines (toml's parse errors quote the offending line
//! under a `|` gutter; weight mismatches list keys on indented lines).

/// `err` and its causes as one line, each cause once (an `anyhow::Error` passes as
/// `err.as_ref()`).
pub fn one_line(err: &(dyn std::error::Error + 'static)) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut next = Some(err);
    while let Some(cause) = next {
        next = cause.source();
        let text = flatten(&cause.to_string());
        match parts.last_mut() {
            Some(last) if last.ends_with(&text) => {}
            // A cause that repeats its context and adds to it replaces the context.
            Some(last) if text.starts_with(last.as_str()) => *last = text,
            _ => parts.push(text),
        }
    }
    parts.join(": ")
}

/// A message's lines joined by `; `, without the source-snippet lines of toml-style errors
/// (`   |`, `15 | appearance_d`, `   |     ^`).
fn flatten(text: &str) -> String {
    let snippet = |line: &str| {
        let rest = line.trim_start().trim_start_matches(|c: char| c.is_ascii_digit());
        rest.trim_start().starts_with('|')
    };
    text.lines()
        .filter(|l| !l.trim().is_empty() && !snippet(l))
        .map(str::trim)
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of the library errors: the source in the message and as `source()`.
    #[derive(Debug)]
    struct Io {
        path: String,
        source: std::io::Error,
    }

    impl std::fmt::Display for Io {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "{}: {}", self.path, self.source)
        }
    }

    impl std::error::Error for Io {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn causes_already_in_the_message_are_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let err = anyhow::Error::new(Io { path: "a.toml".into(), source: io });
        assert_eq!(one_line(err.as_ref()), "a.toml: No such file or directory");
        let err = err.context("a.toml");
        assert_eq!(one_line(err.as_ref()), "a.toml: No such file or directory");
        let err = anyhow::anyhow!("inner").context("outer");
        assert_eq!(one_line(err.as_ref()), "outer: inner");
    }

    #[test]
    fn multi_line_messages_become_one_line() {
        let text = "TOML parse error at line 15, column 13\n   |\n15 | appearance_d\n   |             ^\nexpected `.`, `=`\n";
        assert_eq!(flatten(text), "TOML parse error at line 15, column 13; expected `.`, `=`");
        let text =
            "the weights do not match: 3 missing\n  likely cause: another size\n  missing: a, b";
        assert_eq!(
            flatten(text),
            "the weights do not match: 3 missing; likely cause: another size; missing: a, b"
        );
    }
}
