//! One batch co-segmented, under a key of everything it depends on.
use super::*;

impl Stages {
    /// Whether a batch starts from the classifier of its category's batch 0.
    pub(super) fn warm_started(&self, index: usize) -> bool {
        index > 0 && self.job.cosegment.warm_start.is_some()
    }

    /// A batch's shape ids and where its result lives (keyed by everything it depends on:
    /// for a warm-started batch, batch 0's key too).
    pub(super) fn batch_location(
        &mut self,
        category: &str,
        index: usize,
    ) -> Result<(Vec<String>, String, Location), JobError> {
        let plan = self.plan_holding(category, index)?;
        let prior = self.category_prior(category)?;
        let batch = plan
            .batches
            .get(index)
            .ok_or_else(|| stage_error("cosegment", format!("{category} has no batch {index}")))?;
        let ids: Vec<String> = batch.iter().map(|&s| plan.shape_ids[s].clone()).collect();
        let epochs = self.job.cosegment.epochs.map(|e| e.to_string()).unwrap_or_default();
        let mut parts = vec![
            self.presets.coseg_text.clone(),
            self.presets.k(category)?.to_string(),
            epochs,
            prior.key.clone(),
            ids.join(","),
            format!("dataset:{}", self.dataset_key()?),
            format!("threads per task:{}", self.job.compute.threads_per_task),
            format!("labels revision:{}", coseg_cosegment::LABELS_REVISION),
        ];
        if let (true, Some(warm)) = (self.warm_started(index), self.job.cosegment.warm_start.clone()) {
            let (_, first_key, _) = self.batch_location(category, 0)?;
            parts.push(format!("warm:{first_key}:{}:{:?}", warm.epochs, warm.learning_rate));
        }
        let refs: Vec<&str> = parts.iter().map(String::as_str).collect();
        let batch_key = key(&refs);
        let at = self.layout.batch(&CategoryKey::of(category), &batch_key);
        Ok((ids, batch_key, at))
    }

    /// Co-segments one batch; `true` when it was already finished.
    pub fn batch(&mut self, category: &str, index: usize) -> Result<bool, JobError> {
        let (ids, _, at) = self.batch_location(category, index)?;
        if at.exists(RunLayout::BATCH_RESULT)? {
            return Ok(true);
        }
        let (init, epochs, learning_rate) = match self.job.cosegment.warm_start.clone() {
            Some(warm) if self.warm_started(index) => {
                let (_, _, first) = self.batch_location(category, 0)?;
                if !first.exists(RunLayout::BATCH_RESULT)? {
                    return Err(stage_error(
                        &format!("cosegment {category} batch {index}"),
                        format!("{}: batch 0, which this batch starts from, is not finished", first.url()),
                    ));
                }
                let rate = warm.learning_rate.unwrap_or(self.presets.coseg.schedule.learning_rate / 10.0);
                (Some(first), Some(warm.epochs), Some(rate))
            }
            _ => (None, self.job.cosegment.epochs, None),
        };
        let prior = self.category_prior(category)?;
        let dataset = self.dataset()?;
        let k = self.presets.k(category)?;
        let options = CosegOptions {
            category: category.to_string(),
            shapes: ids.clone(),
            k: Some(k),
            epochs,
            learning_rate,
            init,
            ..CosegOptions::default()
        };
        let result = cosegment(&prior.prior, &dataset, &self.presets.coseg, &options, &mut |_| {})?;
        if let Some(why) = &result.stopped {
            return Err(stage_error(&format!("cosegment {category} batch {index}"), why.clone()));
        }
        let provenance = serde_json::json!({
            "stage": "cosegment", "batch": index, "shapes": ids, "k": k, "init": result.init,
        });
        write_result(&result, &at, &provenance)?;
        Ok(false)
    }
}
