//! Workloads shared by the criterion benches and the runner.
use coseg_geometry::TriangleMesh;

/// A UV sphere with about `faces` triangular faces (each its own polygon).
pub fn sphere_mesh(faces: usize) -> TriangleMesh {
    let rings = ((faces / 3) as f64).sqrt().max(3.0) as usize;
    let segments = (faces / (2 * rings)).max(3);
    let mut vertices = Vec::with_capacity((rings + 1) * segments);
    for i in 0..=rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            vertices.push([theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()]);
        }
    }
    let mut polygons = Vec::with_capacity(2 * rings * segments);
    for i in 0..rings as u32 {
        for j in 0..segments as u32 {
            let s = segments as u32;
            let (a, b) = (i * s + j, i * s + (j + 1) % s);
            let (c, d) = (a + s, b + s);
            polygons.push(vec![a, c, b]);
            polygons.push(vec![b, c, d]);
        }
    }
    // Indices are in range by construction.
    match TriangleMesh::from_polygons(vertices, &polygons) {
        Ok(mesh) => mesh,
        Err(e) => unreachable!("sphere construction: {e}"),
    }
}

/// Times prior training steps as `coseg prior train` runs them (batch assembly, noise,
/// forward, backward, Adam, and the checkpoint written after each epoch), on batches of
/// `batch` parts, each drawn from `shapes` sphere shapes (`batch / shapes` parts per shape),
/// `STEPS_PER_EPOCH` batches per epoch (real categories have dozens: the PSB chairs 52), for
/// `epochs` epochs after one warm-up epoch. `shapes = batch` is the authors' case, every
/// sample of another shape. Returns the median milliseconds per step and the milliseconds to
/// compute one shape's grouping plan.
pub fn prior_step(preset: &std::path::Path, batch: usize, shapes: usize, epochs: usize) -> anyhow::Result<(f64, f64)> {
    use coseg_store::Location;
    const STEPS_PER_EPOCH: usize = 4;
    let text = std::fs::read_to_string(preset)?;
    let mut config = coseg_prior::PriorConfig::from_toml_str(&text, &preset.display().to_string())?;
    let shapes = shapes.clamp(1, batch);
    config.training.batch = batch;
    config.training.shapes_per_batch = Some(shapes);
    coseg_nn::Runtime::cpu_or_all_cores(None);
    let (dataset, plan_seconds) =
        sphere_dataset("bench-prior-step", shapes * STEPS_PER_EPOCH, batch / shapes, &config, None)?;
    let out = Location::parse("memory://bench-prior-step/prior")?;
    let options = coseg_prior::TrainOptions {
        category: "sphere".into(),
        holdout: 0.0,
        epochs: Some(epochs + 1),
        second_thread: false,
    };
    let summary = coseg_prior::train(&config, &text, &dataset, &out, &options, &mut |_| {})?;
    let mut times: Vec<f64> = summary.metadata.epoch_seconds[1..].to_vec();
    times.sort_by(f64::total_cmp);
    let per_step = times[times.len() / 2] / STEPS_PER_EPOCH as f64;
    Ok((per_step * 1e3, plan_seconds / (shapes * STEPS_PER_EPOCH) as f64 * 1e3))
}

/// A dataset of `shapes` spheres (category "sphere") sampled to the preset's point count, each
/// with one human segmentation that gives `parts` training samples: `parts` bands of equal
/// area along y, or for `parts = 1` a cap too small to train on and the rest. With
/// `mesh_file`, the sphere is written there as an OFF mesh and every shape is its sample (the
/// co-segmentation's `regions` read the shapes' meshes); without, the shapes name no file.
/// Returns it and the total seconds spent computing the shapes' grouping plans.
pub fn sphere_dataset(
    name: &str,
    shapes: usize,
    parts: usize,
    config: &coseg_prior::PriorConfig,
    mesh_file: Option<&std::path::Path>,
) -> anyhow::Result<(coseg_store::Dataset, f64)> {
    use coseg_store::{Dataset, DatasetWriter, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord};
    let root = Location::parse(&format!("memory://{name}/data"))?;
    let mut writer = DatasetWriter::create(&root)?;
    let sphere = sphere_mesh(20_000);
    if let Some(file) = mesh_file {
        let faces: Vec<Vec<u32>> = sphere.triangles().iter().map(|t| t.to_vec()).collect();
        coseg_ingest::formats::off::write_off(file, sphere.vertices(), &faces)?;
    }
    let face_count = sphere.face_count();
    let mesh = coseg_geometry::Shape::Mesh(sphere);
    let mut plan_seconds = 0.0;
    for i in 0..shapes {
        let sampled = coseg_geometry::sample_shape(&mesh, config.points, i as u64)?;
        let points = sampled.points;
        let started = std::time::Instant::now();
        coseg_prior::GroupingPlan::compute(&points, config)?;
        plan_seconds += started.elapsed().as_secs_f64();
        // A sphere's area is uniform in y, so equal steps in y give equal-area bands.
        let labels: Vec<i32> = points
            .iter()
            .map(|p| match parts {
                0 | 1 => i32::from(p[1] > 0.98),
                n => (((p[1] + 1.0) / 2.0 * n as f32) as i32).clamp(0, n as i32 - 1),
            })
            .collect();
        let mut record = ShapeRecord::example("sphere", &format!("s{i}"));
        match mesh_file {
            Some(file) => {
                record.source_uri = file.display().to_string();
                record.source_element = sampled.source_element.as_str().into();
                record.element_count = face_count as u32;
                record.source_index = sampled.source_index;
            }
            None => {
                record.element_count = config.points as u32;
                record.source_index = vec![0; config.points];
            }
        }
        record.points = points;
        writer.add_shape(record)?;
        writer.add_segmentation(SegmentationRecord {
            category: "sphere".into(),
            shape_id: format!("s{i}"),
            segmentation_id: "human-0".into(),
            kind: SegmentationKind::Human,
            point_labels: labels,
            element_labels: None,
            label_names: None,
            provenance: None,
        })?;
    }
    writer.commit(Manifest::default())?;
    Ok((Dataset::open(&root)?, plan_seconds))
}

