//! A training step whose two encoders run side by side. With `[msg] indicator = false` the
//! MSG encoder and the whole-shape encoder both see a batch's distinct shapes alone and share
//! no variable, so a step runs them as graphs of their own: both forwards, the head's
//! forward and backward down to the two encoders' outputs, then both encoders' backwards from
//! the gradients that reached those outputs. The whole-shape encoder's half runs on the
//! training thread or, where a job has a worker with nothing to do in its stage, on a second
//! thread (issue 15: a category's prior trained on one core while the other waited). On the
//! PSB chairs with prior-fast either encoder is about 30% of a step's CPU time (the head, on
//! every row, is the largest part and needs both), so a step takes at best about 0.7 of its
//! time on one thread; which encoder goes to the second thread made no difference beyond
//! noise (`bench/README.md`).
//!
//! Either way each encoder computes the same operations on tensors of the same values, and
//! the head's gradients at the encoders' outputs are what the one graph gave them, so a
//! prior trained on one thread or two is the same to the bit, and the same as the one graph
//! this replaces (tests below and in `train`): labels do not depend on `-w`.
use std::sync::mpsc;
use std::thread::JoinHandle;

use coseg_nn::tch::{Kind, Tensor};

use crate::PriorError;
use crate::network::{PartPrior, PlanBatch, PriorOutput, ShapeEncoderNet};
use crate::train::TrainingBatch;

/// What the whole-shape encoder's half of a step is asked to do.
enum Request {
    Forward(PlanBatch),
    Backward(Tensor),
}

/// The whole-shape encoder's half of every training step: here, or on a second thread that
/// holds a second handle on the encoder's variables (`ShapeEncoderNet::sharing_parameters`).
pub(crate) struct ShapeBranch<'a> {
    encoder: &'a ShapeEncoderNet,
    helper: Option<Helper>,
    /// The last forward's output, with its graph, until its backward (here only).
    pending: Option<Tensor>,
    /// The last forward's output without its graph, until the step takes it (here only).
    features: Option<Result<Tensor, PriorError>>,
}

struct Helper {
    requests: mpsc::Sender<Request>,
    replies: mpsc::Receiver<Result<Tensor, PriorError>>,
    thread: Option<JoinHandle<()>>,
}

impl<'a> ShapeBranch<'a> {
    /// `second_thread`: run the encoder's half on a thread of its own, with `threads` libtorch
    /// threads (the training thread's own count).
    pub(crate) fn new(encoder: &'a ShapeEncoderNet, second_thread: bool, threads: usize) -> Result<Self, PriorError> {
        let helper = second_thread.then(|| Helper::spawn(encoder.sharing_parameters(), threads)).transpose()?;
        Ok(Self { encoder, helper, pending: None, features: None })
    }

    fn start_forward(&mut self, plans: PlanBatch) -> Result<(), PriorError> {
        match &mut self.helper {
            Some(helper) => helper.send(Request::Forward(plans)),
            None => {
                self.features = Some(forward(self.encoder, &plans, &mut self.pending));
                Ok(())
            }
        }
    }

    /// The features of the forward started last, without their graph.
    fn features(&mut self) -> Result<Tensor, PriorError> {
        match &mut self.helper {
            Some(helper) => helper.reply()?,
            None => self.features.take().unwrap_or_else(|| Err(PriorError::Internal("no forward to take".into()))),
        }
    }

    fn start_backward(&mut self, grad: Tensor) -> Result<(), PriorError> {
        match &mut self.helper {
            Some(helper) => helper.send(Request::Backward(grad)),
            None => {
                backward(&mut self.pending, &grad);
                Ok(())
            }
        }
    }

    fn finish_backward(&mut self) -> Result<(), PriorError> {
        match &mut self.helper {
            Some(helper) => helper.reply()?.map(drop),
            None => Ok(()),
        }
    }
}

