//! How far apart people are: for a benchmark with several human segmentations per mesh (PSB),
//! `1 − RI` between every pair of one mesh's segmentations, averaged per mesh, then over the
//! category's meshes. Computed on what the people labelled (mesh faces), not on sampled
//! points, as the benchmark does.
use std::collections::BTreeMap;

use coseg_store::{Dataset, SegmentationKind};
use serde::Serialize;

use crate::{EvalError, rand_index};

/// One mesh's mean pairwise `1 − RI` between its human segmentations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshAgreement {
    pub shape_id: String,
    pub ri_error: f64,
    pub faces: usize,
    pub segmentations: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HumanCategory {
    /// Mean over meshes of the mean pairwise `1 − RI`.
    pub ri_error: f64,
    /// Meshes with at least two human segmentations (the others have no pair).
    pub meshes: usize,
    pub pairs: usize,
    pub per_mesh: Vec<MeshAgreement>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HumanAgreement {
    pub categories: BTreeMap<String, HumanCategory>,
}

/// Pairwise human disagreement per category of `data` (categories without two human
/// segmentations of one mesh are left out; none at all is an error).
pub fn human_agreement(data: &Dataset) -> Result<HumanAgreement, EvalError> {
    let mut categories = BTreeMap::new();
    for category in data.categories() {
        let name = data.category(&category)?.name.clone();
        let mut by_mesh: BTreeMap<String, Vec<Vec<i32>>> = BTreeMap::new();
        for s in data.read_segmentations(&category)? {
            if s.kind == SegmentationKind::Human {
                by_mesh.entry(s.shape_id).or_default().push(s.element_labels.unwrap_or(s.point_labels));
            }
        }
        let mut per_mesh = Vec::new();
        let mut pairs = 0;
        for (mesh, segs) in &by_mesh {
            let mut sum = 0.0;
            let mut count = 0;
            for (i, a) in segs.iter().enumerate() {
                for b in &segs[i + 1..] {
                    if a.len() != b.len() {
                        return Err(EvalError::HumanLength {
                            category: name.clone(),
                            shape: mesh.clone(),
                            a: a.len(),
                            b: b.len(),
                        });
                    }
                    sum += 1.0 - rand_index(a, b)?;
                    count += 1;
                }
            }
            if count > 0 {
                pairs += count;
                per_mesh.push(MeshAgreement {
                    shape_id: mesh.clone(),
                    ri_error: sum / count as f64,
                    faces: segs[0].len(),
                    segmentations: segs.len(),
                });
            }
        }
        if per_mesh.is_empty() {
            continue;
        }
        let ri_error = per_mesh.iter().map(|m| m.ri_error).sum::<f64>() / per_mesh.len() as f64;
        categories.insert(name, HumanCategory { ri_error, meshes: per_mesh.len(), pairs, per_mesh });
    }
    if categories.is_empty() {
        return Err(EvalError::NoSegmentations {
            data: data.location().url().to_string(),
            category: "any".into(),
            kind: format!("{} (two per mesh)", SegmentationKind::Human.as_str()),
        });
    }
    Ok(HumanAgreement { categories })
}

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_store::{DatasetWriter, Location, Manifest, SegmentationRecord, ShapeRecord};

    fn human(shape: &str, id: &str, faces: Vec<i32>) -> SegmentationRecord {
        SegmentationRecord {
            category: "Chair".into(),
            shape_id: shape.into(),
            segmentation_id: id.into(),
            kind: SegmentationKind::Human,
            point_labels: vec![0, 0],
            element_labels: Some(faces),
            label_names: None,
            provenance: None,
        }
    }

    #[test]
    fn pairs_are_averaged_per_mesh_then_per_category_on_faces() {
        let at = Location::parse("memory://humans/a").unwrap();
        let mut w = DatasetWriter::create(&at).unwrap();
        for shape in ["1", "2", "3"] {
            w.add_shape(ShapeRecord::example("Chair", shape)).unwrap();
        }
        // Mesh 1: three people; pairs (a,b) agree, (a,c) and (b,c) split 4 faces 2+2 vs 4.
        w.add_segmentation(human("1", "h0", vec![0, 0, 0, 0])).unwrap();
        w.add_segmentation(human("1", "h1", vec![5, 5, 5, 5])).unwrap();
        w.add_segmentation(human("1", "h2", vec![0, 0, 1, 1])).unwrap();
        // Mesh 2: two people who agree up to names. Mesh 3: one person, no pair.
        w.add_segmentation(human("2", "h0", vec![0, 1, 1])).unwrap();
        w.add_segmentation(human("2", "h1", vec![1, 0, 0])).unwrap();
        w.add_segmentation(human("3", "h0", vec![0, 1])).unwrap();
        w.commit(Manifest::default()).unwrap();
        let report = human_agreement(&Dataset::open(&at).unwrap()).unwrap();
        let chair = &report.categories["Chair"];
        // Mesh 1: (0 + 4/6 + 4/6) / 3; mesh 2: 0; category: the mean of the two meshes.
        let mesh1 = (2.0 * 4.0 / 6.0) / 3.0;
        assert!((chair.per_mesh[0].ri_error - mesh1).abs() < 1e-12);
        assert!((chair.ri_error - mesh1 / 2.0).abs() < 1e-12);
        assert_eq!((chair.meshes, chair.pairs), (2, 4));
    }

    #[test]
    fn no_pairs_and_unequal_face_counts_are_errors() {
        let at = Location::parse("memory://humans/b").unwrap();
        let mut w = DatasetWriter::create(&at).unwrap();
        w.add_shape(ShapeRecord::example("Chair", "1")).unwrap();
        w.add_segmentation(human("1", "h0", vec![0, 1])).unwrap();
        w.commit(Manifest::default()).unwrap();
        assert!(matches!(human_agreement(&Dataset::open(&at).unwrap()), Err(EvalError::NoSegmentations { .. })));
        let mut w = DatasetWriter::create(&at).unwrap();
        w.add_shape(ShapeRecord::example("Chair", "1")).unwrap();
        w.add_segmentation(human("1", "h0", vec![0, 1])).unwrap();
        w.add_segmentation(human("1", "h1", vec![0, 1, 1])).unwrap();
        w.commit(Manifest::default()).unwrap();
        let err = human_agreement(&Dataset::open(&at).unwrap()).unwrap_err().to_string();
        assert_eq!(err, "shape '1' (Chair): two human segmentations label 2 and 3 elements");
    }
}
