//! ShapeNet part point files: v0 `.pts` (`x y z` per line) and v0_normal `.txt`
//! (`x y z nx ny nz label` per line).
use std::path::Path;

use coseg_geometry::PointCloud;

use crate::IngestError;
use crate::text::{content_lines, coordinate, number, point3, read_text};

pub fn read_pts(file: &Path) -> Result<PointCloud, IngestError> {
    let text = read_text(file)?;
    let mut points = Vec::new();
    for (line, content) in content_lines(&text) {
        points.push(point3(file, line, content.split_whitespace())?);
    }
    PointCloud::new(points, None).map_err(|e| IngestError::geometry(file, e))
}

/// Reads a v0_normal file: the cloud (with normals) and one label per point.
pub fn read_normal_txt(file: &Path) -> Result<(PointCloud, Vec<i32>), IngestError> {
    let text = read_text(file)?;
    let mut points = Vec::new();
    let mut normals = Vec::new();
    let mut labels = Vec::new();
    for (line, content) in content_lines(&text) {
        let tokens: Vec<&str> = content.split_whitespace().collect();
        if tokens.len() != 7 {
            return Err(IngestError::parse(
                file,
                Some(line),
                format!("expected 'x y z nx ny nz label', found {} values", tokens.len()),
            ));
        }
        points.push(point3(file, line, tokens[..3].iter().copied())?);
        let mut n = [0.0f32; 3];
        for k in 0..3 {
            n[k] = coordinate(file, line, tokens[3 + k])?;
        }
        normals.push(n);
        // Labels are integers, though some copies write them as `6.000000`.
        let label: f64 = number(file, line, tokens[6], "a label")?;
        if label.fract() != 0.0 || !label.is_finite() {
            return Err(IngestError::parse(file, Some(line), format!("label '{}' is not an integer", tokens[6])));
        }
        labels.push(label as i32);
    }
    let cloud = PointCloud::new(points, Some(normals)).map_err(|e| IngestError::geometry(file, e))?;
    Ok((cloud, labels))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_txt_with_bad_row() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("x.txt");
        std::fs::write(&f, "0 0 0 0 0 1 6\n1 0 0 0 0 1 7.000000\n").unwrap();
        let (cloud, labels) = read_normal_txt(&f).unwrap();
        assert_eq!((cloud.points.len(), labels), (2, vec![6, 7]));
        std::fs::write(&f, "0 0 0 0 0 1 6\n1 0 0 0 1 7\n").unwrap();
        assert!(read_normal_txt(&f).unwrap_err().to_string().contains("x.txt:2: expected"));
    }
}
