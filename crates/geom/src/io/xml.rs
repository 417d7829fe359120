//! A small, strict XML 1.0 reader for the parts of a 3MF package (the model parts and the OPC
//! relationships).
//!
//! Strict where a sloppy reader would silently misread a damaged file: every element must be
//! closed by its own name, the root element must be closed (a truncated part is an error, not a
//! shorter model), attributes must be `name="value"` separated by white space and not repeated,
//! entity references must be the five predefined ones or character references, namespace
//! prefixes must be declared, and nothing but white space, comments and processing instructions
//! may stand outside the root element. DTDs are refused (3MF core §2.3.2 forbids them: they are
//! the door to entity-expansion attacks), and so is any encoding but UTF-8 (also §2.3.2).
//!
//! It is a push parser over the whole text: it calls [`Handler::start`] and [`Handler::end`]
//! with namespace-resolved names and never builds a tree, so a large mesh costs no more memory
//! than its numbers. Every error names the part and the line and column it found.

use std::borrow::Cow;

/// The namespace of `xml:` attributes (bound without declaration).
const XML_NS: &str = "http://www.w3.org/XML/1998/namespace";

/// An opened element as the handler sees it.
pub(super) struct Element<'x, 'a> {
    /// The namespace URI ("" for none).
    pub ns: &'x str,
    /// The local name (after any prefix).
    pub local: &'a str,
    /// Byte offset of the start tag in the text.
    pub at: usize,
    attrs: &'x [Attr<'a>],
    scope: &'x [Binding<'a>],
}

struct Attr<'a> {
    prefix: &'a str,
    local: &'a str,
    value: Cow<'a, str>,
}

struct Binding<'a> {
    prefix: &'a str,
    uri: Cow<'a, str>,
}

impl Element<'_, '_> {
    /// The value of an attribute in no namespace (written without a prefix).
    pub fn attr(&self, local: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|a| a.prefix.is_empty() && a.local == local)
            .map(|a| &*a.value)
    }

    /// The value of a prefixed attribute whose prefix is bound to namespace `ns`.
    pub fn attr_ns(&self, ns: &str, local: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|a| {
                !a.prefix.is_empty() && a.local == local && self.resolve(a.prefix) == Some(ns)
            })
            .map(|a| &*a.value)
    }

    /// The namespace URI a prefix is bound to here ("" is the default namespace).
    pub fn resolve(&self, prefix: &str) -> Option<&str> {
        resolve(self.scope, prefix)
    }
}

fn resolve<'s>(scope: &'s [Binding<'_>], prefix: &str) -> Option<&'s str> {
    scope
        .iter()
        .rev()
        .find(|b| b.prefix == prefix)
        .map(|b| &*b.uri)
}

/// What a document's reader does with its elements. An `Err` stops the parse; the parser adds
/// the part name and the position of the element's start tag.
pub(super) trait Handler<'a> {
    fn start(&mut self, el: &Element<'_, 'a>) -> Result<(), String>;
    fn end(&mut self, ns: &str, local: &'a str) -> Result<(), String>;
}

/// An element still open, for matching its end tag.
struct Open<'a> {
    qname: &'a str,
    local: &'a str,
    /// `bindings.len()` before this element's own declarations.
    scope_len: usize,
    at: usize,
}

/// "`part`: line L, column C: msg".
pub(super) fn locate(text: &str, part: &str, at: usize, msg: &str) -> String {
    format!("{part}: {}: {msg}", line_col(text, at))
}

/// "line L, column C" of byte offset `at` (columns count characters, from 1).
fn line_col(text: &str, at: usize) -> String {
    let at = at.min(text.len());
    // Byte offsets may fall inside a character only for positions we computed from ASCII
    // delimiters, which are character boundaries; guard anyway.
    let at = (0..=at)
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0);
    let before = &text[..at];
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    format!("line {line}, column {column}")
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r')
}

/// The index of the first byte at or after `j` that `keep` rejects.
fn skip(b: &[u8], mut j: usize, keep: fn(u8) -> bool) -> usize {
    while j < b.len() && keep(b[j]) {
        j += 1;
    }
    j
}

fn is_name_start(b: u8) -> bool {
    b.is_ascii_alphabetic() || b == b'_' || b == b':' || b >= 0x80
}

fn is_name_char(b: u8) -> bool {
    is_name_start(b) || b.is_ascii_digit() || b == b'-' || b == b'.'
}

/// Splits a qualified name into prefix and local part ("" prefix when there is none).
fn split_qname(q: &str) -> Option<(&str, &str)> {
    match q.split_once(':') {
        None => Some(("", q)),
        Some((p, l)) if !p.is_empty() && !l.is_empty() && !l.contains(':') => Some((p, l)),
        _ => None,
    }
}

