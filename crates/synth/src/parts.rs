//! The shape grammar: primitives, parts, and one generator per category.
use coseg_geometry::{DisjointSets, SeededRng};

type Mesh = (Vec<[f32; 3]>, Vec<Vec<u32>>);

/// The categories `coseg synth` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Category {
    Chair,
    Table,
    Airplane,
    Lamp,
}

impl Category {
    pub const ALL: [Category; 4] = [Category::Chair, Category::Table, Category::Airplane, Category::Lamp];

    pub fn name(self) -> &'static str {
        match self {
            Category::Chair => "chair",
            Category::Table => "table",
            Category::Airplane => "airplane",
            Category::Lamp => "lamp",
        }
    }

    /// Case-insensitive, as every category on the command line.
    pub fn parse(text: &str) -> Result<Category, crate::SynthError> {
        Category::ALL
            .into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(text))
            .ok_or_else(|| crate::SynthError::UnknownCategory(text.to_string()))
    }

    /// Ground-truth part names; label `l` (1-based, as COSEG numbers them) is `names[l-1]`.
    pub fn part_names(self) -> &'static [&'static str] {
        match self {
            Category::Chair => &["back", "seat", "legs", "arms"],
            Category::Table => &["top", "legs", "shelf"],
            Category::Airplane => &["fuselage", "wings", "tail", "engines"],
            Category::Lamp => &["base", "pole", "shade"],
        }
    }
}

/// A ground-truth part: a label and the primitives (pieces) it is built from.
#[derive(Debug, Clone)]
pub struct Part {
    pub label: i32,
    pub pieces: Vec<Mesh>,
}

#[derive(Debug, Clone)]
pub struct SynthShape {
    pub category: Category,
    pub parts: Vec<Part>,
    /// Pairs of parts (indices into `parts`) that touch: candidates for merging.
    pub adjacent: Vec<(usize, usize)>,
}

fn cuboid(center: [f32; 3], half: [f32; 3], tilt_x: f32) -> Mesh {
    let (s, c) = tilt_x.sin_cos();
    let mut vertices = Vec::with_capacity(8);
    for &dx in &[-1.0, 1.0] {
        for &dy in &[-1.0, 1.0] {
            for &dz in &[-1.0, 1.0] {
                let (x, y, z) = (dx * half[0], dy * half[1], dz * half[2]);
                // Tilt about the x axis through the centre (a reclining back).
                vertices.push([center[0] + x, center[1] + y * c - z * s, center[2] + y * s + z * c]);
            }
        }
    }
    let faces = vec![
        vec![0, 1, 3, 2],
        vec![4, 6, 7, 5],
        vec![0, 4, 5, 1],
        vec![2, 3, 7, 6],
        vec![0, 2, 6, 4],
        vec![1, 5, 7, 3],
    ];
    (vertices, faces)
}

/// A closed frustum from `a` (radius `ra`) to `b` (radius `rb`); caps are n-gons, so the
/// OFF files exercise polygon triangulation.
fn frustum(a: [f32; 3], b: [f32; 3], ra: f32, rb: f32, segments: usize) -> Mesh {
    let axis = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt().max(1e-6);
    let w = axis.map(|x| x / len);
    let helper = if w[1].abs() < 0.9 { [0.0, 1.0, 0.0] } else { [1.0, 0.0, 0.0] };
    let cross =
        |p: [f32; 3], q: [f32; 3]| [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]];
    let u = {
        let t = cross(helper, w);
        let n = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        t.map(|x| x / n)
    };
    let v = cross(w, u);
    let mut vertices = Vec::with_capacity(2 * segments);
    for (center, r) in [(a, ra), (b, rb)] {
        for k in 0..segments {
            let t = std::f32::consts::TAU * k as f32 / segments as f32;
            let (s, c) = t.sin_cos();
            vertices.push([0, 1, 2].map(|i| center[i] + r * (c * u[i] + s * v[i])));
        }
    }
    let n = segments as u32;
    let mut faces: Vec<Vec<u32>> = (0..n).map(|k| vec![k, (k + 1) % n, n + (k + 1) % n, n + k]).collect();
    faces.push((0..n).rev().collect());
    faces.push((n..2 * n).collect());
    (vertices, faces)
}

