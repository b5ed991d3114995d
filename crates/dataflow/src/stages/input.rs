//! Built-in data and the ingest of the job's input (and of `--add`'s shapes), each made again
//! when the job asks for other inputs than its record names.
use super::*;

impl Stages {
    /// Generates the job's built-in data (into a local folder below the output).
    pub fn synth(&self) -> Result<StageOutcome, JobError> {
        let Some(synth) = &self.job.synth else { return Ok(StageOutcome::Reused) };
        let raw = Path::new(&self.out_dir).join(RunLayout::RAW);
        let at = Location::parse(&raw.display().to_string())?;
        let inputs = Inputs::from([
            ("categories".into(), synth.categories.join(",")),
            ("shapes".into(), synth.shapes.to_string()),
            ("seed".into(), synth.seed.to_string()),
        ]);
        remake_unless_current(&at, "synth", &inputs, || {
            let categories =
                synth.categories.iter().map(|c| coseg_synth::Category::parse(c)).collect::<Result<Vec<_>, _>>()?;
            let options = coseg_synth::SynthOptions { categories, shapes: synth.shapes, seed: synth.seed };
            coseg_synth::generate(&raw, &options)?;
            Ok(())
        })
    }

    pub(super) fn input_options(&self) -> IngestOptions {
        IngestOptions {
            points: self.job.input.points,
            categories: self.job.input.categories.clone(),
            ..IngestOptions::default()
        }
    }

    /// The shapes of `input` the job ingests.
    fn select_input(&self, input: &str) -> Result<Vec<SourceShape>, JobError> {
        Ok(coseg_ingest::select(self.job.input.format, Path::new(input), &self.input_options())?)
    }

    /// What the dataset is ingested from: the `selected` shapes of `input`.
    pub(super) fn ingest_inputs(&self, input: &str, selected: &[SourceShape]) -> Result<Inputs, JobError> {
        let i = &self.job.input;
        Ok(Inputs::from([
            ("format".into(), i.format.name().to_string()),
            ("path".into(), input.to_string()),
            ("files".into(), sources_fingerprint(input, selected)?),
            ("points".into(), i.points.to_string()),
            ("categories".into(), if i.categories.is_empty() { "all".into() } else { i.categories.join(",") }),
        ]))
    }

    /// Ingests the input (and merges `--add`'s shapes into it); returns how, and the
    /// categories.
    pub fn ingest(&mut self) -> Result<(StageOutcome, Vec<String>), JobError> {
        let at = self.dataset_at();
        let input = self.job.expand(&self.job.input.path, &self.out_dir, "");
        let selected = self.select_input(&input)?;
        let inputs = self.ingest_inputs(&input, &selected)?;
        let mut outcome = remake_unless_current(&at, "ingest", &inputs, || {
            let (input_format, options) = (self.job.input.format, self.input_options());
            let run = || ingest_selected(&selected, input_format, Path::new(&input), &at, &options, &mut |_| {});
            // The job's other workers wait while one ingests: the sampling gets every core of
            // the host, not this process's share (`run` sizes the global pool to that share).
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            match rayon::ThreadPoolBuilder::new().num_threads(cores).build() {
                Ok(pool) => pool.install(run)?,
                Err(_) => run()?,
            };
            Ok(())
        })?;
        if let Some(url) = self.add.clone()
            && self.merge_added(&url)?
            && outcome.reused()
        {
            outcome = StageOutcome::Computed(format!("shapes added from {url}"));
        }
        let dataset = Dataset::open(&at)?;
        let mut names = Vec::new();
        for category in dataset.categories() {
            names.push(dataset.category(&category)?.name.clone());
        }
        Ok((outcome, names))
    }

    /// Ingests `url` (the job's input format) beside the dataset and merges shapes not yet
    /// in it into their categories. Returns whether anything was merged: adding the same
    /// folder again is a no-op, a shape id that the category has from another source is an
    /// error.
    pub(super) fn merge_added(&mut self, url: &str) -> Result<bool, JobError> {
        // Made again when the folder's files are not the ones it was ingested from: shapes
        // put in the folder since are then added too, not left out by an earlier ingest.
        let added_at = self.layout.added(&key(&[url]));
        let selected = self.select_input(url)?;
        let inputs = self.ingest_inputs(url, &selected)?;
        remake_unless_current(&added_at, "add", &inputs, || {
            let (format, options) = (self.job.input.format, self.input_options());
            ingest_selected(&selected, format, Path::new(url), &added_at, &options, &mut |_| {})?;
            Ok(())
        })?;
        let added = Dataset::open(&added_at)?;
        let at = self.dataset_at();
        let dataset = Dataset::open(&at)?;
        let mut writer: Option<DatasetWriter> = None;
        let mut rewritten = Vec::new();
        for category in added.categories() {
            let name = added.category(&category)?.name.clone();
            let old_shapes =
                if dataset.categories().contains(&category) { dataset.read_shapes(&category)? } else { Vec::new() };
            let mut new_shapes = Vec::new();
            for shape in added.read_shapes(&category)? {
                match old_shapes.iter().find(|s| s.shape_id == shape.shape_id) {
                    // Added before, from the same file as it is now.
                    Some(old) if *old == shape => {}
                    // Its batches were co-segmented from what it was: replacing it would
                    // leave them describing another shape.
                    Some(old) if old.source_uri == shape.source_uri => {
                        return Err(stage_error(
                            "add",
                            format!(
                                "{}: shape '{}' of {name} has changed since it joined the job; a changed \
                                 shape needs the job run again into a new output (or its own new id)",
                                shape.source_uri, shape.shape_id
                            ),
                        ));
                    }
                    Some(old) => {
                        return Err(stage_error(
                            "add",
                            format!(
                                "{}: shape '{}' of {name} is already in the job, from {}",
                                shape.source_uri, shape.shape_id, old.source_uri
                            ),
                        ));
                    }
                    None => new_shapes.push(shape),
                }
            }
            if new_shapes.is_empty() {
                continue;
            }
            let new_ids: Vec<String> = new_shapes.iter().map(|s| s.shape_id.clone()).collect();
            let w = match &mut writer {
                Some(w) => w,
                None => writer.insert(DatasetWriter::create(&at)?),
            };
            let old_segs = if old_shapes.is_empty() { Vec::new() } else { dataset.read_segmentations(&category)? };
            let new_segs = added.read_segmentations(&category)?.into_iter().filter(|s| new_ids.contains(&s.shape_id));
            for shape in old_shapes.into_iter().chain(new_shapes) {
                w.add_shape(shape)?;
            }
            for seg in old_segs.into_iter().chain(new_segs) {
                w.add_segmentation(seg)?;
            }
            tracing::info!(category = name, added = new_ids.len(), "merged added shapes");
            rewritten.push(CategoryKey::of(&name));
        }
        match writer {
            Some(w) => {
                let produced_by = serde_json::json!({"stage": "add", "from": url});
                // The rewritten categories keep their skip records (the commit replaces them).
                let skipped = dataset
                    .manifest()
                    .skipped
                    .iter()
                    .filter(|s| rewritten.contains(&CategoryKey::of(&s.category)))
                    .cloned()
                    .collect();
                w.commit(Manifest { produced_by, skipped, ..Manifest::default() })?;
                self.dataset = None;
                Ok(true)
            }
            None => Ok(false),
        }
    }
}
