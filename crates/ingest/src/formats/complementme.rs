//! ComplementMe component collections, as `mhsung/complement-me` ships them per synset:
//!
//! ```text
//! component_all_centered_point_clouds.npy   C × P × 3, each component centred at its bbox centre
//! component_all_positions.npy               C × 4: centre xyz, area
//! component_all_component_labels.txt        CSV, one row per component, with columns md5, idx
//! ```
//!
//! A whole shape is its components' points moved back to their centres and resampled in
//! proportion to area; each point's label is its component's `idx`.
use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use coseg_geometry::PointCloud;

use crate::IngestError;
use crate::formats::write_atomically;

pub const POINT_CLOUDS: &str = "component_all_centered_point_clouds.npy";
pub const POSITIONS: &str = "component_all_positions.npy";
pub const LABELS: &str = "component_all_component_labels.txt";

/// One synset's components, loaded once and shared by the shapes that use them.
#[derive(Debug)]
pub struct ComplementMe {
    pub dir: PathBuf,
    points: Vec<f32>,
    points_per_component: usize,
    positions: Vec<[f32; 4]>,
    /// md5 → (component idx, row), sorted by idx.
    shapes: BTreeMap<String, Vec<(i32, usize)>>,
}

fn read_npy_f32(file: &Path) -> Result<(Vec<u64>, Vec<f32>), IngestError> {
    let open = || -> Result<npyz::NpyFile<BufReader<std::fs::File>>, IngestError> {
        let f = std::fs::File::open(file).map_err(|e| IngestError::io(file, e))?;
        npyz::NpyFile::new(BufReader::new(f)).map_err(|e| IngestError::parse(file, None, format!("invalid .npy: {e}")))
    };
    let npy = open()?;
    let shape = npy.shape().to_vec();
    let data = match npy.into_vec::<f32>() {
        Ok(v) => v,
        Err(_) => open()?
            .into_vec::<f64>()
            .map_err(|e| IngestError::parse(file, None, format!("expected float32 or float64 data: {e}")))?
            .into_iter()
            .map(|x| x as f32)
            .collect(),
    };
    let expected: u64 = shape.iter().product();
    if data.len() as u64 != expected {
        return Err(IngestError::parse(
            file,
            None,
            format!("holds {} values, its shape {shape:?} needs {expected}", data.len()),
        ));
    }
    if let Some(i) = data.iter().position(|x| !x.is_finite()) {
        return Err(IngestError::parse(file, None, format!("value {i} is not finite")));
    }
    Ok((shape, data))
}

impl ComplementMe {
    pub fn open(dir: &Path) -> Result<Self, IngestError> {
        let clouds_file = dir.join(POINT_CLOUDS);
        let (shape, points) = read_npy_f32(&clouds_file)?;
        if shape.len() != 3 || shape[2] != 3 || shape[1] == 0 {
            return Err(IngestError::parse(&clouds_file, None, format!("expected shape C × P × 3, found {shape:?}")));
        }
        let components = shape[0] as usize;
        let positions_file = dir.join(POSITIONS);
        let (pshape, pdata) = read_npy_f32(&positions_file)?;
        if pshape != [components as u64, 4] {
            return Err(IngestError::parse(
                &positions_file,
                None,
                format!("expected shape [{components}, 4], found {pshape:?}"),
            ));
        }
        let positions = pdata.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        let labels_file = dir.join(LABELS);
        let mut reader =
            csv::Reader::from_path(&labels_file).map_err(|e| IngestError::parse(&labels_file, None, e.to_string()))?;
        let headers = reader.headers().map_err(|e| IngestError::parse(&labels_file, Some(1), e.to_string()))?.clone();
        let column = |name: &str| {
            headers
                .iter()
                .position(|h| h.trim() == name)
                .ok_or_else(|| IngestError::parse(&labels_file, Some(1), format!("no '{name}' column")))
        };
        let (md5_col, idx_col) = (column("md5")?, column("idx")?);
        let mut shapes: BTreeMap<String, Vec<(i32, usize)>> = BTreeMap::new();
        let mut rows = 0;
        for (row, record) in reader.records().enumerate() {
            let line = row + 2;
            let record = record.map_err(|e| IngestError::parse(&labels_file, Some(line), e.to_string()))?;
            let md5 = record.get(md5_col).unwrap_or("").trim().to_string();
            let idx_text = record.get(idx_col).unwrap_or("").trim();
            let idx: i32 = idx_text.parse().map_err(|_| {
                IngestError::parse(&labels_file, Some(line), format!("idx '{idx_text}' is not an integer"))
            })?;
            if md5.is_empty() {
                return Err(IngestError::parse(&labels_file, Some(line), "empty md5"));
            }
            shapes.entry(md5).or_default().push((idx, row));
            rows += 1;
        }
        if rows != components {
            return Err(IngestError::parse(
                &labels_file,
                None,
                format!("has {rows} components, {POINT_CLOUDS} has {components}"),
            ));
        }
        for parts in shapes.values_mut() {
            parts.sort();
        }
        Ok(Self { dir: dir.to_path_buf(), points, points_per_component: shape[1] as usize, positions, shapes })
    }

    /// The synset's files, which every one of its shapes is read from.
    pub fn files(&self) -> Vec<PathBuf> {
        [POINT_CLOUDS, POSITIONS, LABELS].iter().map(|name| self.dir.join(name)).collect()
    }

    pub fn shape_ids(&self) -> impl Iterator<Item = &str> {
        self.shapes.keys().map(String::as_str)
    }