fn cylinder(a: [f32; 3], b: [f32; 3], r: f32) -> Mesh {
    frustum(a, b, r, r, 12)
}

fn concat(meshes: &[Mesh]) -> Mesh {
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for (v, f) in meshes {
        let offset = vertices.len() as u32;
        vertices.extend_from_slice(v);
        faces.extend(f.iter().map(|face| face.iter().map(|i| i + offset).collect()));
    }
    (vertices, faces)
}

fn r(rng: &mut SeededRng, lo: f32, hi: f32) -> f32 {
    rng.range_f64(f64::from(lo), f64::from(hi)) as f32
}

impl SynthShape {
    /// The whole shape with one ground-truth label per face.
    pub fn ground_truth_mesh(&self) -> (Vec<[f32; 3]>, Vec<Vec<u32>>, Vec<i32>) {
        let mut labels = Vec::new();
        let mut pieces = Vec::new();
        for part in &self.parts {
            for piece in &part.pieces {
                labels.extend(std::iter::repeat_n(part.label, piece.1.len()));
                pieces.push(piece.clone());
            }
        }
        let (vertices, faces) = concat(&pieces);
        (vertices, faces, labels)
    }

    /// An inconsistent segmentation, as component collections have: each adjacent pair of
    /// parts is merged with probability 0.3, each multi-piece part left alone is split into
    /// its pieces with probability 0.5, and the components come out in random order.
    pub fn inconsistent_components(&self, rng: &mut SeededRng) -> Vec<Mesh> {
        let mut merged = DisjointSets::new(self.parts.len());
        for &(a, b) in &self.adjacent {
            if rng.chance(0.3) {
                merged.join(a, b);
            }
        }
        let mut components: Vec<Mesh> = Vec::new();
        for members in merged.groups() {
            let first = members[0];
            if members.len() == 1 && self.parts[first].pieces.len() > 1 && rng.chance(0.5) {
                components.extend(self.parts[first].pieces.iter().cloned());
            } else {
                let pieces: Vec<Mesh> = members.iter().flat_map(|&j| self.parts[j].pieces.iter().cloned()).collect();
                components.push(concat(&pieces));
            }
        }
        rng.shuffle(&mut components);
        components
    }
}

/// Generates one shape of a category.
pub fn generate_shape(category: Category, rng: &mut SeededRng) -> SynthShape {
    match category {
        Category::Chair => chair(rng),
        Category::Table => table(rng),
        Category::Airplane => airplane(rng),
        Category::Lamp => lamp(rng),
    }
}

fn legs_at_corners(rng: &mut SeededRng, hw: f32, hd: f32, top: f32) -> Vec<Mesh> {
    let thickness = r(rng, 0.03, 0.07);
    let round = rng.chance(0.5);
    let inset = r(rng, 0.0, 0.08);
    let mut legs = Vec::new();
    for &sx in &[-1.0f32, 1.0] {
        for &sz in &[-1.0f32, 1.0] {
            let (x, z) = (sx * (hw - thickness - inset), sz * (hd - thickness - inset));
            legs.push(if round {
                cylinder([x, 0.0, z], [x, top, z], thickness)
            } else {
                cuboid([x, top / 2.0, z], [thickness, top / 2.0, thickness], 0.0)
            });
        }
    }
    legs
}

fn pedestal(rng: &mut SeededRng, top: f32) -> Vec<Mesh> {
    let foot = r(rng, 0.25, 0.45);
    vec![
        cylinder([0.0, 0.04, 0.0], [0.0, top, 0.0], r(rng, 0.04, 0.08)),
        frustum([0.0, 0.0, 0.0], [0.0, 0.04, 0.0], foot, foot * 0.9, 16),
    ]
}

