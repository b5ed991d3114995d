//! Whether a co-segmentation collapsed: one label over nearly every point, or most shapes in
//! a single part. No ground truth needed, so every job checks it, and a collapsed category
//! is reported as a warning with the shapes concerned instead of as a quiet low score.
use serde::{Deserialize, Serialize};

/// A label covering at least this share of all points is a collapse into one part (the
/// demo's chairs before this check: one label on 14 of 16 shapes, 1 − RI 0.66; the demo's
/// collapses measured since held 93–99.6% of the points). Not 0.8, as it was: a category
/// with one large part reaches that with its own ground truth (the Labeled PSB tables' tops
/// hold 81.9% of their sampled points, the job's labels, better than people's, 81.6%; the
/// demo's tables' tops 70–71%, the MeshCNN vases' bodies 75%), and a warning that calls the
/// truth collapsed says nothing.
pub const COLLAPSE_SHARE: f64 = 0.9;
/// More than this share of shapes with a single part is flagged.
pub const SINGLE_PART_SHARE: f64 = 0.25;

/// Part counts of one category's labels, and the warnings they call for.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PartCounts {
    /// Mean number of distinct labels per shape.
    pub parts_per_shape: f64,
    /// Share of all points under the most used label.
    pub largest_label_share: f64,
    /// Shapes whose points all carry one label.
    pub single_part_shapes: Vec<String>,
    /// What a user must know before trusting the labels; empty when nothing is wrong.
    pub warnings: Vec<String>,
}

/// Part counts of `shapes` (id and point labels of each).
pub fn part_counts<'a>(shapes: impl IntoIterator<Item = (&'a str, &'a [i32])>) -> PartCounts {
    let mut totals: std::collections::BTreeMap<i32, usize> = Default::default();
    let mut parts = 0usize;
    let mut count = 0usize;
    let mut single = Vec::new();
    for (id, labels) in shapes {
        let mut used: Vec<i32> = labels.to_vec();
        used.sort_unstable();
        used.dedup();
        for &l in labels {
            *totals.entry(l).or_default() += 1;
        }
        if used.len() == 1 {
            single.push(id.to_string());
        }
        parts += used.len();
        count += 1;
    }
    let points: usize = totals.values().sum();
    let (largest, largest_points) =
        totals.iter().max_by_key(|(l, n)| (**n, std::cmp::Reverse(**l))).map_or((0, 0), |(l, n)| (*l, *n));
    let share = if points == 0 { 0.0 } else { largest_points as f64 / points as f64 };
    let mut warnings = Vec::new();
    if points > 0 && share >= COLLAPSE_SHARE {
        warnings.push(format!(
            "COLLAPSED: label {largest} covers {:.1}% of all points ({} labels used): the shapes were not split into parts",
            100.0 * share,
            totals.len()
        ));
    }
    if count > 0 && single.len() as f64 > SINGLE_PART_SHARE * count as f64 {
        let listed: Vec<&str> = single.iter().take(12).map(String::as_str).collect();
        let more = if single.len() > listed.len() {
            format!(" and {} more", single.len() - listed.len())
        } else {
            String::new()
        };
        warnings.push(format!("{} of {count} shapes got a single part: {}{more}", single.len(), listed.join(", ")));
    }
    PartCounts {
        parts_per_shape: if count == 0 { 0.0 } else { parts as f64 / count as f64 },
        largest_label_share: share,
        single_part_shapes: single,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_collapsed_category_is_named_with_its_shapes() {
        let one = [0; 10];
        let two = [0, 0, 0, 0, 0, 0, 0, 0, 1, 1];
        let counts = part_counts([("a", &one[..]), ("b", &one[..]), ("c", &two[..])]);
        assert!((counts.parts_per_shape - 4.0 / 3.0).abs() < 1e-12);
        assert!((counts.largest_label_share - 28.0 / 30.0).abs() < 1e-12);
        assert_eq!(counts.single_part_shapes, vec!["a", "b"]);
        assert_eq!(counts.warnings.len(), 2, "{:?}", counts.warnings);
        assert!(counts.warnings[0].starts_with("COLLAPSED: label 0 covers 93.3%"), "{}", counts.warnings[0]);
        assert!(counts.warnings[1].contains("2 of 3 shapes got a single part: a, b"), "{}", counts.warnings[1]);
        // One large part and a small one on every shape (a table's top and legs, as the
        // Labeled PSB tables' truth: 82% and 18%): split, so nothing to say.
        let table = [0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1];
        let tables = part_counts([("a", &table[..]), ("b", &table[..])]);
        assert!(tables.largest_label_share > 0.8 && tables.warnings.is_empty(), "{:?}", tables.warnings);
        // Balanced parts on every shape: nothing to say.
        let split = [0, 0, 1, 1, 2, 2];
        let fine = part_counts([("a", &split[..]), ("b", &split[..])]);
        assert!(fine.warnings.is_empty() && fine.single_part_shapes.is_empty());
        assert_eq!(fine.parts_per_shape, 3.0);
    }
}
