//! Text helpers: the protocol-0 textual arguments (decimal numbers, quoted and escaped
//! strings) and latin-1 conversions.

/// Parses a decimal integer as Python's `int()` would for pickle-written text: optional
/// surrounding whitespace, an optional sign, digits.
pub(crate) fn parse_int(text: &[u8]) -> Result<i64, String> {
    let text = std::str::from_utf8(text).map_err(|_| "integer text is not ASCII".to_owned())?;
    let trimmed = text.trim();
    trimmed.parse::<i64>().map_err(|e| match e.kind() {
        std::num::IntErrorKind::PosOverflow | std::num::IntErrorKind::NegOverflow => {
            format!("integer {trimmed} does not fit in 64 bits")
        }
        _ => format!("{trimmed:?} is not an integer"),
    })
}

/// Parses the LONG argument: a decimal integer with an optional trailing `L` (Python 2).
pub(crate) fn parse_long(text: &[u8]) -> Result<i64, String> {
    let text = text.strip_suffix(b"L").unwrap_or(text);
    parse_int(text)
}

/// Parses the FLOAT argument (`repr` of a float: `1.5`, `1e+300`, `inf`, `nan`).
pub(crate) fn parse_float(text: &[u8]) -> Result<f64, String> {
    let text = std::str::from_utf8(text).map_err(|_| "float text is not ASCII".to_owned())?;
    text.trim().parse::<f64>().map_err(|_| format!("{:?} is not a float", text.trim()))
}

/// Decodes the argument of STRING: a quoted Python 2 string literal with backslash escapes
/// (what `codecs.escape_decode` accepts), into its bytes.
pub(crate) fn decode_quoted_string(line: &[u8]) -> Result<Vec<u8>, String> {
    let inner = match line {
        [q, inner @ .., last] if q == last && (*q == b'\'' || *q == b'"') => inner,
        _ => return Err("the STRING argument must be quoted".to_owned()),
    };
    let mut out = Vec::with_capacity(inner.len());
    let mut i = 0;
    while i < inner.len() {
        let byte = inner[i];
        i += 1;
        if byte != b'\\' {
            out.push(byte);
            continue;
        }
        let Some(&esc) = inner.get(i) else {
            return Err("string ends with a lone backslash".to_owned());
        };
        i += 1;
        match esc {
            b'\n' => {} // line continuation
            b'\\' | b'\'' | b'"' => out.push(esc),
            b'a' => out.push(0x07),
            b'b' => out.push(0x08),
            b'f' => out.push(0x0c),
            b'n' => out.push(b'\n'),
            b'r' => out.push(b'\r'),
            b't' => out.push(b'\t'),
            b'v' => out.push(0x0b),
            b'x' => {
                let hex = inner.get(i..i + 2).ok_or("truncated \\x escape")?;
                let value = std::str::from_utf8(hex)
                    .ok()
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                    .ok_or("invalid \\x escape")?;
                out.push(value);
                i += 2;
            }
            b'0'..=b'7' => {
                // Up to three octal digits; values above 0o377 wrap to a byte, as in CPython.
                let mut value = u32::from(esc - b'0');
                for _ in 0..2 {
                    match inner.get(i) {
                        Some(&d @ b'0'..=b'7') => {
                            value = value * 8 + u32::from(d - b'0');
                            i += 1;
                        }
                        _ => break,
                    }
                }
                out.push((value & 0xff) as u8);
            }
            // Unknown escapes stay as written.
            other => out.extend_from_slice(&[b'\\', other]),
        }
    }
    Ok(out)
}

/// Decodes the argument of UNICODE (`raw-unicode-escape`): bytes are latin-1 characters,
/// except `\uXXXX` / `\UXXXXXXXX` after an odd number of backslashes.
pub(crate) fn decode_raw_unicode_escape(line: &[u8]) -> Result<String, String> {
    let mut out = String::with_capacity(line.len());
    let mut i = 0;
    while i < line.len() {
        if line[i] != b'\\' {
            out.push(char::from(line[i]));
            i += 1;
            continue;
        }
        let run_start = i;
        while i < line.len() && line[i] == b'\\' {
            out.push('\\');
            i += 1;
        }
        let odd = (i - run_start) % 2 == 1;
        let digits = match line.get(i) {
            Some(b'u') if odd => 4,
            Some(b'U') if odd => 8,
            _ => continue,
        };
        out.pop(); // the backslash introducing the escape
        let hex = line.get(i + 1..i + 1 + digits).ok_or("truncated \\u escape")?;
        let code = std::str::from_utf8(hex)
            .ok()
            .and_then(|h| u32::from_str_radix(h, 16).ok())
            .ok_or("invalid \\u escape")?;
        let ch = char::from_u32(code)
            .ok_or_else(|| format!("\\u escape U+{code:04X} is not a Unicode scalar value"))?;
        out.push(ch);
        i += 1 + digits;
    }
    Ok(out)
}