fn chair(rng: &mut SeededRng) -> SynthShape {
    let (hw, hd) = (r(rng, 0.4, 0.6), r(rng, 0.4, 0.55));
    let thick = r(rng, 0.03, 0.06);
    let height = r(rng, 0.8, 1.1);
    let seat = Part { label: 2, pieces: vec![cuboid([0.0, height, 0.0], [hw, thick, hd], 0.0)] };
    let legs = Part {
        label: 3,
        pieces: if rng.chance(0.7) {
            legs_at_corners(rng, hw, hd, height - thick)
        } else {
            pedestal(rng, height - thick)
        },
    };
    let back_height = r(rng, 0.7, 1.3);
    let tilt = r(rng, -0.3, 0.0);
    let back_z = -hd + 0.03;
    let back_center = [0.0, height + thick + back_height / 2.0, back_z];
    let back = if rng.chance(0.6) {
        Part { label: 1, pieces: vec![cuboid(back_center, [hw, back_height / 2.0, 0.03], tilt)] }
    } else {
        let slats = 2 + rng.below(3);
        let mut pieces: Vec<Mesh> = (0..slats)
            .map(|k| {
                let x = -hw * 0.9 + 1.8 * hw * k as f32 / (slats - 1) as f32;
                cuboid([x, back_center[1], back_z], [0.03, back_height / 2.0, 0.03], tilt)
            })
            .collect();
        let rail_y = height + thick + back_height;
        pieces.push(cuboid([0.0, rail_y, back_z - tilt.sin() * back_height / 2.0], [hw, 0.05, 0.035], tilt));
        Part { label: 1, pieces }
    };
    let mut parts = vec![back, seat, legs];
    let mut adjacent = vec![(0, 1), (1, 2)];
    if rng.chance(0.45) {
        let arm_h = r(rng, 0.2, 0.35);
        let mut pieces = Vec::new();
        for &sx in &[-1.0f32, 1.0] {
            let x = sx * (hw - 0.03);
            pieces.push(cuboid([x, height + thick + arm_h / 2.0, hd * 0.5], [0.03, arm_h / 2.0, 0.03], 0.0));
            pieces.push(cuboid([x, height + thick + arm_h, 0.0], [0.05, 0.03, hd], 0.0));
        }
        parts.push(Part { label: 4, pieces });
        adjacent.extend([(3, 0), (3, 1)]);
    }
    SynthShape { category: Category::Chair, parts, adjacent }
}

fn table(rng: &mut SeededRng) -> SynthShape {
    let height = r(rng, 0.6, 0.9);
    let thick = r(rng, 0.03, 0.07);
    let round = rng.chance(0.35);
    let (hw, hd) = if round {
        let radius = r(rng, 0.5, 0.8);
        (radius * 0.7, radius * 0.7)
    } else {
        (r(rng, 0.6, 1.2), r(rng, 0.4, 0.7))
    };
    let top = Part {
        label: 1,
        pieces: vec![if round {
            frustum([0.0, height - thick, 0.0], [0.0, height, 0.0], hw / 0.7, hw / 0.7, 24)
        } else {
            cuboid([0.0, height - thick / 2.0, 0.0], [hw, thick / 2.0, hd], 0.0)
        }],
    };
    let legs = Part {
        label: 2,
        pieces: match rng.below(3) {
            0 | 1 => legs_at_corners(rng, hw, hd, height - thick),
            _ => pedestal(rng, height - thick),
        },
    };
    let mut parts = vec![top, legs];
    let mut adjacent = vec![(0, 1)];
    if !round && rng.chance(0.4) {
        let y = r(rng, 0.1, 0.3);
        parts.push(Part { label: 3, pieces: vec![cuboid([0.0, y, 0.0], [hw * 0.85, 0.02, hd * 0.85], 0.0)] });
        adjacent.push((1, 2));
    }
    SynthShape { category: Category::Table, parts, adjacent }
}

