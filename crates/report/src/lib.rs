//! A static HTML report of a job's result (`coseg report RUN --out DIR`), for the people who
//! must look at it: per category a gallery of the segmented shapes rendered from several
//! views (PNG, drawn on the CPU), the metric table, the loss curves of the co-segmentation
//! batches and of the prior's training, and the stitching agreement of every overlap, low
//! ones flagged.
//!
//! ```
//! use coseg_report::render::{Drawable, View, render};
//!
//! let cloud = Drawable::Points { points: vec![[0.0, 0.0, 0.0], [0.3, 0.2, 0.1]], labels: vec![0, 1] };
//! let image = render(&cloud, View { azimuth: 30.0, elevation: 20.0 }, 64);
//! assert!(image.drawn_pixels() > 0);
//! let png = image.png()?;
//! assert_eq!(&png[1..4], b"PNG");
//! # Ok::<(), coseg_report::ReportError>(())
//! ```
pub mod render;

use std::fmt::Write as _;
use std::path::Path;

use coseg_cosegment::BatchResultFile;
use coseg_dataflow::{JobSummary, StitchFile};
use coseg_geometry::{Normalization, Shape};
use coseg_prior::Checkpoint;
use coseg_store::{CategoryKey, Dataset, RunLayout, SegmentationKind, ShapeRecord};
use serde::Serialize;

use render::{Drawable, VIEWS, render};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{run}: not a job output ({why})")]
    NotARun { run: String, why: String },
    #[error("{file}: cannot write: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode PNG: {0}")]
    Png(String),
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
    #[error(transparent)]
    Job(#[from] coseg_dataflow::JobError),
    #[error(transparent)]
    Prior(#[from] coseg_prior::PriorError),
    #[error(transparent)]
    Cosegment(#[from] coseg_cosegment::CosegError),
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Pixels per image side.
    pub size: usize,
    /// Shapes drawn per category (the gallery of a category of thousands stays readable).
    pub max_shapes: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self { size: 220, max_shapes: 24 }
    }
}

/// What a report holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportSummary {
    pub categories: usize,
    pub images: usize,
    /// Shapes drawn from their sampled points because their source could not be read.
    pub drawn_as_points: usize,
}

fn write_file(file: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io { file: file.display().to_string(), source };
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(file, bytes).map_err(|source| ReportError::Io { file: file.display().to_string(), source })
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The shape drawn with its labels: the source mesh with labels carried back to its faces
/// where the source can be read, else the sampled points.
fn drawable(shape: &ShapeRecord, labels: &[i32]) -> (Drawable, bool) {
    let normalization = Normalization { center: shape.center, scale: shape.scale };
    if let Ok(geometry) = coseg_ingest::read_source_geometry(&shape.source_uri)
        && let Ok(faces) = coseg_eval::element_labels(shape, &geometry, labels, coseg_eval::FaceTransfer::default())
    {
        match geometry {
            Shape::Mesh(mesh) => {
                let vertices = mesh.vertices().iter().map(|&v| normalization.apply(v)).collect();
                let labels = mesh.triangle_face().iter().map(|&f| faces[f as usize]).collect();
                return (Drawable::Mesh { vertices, triangles: mesh.triangles().to_vec(), labels }, true);
            }
            Shape::Cloud(cloud) => {
                let points = cloud.points.iter().map(|&p| normalization.apply(p)).collect();
                return (Drawable::Points { points, labels: faces }, true);
            }
        }
    }
    (Drawable::Points { points: shape.points.clone(), labels: labels.to_vec() }, false)
}

/// An SVG line chart of one or more series (each a list of values per epoch).
fn svg_chart(title: &str, series: &[(String, Vec<f64>)]) -> String {
    let (w, h, pad) = (420.0, 180.0, 30.0);
    let values: Vec<f64> = series.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| v.is_finite()).collect();
    if values.is_empty() {
        return format!("<p>{}: no values recorded.</p>", escape(title));
    }
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let longest = series.iter().map(|(_, v)| v.len()).max().unwrap_or(1);
    let mut svg = format!(
        "<figure><svg class=\"chart\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" role=\"img\" aria-label=\"{}\">\
         <rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"#fafafa\" stroke=\"#ccc\"/>",
        escape(title)
    );
    for (i, (_, v)) in series.iter().enumerate() {
        let [r, g, b] = coseg_ingest::formats::ply::label_colour(i as i32);
        let points: Vec<String> = v
            .iter()
            .enumerate()
            .filter(|(_, y)| y.is_finite())
            .map(|(x, y)| {
                let px = pad + (w - 2.0 * pad) * x as f64 / (longest.max(2) - 1) as f64;
                let py = h - pad - (h - 2.0 * pad) * (y - lo) / span;
                format!("{px:.1},{py:.1}")
            })
            .collect();
        let _ = write!(
            svg,
            "<polyline fill=\"none\" stroke=\"rgb({r},{g},{b})\" stroke-width=\"1.5\" points=\"{}\"/>",
            points.join(" ")
        );
        // A marker per epoch, so that a one-epoch curve still shows.
        for p in &points {
            let (x, y) = p.split_once(',').unwrap_or(("0", "0"));
            let _ = write!(svg, "<circle cx=\"{x}\" cy=\"{y}\" r=\"2\" fill=\"rgb({r},{g},{b})\"/>");
        }
    }
    let _ = write!(
        svg,
        "<text x=\"{pad}\" y=\"16\" font-size=\"11\">{hi:.4}</text><text x=\"{pad}\" y=\"{}\" font-size=\"11\">{lo:.4}</text>\
         <text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"end\">epoch {longest}</text></svg>",
        h - 8.0,
        w - pad,
        h - 8.0
    );
    let legend: Vec<String> = series.iter().map(|(n, _)| escape(n)).collect();
    let _ = write!(svg, "<figcaption>{}: {}</figcaption></figure>", escape(title), legend.join(", "));
    svg
}

