//! Label-free over-segmentations of a mesh: regions bounded by its valleys, the way people
//! cut shapes into parts where the surface folds inwards (the minima rule), at several
//! granularities. They stand in for ComplementMe's components or PSB's human segmentations
//! as a part prior's training data where a category has meshes but no person's cuts.
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use crate::{DisjointSets, FaceAdjacency, TriangleMesh};

/// The separation of two regions that meet over flat surface, so that among flat
/// boundaries the smaller region still merges first.
const FLAT_SEPARATION: f64 = 0.01;

/// The mesh's faces merged into regions, greedily, cheapest merge first, and the labelling
/// at each of `region_counts` regions (one per count, in the order given; labels are
/// `0..n`, numbered by each region's first face). A merge's cost is the mean valley along the
/// two regions' shared boundary (`1 − cos` of the dihedral angle where the faces fold
/// inwards, 0 at ridges) times the square root of the smaller region's share of the surface:
/// slivers merge first whatever separates them, large regions only across shallow valleys.
///
/// Ridges weighted a fifth of a valley gave cuts further from people's parts on the MeshCNN
/// COSEG chairs and vases (1 − RI against their labels, 4 regions: 0.231 against 0.179,
/// 0.273 against 0.210) and about the same on the aliens (0.288 against 0.297).
/// A mesh of more connected components than a count keeps one region per component.
pub fn oversegment(mesh: &TriangleMesh, adjacency: &FaceAdjacency, region_counts: &[usize]) -> Vec<Vec<u32>> {
    merge_regions(mesh, adjacency, region_counts, None).0
}

/// The regions [`oversegment`] has when its cheapest merge would first cost more than
/// `max_cost` (labels `0..n` by first face, as there): a scale set by how deep the valleys
/// are rather than by a count, so a mesh of many valley-bounded pieces (an alien's limbs)
/// keeps more regions than one of few (a vase). A cost is a mean `1 − cos` fold times the
/// square root of the smaller region's share of the surface.
pub fn oversegment_to_cost(mesh: &TriangleMesh, adjacency: &FaceAdjacency, max_cost: f64) -> Vec<u32> {
    merge_regions(mesh, adjacency, &[], Some(max_cost)).1.unwrap_or_default()
}