/// Times co-segmentation as `coseg cosegment` runs it on `shapes` spheres, with an untrained
/// prior of `prior_preset` (the time does not depend on the weights). Returns the median
/// seconds per optimisation step (after the first), the whole run's seconds, and the steps.
pub fn coseg_run(
    prior_preset: &std::path::Path,
    coseg_preset: &std::path::Path,
    shapes: usize,
    epochs: usize,
) -> anyhow::Result<(f64, f64, usize)> {
    let prior_config = coseg_prior::PriorConfig::from_file(prior_preset)?;
    let config = coseg_cosegment::CosegConfig::from_file(coseg_preset)?;
    coseg_nn::Runtime::cpu_or_all_cores(None);
    // The shipped presets make the labels whole over each mesh's regions, which reads it.
    let meshes = tempfile::tempdir()?;
    let mesh_file = meshes.path().join("sphere.off");
    let (dataset, _) = sphere_dataset("bench-coseg", shapes, 2, &prior_config, Some(&mesh_file))?;
    let vs = coseg_nn::tch::nn::VarStore::new(coseg_nn::tch::Device::Cpu);
    let network = coseg_prior::PartPrior::new(&vs.root(), &prior_config);
    coseg_nn::seeded_init(&vs, 0);
    let metadata = coseg_prior::TrainingMetadata {
        category: "sphere".into(),
        data: "memory://bench-coseg/data".into(),
        shapes: Vec::new(),
        held_out: Vec::new(),
        samples: 0,
        epochs_target: 1,
        epochs_completed: 1,
        epoch_losses: vec![0.0],
        epoch_seconds: vec![0.0],
        adam_steps: 0,
        coseg_version: String::new(),
    };
    let prior = coseg_prior::TrainedPrior::frozen(prior_config, metadata, vs, network);
    let options =
        coseg_cosegment::CosegOptions { category: "sphere".into(), epochs: Some(epochs), ..Default::default() };
    let mut last = std::time::Instant::now();
    let mut step_times = Vec::new();
    let result = coseg_cosegment::cosegment(&prior, &dataset, &config, &options, &mut |e| {
        if matches!(e, coseg_cosegment::CosegEvent::Step { .. }) {
            step_times.push(last.elapsed().as_secs_f64());
        }
        last = std::time::Instant::now();
    })?;
    let steps = step_times.len();
    let mut times: Vec<f64> = step_times.into_iter().skip(1).collect();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    Ok((median, result.seconds, steps))
}

/// The fixed part of the job-scale benchmark's jobs.
#[derive(Debug, Clone)]
pub struct JobSettings {
    pub prior: std::path::PathBuf,
    pub coseg: std::path::PathBuf,
    pub epochs: usize,
    pub batch: usize,
    pub overlap: usize,
}

