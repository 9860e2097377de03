//! A scan of the URDF's XML structure before the XML parser reads it: the parser recurses
//! once per nested element, so 200,000 nested elements overflow the stack (an abort, not an
//! error), and it reads the first of two `<robot>` roots without a word. The scan is a
//! loop over the text (no recursion) that counts element depth and root elements; comments,
//! CDATA sections, processing instructions, the DOCTYPE and quoted attribute values are
//! skipped whole.

use crate::error::{line_of, BadInput, Result};
use std::path::Path;

/// Deepest element nesting a URDF may have (a URDF needs five:
/// robot/link/collision/geometry/box; xacro output and extensions a few more).
pub const MAX_DEPTH: usize = 64;

/// Checks that `text` has exactly one root element and no element nested deeper than
/// [`MAX_DEPTH`]. Err names the file and the line. Malformed XML that the scan does not
/// need to understand is left to the parser, which reports it.
pub fn check_structure(path: &Path, text: &str) -> Result<()> {
    let bytes = text.as_bytes();
    let bad = |at: usize, problem: String| -> crate::error::Error {
        BadInput::new(path, format!("line {}", line_of(text, at)), problem).into()
    };
    let find = |from: usize, pat: &str| -> Option<usize> {
        text.get(from..)?.find(pat).map(|i| from + i + pat.len())
    };
    let mut depth = 0usize;
    let mut roots = 0usize;
    let mut i = 0usize;
    while let Some(off) = bytes[i..].iter().position(|&b| b == b'<') {
        let at = i + off;
        let rest = &text[at..];
        // Markup that holds no element: skipped to its end.
        let skip_to = if rest.starts_with("<!--") {
            Some("-->")
        } else if rest.starts_with("<![CDATA[") {
            Some("]]>")
        } else if rest.starts_with("<?") {
            Some("?>")
        } else if rest.starts_with("<!") {
            Some(">")
        } else {
            None
        };
        if let Some(end) = skip_to {
            match find(at, end) {
                Some(next) => i = next,
                None => return Ok(()),
            }
            continue;
        }
        // A tag: find its end outside quoted attribute values.
        let mut j = at + 1;
        let mut quote: Option<u8> = None;
        while j < bytes.len() {
            let c = bytes[j];
            match quote {
                Some(q) if c == q => quote = None,
                Some(_) => {}
                None if c == b'"' || c == b'\'' => quote = Some(c),
                None if c == b'>' => break,
                None => {}
            }
            j += 1;
        }
        if j >= bytes.len() {
            // An unterminated tag: the parser says what is wrong.
            return Ok(());
        }
        let closing = rest.starts_with("</");
        let self_closing = bytes[j - 1] == b'/';
        if closing {
            depth = depth.saturating_sub(1);
        } else if !self_closing {
            if depth == 0 {
                roots += 1;
            }
            depth += 1;
            if depth > MAX_DEPTH {
                return Err(bad(
                    at,
                    format!("elements nested more than {MAX_DEPTH} deep (a URDF needs about five)"),
                ));
            }
        } else if depth == 0 {
            roots += 1;
        }
        if roots > 1 {
            return Err(bad(
                at,
                "a second root element: a URDF has exactly one <robot>".to_string(),
            ));
        }
        i = j + 1;
    }
    Ok(())
}