/// The merges of [`oversegment`], snapshotted at each of `region_counts` and, with
/// `max_cost`, before the first merge that costs more.
fn merge_regions(
    mesh: &TriangleMesh,
    adjacency: &FaceAdjacency,
    region_counts: &[usize],
    max_cost: Option<f64>,
) -> (Vec<Vec<u32>>, Option<Vec<u32>>) {
    let faces = mesh.face_count();
    let mut area = mesh.face_areas();
    let total_area: f64 = area.iter().sum::<f64>().max(f64::MIN_POSITIVE);
    // Per region: its neighbours' shared boundary length and fold-weighted length.
    let mut boundary: Vec<HashMap<u32, (f64, f64)>> = vec![HashMap::new(); faces];
    for (f, neighbors) in adjacency.neighbors.iter().enumerate() {
        for n in neighbors {
            if n.face as usize == f {
                continue;
            }
            // Only valleys separate: a ridge runs along a part's own edges (a seat's rim, a
            // leg's corners) as often as between parts.
            let weight = if n.concave { 1.0 - f64::from(n.dihedral).cos() } else { 0.0 };
            let length = f64::from(n.edge_length).max(1e-12);
            let entry = boundary[f].entry(n.face).or_insert((0.0, 0.0));
            entry.0 += length;
            entry.1 += length * weight;
        }
    }
    let cost = |a_area: f64, b_area: f64, (length, folded): (f64, f64)| -> f64 {
        (folded / length + FLAT_SEPARATION) * (a_area.min(b_area) / total_area).sqrt()
    };
    let mut regions_of = DisjointSets::new(faces);
    let mut version = vec![0u32; faces];
    let mut heap: BinaryHeap<Reverse<Candidate>> = BinaryHeap::new();
    for (a, neighbors) in boundary.iter().enumerate() {
        for (&b, &shared) in neighbors {
            if (a as u32) < b {
                let c = cost(area[a], area[b as usize], shared);
                heap.push(Reverse(Candidate { cost: c, a: a as u32, b, versions: [0, 0] }));
            }
        }
    }
    let mut wanted: Vec<(usize, usize)> = region_counts.iter().copied().enumerate().map(|(i, n)| (n, i)).collect();
    wanted.sort_unstable_by(|x, y| y.cmp(x));
    let mut out: Vec<Vec<u32>> = vec![Vec::new(); region_counts.len()];
    let mut regions = faces;
    let mut next = 0;
    let snapshot = |sets: &mut DisjointSets, regions: usize, next: &mut usize, out: &mut Vec<Vec<u32>>| {
        while *next < wanted.len() && wanted[*next].0 >= regions {
            out[wanted[*next].1] = sets.labels();
            *next += 1;
        }
    };
    snapshot(&mut regions_of, regions, &mut next, &mut out);
    let mut at_cost: Option<Vec<u32>> = None;
    while next < wanted.len() || (max_cost.is_some() && at_cost.is_none()) {
        let Some(Reverse(candidate)) = heap.pop() else { break };
        let (a, b) = (candidate.a as usize, candidate.b as usize);
        if !regions_of.is_root(a)
            || !regions_of.is_root(b)
            || version[a] != candidate.versions[0]
            || version[b] != candidate.versions[1]
        {
            continue;
        }
        if at_cost.is_none() && max_cost.is_some_and(|max| candidate.cost > max) {
            at_cost = Some(regions_of.labels());
            if next == wanted.len() {
                break;
            }
        }
        // Merge the region of fewer neighbours into the other: each merge then costs the
        // smaller map.
        let (keep, gone) = if boundary[a].len() >= boundary[b].len() { (a, b) } else { (b, a) };
        regions_of.join_into(keep, gone);
        area[keep] += area[gone];
        version[keep] += 1;
        let moved = std::mem::take(&mut boundary[gone]);
        boundary[keep].remove(&(gone as u32));
        for (n, (length, folded)) in moved {
            if n as usize == keep {
                continue;
            }
            let shared = boundary[n as usize].remove(&(gone as u32)).unwrap_or((length, folded));
            let entry = boundary[keep].entry(n).or_insert((0.0, 0.0));
            entry.0 += shared.0;
            entry.1 += shared.1;
            let merged = *entry;
            boundary[n as usize].insert(keep as u32, merged);
        }
        for (&n, &shared) in &boundary[keep] {
            let n = n as usize;
            let c = cost(area[keep], area[n], shared);
            let (x, y) = if keep < n { (keep, n) } else { (n, keep) };
            heap.push(Reverse(Candidate { cost: c, a: x as u32, b: y as u32, versions: [version[x], version[y]] }));
        }
        regions -= 1;
        snapshot(&mut regions_of, regions, &mut next, &mut out);
    }
    // Counts below the number of connected components: one region per component.
    let finest = regions_of.labels();
    for labels in &mut out {
        if labels.is_empty() {
            labels.clone_from(&finest);
        }
    }
    let at_cost = max_cost.map(|_| at_cost.unwrap_or_else(|| finest.clone()));
    (out, at_cost)
}

/// The least fold, in radians, that counts as a valley when a piece is asked whether it has
/// one: coplanar triangles of one flat side fold by rounding error alone.
const VALLEY_TOLERANCE: f32 = 1e-3;