fn airplane(rng: &mut SeededRng) -> SynthShape {
    let length = r(rng, 3.0, 5.0);
    let radius = r(rng, 0.2, 0.35);
    let fuselage = Part {
        label: 1,
        pieces: vec![
            cylinder([-length / 2.0, 0.0, 0.0], [length / 2.0, 0.0, 0.0], radius),
            frustum([length / 2.0, 0.0, 0.0], [length / 2.0 + radius * 2.0, 0.0, 0.0], radius, 0.02, 12),
        ],
    };
    let span = r(rng, 1.5, 2.8);
    let chord = r(rng, 0.4, 0.8);
    let wing_x = r(rng, -0.2, 0.4);
    let wings = Part { label: 2, pieces: vec![cuboid([wing_x, 0.0, 0.0], [chord / 2.0, 0.03, span], 0.0)] };
    let tail_x = -length / 2.0 + 0.2;
    let tail = Part {
        label: 3,
        pieces: vec![
            cuboid([tail_x, 0.0, 0.0], [0.2, 0.02, span * 0.35], 0.0),
            cuboid([tail_x, radius + 0.3, 0.0], [0.25, 0.3, 0.02], 0.0),
        ],
    };
    let mut parts = vec![fuselage, wings, tail];
    let mut adjacent = vec![(0, 1), (0, 2)];
    let engines = [0, 2, 2, 4][rng.below(4)];
    if engines > 0 {
        let mut pieces = Vec::new();
        for k in 0..engines {
            let z = if k % 2 == 0 { 1.0 } else { -1.0 } * span * if k < 2 { 0.4 } else { 0.75 };
            let x = wing_x + chord * 0.5;
            pieces.push(cylinder([x - 0.5, -0.18, z], [x + 0.2, -0.18, z], 0.12));
        }
        parts.push(Part { label: 4, pieces });
        adjacent.push((1, 3));
    }
    SynthShape { category: Category::Airplane, parts, adjacent }
}

fn lamp(rng: &mut SeededRng) -> SynthShape {
    let base_r = r(rng, 0.2, 0.4);
    let base = Part {
        label: 1,
        pieces: vec![if rng.chance(0.5) {
            frustum([0.0, 0.0, 0.0], [0.0, 0.06, 0.0], base_r, base_r * 0.8, 16)
        } else {
            cuboid([0.0, 0.03, 0.0], [base_r, 0.03, base_r], 0.0)
        }],
    };
    let height = r(rng, 0.8, 1.6);
    let bent = rng.chance(0.4);
    let top = if bent { [r(rng, 0.3, 0.6), height, 0.0] } else { [0.0, height, 0.0] };
    let pole = Part {
        label: 2,
        pieces: if bent {
            let elbow = [0.0, height * 0.7, 0.0];
            vec![cylinder([0.0, 0.06, 0.0], elbow, 0.025), cylinder(elbow, top, 0.025)]
        } else {
            vec![cylinder([0.0, 0.06, 0.0], top, 0.025)]
        },
    };
    let shade_h = r(rng, 0.25, 0.45);
    let (r_low, r_high) = (r(rng, 0.2, 0.4), r(rng, 0.08, 0.2));
    let shade = Part {
        label: 3,
        pieces: vec![frustum(
            [top[0], top[1] - shade_h * 0.6, top[2]],
            [top[0], top[1] + shade_h * 0.4, top[2]],
            r_low,
            r_high,
            20,
        )],
    };
    SynthShape { category: Category::Lamp, parts: vec![base, pole, shade], adjacent: vec![(0, 1), (1, 2)] }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chairs_vary_in_topology() {
        let mut with_arms = 0;
        let mut piece_counts = std::collections::BTreeSet::new();
        for seed in 0..40 {
            let shape = generate_shape(Category::Chair, &mut SeededRng::new(seed));
            with_arms += usize::from(shape.parts.iter().any(|p| p.label == 4));
            piece_counts.insert(shape.parts.iter().map(|p| p.pieces.len()).sum::<usize>());
        }
        assert!(with_arms > 5 && with_arms < 35, "{with_arms}");
        assert!(piece_counts.len() >= 4, "{piece_counts:?}");
    }

    #[test]
    fn labels_cover_every_face_and_components_partition_them() {
        for category in Category::ALL {
            let mut rng = SeededRng::new(7);
            let shape = generate_shape(category, &mut rng);
            let (vertices, faces, labels) = shape.ground_truth_mesh();
            assert_eq!(faces.len(), labels.len());
            assert!(labels.iter().all(|&l| l >= 1 && l as usize <= category.part_names().len()));
            assert!(faces.iter().flatten().all(|&i| (i as usize) < vertices.len()));
            let components = shape.inconsistent_components(&mut rng);
            assert_eq!(components.iter().map(|c| c.1.len()).sum::<usize>(), faces.len());
        }
    }
}
