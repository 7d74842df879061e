//! Small decoders the reader needs: Python's integer encoding, protocol-0 text
//! literals, and latin-1 ⇄ UTF-8 for the way protocol 2 carries bytes as `str`.

/// `s.encode('latin-1')`, or None if `s` has a character above U+00FF. Works on the
/// UTF-8 bytes directly (protocol-2 array data comes this way, so it must be fast):
/// U+0080..U+00FF are exactly the two-byte sequences starting 0xC2 or 0xC3.
pub(crate) fn latin1_from_utf8(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len());
    let mut bytes = s.as_bytes().iter();
    while let Some(&c) = bytes.next() {
        match c {
            0x00..=0x7f => out.push(c),
            0xc2 | 0xc3 => {
                let &n = bytes.next()?;
                out.push(((c & 0x03) << 6) | (n & 0x3f));
            }
            _ => return None,
        }
    }
    Some(out)
}

/// Decodes UTF-8 holding only U+0000..U+00FF into latin-1 bytes in one pass; None if
/// the text has other characters or is not valid UTF-8 (the caller then falls back to
/// full UTF-8 decoding). Protocol-2 array data is such text, mostly non-ASCII at
/// random, so the loop avoids data-dependent branches: ASCII bytes map to themselves,
/// a lead byte C2/C3 combines with the next byte, continuation bytes are dropped.
pub(crate) fn utf8_to_latin1(b: &[u8]) -> Option<Vec<u8>> {
    let mut out = vec![0u8; b.len()];
    let mut j = 0usize;
    let mut bad = 0u8;
    let mut prev_lead = 0u8;
    let nexts = b.iter().skip(1).copied().chain(std::iter::once(0));
    for (&c, next) in b.iter().zip(nexts) {
        let is_cont = u8::from(c & 0xc0 == 0x80);
        let is_lead = u8::from(c >= 0xc0);
        bad |= (is_lead & u8::from(c | 1 != 0xc3))
            | (is_lead & u8::from(next & 0xc0 != 0x80))
            | (is_cont & (prev_lead ^ 1));
        let m = 0u8.wrapping_sub(is_lead);
        let v = (c & !m) | ((((c & 3) << 6) | (next & 0x3f)) & m);
        // j never passes the input position, so the slot always exists.
        if let Some(slot) = out.get_mut(j) {
            *slot = v;
        }
        j += usize::from(is_cont ^ 1);
        prev_lead = is_lead;
    }
    if bad != 0 {
        return None;
    }
    out.truncate(j);
    Some(out)
}

/// Little-endian two's complement (Python's `encode_long`) to i64.
pub(crate) fn decode_long(b: &[u8]) -> Option<i64> {
    let Some(&last) = b.last() else {
        return Some(0);
    };
    let neg = last & 0x80 != 0;
    if b.len() > 8 {
        // Longer encodings fit only if the extra bytes are pure sign extension.
        let ext = if neg { 0xff } else { 0x00 };
        if b[8..].iter().any(|&x| x != ext) {
            return None;
        }
        let v = i64::from_le_bytes(b[..8].try_into().ok()?);
        return ((v < 0) == neg).then_some(v);
    }
    let mut a = [if neg { 0xff } else { 0x00 }; 8];
    a[..b.len()].copy_from_slice(b);
    Some(i64::from_le_bytes(a))
}