/// `regions` (one per face, as [`oversegment`] gives them) with every connected piece of
/// the mesh that has no valley anywhere made one region: by the minima rule a part boundary
/// runs along a valley, so a convex piece (a box, a cylinder) is one part's or none, whatever
/// the count asked of [`oversegment`]. A mesh of fewer faces than the count (the demo's
/// boxes: 44 faces against 64 regions) is otherwise left one region per face. Each such
/// piece takes the region of its first face.
pub fn whole_valley_free_pieces(adjacency: &FaceAdjacency, regions: &[u32]) -> Vec<u32> {
    let faces = regions.len().min(adjacency.neighbors.len());
    let mut pieces = DisjointSets::new(faces);
    let mut has_valley = vec![false; faces];
    for (f, neighbors) in adjacency.neighbors.iter().enumerate().take(faces) {
        for n in neighbors.iter().filter(|n| (n.face as usize) < faces) {
            pieces.join(f, n.face as usize);
            has_valley[f] |= n.concave && n.dihedral > VALLEY_TOLERANCE;
        }
    }
    let piece = pieces.labels();
    let mut valley_in = vec![false; faces];
    let mut first_region: Vec<Option<u32>> = vec![None; faces];
    for f in 0..faces {
        let p = piece[f] as usize;
        valley_in[p] |= has_valley[f];
        first_region[p].get_or_insert(regions[f]);
    }
    regions
        .iter()
        .enumerate()
        .map(|(f, &region)| {
            let p = piece.get(f).map(|&p| p as usize);
            match p {
                Some(p) if !valley_in[p] => first_region[p].unwrap_or(region),
                _ => region,
            }
        })
        .collect()
}

/// Each point's label replaced by the majority label of the points of its region (`regions`,
/// one id per point, e.g. its face's region from [`oversegment`]): a label that stops inside
/// a region instead of at one of its valleys, such as a chair's leg cut across halfway, moves
/// to the valley. A tie goes to the smaller label.
///
/// # Errors
/// A different number of labels and regions.
pub fn majority_per_region(labels: &[i32], regions: &[u32]) -> Result<Vec<i32>, String> {
    if labels.len() != regions.len() {
        return Err(format!("{} labels for {} points", labels.len(), regions.len()));
    }
    let winner = majorities(regions.iter().copied().zip(labels.iter().copied()));
    Ok(regions.iter().zip(labels).map(|(r, &label)| winner.get(r).copied().unwrap_or(label)).collect())
}

/// Per region, the label most of the `(region, label)` pairs give it, a tie the smaller.
fn majorities(votes: impl Iterator<Item = (u32, i32)>) -> HashMap<u32, i32> {
    let mut counts: HashMap<u32, HashMap<i32, usize>> = HashMap::new();
    for (region, label) in votes {
        *counts.entry(region).or_default().entry(label).or_default() += 1;
    }
    counts
        .into_iter()
        .filter_map(|(region, counts)| {
            counts.into_iter().max_by_key(|&(label, n)| (n, Reverse(label))).map(|(label, _)| (region, label))
        })
        .collect()
}

/// Each disputed point's label (`disputed`, one flag per point) replaced by the majority
/// label of its region's undisputed points, a tie the smaller label; a region of disputed
/// points alone keeps its labels, and so does every undisputed point. Where several
/// labellings disagree (a vote's runs), the points they agree on say which part a
/// valley-bounded region is, and the rest follow them instead of splitting the region.
///
/// # Errors
/// A different number of labels, regions and flags.
pub fn settle_disputed(labels: &[i32], regions: &[u32], disputed: &[bool]) -> Result<Vec<i32>, String> {
    if labels.len() != regions.len() || labels.len() != disputed.len() {
        return Err(format!("{} labels for {} points and {} flags", labels.len(), regions.len(), disputed.len()));
    }
    let undisputed = regions.iter().zip(labels).zip(disputed).filter(|(_, d)| !**d);
    let winner = majorities(undisputed.map(|((&region, &label), _)| (region, label)));
    Ok(labels
        .iter()
        .zip(regions)
        .zip(disputed)
        .map(|((&label, region), &d)| if d { winner.get(region).copied().unwrap_or(label) } else { label })
        .collect())
}