fn number(value: Option<f64>) -> String {
    value.map_or("–".to_string(), |x| format!("{x:.4}"))
}

/// Writes `out/index.html` and its images for the job output at `run`.
pub fn write_report(run: &str, out: &Path, options: &ReportOptions) -> Result<ReportSummary, ReportError> {
    let layout = RunLayout::parse(run)?;
    let summary = JobSummary::read(&layout)?.ok_or_else(|| ReportError::NotARun {
        run: run.to_string(),
        why: "no summary.json; has the job finished?".into(),
    })?;
    let categories = summary.categories;
    let mut html = String::from(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>coseg report</title><style>\
         body{font-family:sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse;margin:1em 0}\
         td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{background:#f0f0f0}\
         .gallery{display:flex;flex-wrap:wrap;gap:12px}.shape{border:1px solid #ddd;padding:6px}\
         .shape img{display:inline-block;margin:1px}.low{background:#fdd}.warning{background:#c00;color:#fff;font-weight:bold;padding:8px 12px;font-size:1.2em}.charts{display:flex;flex-wrap:wrap;gap:16px}\
         </style></head><body>",
    );
    let _ = write!(html, "<h1>coseg report</h1><p>Job output: <code>{}</code></p>", escape(run));
    let _ = write!(html, "<p id=\"image-check\">Checking images…</p>");
    let mut report = ReportSummary { categories: 0, images: 0, drawn_as_points: 0 };
    for c in &categories {
        let name = c.category.clone();
        let key = CategoryKey::of(&name);
        report.categories += 1;
        let _ = write!(html, "<section id=\"{0}\"><h2>{0}</h2>", escape(&name));
        for warning in &c.warnings {
            let _ = write!(html, "<p class=\"warning\">Warning: {}</p>", escape(warning));
        }
        let _ = write!(
            html,
            "<table><tr><th>shapes</th><th>batches (reused)</th><th>labels used</th><th>consistency</th>\
             <th>low overlaps</th><th>1 − RI</th><th>accuracy</th><th>mIoU</th></tr>\
             <tr><td>{}</td><td>{} ({})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr></table>",
            c.shapes,
            c.batches,
            c.batches_reused,
            c.labels_used,
            number(Some(c.consistency)),
            c.low_overlaps,
            number(c.ri_error),
            number(c.accuracy),
            number(c.miou),
        );

        // Gallery.
        let final_at = layout.final_labels(&key);
        let data = Dataset::open(&final_at)?;
        let category = data.categories().into_iter().next().ok_or_else(|| ReportError::NotARun {
            run: run.to_string(),
            why: format!("{} holds no category", final_at.url()),
        })?;
        let labels: std::collections::HashMap<String, Vec<i32>> = data
            .read_segmentations(&category)?
            .into_iter()
            .filter(|s| s.kind == SegmentationKind::Predicted)
            .map(|s| (s.shape_id, s.point_labels))
            .collect();
        let shapes = data.read_shapes(&category)?;
        let _ = write!(
            html,
            "<h3>Shapes ({} of {})</h3><div class=\"gallery\">",
            shapes.len().min(options.max_shapes),
            shapes.len()
        );
        for shape in shapes.iter().take(options.max_shapes) {
            let Some(l) = labels.get(&shape.shape_id) else { continue };
            let (drawable, from_source) = drawable(shape, l);
            if !from_source {
                report.drawn_as_points += 1;
            }
            let _ = write!(html, "<div class=\"shape\"><div>");
            for (v, view) in VIEWS.iter().enumerate() {
                let rel = format!("images/{key}/{}-{v}.png", shape.shape_id);
                write_file(&out.join(&rel), &render(&drawable, *view, options.size).png()?)?;
                report.images += 1;
                let _ = write!(
                    html,
                    "<img src=\"{}\" width=\"{s}\" height=\"{s}\" alt=\"{} view {v}\">",
                    escape(&rel),
                    escape(&shape.shape_id),
                    s = options.size
                );
            }
            let mut used: Vec<i32> = l.clone();
            used.sort_unstable();
            used.dedup();
            let _ = write!(
                html,
                "</div><div>{} — parts: {}{}</div></div>",
                escape(&shape.shape_id),
                used.len(),
                if from_source { "" } else { " (sampled points)" }
            );
        }
        let _ = write!(html, "</div>");

        // Stitching agreement and loss curves.
        let stitch = StitchFile::read(&final_at)?;
        let _ = write!(html, "<h3>Stitching</h3>");
        match stitch.as_ref().map(|s| &s.overlaps) {
            Some(overlaps) if !overlaps.is_empty() => {
                let _ = write!(
                    html,
                    "<table><tr><th>batches</th><th>shared shapes</th><th>shared points</th><th>agreement</th></tr>"
                );
                for o in overlaps {
                    let _ = write!(
                        html,
                        "<tr{}><td>{} – {}</td><td>{}</td><td>{}</td><td>{}{}</td></tr>",
                        if o.low { " class=\"low\"" } else { "" },
                        o.a,
                        o.b,
                        o.shared_shapes,
                        o.shared_points,
                        number(Some(o.agreement)),
                        if o.low { " (low)" } else { "" }
                    );
                }
                let _ = write!(html, "</table>");
            }
            _ => {
                let _ = write!(html, "<p>One batch: nothing to stitch.</p>");
            }
        }
        let mut curves = Vec::new();
        for (i, k) in stitch.iter().flat_map(|s| &s.batch_keys).enumerate() {
            let Some(batch) = BatchResultFile::read(&layout.batch(&key, k))? else { continue };
            curves.push((format!("batch {i}"), batch.result.epoch_losses.iter().map(|t| t.total).collect()));
        }
        let _ = write!(html, "<h3>Loss curves</h3><div class=\"charts\">");
        html.push_str(&svg_chart("co-segmentation loss per epoch", &curves));
        if let Some(training) = Checkpoint::read_metadata(&layout.prior(&key))? {
            let losses = training.epoch_losses;
            html.push_str(&svg_chart("prior training loss per epoch", &[("prior".to_string(), losses)]));
        } else {
            let _ = write!(html, "<p>The prior was given, not trained by this job: no training curve here.</p>");
        }
        let _ = write!(html, "</div></section>");
    }
    // Says in the page (and to a headless browser's DOM dump) whether every image loaded.
    html.push_str(
        "<script>window.addEventListener('load',()=>{const all=[...document.images];\
         const ok=all.filter(i=>i.complete&&i.naturalWidth>0).length;\
         document.body.dataset.imagesLoaded=ok+'/'+all.length;\
         document.getElementById('image-check').textContent=ok===all.length?`All ${all.length} images loaded.`:\
         `${all.length-ok} of ${all.length} images failed to load.`;});</script></body></html>",
    );
    write_file(&out.join("index.html"), html.as_bytes())?;
    Ok(report)
}