impl JobSettings {
    /// Writes a job over `shapes` synthetic chairs into `dir/<name>.toml`: with `given`, it
    /// reuses that prior; without, it trains one (2 epochs). With `raw`, the chairs are read
    /// from that `coseg synth` folder (generated once, outside the timed job); without, the
    /// job generates them itself.
    pub fn write_job(
        &self,
        dir: &std::path::Path,
        name: &str,
        shapes: usize,
        given: Option<&std::path::Path>,
        raw: Option<&std::path::Path>,
    ) -> anyhow::Result<std::path::PathBuf> {
        let absolute = |p: &std::path::Path| std::fs::canonicalize(p).map(|p| p.display().to_string());
        let prior = match given {
            Some(at) => format!("given = \"{}\"", at.display()),
            None => "format = \"components\"\npath = \"{out}/raw/components/{category}\"\nepochs = 2".to_string(),
        };
        let (prior_config, coseg_config) = (absolute(&self.prior)?, absolute(&self.coseg)?);
        let points = coseg_prior::PriorConfig::from_file(&self.prior)?.points;
        let (synth, input) = match raw {
            Some(raw) => (String::new(), format!("{}/coseg", raw.display())),
            None => (format!("[synth]\ncategories = [\"chair\"]\nshapes = {shapes}\n"), "{out}/raw/coseg".to_string()),
        };
        let text = format!(
            "name = \"{name}\"\nout = \"unused\"\n{synth}\
             [input]\nformat = \"coseg\"\npath = \"{input}\"\npoints = {points}\n\
             [prior]\n{prior}\nconfig = \"{prior_config}\"\n\
             [cosegment]\nconfig = \"{coseg_config}\"\nk = 4\nepochs = {epochs}\n\
             [batches]\nstrategy = \"chain\"\nsize = {batch}\noverlap = {overlap}\n",
            epochs = self.epochs,
            batch = self.batch,
            overlap = self.overlap,
        );
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, text)?;
        Ok(file)
    }
}

/// What this host computes and copies per second: the figures every speed claim is read
/// beside, since the development hosts differ by 2–3× (`coseg-bench host`).
#[derive(Debug, Clone, PartialEq)]
pub struct HostFigures {
    /// libtorch single-precision matrix multiply (2048 × 2048), at 1 and 2 threads.
    pub sgemm_gflops: [f64; 2],
    /// A 256 MiB buffer copied in memory.
    pub copy_gb_per_s: f64,
    /// How the host's kernels round, at one thread (`coseg_nn::Runtime::numerics`): hosts
    /// that print different ones give one job different labels, so quality figures from them
    /// differ by more than the code does.
    pub numerics: String,
}

impl HostFigures {
    /// Best of a few repetitions each (the least disturbed by whatever else runs). Leaves
    /// libtorch's thread count as it found it.
    pub fn measure() -> Self {
        use coseg_nn::tch::{Kind, Tensor};
        let n = 2048i64;
        let before = coseg_nn::tch::get_num_threads();
        let a = Tensor::ones([n, n], (Kind::Float, coseg_nn::tch::Device::Cpu)) * 0.5;
        let mut sgemm_gflops = [0.0; 2];
        for (slot, threads) in sgemm_gflops.iter_mut().zip([1, 2]) {
            coseg_nn::tch::set_num_threads(threads);
            let _warm = a.matmul(&a);
            let best = (0..4)
                .map(|_| {
                    let start = std::time::Instant::now();
                    let c = a.matmul(&a);
                    let secs = start.elapsed().as_secs_f64();
                    drop(c);
                    secs
                })
                .fold(f64::INFINITY, f64::min);
            *slot = 2.0 * (n as f64).powi(3) / best / 1e9;
        }
        coseg_nn::tch::set_num_threads(before);
        let numerics = coseg_nn::host_numerics_or_reason();
        let bytes = 256usize << 20;
        let source = vec![1u8; bytes];
        let mut target = vec![0u8; bytes];
        let best = (0..5)
            .map(|_| {
                let start = std::time::Instant::now();
                target.copy_from_slice(&source);
                std::hint::black_box(&target);
                start.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min);
        Self { sgemm_gflops, copy_gb_per_s: bytes as f64 / best / 1e9, numerics }
    }

    /// The lines printed at the top of every `coseg-bench` report.
    pub fn lines(&self) -> String {
        format!(
            "host: sgemm {:.0} GFLOP/s at 1 thread, {:.0} at 2 (libtorch, 2048 × 2048)\nhost: memory copy {:.1} GB/s (256 MiB)\nhost: libtorch numerics {}",
            self.sgemm_gflops[0], self.sgemm_gflops[1], self.copy_gb_per_s, self.numerics
        )
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_co_segmentation_benchmark_runs_the_shipped_preset() {
        // coseg-fast makes its labels whole over each mesh's regions, so the spheres must
        // name a mesh that can be read (they named none, and the runner failed on it).
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let (per_step, total, steps) =
            super::coseg_run(&root.join("configs/prior-fast.toml"), &root.join("configs/coseg-fast.toml"), 2, 1)
                .unwrap();
        assert_eq!(steps, 1, "two shapes, one epoch, one minibatch");
        assert!(per_step.is_nan() && total > 0.0, "one step has no median after the first: {per_step} {total}");
    }
}