/// A candidate merge of regions `a < b`, valid while both keep the versions it was made at.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    cost: f64,
    a: u32,
    b: u32,
    versions: [u32; 2],
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    /// Cheapest first; ties by the regions' indices, so the merge order is reproducible.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.cost.total_cmp(&other.cost).then(self.a.cmp(&other.a)).then(self.b.cmp(&other.b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Point3;

    /// An axis-aligned box as 12 triangles (2 per side), outward normals, from `lo` to `hi`.
    fn cuboid(lo: Point3, hi: Point3) -> (Vec<Point3>, Vec<Vec<u32>>) {
        let v: Vec<Point3> = (0..8)
            .map(|i| {
                [
                    if i & 1 == 0 { lo[0] } else { hi[0] },
                    if i & 2 == 0 { lo[1] } else { hi[1] },
                    if i & 4 == 0 { lo[2] } else { hi[2] },
                ]
            })
            .collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let faces = quads.iter().flat_map(|q| [vec![q[0], q[1], q[2]], vec![q[0], q[2], q[3]]]).collect();
        (v, faces)
    }

    #[test]
    fn a_piece_without_a_valley_is_one_region_whatever_the_count() {
        // A box (convex: ridges only) beside an L of two quads folding inwards (a valley).
        let (mut v, mut faces) = cuboid([0.0; 3], [1.0; 3]);
        let base = v.len() as u32;
        v.extend([
            [3.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
            [4.0, 1.0, 0.0],
            [3.0, 1.0, 0.0],
            [4.0, 0.0, 1.0],
            [4.0, 1.0, 1.0],
        ]);
        faces.push(vec![base, base + 1, base + 2, base + 3]);
        faces.push(vec![base + 2, base + 1, base + 4, base + 5]);
        let mesh = TriangleMesh::from_polygons(v, &faces).unwrap();
        let adjacency = FaceAdjacency::of(&mesh);
        // As many regions as faces: every face its own.
        let each = oversegment(&mesh, &adjacency, &[14]).swap_remove(0);
        assert_eq!(each, (0..14).collect::<Vec<u32>>());
        let whole = whole_valley_free_pieces(&adjacency, &each);
        // The box's twelve triangles (six polygons, two each: faces 0–11) become region 0; the L
        // keeps its two regions either side of its valley.
        assert_eq!(whole, [vec![0; 12], vec![12, 13]].concat());
    }

    /// A strip of four unit quads: a ridge (`D` folds down), two coplanar floor quads
    /// (`A`, `B`) and a valley (`C` rises as a wall), faces `A, B, C, D`.
    fn strip() -> TriangleMesh {
        let quads: [[Point3; 4]; 4] = [
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 1.0, 0.0], [1.0, 1.0, 0.0]],
            [[2.0, 1.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.0, 1.0], [2.0, 1.0, 1.0]],
            [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, -1.0], [0.0, 0.0, -1.0]],
        ];
        let mut vertices: Vec<Point3> = Vec::new();
        let faces: Vec<Vec<u32>> = quads
            .iter()
            .map(|q| {
                q.iter()
                    .map(|p| match vertices.iter().position(|v| v == p) {
                        Some(i) => i as u32,
                        None => {
                            vertices.push(*p);
                            vertices.len() as u32 - 1
                        }
                    })
                    .collect()
            })
            .collect();
        TriangleMesh::from_polygons(vertices, &faces).unwrap()
    }

    /// Only the valley separates.
    #[test]
    fn valleys_separate_regions_before_ridges_and_flat_seams() {
        let mesh = strip();
        let adjacency = FaceAdjacency::of(&mesh);
        let [three, two] = <[Vec<u32>; 2]>::try_from(oversegment(&mesh, &adjacency, &[3, 2])).unwrap();
        assert_eq!(three, vec![0, 0, 1, 2], "the flat seam goes first (a tie with the ridge, by index)");
        assert_eq!(two, vec![0, 0, 1, 0], "then the ridge; the valley stays");
    }

    #[test]
    fn merging_to_a_cost_stops_before_the_first_merge_that_costs_more() {
        let mesh = strip();
        let adjacency = FaceAdjacency::of(&mesh);
        // The seam and the ridge cost 0.01 × √(1/4) = 0.005, the valley (1 + 0.01) × √(1/4).
        assert_eq!(oversegment_to_cost(&mesh, &adjacency, 0.001), vec![0, 1, 2, 3], "nothing is that cheap");
        assert_eq!(oversegment_to_cost(&mesh, &adjacency, 0.1), vec![0, 0, 1, 0], "all but the valley");
        assert_eq!(oversegment_to_cost(&mesh, &adjacency, 1.0), vec![0, 0, 0, 0], "the valley too");
        assert_eq!(
            oversegment_to_cost(&mesh, &adjacency, 0.1),
            oversegment(&mesh, &adjacency, &[2]).swap_remove(0),
            "the merges are the counts' own"
        );
    }

    #[test]
    fn disputed_points_take_their_regions_undisputed_majority() {
        let regions = [0, 0, 0, 0, 1, 1, 2, 2];
        let labels = [1, 1, 2, 0, 3, 0, 2, 1];
        let disputed = [false, false, true, true, false, false, true, true];
        // Region 0: the two undisputed 1s settle both disputed points; region 1 has no disputed
        // point (its tie would go to 0); region 2 has no undisputed point and keeps its labels.
        assert_eq!(settle_disputed(&labels, &regions, &disputed).unwrap(), vec![1, 1, 1, 1, 3, 0, 2, 1]);
        let tie = settle_disputed(&[2, 1, 0], &[0, 0, 0], &[false, false, true]).unwrap();
        assert_eq!(tie, vec![2, 1, 1], "a tie goes to the smaller label");
        assert!(settle_disputed(&labels, &regions, &disputed[..7]).is_err());
    }

    #[test]
    fn regions_nest_coarser_counts_and_keep_components_apart() {
        // Two separate boxes, a flat slab and a tall one beside it.
        let (mut v, mut f) = cuboid([0.0; 3], [2.0, 2.0, 0.2]);
        let (v2, f2) = cuboid([3.0, 0.0, 0.0], [3.5, 0.5, 3.0]);
        let offset = v.len() as u32;
        v.extend(v2);
        f.extend(f2.into_iter().map(|face| face.into_iter().map(|i| i + offset).collect::<Vec<_>>()));
        let mesh = TriangleMesh::from_polygons(v, &f).unwrap();
        let adjacency = FaceAdjacency::of(&mesh);
        let [six, two, one] = <[Vec<u32>; 3]>::try_from(oversegment(&mesh, &adjacency, &[6, 2, 1])).unwrap();
        let count = |l: &[u32]| l.iter().max().map_or(0, |&m| m + 1);
        assert_eq!((count(&six), count(&two), count(&one)), (6, 2, 2), "one region per box at most");
        // At two regions, each box is one region.
        assert!(two[..12].iter().all(|&l| l == two[0]) && two[12..].iter().all(|&l| l == two[12]));
        assert_ne!(two[0], two[12]);
        // Nested: faces together at six regions are together at two.
        for a in 0..24 {
            for b in 0..24 {
                if six[a] == six[b] {
                    assert_eq!(two[a], two[b]);
                }
            }
        }
    }

    #[test]
    fn each_point_takes_its_regions_majority_and_ties_the_smaller_label() {
        let regions = [0, 0, 0, 0, 1, 1];
        let labels = [5, 5, 7, 5, 7, 2];
        assert_eq!(majority_per_region(&labels, &regions).unwrap(), vec![5, 5, 5, 5, 2, 2]);
        assert!(majority_per_region(&labels[..2], &regions).unwrap_err().contains("2 labels for 6 points"));
    }
}
