//! `.seg` label files: one integer label per line, one line per face (COSEG, PSB) or per
//! point (ShapeNet part).
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::IngestError;
use crate::formats::write_atomically;
use crate::text::{content_lines, number, read_text};

/// Reads labels and checks there is exactly one per element (`what` names the elements).
pub fn read_seg(file: &Path, expected: usize, what: &str) -> Result<Vec<i32>, IngestError> {
    let text = read_text(file)?;
    let mut labels = Vec::with_capacity(expected);
    let mut last = 0;
    for (line, content) in content_lines(&text) {
        let mut tokens = content.split_whitespace();
        let token = tokens.next().unwrap_or("");
        if tokens.next().is_some() {
            return Err(IngestError::parse(file, Some(line), "expected one label per line"));
        }
        labels.push(number(file, line, token, "an integer label")?);
        last = line;
    }
    if labels.len() != expected {
        return Err(IngestError::parse(
            file,
            Some(last.max(1)),
            format!("has {} labels but the shape has {expected} {what}", labels.len()),
        ));
    }
    Ok(labels)
}

/// The largest label `part_names.txt` may name (names are kept indexed by label).
pub const MAX_NAMED_LABEL: i32 = 1023;

/// `id name` lines naming labels (`#` starts a comment; `file` names the text in errors),
/// each id in `ids`: `coseg export --names-file` and a COSEG set's `part_names.txt`.
pub fn parse_label_names(
    text: &str,
    file: &Path,
    ids: std::ops::RangeInclusive<i32>,
) -> Result<BTreeMap<i32, String>, IngestError> {
    let mut names = BTreeMap::new();
    for (line, content) in content_lines(text) {
        let error = |message: String| IngestError::parse(file, Some(line), message);
        let (id, name) = content.split_once(char::is_whitespace).ok_or_else(|| error("expected `id name`".into()))?;
        let id: i32 = id.parse().map_err(|_| error(format!("'{id}' is not a label id")))?;
        if !ids.contains(&id) {
            return Err(error(format!("label {id} is outside {}..={}", ids.start(), ids.end())));
        }
        if names.insert(id, name.trim().to_string()).is_some() {
            return Err(error(format!("label {id} is named twice")));
        }
    }
    Ok(names)
}

/// A COSEG set's optional `part_names.txt` ([`parse_label_names`], labels 0 to
/// [`MAX_NAMED_LABEL`], those of its `.seg` files), as names indexed by label (a label without
/// a line, such as 0 where labels count from 1, is named ""). The COSEG sets ship none; `coseg
/// synth` writes one, so the synthetic parts keep their names.
pub fn read_part_names(file: &Path) -> Result<Vec<String>, IngestError> {
    let named = parse_label_names(&read_text(file)?, file, 0..=MAX_NAMED_LABEL)?;
    let mut names = vec![String::new(); named.last_key_value().map_or(0, |(&l, _)| l as usize + 1)];
    for (label, name) in named {
        names[label as usize] = name;
    }
    Ok(names)
}

/// Writes `part_names.txt` lines for `names[i]` as label `first + i`.
pub fn write_part_names(file: &Path, names: &[&str], first: i32) -> Result<(), IngestError> {
    let mut out = String::new();
    for (i, name) in names.iter().enumerate() {
        let _ = writeln!(out, "{} {name}", first + i as i32);
    }
    write_atomically(file, out.as_bytes())
}

pub fn write_seg(file: &Path, labels: &[i32]) -> Result<(), IngestError> {
    let mut out = String::with_capacity(labels.len() * 3);
    for l in labels {
        let _ = writeln!(out, "{l}");
    }
    write_atomically(file, out.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_mismatch_and_junk_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.seg");
        write_seg(&f, &[1, 2, 2]).unwrap();
        assert_eq!(read_seg(&f, 3, "faces").unwrap(), vec![1, 2, 2]);
        let err = read_seg(&f, 4, "faces").unwrap_err().to_string();
        assert!(err.ends_with("a.seg:3: has 3 labels but the shape has 4 faces"), "{err}");
        std::fs::write(&f, "1\nx\n").unwrap();
        assert!(read_seg(&f, 2, "faces").unwrap_err().to_string().contains("a.seg:2: expected an integer label"));
        std::fs::write(&f, [b'1', b'\n', 0xff, b'\n']).unwrap();
        assert!(read_seg(&f, 2, "faces").unwrap_err().to_string().contains("a.seg:2: not UTF-8"));
    }
}
