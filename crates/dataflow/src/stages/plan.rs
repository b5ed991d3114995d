//! A category's batch plan, stored before any batch runs and extended, never rewritten, when
//! shapes are added.
use super::*;

impl Stages {
    pub(super) fn plan_file(&mut self, category: &str) -> Result<String, JobError> {
        let b = self.job.batches.clone();
        let order = serde_json::to_string(&b.order).unwrap_or_default();
        let strategy = serde_json::to_string(&b.strategy).unwrap_or_default();
        let (size, overlap, seed) = (b.size.to_string(), b.overlap.to_string(), b.seed.to_string());
        let dataset = self.dataset_key()?;
        let mut parts = vec![strategy, size, overlap, seed, order, dataset];
        if let Some(sample) = b.sample {
            parts.push(format!("sample:{sample}"));
        }
        let plan_key = key(&parts.iter().map(String::as_str).collect::<Vec<_>>());
        Ok(self.layout.plan_file(&CategoryKey::of(category), &plan_key))
    }

    /// The category's batch plan: the stored one, extended by batches for shapes it does not
    /// cover yet (so finished batches stay valid), or a new one. Stored before any batch runs.
    /// With a category model, shapes the plan does not hold are the model's to label: the
    /// plan is never extended, and `[batches] sample` makes a new one over that many shapes.
    pub(super) fn fix_plan(&mut self, category: &str) -> Result<Rc<OverlapPlan>, JobError> {
        let file = self.plan_file(category)?;
        let dataset = self.dataset()?;
        let shapes = dataset.read_shapes(category)?;
        let ids: Vec<String> = shapes.iter().map(|s| s.shape_id.clone()).collect();
        let b = self.job.batches.clone();
        let stored = self.read_plan(&file)?;
        let plan = match stored {
            Some(plan) => {
                if let Some(gone) = plan.shape_ids.iter().find(|id| !ids.contains(id)) {
                    return Err(stage_error(
                        "plan",
                        format!(
                            "{}: shape '{gone}' of the stored plan is no longer in {category}",
                            self.layout.root().child(&file).url()
                        ),
                    ));
                }
                let new: Vec<String> = ids.iter().filter(|id| !plan.shape_ids.contains(id)).cloned().collect();
                if new.is_empty() || self.job.model.is_some() { plan } else { plan.extended(&new, b.size, b.overlap)? }
            }
            None => {
                let descriptor_order = || {
                    let descriptors: Vec<Vec<f32>> = shapes.iter().map(|s| global_descriptor(&s.points)).collect();
                    similarity_order(&descriptors).into_iter().map(|i| ids[i].clone()).collect::<Vec<String>>()
                };
                let sampled = match b.sample {
                    Some(n) if n < ids.len() => Some(spread_sample(&descriptor_order(), n)),
                    _ => None,
                };
                let ordered: Vec<String> = match (sampled, b.order) {
                    (Some(sample), ShapeOrder::Descriptor) => sample,
                    (Some(sample), ShapeOrder::Dataset) => {
                        ids.iter().filter(|id| sample.contains(id)).cloned().collect()
                    }
                    (None, ShapeOrder::Dataset) => ids,
                    (None, ShapeOrder::Descriptor) => descriptor_order(),
                };
                OverlapPlan::new(b.strategy, &ordered, b.size, b.overlap, b.seed)?
            }
        };
        self.layout.root().put(&file, to_json("plan", &plan)?.into())?;
        let plan = Rc::new(plan);
        self.plans.insert(category.to_string(), plan.clone());
        Ok(plan)
    }

    pub(super) fn read_plan(&self, file: &str) -> Result<Option<OverlapPlan>, JobError> {
        let Some(bytes) = self.layout.root().get(file)? else { return Ok(None) };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| stage_error("plan", format!("{}: {e}", self.layout.root().child(file).url())))
    }

    pub(super) fn plan(&mut self, category: &str) -> Result<Rc<OverlapPlan>, JobError> {
        if let Some(plan) = self.plans.get(category) {
            return Ok(plan.clone());
        }
        let file = self.plan_file(category)?;
        let plan = self
            .read_plan(&file)?
            .ok_or_else(|| stage_error("plan", format!("{}: no plan", self.layout.root().child(&file).url())))?;
        let plan = Rc::new(plan);
        self.plans.insert(category.to_string(), plan.clone());
        Ok(plan)
    }
}

/// `n` of `ordered` at even steps along it (its first and, for `n` > 1, its last), so a
/// sample of a descriptor order spans the category's variety.
fn spread_sample(ordered: &[String], n: usize) -> Vec<String> {
    let len = ordered.len();
    if n >= len {
        return ordered.to_vec();
    }
    (0..n).map(|i| ordered[if n == 1 { 0 } else { i * (len - 1) / (n - 1) }].clone()).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_sample_spreads_along_the_order_without_repeats() {
        let ids: Vec<String> = (0..10).map(|i| i.to_string()).collect();
        let picked = super::spread_sample(&ids, 4);
        assert_eq!(picked, ["0", "3", "6", "9"]);
        let mut distinct = super::spread_sample(&ids, 9);
        distinct.dedup();
        assert_eq!(distinct.len(), 9);
        assert_eq!(super::spread_sample(&ids, 20).len(), 10);
    }
}