    /// The shape as about `target` points, each component contributing in proportion to
    /// its area (at least one point), and the component idx of every point.
    pub fn shape_cloud(&self, md5: &str, target: usize) -> Result<(PointCloud, Vec<i32>), IngestError> {
        let labels_file = self.dir.join(LABELS);
        let parts = self
            .shapes
            .get(md5)
            .ok_or_else(|| IngestError::parse(&labels_file, None, format!("no components for shape {md5}")))?;
        let areas: Vec<f64> = parts.iter().map(|&(_, row)| f64::from(self.positions[row][3].max(0.0))).collect();
        let total: f64 = areas.iter().sum();
        let p = self.points_per_component;
        let mut points = Vec::with_capacity(target + parts.len());
        let mut labels = Vec::with_capacity(target + parts.len());
        for (&(idx, row), area) in parts.iter().zip(&areas) {
            let share = if total > 0.0 { area / total } else { 1.0 / parts.len() as f64 };
            let count = ((share * target as f64).round() as usize).max(1);
            let centre = &self.positions[row];
            for j in 0..count {
                // Evenly strided; repeats points when a component needs more than it has.
                let k = j * p / count;
                let base = (row * p + k) * 3;
                points.push([0, 1, 2].map(|c| self.points[base + c] + centre[c]));
                labels.push(idx);
            }
        }
        let cloud =
            PointCloud::new(points, None).map_err(|e| IngestError::geometry(&self.dir.join(POINT_CLOUDS), e))?;
        Ok((cloud, labels))
    }
}

/// One component for `write_complementme`: points in shape coordinates and its area.
#[derive(Debug, Clone)]
pub struct ComponentInput {
    pub md5: String,
    pub idx: i32,
    pub points: Vec<[f32; 3]>,
    pub area: f32,
}

/// Writes components in ComplementMe's layout. Every component must have the same number
/// of points (the format is one dense array).
pub fn write_complementme(dir: &Path, components: &[ComponentInput]) -> Result<(), IngestError> {
    std::fs::create_dir_all(dir).map_err(|e| IngestError::io(dir, e))?;
    let p = components.first().map(|c| c.points.len()).unwrap_or(0);
    if components.iter().any(|c| c.points.len() != p) || p == 0 {
        return Err(IngestError::layout(dir, "every component needs the same, non-zero number of points"));
    }
    let mut clouds = Vec::with_capacity(components.len() * p * 3);
    let mut positions = Vec::with_capacity(components.len() * 4);
    for c in components {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for q in &c.points {
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        for q in &c.points {
            clouds.extend((0..3).map(|k| q[k] - centre[k]));
        }
        positions.extend_from_slice(&[centre[0], centre[1], centre[2], c.area]);
    }
    write_npy(&dir.join(POINT_CLOUDS), &[components.len() as u64, p as u64, 3], &clouds)?;
    write_npy(&dir.join(POSITIONS), &[components.len() as u64, 4], &positions)?;
    let mut csv = String::from("md5,idx\n");
    for c in components {
        csv.push_str(&format!("{},{}\n", c.md5, c.idx));
    }
    write_atomically(&dir.join(LABELS), csv.as_bytes())?;
    let mut md5s: Vec<&str> = components.iter().map(|c| c.md5.as_str()).collect();
    md5s.dedup();
    write_atomically(&dir.join("component_all_md5s.txt"), (md5s.join("\n") + "\n").as_bytes())
}

fn write_npy(file: &Path, shape: &[u64], data: &[f32]) -> Result<(), IngestError> {
    use npyz::WriterBuilder;
    let mut bytes = Vec::new();
    {
        let mut writer = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut bytes)
            .begin_nd()
            .map_err(|e| IngestError::io(file, e))?;
        writer.extend(data.iter().copied()).map_err(|e| IngestError::io(file, e))?;
        writer.finish().map_err(|e| IngestError::io(file, e))?;
    }
    write_atomically(file, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_then_read_recovers_components_and_positions() {
        let dir = tempfile::tempdir().unwrap();
        let square =
            |x: f32| (0..16).map(|i| [x + (i % 4) as f32 * 0.1, (i / 4) as f32 * 0.1, 0.0]).collect::<Vec<_>>();
        let components = vec![
            ComponentInput { md5: "aaa".into(), idx: 0, points: square(0.0), area: 1.0 },
            ComponentInput { md5: "aaa".into(), idx: 1, points: square(5.0), area: 3.0 },
            ComponentInput { md5: "bbb".into(), idx: 0, points: square(1.0), area: 1.0 },
        ];
        write_complementme(dir.path(), &components).unwrap();
        let data = ComplementMe::open(dir.path()).unwrap();
        assert_eq!(data.shape_ids().collect::<Vec<_>>(), vec!["aaa", "bbb"]);
        let (cloud, labels) = data.shape_cloud("aaa", 100).unwrap();
        assert_eq!(labels.iter().filter(|&&l| l == 1).count(), 75);
        // Points are back at their original place: component 1 lies at x >= 5.
        for (p, l) in cloud.points.iter().zip(&labels) {
            assert_eq!(*l == 1, p[0] >= 4.99, "{p:?} {l}");
        }
    }

    #[test]
    fn mismatched_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let pts = vec![[0.0f32; 3]; 4];
        write_complementme(dir.path(), &[ComponentInput { md5: "a".into(), idx: 0, points: pts, area: 1.0 }]).unwrap();
        std::fs::write(dir.path().join(LABELS), "md5,idx\na,0\na,1\n").unwrap();
        let err = ComplementMe::open(dir.path()).unwrap_err().to_string();
        assert!(err.contains(LABELS) && err.contains("has 2 components"), "{err}");
        std::fs::write(dir.path().join(POINT_CLOUDS), b"garbage").unwrap();
        assert!(ComplementMe::open(dir.path()).unwrap_err().to_string().contains(POINT_CLOUDS));
    }
}
