//! Several labellings of one set as one: the restarts of a batch, or whole runs of a job under
//! other seeds (each with a prior of its own). Each labelling is matched into a reference
//! one's label space by the Hungarian matching of most agreeing points (the stitch's
//! matching), then voted per point, ties to the reference. The reference is chosen without
//! ground truth: the restarts' lowest loss, or the runs' medoid (the run that agrees most with
//! the others). Each labelling is matched to the reference alone, not to the others as the
//! stitch's batches are, so that one collapsed labelling cannot pull the others' matchings onto
//! its one label.
use crate::{PointVotes, StitchError, best_assignment};

/// Per labelling, per shape, a label in 0..k per point.
pub type Labelling = [Vec<i32>];

/// The map of `other`'s labels onto `reference`'s (`map[l]` is the reference label for
/// `other`'s label `l`) that makes the most points agree, and how many points then agree.
/// `index` names `other` in errors.
pub fn matching(
    reference: &Labelling,
    other: &Labelling,
    k: usize,
    index: usize,
) -> Result<(Vec<usize>, i64), StitchError> {
    check_alike(reference, other, k, index)?;
    let mut agree = vec![0i64; k * k];
    for (&a, &b) in other.iter().flatten().zip(reference.iter().flatten()) {
        // In range: checked above.
        agree[a as usize * k + b as usize] += 1;
    }
    let map = best_assignment(&agree, k)?;
    let agreeing = (0..k).map(|l| agree[l * k + map[l]]).sum();
    Ok((map, agreeing))
}

/// The labelling that agrees with the others on the most points, each matched to it: the
/// runs' consensus, chosen without ground truth. Ties go to the earliest. A pair's agreeing
/// points are the same whichever of the two is matched to the other (the best one-to-one map
/// and its transpose), so each pair is matched once.
pub fn medoid(labellings: &[&Labelling], k: usize) -> Result<usize, StitchError> {
    let mut totals = vec![0i64; labellings.len()];
    for (r, reference) in labellings.iter().enumerate() {
        for (o, other) in labellings.iter().enumerate().skip(r + 1) {
            let agreeing = matching(reference, other, k, o)?.1;
            totals[r] += agreeing;
            totals[o] += agreeing;
        }
    }
    Ok(totals.iter().enumerate().fold(0, |best, (r, &total)| if total > totals[best] { r } else { best }))
}

/// The vote of `labellings`, in the first one's label space: each matched to the first, then
/// per point the label most of them give it, ties to the first.
pub fn vote(labellings: &[&Labelling], k: usize) -> Result<Vec<Vec<i32>>, StitchError> {
    let Some(first) = labellings.first() else { return Ok(Vec::new()) };
    let mut votes = PointVotes::new(k, first.len());
    for (r, other) in labellings.iter().enumerate() {
        let map = if r == 0 {
            check_alike(first, other, k, 0)?;
            (0..k).collect()
        } else {
            matching(first, other, k, r)?.0
        };
        for (shape, labels) in other.iter().enumerate() {
            votes.add(shape, labels, &map)?;
        }
    }
    Ok(votes.winners())
}

/// `other` labels the shapes and points `reference` does, with labels in 0..k.
fn check_alike(reference: &Labelling, other: &Labelling, k: usize, index: usize) -> Result<(), StitchError> {
    let mismatch = |message: String| StitchError::Labelling { labelling: index, message };
    if other.len() != reference.len() {
        return Err(mismatch(format!("labels {} shapes, the first labels {}", other.len(), reference.len())));
    }
    for (shape, (a, b)) in other.iter().zip(reference).enumerate() {
        if a.len() != b.len() {
            return Err(mismatch(format!("labels {} points of shape {shape}, the first {}", a.len(), b.len())));
        }
        if let Some(&l) = a.iter().chain(b).find(|&&l| usize::try_from(l).map_or(true, |l| l >= k)) {
            return Err(mismatch(format!("has label {l} on shape {shape}, outside 0..{k}")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two shapes of four points.
    fn labelling(a: [i32; 4], b: [i32; 4]) -> Vec<Vec<i32>> {
        vec![a.to_vec(), b.to_vec()]
    }

    #[test]
    fn the_medoid_is_the_labelling_the_others_agree_with_and_leads_the_vote() {
        // Runs 0 and 2 find the same parts under other names; run 1 merges two of them.
        let run0 = labelling([0, 0, 1, 2], [0, 1, 1, 2]);
        let run1 = labelling([0, 0, 1, 1], [0, 1, 1, 1]);
        let run2 = labelling([2, 2, 0, 1], [2, 0, 0, 1]);
        let runs: Vec<&Labelling> = vec![&run1, &run0, &run2];
        let (map, agreeing) = matching(&run0, &run2, 3, 2).unwrap();
        assert_eq!((map, agreeing), (vec![1, 2, 0], 8));
        let m = medoid(&runs, 3).unwrap();
        assert_eq!(m, 1, "run 0 (second here) agrees with run 2 on every point");
        let ordered: Vec<&Labelling> = vec![runs[m], runs[0], runs[2]];
        assert_eq!(vote(&ordered, 3).unwrap(), run0);
        // With the merging run as the reference, the two that agree outvote it.
        assert_eq!(vote(&[&run1, &run0, &run2], 3).unwrap(), run0);
    }

    #[test]
    fn labellings_of_other_shapes_or_points_or_labels_are_refused_by_index() {
        let a = labelling([0, 0, 1, 1], [0, 1, 1, 1]);
        let fewer = vec![vec![0, 0, 1, 1]];
        let shorter = vec![vec![0, 0, 1, 1], vec![0, 1, 1]];
        let outside = labelling([0, 0, 1, 3], [0, 1, 1, 1]);
        for (bad, expected) in [
            (&fewer, "labelling 1: labels 1 shapes, the first labels 2"),
            (&shorter, "labelling 1: labels 3 points of shape 1, the first 4"),
            (&outside, "labelling 1: has label 3 on shape 0, outside 0..2"),
        ] {
            let err = vote(&[&a, bad], 2).unwrap_err().to_string();
            assert_eq!(err, expected);
        }
        assert!(medoid(&[&a, &outside], 2).is_err());
    }
}
