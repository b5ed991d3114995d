//! A small CPU rasteriser for report images: orthographic views of a labelled mesh
//! (z-buffered, flat-shaded triangles) or point cloud (z-buffered discs), written as PNG.
//! No GPU, no display, deterministic.
use coseg_ingest::formats::ply::label_colour;

use crate::ReportError;

/// What to draw, in normalised coordinates (the unit ball).
#[derive(Debug, Clone)]
pub enum Drawable {
    /// Triangles with one label each.
    Mesh {
        vertices: Vec<[f32; 3]>,
        triangles: Vec<[u32; 3]>,
        labels: Vec<i32>,
    },
    Points {
        points: Vec<[f32; 3]>,
        labels: Vec<i32>,
    },
}

/// A view direction: turned `azimuth` degrees about the vertical (y) axis, tilted
/// `elevation` degrees down onto the shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub azimuth: f32,
    pub elevation: f32,
}

/// The report's three views: front-left, back-right, and from the side, all a little above.
pub const VIEWS: [View; 3] = [
    View { azimuth: 35.0, elevation: 20.0 },
    View { azimuth: 215.0, elevation: 20.0 },
    View { azimuth: 110.0, elevation: 10.0 },
];

fn rotate(p: [f32; 3], view: View) -> [f32; 3] {
    let (sa, ca) = view.azimuth.to_radians().sin_cos();
    let (se, ce) = view.elevation.to_radians().sin_cos();
    let x = ca * p[0] + sa * p[2];
    let z = -sa * p[0] + ca * p[2];
    let y = ce * p[1] - se * z;
    let z = se * p[1] + ce * z;
    [x, y, z]
}

/// An RGB image, row-major, white background.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Image {
    /// Distinct colours present other than the background (a test of "something was drawn").
    pub fn drawn_pixels(&self) -> usize {
        self.rgb.chunks(3).filter(|p| p != &[255, 255, 255]).count()
    }

    pub fn png(&self) -> Result<Vec<u8>, ReportError> {
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(|e| ReportError::Png(e.to_string()))?;
            writer.write_image_data(&self.rgb).map_err(|e| ReportError::Png(e.to_string()))?;
        }
        Ok(out)
    }
}

/// Renders `drawable` from `view` into a `size × size` image.
pub fn render(drawable: &Drawable, view: View, size: usize) -> Image {
    let mut rgb = vec![255u8; size * size * 3];
    let mut depth = vec![f32::NEG_INFINITY; size * size];
    // The unit ball fills the image, with a small margin.
    let half = size as f32 / 2.0;
    let to_pixel = |p: [f32; 3]| [half + p[0] * half * 0.95, half - p[1] * half * 0.95, p[2]];
    let light = {
        let l = [0.4f32, 0.7, 0.6];
        let n = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
        l.map(|c| c / n)
    };
    match drawable {
        Drawable::Mesh { vertices, triangles, labels } => {
            let projected: Vec<[f32; 3]> = vertices.iter().map(|&v| to_pixel(rotate(v, view))).collect();
            let rotated: Vec<[f32; 3]> = vertices.iter().map(|&v| rotate(v, view)).collect();
            for (t, &label) in triangles.iter().zip(labels) {
                let [a, b, c] = t.map(|i| projected.get(i as usize).copied().unwrap_or([0.0; 3]));
                let [ra, rb, rc] = t.map(|i| rotated.get(i as usize).copied().unwrap_or([0.0; 3]));
                let u = [rb[0] - ra[0], rb[1] - ra[1], rb[2] - ra[2]];
                let w = [rc[0] - ra[0], rc[1] - ra[1], rc[2] - ra[2]];
                let n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if len <= 0.0 {
                    continue;
                }
                // Two-sided lighting: meshes of these benchmarks are not consistently oriented.
                let shade = 0.35 + 0.65 * ((n[0] * light[0] + n[1] * light[1] + n[2] * light[2]) / len).abs();
                let colour = label_colour(label).map(|c| (f32::from(c) * shade) as u8);
                fill_triangle(&mut rgb, &mut depth, size, [a, b, c], colour);
            }
        }
        Drawable::Points { points, labels } => {
            let radius = (size as f32 / 160.0).max(1.5);
            for (p, &label) in points.iter().zip(labels) {
                let q = to_pixel(rotate(*p, view));
                // Nearer points a little brighter, for depth.
                let shade = 0.6 + 0.4 * ((q[2] + 1.0) / 2.0).clamp(0.0, 1.0);
                let colour = label_colour(label).map(|c| (f32::from(c) * shade) as u8);
                let r = radius.ceil() as i64;
                for dy in -r..=r {
                    for dx in -r..=r {
                        if (dx * dx + dy * dy) as f32 > radius * radius {
                            continue;
                        }
                        let (x, y) = (q[0] as i64 + dx, q[1] as i64 + dy);
                        plot(&mut rgb, &mut depth, size, x, y, q[2], colour);
                    }
                }
            }
        }
    }
    Image { width: size, height: size, rgb }
}

fn plot(rgb: &mut [u8], depth: &mut [f32], size: usize, x: i64, y: i64, z: f32, colour: [u8; 3]) {
    if x < 0 || y < 0 || x >= size as i64 || y >= size as i64 {
        return;
    }
    let i = y as usize * size + x as usize;
    if z > depth[i] {
        depth[i] = z;
        rgb[i * 3..i * 3 + 3].copy_from_slice(&colour);
    }
}

fn fill_triangle(rgb: &mut [u8], depth: &mut [f32], size: usize, t: [[f32; 3]; 3], colour: [u8; 3]) {
    let [a, b, c] = t;
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area.abs() < 1e-12 {
        return;
    }
    let min_x = a[0].min(b[0]).min(c[0]).floor().max(0.0) as i64;
    let max_x = a[0].max(b[0]).max(c[0]).ceil().min(size as f32 - 1.0) as i64;
    let min_y = a[1].min(b[1]).min(c[1]).floor().max(0.0) as i64;
    let max_y = a[1].max(b[1]).max(c[1]).ceil().min(size as f32 - 1.0) as i64;
    for y in min_y..=max_y {
        for x in min_x..=max_x {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
            let w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
            let w2 = 1.0 - w0 - w1;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let z = w0 * a[2] + w1 * b[2] + w2 * c[2];
            plot(rgb, depth, size, x, y, z, colour);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_and_points_are_drawn_with_their_label_colours() {
        // Two triangles facing the viewer, labels 0 and 1.
        let mesh = Drawable::Mesh {
            vertices: vec![[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            labels: vec![0, 1],
        };
        let front = View { azimuth: 0.0, elevation: 0.0 };
        let image = render(&mesh, front, 64);
        // The square covers about a quarter of the image (side 0.5 of the 1.0 half-width).
        let drawn = image.drawn_pixels();
        assert!((800..1300).contains(&drawn), "{drawn}");
        let pixel = |x: usize, y: usize| &image.rgb[(y * 64 + x) * 3..(y * 64 + x) * 3 + 3];
        assert_ne!(pixel(40, 40), pixel(24, 24), "the two labels differ in colour");
        assert_eq!(pixel(2, 2), &[255, 255, 255]);
        // Seen edge-on, the square all but vanishes.
        assert!(render(&mesh, View { azimuth: 90.0, elevation: 0.0 }, 64).drawn_pixels() < 80);
        let png = image.png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let points = Drawable::Points { points: vec![[0.0, 0.0, 0.0], [0.5, 0.5, 0.0]], labels: vec![2, 3] };
        assert!(render(&points, front, 64).drawn_pixels() > 10);
    }
}
