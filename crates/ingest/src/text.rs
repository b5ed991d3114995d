//! Line-oriented text input shared by the plain-text formats.
use std::path::Path;

use crate::IngestError;

/// Reads a whole file as UTF-8; invalid UTF-8 is an error naming the line it is on.
pub fn read_text(file: &Path) -> Result<String, IngestError> {
    let bytes = std::fs::read(file).map_err(|e| IngestError::io(file, e))?;
    decode_text(file, bytes)
}

pub fn decode_text(file: &Path, bytes: Vec<u8>) -> Result<String, IngestError> {
    String::from_utf8(bytes).map_err(|e| {
        let bad = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..bad].iter().filter(|&&b| b == b'\n').count() + 1;
        IngestError::parse(file, Some(line), format!("not UTF-8 text (invalid byte at offset {bad})"))
    })
}

/// The content lines of a text: comments (`#` to end of line) and blank lines removed,
/// each with its 1-based line number.
pub fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().filter_map(|(i, line)| {
        let line = line.split('#').next().unwrap_or("").trim();
        (!line.is_empty()).then_some((i + 1, line))
    })
}

/// Parses one token, with a message naming what it should have been.
pub fn number<T: std::str::FromStr>(file: &Path, line: usize, token: &str, what: &str) -> Result<T, IngestError> {
    token.parse().map_err(|_| IngestError::parse(file, Some(line), format!("expected {what}, found '{token}'")))
}

/// Parses a coordinate and rejects NaN and infinities.
pub fn coordinate(file: &Path, line: usize, token: &str) -> Result<f32, IngestError> {
    let value: f32 = number(file, line, token, "a coordinate")?;
    if !value.is_finite() {
        return Err(IngestError::parse(file, Some(line), format!("coordinate '{token}' is not finite")));
    }
    Ok(value)
}

/// Parses the first three tokens of a line as a point.
pub fn point3<'a>(
    file: &Path,
    line: usize,
    mut tokens: impl Iterator<Item = &'a str>,
) -> Result<[f32; 3], IngestError> {
    let mut p = [0.0f32; 3];
    for (k, c) in p.iter_mut().enumerate() {
        let token = tokens
            .next()
            .ok_or_else(|| IngestError::parse(file, Some(line), format!("expected 3 coordinates, found {k}")))?;
        *c = coordinate(file, line, token)?;
    }
    Ok(p)
}
