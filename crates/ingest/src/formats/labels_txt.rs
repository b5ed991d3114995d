//! Labeled PSB `<id>_labels.txt`: a part-name line, then a line (or lines) of the 1-based
//! indices of the faces carrying that part; repeated per part.
use std::path::Path;

use crate::IngestError;
use crate::text::{content_lines, number, read_text};

/// Per-face labels (0-based, in order of first appearance of each part name) and the names.
/// Every face must be covered exactly once.
pub fn read_labels_txt(file: &Path, face_count: usize) -> Result<(Vec<i32>, Vec<String>), IngestError> {
    let text = read_text(file)?;
    let mut names: Vec<String> = Vec::new();
    let mut labels = vec![-1i32; face_count];
    let mut current: Option<i32> = None;
    for (line, content) in content_lines(&text) {
        let first = content.split_whitespace().next().unwrap_or("");
        if first.parse::<i64>().is_err() {
            // A part name; the same name twice continues that part.
            let id = match names.iter().position(|n| n == content) {
                Some(i) => i,
                None => {
                    names.push(content.to_string());
                    names.len() - 1
                }
            };
            current = Some(id as i32);
            continue;
        }
        let label = current.ok_or_else(|| IngestError::parse(file, Some(line), "face indices before any part name"))?;
        for token in content.split_whitespace() {
            let index: usize = number(file, line, token, "a 1-based face index")?;
            if index == 0 || index > face_count {
                return Err(IngestError::parse(
                    file,
                    Some(line),
                    format!("face index {index} out of range 1..={face_count}"),
                ));
            }
            let slot = &mut labels[index - 1];
            if *slot >= 0 && *slot != label {
                return Err(IngestError::parse(
                    file,
                    Some(line),
                    format!("face {index} is in both '{}' and '{}'", names[*slot as usize], names[label as usize]),
                ));
            }
            *slot = label;
        }
    }
    if let Some(missing) = labels.iter().position(|&l| l < 0) {
        let count = labels.iter().filter(|&&l| l < 0).count();
        return Err(IngestError::parse(
            file,
            None,
            format!("{count} of {face_count} faces have no part (first: face {})", missing + 1),
        ));
    }
    Ok((labels, names))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_and_indices() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("1_labels.txt");
        std::fs::write(&f, "seat\n1 3\nleg\n2\n4\n").unwrap();
        let (labels, names) = read_labels_txt(&f, 4).unwrap();
        assert_eq!(labels, vec![0, 1, 0, 1]);
        assert_eq!(names, vec!["seat", "leg"]);
        assert!(read_labels_txt(&f, 5).unwrap_err().to_string().contains("1 of 5 faces have no part"));
        std::fs::write(&f, "seat\n1 9\n").unwrap();
        assert!(read_labels_txt(&f, 4).unwrap_err().to_string().contains(":2: face index 9 out of range"));
    }
}
