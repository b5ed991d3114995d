//! A category's batch plan, stored before any batch runs and extended, never rewritten, when
//! shapes are added.
use super::*;

impl Stages {
    pub(super) fn plan_file(&mut self, category: &str) -> Result<String, JobError> {
        let b = &self.job.batches;
        let order = serde_json::to_string(&b.order).unwrap_or_default();
        let strategy = serde_json::to_string(&b.strategy).unwrap_or_default();
        let (size, overlap, seed) = (b.size.to_string(), b.overlap.to_string(), b.seed.to_string());
        let dataset = self.dataset_key()?;
        let plan_key = key(&[&strategy, &size, &overlap, &seed, &order, &dataset]);
        Ok(self.layout.plan_file(&CategoryKey::of(category), &plan_key))
    }

    /// The category's batch plan: the stored one, extended by batches for shapes it does not
    /// cover yet (so finished batches stay valid), or a new one. Stored before any batch runs.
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
                if new.is_empty() { plan } else { plan.extended(&new, b.size, b.overlap)? }
            }
            None => {
                let ordered: Vec<String> = match b.order {
                    ShapeOrder::Dataset => ids,
                    ShapeOrder::Descriptor => {
                        let descriptors: Vec<Vec<f32>> = shapes.iter().map(|s| global_descriptor(&s.points)).collect();
                        similarity_order(&descriptors).into_iter().map(|i| ids[i].clone()).collect()
                    }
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
