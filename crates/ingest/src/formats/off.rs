//! OFF meshes (Princeton/COSEG style), read robustly: `#` comments, blank lines, counts on
//! the header line or the next, `COFF`/`NOFF`-style headers, polygons of any size (fan
//! triangulated, original face ids kept), and extra colour columns after vertices or faces.
use std::path::Path;

use coseg_geometry::TriangleMesh;

use crate::IngestError;
use crate::formats::write_atomically;
use crate::text::{content_lines, number, point3, read_text};

pub fn read_off(file: &Path) -> Result<TriangleMesh, IngestError> {
    parse_off(file, &read_text(file)?)
}

pub fn parse_off(file: &Path, text: &str) -> Result<TriangleMesh, IngestError> {
    let mut lines = content_lines(text);
    let (header_line, header) =
        lines.next().ok_or_else(|| IngestError::parse(file, None, "empty file: no OFF header"))?;
    let mut tokens = header.split_whitespace();
    let magic = tokens.next().unwrap_or("");
    if !magic.ends_with("OFF") {
        return Err(IngestError::parse(file, Some(header_line), format!("expected an OFF header, found '{magic}'")));
    }
    // Counts follow on the header line ("OFF 8 6 0") or on the next content line.
    let rest: Vec<&str> = tokens.collect();
    let (count_line, counts): (usize, Vec<&str>) = if rest.is_empty() {
        let (l, text) = lines
            .next()
            .ok_or_else(|| IngestError::parse(file, Some(header_line), "file ends before the vertex/face counts"))?;
        (l, text.split_whitespace().collect())
    } else {
        (header_line, rest)
    };
    if counts.len() < 2 {
        return Err(IngestError::parse(file, Some(count_line), "expected 'vertices faces [edges]' counts"));
    }
    let vertex_count: usize = number(file, count_line, counts[0], "a vertex count")?;
    let face_count: usize = number(file, count_line, counts[1], "a face count")?;
    // Never trust a count for an allocation larger than the file can hold.
    let mut vertices = Vec::with_capacity(vertex_count.min(text.len() / 6 + 1));
    let mut last_line = count_line;
    for i in 0..vertex_count {
        let (l, line) = lines.next().ok_or_else(|| {
            IngestError::parse(file, Some(last_line), format!("file ends after {i} of {vertex_count} vertices"))
        })?;
        vertices.push(point3(file, l, line.split_whitespace())?);
        last_line = l;
    }
    let mut faces = Vec::with_capacity(face_count.min(text.len() / 6 + 1));
    for i in 0..face_count {
        let (l, line) = lines.next().ok_or_else(|| {
            IngestError::parse(file, Some(last_line), format!("file ends after {i} of {face_count} faces"))
        })?;
        let mut tokens = line.split_whitespace();
        let corners: usize = number(file, l, tokens.next().unwrap_or(""), "a face's corner count")?;
        if corners < 3 {
            return Err(IngestError::parse(
                file,
                Some(l),
                format!("a face needs at least 3 corners, this one has {corners}"),
            ));
        }
        let mut face = Vec::with_capacity(corners.min(64));
        for k in 0..corners {
            let token = tokens
                .next()
                .ok_or_else(|| IngestError::parse(file, Some(l), format!("face lists {k} of its {corners} corners")))?;
            let index: u32 = number(file, l, token, "a vertex index")?;
            if index as usize >= vertex_count {
                return Err(IngestError::parse(
                    file,
                    Some(l),
                    format!("vertex index {index} out of range (the mesh has {vertex_count} vertices)"),
                ));
            }
            face.push(index);
        }
        faces.push(face);
        last_line = l;
    }
    TriangleMesh::from_polygons(vertices, &faces).map_err(|e| IngestError::geometry(file, e))
}

/// Writes an OFF mesh (used by `coseg synth`).
pub fn write_off(file: &Path, vertices: &[[f32; 3]], faces: &[Vec<u32>]) -> Result<(), IngestError> {
    let mut out = String::with_capacity(32 * (vertices.len() + faces.len()) + 32);
    out.push_str(&format!("OFF\n{} {} 0\n", vertices.len(), faces.len()));
    for v in vertices {
        out.push_str(&format!("{} {} {}\n", v[0], v[1], v[2]));
    }
    for f in faces {
        out.push_str(&f.len().to_string());
        for i in f {
            out.push_str(&format!(" {i}"));
        }
        out.push('\n');
    }
    write_atomically(file, out.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<TriangleMesh, IngestError> {
        parse_off(Path::new("t.off"), text)
    }

    #[test]
    fn counts_on_header_line_comments_quads_and_colours() {
        let mesh = parse(
            "# a comment\nOFF 5 2 0\n\n0 0 0\n1 0 0 # trailing comment\n1 1 0\n0 1 0 255 0 0\n0.5 2 0\n4 0 1 2 3 255 0 0\n3 3 2 4\n",
        )
        .unwrap();
        assert_eq!(mesh.face_count(), 2);
        assert_eq!(mesh.triangles().len(), 3);
        assert_eq!(mesh.triangle_face(), &[0, 0, 1]);
    }

    #[test]
    fn errors_name_file_and_line() {
        let cases = [
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n", "t.off:4: file ends after 2 of 3 vertices"),
            ("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", "t.off:4: coordinate 'nan' is not finite"),
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "t.off:6: vertex index 3 out of range"),
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n", "t.off:6: face lists 2 of its 3 corners"),
            ("PLY\n", "t.off:1: expected an OFF header"),
            ("OFF\n3 x\n", "t.off:2: expected a face count"),
            ("", "t.off: empty file"),
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 inf 0\n3 0 1 2\n", "t.off:5: coordinate 'inf' is not finite"),
        ];
        for (text, expected) in cases {
            let err = parse(text).unwrap_err().to_string();
            assert!(err.starts_with(expected), "{err:?} should start with {expected:?}");
        }
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("m.off");
        let vertices = vec![[0.0, 0.0, 0.0], [1.5, 0.0, 0.0], [0.0, 1.0, 0.25]];
        write_off(&file, &vertices, &[vec![0, 1, 2]]).unwrap();
        let mesh = read_off(&file).unwrap();
        assert_eq!(mesh.vertices(), &vertices[..]);
    }
}
