//! A category's prior: trained (or resumed) on its keyed training data, or a given one checked.
use super::*;

impl Stages {
    /// Trains (or resumes, or reuses) the category's prior and fixes its batch plan; returns
    /// how the prior came to be, and the number of batches. `second_thread`: training may
    /// take a second core (`TrainOptions::second_thread`; the prior is the same either way).
    pub fn prior(&mut self, category: &str, second_thread: bool) -> Result<(StageOutcome, usize), JobError> {
        let key_name = CategoryKey::of(category);
        let outcome = match &self.job.prior.source {
            // A given prior is only checked: it loads, and it is one of this category's.
            PriorSource::Given { .. } => {
                let prior = self.category_prior(category)?;
                let expected = self.job.prior.category.as_deref().unwrap_or(category);
                if !coseg_prior::same_category(&prior.trained_on, expected) {
                    return Err(stage_error(
                        "prior",
                        format!(
                            "{}: a prior of '{}', not of '{expected}'",
                            self.prior_at(category)?.url(),
                            prior.trained_on
                        ),
                    ));
                }
                StageOutcome::Reused
            }
            PriorSource::Train { format, path, geometric_parts } => {
                let format = *format;
                let prior_data_at = self.layout.prior_data(&key_name);
                let input = self.job.expand(path, &self.out_dir, key_name.as_str());
                let points = self.presets.prior.points;
                // Only the prior's category is read (of the PSB's, or the MeshCNN folder's
                // sets): its data is not made again when another category's files change.
                let wanted = self.job.prior.category.as_deref().unwrap_or(category);
                // The collection is read once: its categories, the selection, the ingest.
                let discovered = coseg_ingest::discover(format, Path::new(&input))?;
                let found = coseg_ingest::category_names(&discovered);
                let prior_category =
                    found.iter().find(|c| coseg_prior::same_category(c, wanted)).cloned().ok_or_else(|| {
                        stage_error(
                            "prior",
                            format!("{input}: no category '{wanted}' (categories found: {})", found.join(", ")),
                        )
                    })?;
                let options = IngestOptions {
                    points,
                    geometric_parts: geometric_parts.clone(),
                    categories: vec![prior_category.clone()],
                    ..IngestOptions::default()
                };
                let selected = coseg_ingest::select_from(discovered, format, Path::new(&input), &options)?;
                let mut data_inputs = Inputs::from([
                    ("format".into(), format.name().to_string()),
                    ("path".into(), input.clone()),
                    // The category's files name the category (the prior's own inputs name
                    // it too): the demo's data, one category to a folder, keeps its key.
                    ("files".into(), sources_fingerprint(&input, &selected)?),
                    ("points".into(), points.to_string()),
                ]);
                // Only when asked for: the keys of jobs without them stay what they were.
                if !geometric_parts.is_empty() {
                    let counts: Vec<String> = geometric_parts.iter().map(usize::to_string).collect();
                    data_inputs.insert("geometric parts".into(), counts.join(","));
                }
                remake_unless_current(&prior_data_at, "prior data", &data_inputs, || {
                    ingest_selected(&selected, format, Path::new(&input), &prior_data_at, &options, &mut |_| {})?;
                    Ok(())
                })?;
                let prior_data = Dataset::open(&prior_data_at)?;
                // Epochs are not an input: training resumes, or goes on to more epochs.
                let inputs = Inputs::from([
                    ("preset".into(), key(&[&self.presets.prior_text])),
                    ("data".into(), inputs_key(&data_inputs)),
                    ("category".into(), prior_category.clone()),
                    ("threads per task".into(), self.job.compute.threads_per_task.to_string()),
                ]);
                let at = self.prior_at(category)?;
                let stale = make_ready(&at, &inputs)?;
                if stale.is_some() {
                    // Recorded first: a prior killed mid-way resumes from its checkpoint.
                    record(&at, "prior", &inputs)?;
                }
                tracing::info!(category, second_thread, "training the prior");
                let options = TrainOptions {
                    category: prior_category,
                    holdout: 0.0,
                    epochs: self.job.prior.epochs,
                    second_thread,
                };
                let p = &self.presets;
                let epochs_run = train(&p.prior, &p.prior_text, &prior_data, &at, &options, &mut |_| {})?.epochs_run;
                match (stale, epochs_run) {
                    (Some(why), _) => StageOutcome::Computed(why),
                    (None, 0) => StageOutcome::Reused,
                    (None, n) => StageOutcome::Computed(format!("resumed, {n} epochs left")),
                }
            }
        };
        let plan = self.fix_plan(category)?;
        Ok((outcome, plan.batches.len()))
    }

    /// Where the category's prior is: the given one, or the one this job trains.
    pub(super) fn prior_at(&self, category: &str) -> Result<Location, JobError> {
        let key_name = CategoryKey::of(category);
        Ok(match &self.job.prior.source {
            PriorSource::Given { path } => {
                Location::existing(&self.job.expand(path, &self.out_dir, key_name.as_str()))?
            }
            PriorSource::Train { .. } => self.layout.prior(&key_name),
        })
    }

    pub(super) fn category_prior(&mut self, category: &str) -> Result<Rc<CategoryPrior>, JobError> {
        if let Some(prior) = self.priors.get(category) {
            return Ok(prior.clone());
        }
        let prior = TrainedPrior::load(&self.prior_at(category)?, coseg_nn::tch::Device::Cpu)?;
        // The prior's identity for batch keys: its preset and everything training recorded.
        let metadata = serde_json::to_string(&prior.metadata).map_err(|e| stage_error("prior", e.to_string()))?;
        let key = format!("{}:{metadata}", prior.config.name);
        let mut prior = prior;
        let trained_on = prior.metadata.category.clone();
        // A cross-category prior (`[prior] category`) is this category's by the job's word:
        // co-segmentation refuses a prior of another category, which is what the job asks
        // for here. The key above keeps the category it was trained on.
        if self.job.prior.category.as_deref().is_some_and(|c| coseg_prior::same_category(&trained_on, c)) {
            prior.metadata.category = category.to_string();
        }
        let prior = Rc::new(CategoryPrior { prior, key, trained_on });
        self.priors.insert(category.to_string(), prior.clone());
        Ok(prior)
    }
}