/// Decodes a protocol-0 STRING argument: a Python 2 `repr` of a str, quotes included.
pub(crate) fn decode_string_literal(l: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let inner = match l {
        [q @ (b'\'' | b'"'), inner @ .., q2] if q == q2 => inner,
        _ => return Err("STRING argument is not a quoted string".into()),
    };
    let mut out = Vec::with_capacity(inner.len());
    let mut i = 0;
    while let Some(&c) = inner.get(i) {
        i += 1;
        if c != b'\\' {
            out.push(c);
            continue;
        }
        let Some(&e) = inner.get(i) else {
            return Err("STRING argument ends with a lone backslash".into());
        };
        i += 1;
        match e {
            b'\\' => out.push(b'\\'),
            b'\'' => out.push(b'\''),
            b'"' => out.push(b'"'),
            b'a' => out.push(7),
            b'b' => out.push(8),
            b'f' => out.push(12),
            b'n' => out.push(b'\n'),
            b'r' => out.push(b'\r'),
            b't' => out.push(b'\t'),
            b'v' => out.push(11),
            b'\n' => {}
            b'x' => {
                let h = inner
                    .get(i..i + 2)
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                    .ok_or("STRING argument has a bad \\x escape")?;
                out.push(h);
                i += 2;
            }
            b'0'..=b'7' => {
                let mut v = u32::from(e - b'0');
                for _ in 0..2 {
                    match inner.get(i) {
                        Some(&d @ b'0'..=b'7') => {
                            v = v * 8 + u32::from(d - b'0');
                            i += 1;
                        }
                        _ => break,
                    }
                }
                out.push((v & 0xff) as u8);
            }
            other => {
                out.push(b'\\');
                out.push(other);
            }
        }
    }
    Ok(out)
}

/// Decodes a protocol-0 UNICODE argument (`raw-unicode-escape`: only `\uXXXX` and
/// `\UXXXXXXXX` are escapes, every other byte is a latin-1 character).
pub(crate) fn decode_raw_unicode_escape(l: &[u8]) -> std::result::Result<String, String> {
    let mut out = String::with_capacity(l.len());
    let mut i = 0;
    while let Some(&c) = l.get(i) {
        if c == b'\\' {
            let width = match l.get(i + 1) {
                Some(b'u') => 4,
                Some(b'U') => 8,
                _ => 0,
            };
            if width > 0 {
                let ch = l
                    .get(i + 2..i + 2 + width)
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u32::from_str_radix(h, 16).ok())
                    .and_then(char::from_u32)
                    .ok_or("UNICODE argument has a bad \\u escape")?;
                out.push(ch);
                i += 2 + width;
                continue;
            }
        }
        out.push(char::from(c));
        i += 1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fused_latin1_decoding() {
        let all: String = (0u8..=255).map(char::from).collect();
        assert_eq!(utf8_to_latin1(all.as_bytes()), Some((0u8..=255).collect()));
        for bad in [
            &b"\xc3"[..],
            b"\x80",
            b"a\xc3\xa9\xa9",
            b"\xc1\xbf",
            b"\xc4\x80",
            b"\xe2\x82\xac",
        ] {
            assert_eq!(utf8_to_latin1(bad), None, "{bad:?}");
        }
        assert_eq!(utf8_to_latin1(b""), Some(vec![]));
    }

    #[test]
    fn latin1() {
        let all: String = (0u8..=255).map(char::from).collect();
        assert_eq!(latin1_from_utf8(&all), Some((0u8..=255).collect()));
        assert_eq!(latin1_from_utf8("a\u{100}"), None);
        assert_eq!(latin1_from_utf8("😀"), None);
    }

    #[test]
    fn long_decoding() {
        assert_eq!(decode_long(&[]), Some(0));
        assert_eq!(decode_long(&[0xff]), Some(-1));
        assert_eq!(decode_long(&[0x00, 0x80]), Some(-32768));
        assert_eq!(decode_long(&[0xff, 0x00]), Some(255));
        assert_eq!(decode_long(&[0, 0, 0, 0, 0, 0, 0, 0x80]), Some(i64::MIN));
        assert_eq!(
            decode_long(&[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f, 0x00]),
            Some(i64::MAX)
        );
        assert_eq!(decode_long(&[0, 0, 0, 0, 0, 0, 0, 0x80, 0x00]), None);
        assert_eq!(decode_long(&[1, 0, 0, 0, 0, 0, 0, 0, 1]), None);
    }

    #[test]
    fn text_literals() {
        assert_eq!(
            decode_string_literal(b"'a\\x00\\n\\'b'").unwrap(),
            b"a\x00\n'b"
        );
        assert_eq!(decode_string_literal(b"\"\\101\"").unwrap(), b"A");
        assert!(decode_string_literal(b"'abc").is_err());
        assert_eq!(
            decode_raw_unicode_escape(b"a\\u00e9\\U0001F600\xff").unwrap(),
            "a\u{e9}\u{1F600}\u{ff}"
        );
    }
}