/// Decodes the entity and character references of attribute values and text.
fn unescape(raw: &str) -> Result<Cow<'_, str>, (usize, String)> {
    if !raw.contains('&') {
        return Ok(Cow::Borrowed(raw));
    }
    let mut out = String::with_capacity(raw.len());
    let mut rest = raw;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let after = &rest[i + 1..];
        let at = raw.len() - rest.len() + i;
        let end = after.find(';').filter(|&e| e <= 10).ok_or_else(|| {
            (
                at,
                "'&' that starts no entity reference (write &amp;)".to_string(),
            )
        })?;
        let name = &after[..end];
        let c = match name {
            "lt" => '<',
            "gt" => '>',
            "amp" => '&',
            "quot" => '"',
            "apos" => '\'',
            _ => {
                let code = if let Some(hex) = name.strip_prefix("#x") {
                    u32::from_str_radix(hex, 16).ok()
                } else if let Some(dec) = name.strip_prefix('#') {
                    dec.parse::<u32>().ok()
                } else {
                    return Err((at, format!("unknown entity &{name}; (3MF allows no DTD)")));
                };
                code.filter(|&c| c == 0x9 || c == 0xA || c == 0xD || c >= 0x20)
                    .and_then(char::from_u32)
                    .ok_or_else(|| (at, format!("bad character reference &{name};")))?
            }
        };
        out.push(c);
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    Ok(Cow::Owned(out))
}