/// Latin-1 bytes as text (every byte is the code point of the same value).
pub(crate) fn latin1_to_string(bytes: &[u8]) -> String {
    bytes.iter().map(|&b| char::from(b)).collect()
}

/// Whether every character of `text` is in U+0000..=U+00FF, i.e. `text.encode('latin1')`
/// succeeds. In UTF-8 those characters use only ASCII bytes, continuation bytes and the lead
/// bytes 0xC2 / 0xC3, so the check is a byte scan.
pub(crate) fn is_latin1(text: &str) -> bool {
    // A fold without early exit vectorizes; the strings checked are mostly array data.
    text.as_bytes().iter().fold(0u8, |max, &b| max.max(b)) < 0xc4
}

/// `text.encode('latin1')` for text that [`is_latin1`]: one byte per character, decoded
/// straight from the UTF-8 bytes.
pub(crate) fn latin1_bytes(text: &str) -> Vec<u8> {
    let bytes = text.as_bytes();
    let mut out = vec![0u8; bytes.len()];
    let mut len = 0;
    // Branch-free compaction (array data is random bytes, so a branch per byte would
    // mispredict half the time): every byte writes a candidate at `len`, and only ASCII bytes
    // and lead bytes advance it. A lead byte 110000xx followed by 10yyyyyy is U+0080..=U+00FF;
    // the continuation byte's own write is overwritten by the next character.
    for (i, &b) in bytes.iter().enumerate() {
        let next = bytes.get(i + 1).copied().unwrap_or(0);
        let decoded = if b >= 0xc0 { ((b & 0x03) << 6) | (next & 0x3f) } else { b };
        // `len <= i < out.len()`, so this never fails.
        if let Some(slot) = out.get_mut(len) {
            *slot = decoded;
        }
        len += usize::from(b & 0xc0 != 0x80);
    }
    out.truncate(len);
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn numbers() {
        assert_eq!(parse_int(b"-42"), Ok(-42));
        assert_eq!(parse_int(b" 7 "), Ok(7));
        assert!(parse_int(b"99999999999999999999").unwrap_err().contains("64 bits"));
        assert!(parse_int(b"1.5").is_err());
        assert_eq!(parse_long(b"123L"), Ok(123));
        assert_eq!(parse_long(b"-5"), Ok(-5));
        assert_eq!(parse_float(b"1.5"), Ok(1.5));
        assert_eq!(parse_float(b"-inf"), Ok(f64::NEG_INFINITY));
        assert!(parse_float(b"nan").unwrap().is_nan());
        assert!(parse_float(b"x").is_err());
    }

    #[test]
    fn quoted_strings_follow_python_escapes() {
        // Python 2: pickle.dumps('a\'b\\\n\x00\xff', 0) writes S'a\'b\\\n\x00\xff' escaped.
        assert_eq!(decode_quoted_string(br"'a\'b\\\n\x00\xff'").unwrap(), b"a'b\\\n\x00\xff");
        assert_eq!(decode_quoted_string(br#""say \"hi\"""#).unwrap(), b"say \"hi\"");
        assert_eq!(decode_quoted_string(br"'\101\0\q'").unwrap(), b"A\0\\q");
        assert!(decode_quoted_string(b"abc").is_err());
        assert!(decode_quoted_string(b"'abc\"").is_err());
        assert!(decode_quoted_string(br"'\x4'").is_err());
        assert!(decode_quoted_string(br"'\'").is_err());
    }

    #[test]
    fn raw_unicode_escape() {
        assert_eq!(decode_raw_unicode_escape(b"caf\xe9").unwrap(), "caf\u{e9}");
        assert_eq!(decode_raw_unicode_escape(br"\u20ac \U0001F600").unwrap(), "\u{20ac} \u{1F600}");
        // An even run of backslashes does not start an escape.
        assert_eq!(decode_raw_unicode_escape(br"\\u20ac").unwrap(), r"\\u20ac");
        assert_eq!(decode_raw_unicode_escape(br"\\\u20ac").unwrap(), "\\\\\u{20ac}");
        assert!(decode_raw_unicode_escape(br"\u12").is_err());
        assert!(decode_raw_unicode_escape(br"\ud800").is_err());
    }

    #[test]
    fn latin1_round_trip() {
        let all: Vec<u8> = (0..=255).collect();
        let text = latin1_to_string(&all);
        assert!(is_latin1(&text));
        assert_eq!(latin1_bytes(&text), all);
        assert!(!is_latin1("\u{100}"));
        assert!(!is_latin1("\u{20ac}"));
    }
}