impl Helper {
    fn spawn(encoder: ShapeEncoderNet, threads: usize) -> Result<Self, PriorError> {
        let (requests, inbox) = mpsc::channel::<Request>();
        let (outbox, replies) = mpsc::channel::<Result<Tensor, PriorError>>();
        let thread = std::thread::Builder::new()
            .name("prior-shape-encoder".into())
            .spawn(move || {
                coseg_nn::Runtime::cpu(threads);
                let mut pending = None;
                for request in inbox {
                    let reply = match request {
                        Request::Forward(plans) => forward(&encoder, &plans, &mut pending),
                        Request::Backward(grad) => {
                            backward(&mut pending, &grad);
                            Ok(Tensor::new())
                        }
                    };
                    if outbox.send(reply).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| PriorError::Internal(format!("cannot start the whole-shape encoder's thread: {e}")))?;
        Ok(Self { requests, replies, thread: Some(thread) })
    }

    fn send(&mut self, request: Request) -> Result<(), PriorError> {
        self.requests.send(request).map_err(|_| self.stopped())
    }

    fn reply(&mut self) -> Result<Result<Tensor, PriorError>, PriorError> {
        self.replies.recv().map_err(|_| self.stopped())
    }

    /// The error of a helper whose thread ended (it panicked: libtorch's errors do).
    fn stopped(&mut self) -> PriorError {
        let why = match self.thread.take().map(JoinHandle::join) {
            Some(Err(panic)) => coseg_nn::panic_message(&*panic),
            _ => "it ended".into(),
        };
        PriorError::Internal(format!("the whole-shape encoder's training thread stopped: {why}"))
    }
}

impl Drop for Helper {
    /// Closes the requests, so the thread's loop ends, and waits for it: its handles on the
    /// encoder's variables are gone when training returns.
    fn drop(&mut self) {
        self.requests = mpsc::channel().0;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The encoder's training forward; keeps the output with its graph in `pending` and gives
/// it back without.
fn forward(encoder: &ShapeEncoderNet, plans: &PlanBatch, pending: &mut Option<Tensor>) -> Result<Tensor, PriorError> {
    let features = encoder.forward_t(plans, true)?;
    let detached = features.detach();
    *pending = Some(features);
    Ok(detached)
}

/// The backward of `pending`'s graph from `grad`, the gradient at its output.
fn backward(pending: &mut Option<Tensor>, grad: &Tensor) {
    if let Some(output) = pending.take() {
        backward_from(&output, grad);
    }
}

/// Backpropagates `grad` (the gradient at `output`) through `output`'s graph: the gradient
/// of Σ output·grad at `output` is `grad` exactly (1 · grad), so the graph's backward sees
/// what a backward of one graph through `output` saw.
fn backward_from(output: &Tensor, grad: &Tensor) {
    (output * grad).sum(Kind::Float).backward();
}

/// A step's encoders after the forward: the MSG encoder's output with its graph (the
/// whole-shape encoder's is in its branch) and the leaves the head saw in their place.
pub(crate) struct EncodersApart {
    msg: Tensor,
    msg_leaf: Tensor,
    shape_leaf: Tensor,
}

impl TrainingBatch {
    /// `forward(network, true)` with the two encoders apart (see the module's docs): the
    /// network's output, and what `EncodersApart::backward` needs once the loss's backward
    /// has run. The branch is `network`'s (`PartPrior::shape_encoder_apart`).
    pub(crate) fn forward_apart(
        &self,
        network: &PartPrior,
        branch: &mut ShapeBranch<'_>,
    ) -> Result<(PriorOutput, EncodersApart), PriorError> {
        branch.start_forward(self.shapes.sharing())?;
        let msg = network.shape_msg_features(&self.shapes, true).ok_or_else(|| {
            PriorError::Internal("encoders apart, but the MSG encoder's features depend on the indicator".into())
        })?;
        let msg_leaf = msg.detach().set_requires_grad(true);
        let shape_leaf = branch.features()?.set_requires_grad(true);
        let output = network.forward_with_features(
            &self.indicator,
            &shape_leaf.index_select(0, &self.shape_rows),
            msg_leaf.index_select(0, &self.shape_rows),
            true,
        );
        Ok((output, EncodersApart { msg, msg_leaf, shape_leaf }))
    }
}

impl EncodersApart {
    /// Both encoders' backwards from the gradients the loss's backward left at their
    /// outputs, side by side when the branch has a thread of its own.
    pub(crate) fn backward(self, branch: &mut ShapeBranch<'_>) -> Result<(), PriorError> {
        branch.start_backward(self.shape_leaf.grad())?;
        backward_from(&self.msg, &self.msg_leaf.grad());
        branch.finish_backward()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::{GroupingPlan, PlanBatch, PriorConfig};
    use coseg_geometry::SeededRng;
    use coseg_nn::tch::{Device, nn};

    /// The tests' tiny preset with an MSG encoder of the points alone, and dropout on.
    fn preset() -> PriorConfig {
        let text = include_str!("../tests/fixtures/prior-tiny.toml")
            .replace("[msg]\n", "[msg]\nindicator = false\n")
            .replace("dropout = 0.0", "dropout = 0.2");
        PriorConfig::from_toml_str(&text, "prior-tiny-points-alone.toml").unwrap()
    }

    /// Two shapes, three rows (parts) of the first and one of the second, grouped for `config`.
    fn batch(config: &PriorConfig) -> TrainingBatch {
        let mut rng = SeededRng::new(7);
        let shapes: Vec<Vec<[f32; 3]>> = (0..2)
            .map(|_| (0..config.points).map(|_| [0, 1, 2].map(|_| rng.range_f64(-1.0, 1.0) as f32)).collect())
            .collect();
        let plans: Vec<GroupingPlan> = shapes.iter().map(|p| GroupingPlan::compute(p, config).unwrap()).collect();
        let rows = [0usize, 0, 0, 1];
        let stack = |of: &[usize]| {
            let points: Vec<&[[f32; 3]]> = of.iter().map(|&i| &shapes[i][..]).collect();
            let plans: Vec<&GroupingPlan> = of.iter().map(|&i| &plans[i]).collect();
            PlanBatch::new(&points, &plans, Device::Cpu)
        };
        let n = config.points;
        let clean: Vec<i64> = (0..rows.len() * n).map(|i| i64::from((i / 7) % 3 == 0)).collect();
        let noisy: Vec<f32> =
            clean.iter().map(|&c| if rng.range_f64(0.0, 1.0) < 0.2 { 1.0 - c as f32 } else { c as f32 }).collect();
        TrainingBatch {
            rows: stack(&rows),
            shapes: stack(&[0, 1]),
            shape_rows: Tensor::from_slice(&[0i64, 0, 0, 1]),
            indicator: Tensor::from_slice(&noisy).view([rows.len() as i64, n as i64]),
            clean: Tensor::from_slice(&clean).view([rows.len() as i64, n as i64]),
        }
    }

    /// How a step is run: one graph, the encoders apart here, or apart on two threads.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Way {
        OneGraph,
        Apart { second_thread: bool },
    }

    /// Every variable (weights and batch-norm statistics) and every gradient after two
    /// training steps taken `way`, from the same seeded start.
    fn after_two_steps(way: Way) -> Vec<(String, Vec<f32>)> {
        // One libtorch thread on each side, as a job's task computes.
        coseg_nn::Runtime::cpu(1);
        let config = preset();
        let batch = batch(&config);
        let vs = nn::VarStore::new(Device::Cpu);
        let network = PartPrior::new(&vs.root(), &config);
        coseg_nn::seeded_init(&vs, 3);
        network.seed_dropout(11);
        let mut adam = coseg_nn::Adam::new(&vs, 1e-2);
        let encoder = network.shape_encoder_apart().unwrap();
        let mut branch = ShapeBranch::new(encoder, way == Way::Apart { second_thread: true }, 1).unwrap();
        for _ in 0..2 {
            let (out, apart) = match way {
                Way::OneGraph => (batch.forward(&network, true).unwrap(), None),
                Way::Apart { .. } => batch.forward_apart(&network, &mut branch).map(|(o, a)| (o, Some(a))).unwrap(),
            };
            let loss = out.log_probs.nll_loss_nd::<Tensor>(&batch.clean, None, coseg_nn::tch::Reduction::Mean, -100);
            adam.zero_grad();
            loss.backward();
            if let Some(apart) = apart {
                apart.backward(&mut branch).unwrap();
            }
            adam.step();
        }
        let variables = vs.variables();
        let mut out: Vec<(String, Vec<f32>)> = Vec::new();
        for (name, t) in &variables {
            out.push((name.clone(), Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()));
            if t.grad().defined() {
                out.push((format!("{name}.grad"), Vec::<f32>::try_from(t.grad().flatten(0, -1)).unwrap()));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    #[test]
    fn encoders_trained_apart_here_or_on_a_second_thread_give_the_one_graphs_bits() {
        let one_graph = after_two_steps(Way::OneGraph);
        assert!(one_graph.iter().any(|(name, _)| name.starts_with("msg") && name.ends_with(".grad")));
        assert!(one_graph.iter().any(|(name, _)| name.starts_with("shape_sa0") && name.ends_with(".grad")));
        assert!(one_graph.iter().any(|(name, _)| name.ends_with("running_mean")));
        for way in [Way::Apart { second_thread: false }, Way::Apart { second_thread: true }] {
            let apart = after_two_steps(way);
            assert_eq!(apart.len(), one_graph.len(), "{way:?}");
            for ((name, a), (_, b)) in apart.iter().zip(&one_graph) {
                // Bit for bit: `==` on the floats' bits, not a tolerance.
                let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{way:?}: {name} differs from the one graph's");
            }
        }
    }

    #[test]
    fn an_encoder_failing_on_the_second_thread_is_an_error_of_the_step_not_a_hang() {
        coseg_nn::Runtime::cpu(1);
        let config = preset();
        // Plans of a preset whose whole-shape encoder groups all points at its first level,
        // where this network's samples centroids.
        let mut other = config.clone();
        other.shape_encoder = crate::ShapeEncoder::Ssg {
            levels: vec![crate::SaLevel { centroids: None, radius: 0.0, samples: 0, mlp: vec![64], raw_mlp: None }],
            propagation: vec![vec![32]],
            out: 32,
        };
        let batch = batch(&other);
        let vs = nn::VarStore::new(Device::Cpu);
        let network = PartPrior::new(&vs.root(), &config);
        for second_thread in [false, true] {
            let mut branch = ShapeBranch::new(network.shape_encoder_apart().unwrap(), second_thread, 1).unwrap();
            let err = batch.forward_apart(&network, &mut branch).err().unwrap().to_string();
            assert!(err.contains("its grouping plan has none"), "second thread {second_thread}: {err}");
        }
    }
}