/// Parses `text` (the whole part, already UTF-8), calling `h` for every element.
pub(super) fn parse<'a>(text: &'a str, part: &str, h: &mut impl Handler<'a>) -> Result<(), String> {
    let err = |at: usize, msg: &str| locate(text, part, at, msg);
    let b = text.as_bytes();
    // Characters XML 1.0 never allows (control characters but tab, LF and CR).
    if let Some(at) = b.iter().position(|&c| c < 0x20 && !is_space(c)) {
        return Err(err(
            at,
            &format!("control character 0x{:02x} is not allowed in XML", b[at]),
        ));
    }
    let mut i = 0;
    if text.starts_with('\u{feff}') {
        i = 3;
    }
    if text[i..].starts_with("<?xml") && b.get(i + 5).is_some_and(|&c| is_space(c) || c == b'?') {
        let end = text[i..]
            .find("?>")
            .map(|e| i + e)
            .ok_or_else(|| err(i, "unclosed XML declaration"))?;
        let decl = &text[i + 5..end];
        if let Some(e) = decl.find("encoding") {
            let v = decl[e + 8..]
                .trim_start()
                .strip_prefix('=')
                .map(str::trim_start);
            let v = v.and_then(|v| {
                let q = v.chars().next()?;
                (q == '"' || q == '\'').then(|| v[1..].split(q).next())?
            });
            match v {
                Some(enc) if enc.eq_ignore_ascii_case("utf-8") => {}
                Some(enc) => {
                    return Err(err(
                        i,
                        &format!("encoding {enc:?}: 3MF parts must be UTF-8"),
                    ));
                }
                None => return Err(err(i, "malformed encoding in the XML declaration")),
            }
        }
        i = end + 2;
    }

    let mut stack: Vec<Open<'a>> = Vec::new();
    let mut bindings: Vec<Binding<'a>> = vec![Binding {
        prefix: "xml",
        uri: Cow::Borrowed(XML_NS),
    }];
    let mut raw_attrs: Vec<(&'a str, Cow<'a, str>, usize)> = Vec::new();
    let mut attrs: Vec<Attr<'a>> = Vec::new();
    let mut seen_root = false;

    loop {
        let next = text[i..].find('<').map(|n| i + n);
        let seg_end = next.unwrap_or(text.len());
        let seg = &text[i..seg_end];
        if stack.is_empty() {
            if let Some(k) = seg.bytes().position(|c| !is_space(c)) {
                let what = if seen_root {
                    "after the root element"
                } else {
                    "before the root element"
                };
                return Err(err(i + k, &format!("text {what}")));
            }
        } else if seg.contains('&') {
            unescape(seg).map_err(|(k, m)| err(i + k, &m))?;
        }
        let Some(lt) = next else { break };
        let rest = &text[lt..];
        if rest.starts_with("</") {
            let s = lt + 2;
            let mut j = skip(b, s, is_name_char);
            let name = &text[s..j];
            j = skip(b, j, is_space);
            if b.get(j) != Some(&b'>') {
                return Err(err(lt, &format!("malformed end tag </{name}")));
            }
            let Some(open) = stack.pop() else {
                return Err(err(lt, &format!("end tag </{name}> with no element open")));
            };
            if open.qname != name {
                return Err(err(
                    lt,
                    &format!(
                        "</{name}> closes <{}> (opened at {})",
                        open.qname,
                        line_col(text, open.at)
                    ),
                ));
            }
            let (prefix, _) = split_qname(open.qname).unwrap_or(("", open.qname));
            let ns = resolve(&bindings, prefix).unwrap_or("");
            h.end(ns, open.local).map_err(|m| err(lt, &m))?;
            bindings.truncate(open.scope_len);
            i = j + 1;
        } else if let Some(body) = rest.strip_prefix("<!--") {
            let end = body
                .find("-->")
                .ok_or_else(|| err(lt, "unclosed comment (truncated?)"))?;
            if let Some(k) = body[..end].find("--") {
                return Err(err(lt + 4 + k, "'--' inside a comment"));
            }
            i = lt + 4 + end + 3;
        } else if rest.starts_with("<![CDATA[") {
            if stack.is_empty() {
                return Err(err(lt, "CDATA outside the root element"));
            }
            let end = rest
                .find("]]>")
                .ok_or_else(|| err(lt, "unclosed CDATA section (truncated?)"))?;
            i = lt + end + 3;
        } else if rest.starts_with("<!DOCTYPE") || rest.starts_with("<!ENTITY") {
            return Err(err(
                lt,
                "DTD declarations are not allowed in 3MF (core spec §2.3.2)",
            ));
        } else if rest.starts_with("<!") {
            return Err(err(lt, "malformed markup '<!'"));
        } else if rest.starts_with("<?") {
            let end = rest
                .find("?>")
                .ok_or_else(|| err(lt, "unclosed processing instruction"))?;
            let target = rest[2..end]
                .split(|c: char| c.is_ascii_whitespace())
                .next()
                .unwrap_or("");
            if target.is_empty() || !is_name_start(target.as_bytes()[0]) {
                return Err(err(lt, "malformed processing instruction"));
            }
            if target.eq_ignore_ascii_case("xml") {
                return Err(err(lt, "XML declaration not at the start of the part"));
            }
            i = lt + end + 2;
        } else {
            // A start tag.
            if seen_root && stack.is_empty() {
                return Err(err(
                    lt,
                    "a second root element (or text after the root element)",
                ));
            }
            let s = lt + 1;
            let mut j = s;
            if j >= b.len() || !is_name_start(b[j]) {
                return Err(err(lt, "'<' that starts no tag (write &lt;)"));
            }
            j = skip(b, j, is_name_char);
            let qname = &text[s..j];
            raw_attrs.clear();
            let empty = loop {
                let ws = j;
                j = skip(b, j, is_space);
                match b.get(j) {
                    None => {
                        return Err(err(
                            lt,
                            &format!("the part ends inside the tag <{qname} (truncated?)"),
                        ));
                    }
                    Some(b'>') => {
                        j += 1;
                        break false;
                    }
                    Some(b'/') if b.get(j + 1) == Some(&b'>') => {
                        j += 2;
                        break true;
                    }
                    Some(&c) if is_name_start(c) && j > ws => {}
                    Some(_) => {
                        return Err(err(
                            j,
                            &format!("malformed tag <{qname}: expected an attribute, '>' or '/>'"),
                        ));
                    }
                }
                let an = j;
                j = skip(b, j, is_name_char);
                let aname = &text[an..j];
                j = skip(b, j, is_space);
                if b.get(j) != Some(&b'=') {
                    return Err(err(an, &format!("attribute {aname} has no '=\"value\"'")));
                }
                j += 1;
                j = skip(b, j, is_space);
                let q = match b.get(j) {
                    Some(&q @ (b'"' | b'\'')) => q,
                    _ => {
                        return Err(err(
                            an,
                            &format!("attribute {aname}: the value is not quoted"),
                        ));
                    }
                };
                let vs = j + 1;
                let Some(ve) = b[vs..].iter().position(|&c| c == q).map(|e| vs + e) else {
                    return Err(err(
                        an,
                        &format!("attribute {aname}: the value is not closed (truncated?)"),
                    ));
                };
                let raw = &text[vs..ve];
                if let Some(k) = raw.find('<') {
                    return Err(err(
                        vs + k,
                        &format!("'<' inside the value of attribute {aname}"),
                    ));
                }
                if raw_attrs.iter().any(|(n, _, _)| *n == aname) {
                    return Err(err(an, &format!("attribute {aname} given twice")));
                }
                let value = unescape(raw).map_err(|(k, m)| err(vs + k, &m))?;
                raw_attrs.push((aname, value, an));
                j = ve + 1;
            };
            // Namespace declarations first, then the names they qualify.
            let scope_len = bindings.len();
            attrs.clear();
            for (aname, value, at) in raw_attrs.drain(..) {
                if aname == "xmlns" {
                    bindings.push(Binding {
                        prefix: "",
                        uri: value,
                    });
                } else if let Some(p) = aname.strip_prefix("xmlns:") {
                    if p.is_empty() || p.contains(':') || value.is_empty() {
                        return Err(err(at, &format!("malformed namespace declaration {aname}")));
                    }
                    bindings.push(Binding {
                        prefix: p,
                        uri: value,
                    });
                } else {
                    let (prefix, local) = split_qname(aname)
                        .ok_or_else(|| err(at, &format!("malformed attribute name {aname}")))?;
                    attrs.push(Attr {
                        prefix,
                        local,
                        value,
                    });
                }
            }
            let (prefix, local) = split_qname(qname)
                .ok_or_else(|| err(lt, &format!("malformed element name <{qname}>")))?;
            let ns = match resolve(&bindings, prefix) {
                Some(ns) => ns,
                None if prefix.is_empty() => "",
                None => {
                    return Err(err(
                        lt,
                        &format!("undeclared namespace prefix {prefix:?} in <{qname}>"),
                    ));
                }
            };
            for a in &attrs {
                if !a.prefix.is_empty() && resolve(&bindings, a.prefix).is_none() {
                    return Err(err(
                        lt,
                        &format!("undeclared namespace prefix {:?} in <{qname}>", a.prefix),
                    ));
                }
            }
            let el = Element {
                ns,
                local,
                at: lt,
                attrs: &attrs,
                scope: &bindings,
            };
            h.start(&el).map_err(|m| err(lt, &m))?;
            seen_root = true;
            if empty {
                let ns = resolve(&bindings, prefix).unwrap_or("");
                h.end(ns, local).map_err(|m| err(lt, &m))?;
                bindings.truncate(scope_len);
            } else {
                stack.push(Open {
                    qname,
                    local,
                    scope_len,
                    at: lt,
                });
            }
            i = j;
        }
    }
    if let Some(open) = stack.last() {
        return Err(format!(
            "{part}: the part ends inside <{}> (opened at {}): truncated or unclosed",
            open.qname,
            line_col(text, open.at)
        ));
    }
    if !seen_root {
        return Err(format!("{part}: no root element"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records start/end events as "ns|local" strings.
    struct Rec(Vec<String>);
    impl<'a> Handler<'a> for Rec {
        fn start(&mut self, el: &Element<'_, 'a>) -> Result<(), String> {
            let a = el.attr("a").unwrap_or("-").to_string();
            self.0.push(format!("<{}|{} a={a}", el.ns, el.local));
            Ok(())
        }
        fn end(&mut self, ns: &str, local: &'a str) -> Result<(), String> {
            self.0.push(format!("</{ns}|{local}"));
            Ok(())
        }
    }

    fn run(s: &str) -> Result<Vec<String>, String> {
        let mut r = Rec(Vec::new());
        parse(s, "p", &mut r).map(|_| r.0)
    }

    #[test]
    fn namespaces_entities_and_empty_elements() {
        let ev = run(concat!(
            "\u{feff}<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<!-- c -->",
            "<r xmlns=\"u\" xmlns:q='v'><q:x a=\"1&amp;&#x32;&#51;&lt;\"/>",
            "<y a = '&quot;'>t&gt;<![CDATA[<z>]]></y></r>\n"
        ))
        .unwrap();
        assert_eq!(
            ev,
            [
                "<u|r a=-",
                "<v|x a=1&23<",
                "</v|x",
                "<u|y a=\"",
                "</u|y",
                "</u|r"
            ]
        );
    }

    #[test]
    fn malformed_xml_is_refused_with_its_position() {
        for (s, want) in [
            ("<r><a></r>", "line 1, column 7: </r> closes <a>"),
            ("<r>\n<a>", "ends inside <a> (opened at line 2, column 1)"),
            ("<r a=\"1", "not closed"),
            ("<r a=1/>", "not quoted"),
            ("<r a=\"1\"b=\"2\"/>", "expected an attribute"),
            ("<r a=\"1\" a=\"2\"/>", "given twice"),
            ("<r a/>", "has no '=\"value\"'"),
            ("<r>&bogus;</r>", "unknown entity"),
            ("<r>a & b</r>", "starts no entity"),
            ("<r/><s/>", "second root"),
            ("<r/>x", "text after"),
            ("<!DOCTYPE r><r/>", "DTD"),
            ("<q:r/>", "undeclared namespace prefix"),
            ("<r q:a=\"1\"/>", "undeclared namespace prefix"),
            ("", "no root element"),
            ("<r>\u{1}</r>", "control character"),
            (
                "<?xml version=\"1.0\" encoding=\"UTF-16\"?><r/>",
                "must be UTF-8",
            ),
            ("<r><!-- x </r>", "unclosed comment"),
            ("<r></r", "malformed end tag"),
            ("<r>< a/></r>", "starts no tag"),
            ("<r", "ends inside the tag"),
        ] {
            let e = run(s).unwrap_err();
            assert!(e.contains(want), "{s:?}: {e}");
            assert!(e.starts_with("p: "), "{e}");
        }
    }
}
