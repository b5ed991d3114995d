//! The libtorch side of coseg: the runtime every network shares (thread budget, device) and
//! the PointNet++ building blocks (`pointnet`), which gather with precomputed indices.
//!
//! ```
//! let runtime = coseg_nn::Runtime::cpu(1);
//! let report = runtime.self_check()?;
//! assert_eq!(report.threads, 1);
//! # Ok::<(), coseg_nn::NnError>(())
//! ```

pub mod pointnet;

mod batch_norm;
mod init;
mod optim;
mod singular;
mod weights;
pub use batch_norm::{BATCH_NORM_MOMENTUM, batch_norm_config, recompute_batch_norm_statistics};
pub use init::{seeded_dropout, seeded_init};
pub use optim::Adam;
pub use singular::{SingularPair, top_singular_pairs, top_singular_values};
pub use weights::{WeightMismatch, load_archive_exact, load_exact};

use tch::{Device, Kind, Tensor};

/// The allocator every coseg binary declares as `#[global_allocator]`. It replaces `malloc`
/// for the whole process, libtorch included, and keeps the pages it frees (set in
/// `.cargo/config.toml`). With glibc's allocator, each training step handed its large
/// activation buffers back to the kernel and faulted them in, zeroed, on the next step: a
/// prior-authors step of 16 × 2048 points took 8.8 s, of which most was the kernel clearing
/// pages; with this allocator it takes about 2.7 s. The cost is that a process keeps its peak
/// memory until it exits.
#[cfg(target_os = "linux")]
pub use tikv_jemallocator::Jemalloc as TensorAllocator;

pub use tch;

/// The text of a caught panic: tch reports a libtorch error by panicking (its calls without
/// `f_`), so a thread or task that runs libtorch ends with one of these.
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_string()))
        .unwrap_or_else(|| "unknown panic".into())
}

#[derive(Debug, thiserror::Error)]
pub enum NnError {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("libtorch self-check computed {got}, expected {expected}")]
    SelfCheck { got: f64, expected: f64 },
    #[error("libtorch panicked: {0}")]
    Panicked(String),
    #[error("a matrix of shape {got:?} where {expected} was expected")]
    Shape { expected: &'static str, got: Vec<i64> },
    #[error("a matrix holds a NaN or an infinity")]
    NonFinite,
}

/// The libtorch settings of one worker. libtorch's thread pool is process-wide, so a job
/// with W workers on C cores gives each `max(1, C / W)` threads instead of letting every
/// worker take all cores.
#[derive(Debug, Clone, Copy)]
pub struct Runtime {
    pub device: Device,
    pub threads: usize,
}

/// What `Runtime::self_check` found.
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeReport {
    pub threads: usize,
    pub mkl: bool,
    pub openmp: bool,
}

impl Runtime {
    /// A CPU runtime with an explicit thread count (at least 1). Call it on every thread that
    /// runs libtorch: the intra-op thread count is per calling thread, while the inter-op
    /// pool is per process and libtorch refuses to set it twice, so it is set once.
    pub fn cpu(threads: usize) -> Self {
        static INTEROP: std::sync::Once = std::sync::Once::new();
        let threads = threads.max(1);
        tch::set_num_threads(threads as i32);
        INTEROP.call_once(|| tch::set_num_interop_threads(1));
        Self { device: Device::Cpu, threads }
    }

    /// A CPU runtime with `threads`, or with every core when none is given (one worker).
    pub fn cpu_or_all_cores(threads: Option<usize>) -> Self {
        Self::cpu(threads.unwrap_or_else(|| Self::threads_per_worker(1)))
    }

    /// Threads per worker when `workers` share this machine's cores.
    pub fn threads_per_worker(workers: usize) -> usize {
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        (cores / workers.max(1)).max(1)
    }

    /// Runs a tiny computation through libtorch to prove the library loads and computes.
    pub fn self_check(&self) -> Result<RuntimeReport, NnError> {
        let a = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).reshape([2, 2]);
        let got = a.matmul(&a).sum(Kind::Double).f_double_value(&[])?;
        let expected = 7.0 + 10.0 + 15.0 + 22.0;
        if (got - expected).abs() > 1e-9 {
            return Err(NnError::SelfCheck { got, expected });
        }
        Ok(RuntimeReport {
            threads: tch::get_num_threads() as usize,
            mkl: tch::utils::has_mkl(),
            openmp: tch::utils::has_openmp(),
        })
    }

    /// A fingerprint of how this host's libtorch and MKL round: the bits of a fixed
    /// computation made of the kernels the networks and the loss use (matrix products, a 1×1
    /// convolution, batch norm, ReLU, max-pool, softmax and its gradient, elementwise
    /// functions, the loss's singular values and their gradient, distances), hashed. The same
    /// code, data and seeds give the same labels to the digit on one host, but other labels
    /// where the kernels round otherwise: on one AVX-512 host the demo gave 0.0628 / 0.1154
    /// with its own kernels and 0.1320 / 0.0744 with `MKL_CBWR=AVX2`, because MKL's SVD
    /// rounded otherwise (bench/README.md, session 39). The loss has since computed its
    /// singular values itself ([`top_singular_values`]), and that host gives one fingerprint
    /// and one set of labels under every `MKL_CBWR` path but `COMPATIBLE` (session 40). Runs
    /// whose fingerprints differ are not expected to give the same labels; equal ones make it
    /// likely, not certain (a kernel outside the set can still differ). It depends on the
    /// thread count, as the computations do.
    ///
    /// Callers that report the host use [`host_numerics`], which computes it as a job's tasks
    /// compute, at one thread.
    pub fn numerics(&self) -> Result<String, NnError> {
        let wave = |n: i64, step: f64| (Tensor::arange(n, (Kind::Float, self.device)) * step).sin();
        let mut computed = Vec::new();
        let weights = wave(64 * 131, 0.37).reshape([64, 131]);
        computed.push(weights.matmul(&wave(131 * 2048, 0.011).reshape([131, 2048])));
        let square = wave(1024 * 1024, 0.0007).reshape([1024, 1024]);
        computed.push(square.matmul(&square));
        let kernel = wave(128 * 64, 0.23).reshape([128, 64, 1, 1]).set_requires_grad(true);
        let grouped = wave(4 * 64 * 512 * 32, 0.0013).reshape([4, 64, 512, 32]);
        let convolved = grouped.conv2d(&kernel, None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
        let normalised = convolved.batch_norm(
            None::<Tensor>,
            None::<Tensor>,
            None::<Tensor>,
            None::<Tensor>,
            true,
            0.1,
            1e-5,
            false,
        );
        let pooled = normalised.relu().amax(3, false);
        let log_soft = pooled.log_softmax(1, Kind::Float);
        (log_soft.square().mean(Kind::Float) + pooled.exp().mean(Kind::Float)).backward();
        computed.extend([pooled.detach(), log_soft.detach(), kernel.grad()]);
        let values = wave(8 * 300 * 2048, 0.00091).reshape([8, 300, 2048]);
        computed.extend([
            values.sigmoid(),
            values.tanh(),
            (values.abs() + 1e-3).log().sqrt(),
            values.softmax(1, Kind::Float),
            values.sum_dim_intlist(2, false, Kind::Float),
        ]);
        // The loss's rank: its values are computed apart from libtorch, so what is hashed is
        // the product that carries its gradient back.
        let descriptors = wave(24 * 128, 0.31).reshape([24, 128]).set_requires_grad(true);
        let [first, second] = top_singular_values(&descriptors)?;
        (&second / (&first + 1e-8)).backward();
        computed.extend([first.detach().view([1]), second.detach().view([1]), descriptors.grad()]);
        let cloud = wave(8 * 2048 * 3, 0.017).reshape([8, 2048, 3]);
        computed.push(Tensor::cdist(&cloud, &cloud.narrow(1, 0, 512), 2.0, None));
        let features = wave(8 * 512 * 64, 0.05).reshape([8, 512, 64]);
        computed.push(features.bmm(&features.transpose(1, 2)));
        // FNV-1a over every value's bits, in order.
        let mut hash = 0xcbf2_9ce4_8422_2325u64;
        for tensor in &computed {
            let bits = Vec::<f32>::try_from(&tensor.flatten(0, -1).contiguous())?;
            for byte in bits.iter().flat_map(|v| v.to_bits().to_le_bytes()) {
                hash = (hash ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
            }
        }
        Ok(format!("{hash:016x}"))
    }
}

/// This host's [`Runtime::numerics`] at one thread, as a job's tasks compute by default
/// (`[compute] threads_per_task`), on a thread of its own: a runtime sets its calling
/// thread's libtorch thread count, which the caller's is left at.
pub fn host_numerics() -> Result<String, NnError> {
    std::thread::spawn(|| Runtime::cpu(1).numerics())
        .join()
        .map_err(|panic| NnError::Panicked(panic_message(&*panic)))?
}

/// [`host_numerics`] for a report, which goes on without it: the fingerprint, or why it was
/// not computed.
pub fn host_numerics_or_reason() -> String {
    host_numerics().unwrap_or_else(|e| format!("not computed ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// libtorch's thread count is the process's, and this crate's tests run side by side in
    /// one process: a test that sets it, or whose bits depend on it staying put, holds this.
    pub(crate) fn libtorch_threads_held() -> std::sync::MutexGuard<'static, ()> {
        static THREADS: std::sync::Mutex<()> = std::sync::Mutex::new(());
        THREADS.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    #[test]
    fn libtorch_computes_with_the_requested_threads() {
        let _held = libtorch_threads_held();
        let report = Runtime::cpu(2).self_check().unwrap();
        assert_eq!(report.threads, 2);
    }

    #[test]
    fn the_numerics_fingerprint_repeats_itself() {
        let _held = libtorch_threads_held();
        let runtime = Runtime::cpu(1);
        let first = runtime.numerics().unwrap();
        assert_eq!(first.len(), 16);
        assert_eq!(runtime.numerics().unwrap(), first);
        assert_eq!(host_numerics().unwrap(), first, "the host's is the one-thread fingerprint");
    }

    #[test]
    #[allow(clippy::panic)]
    fn a_caught_panic_gives_its_text() {
        let formatted = std::panic::catch_unwind(|| panic!("shape {} of {}", 3, 4)).unwrap_err();
        assert_eq!(panic_message(&*formatted), "shape 3 of 4");
        let literal = std::panic::catch_unwind(|| panic!("static text")).unwrap_err();
        assert_eq!(panic_message(&*literal), "static text");
        let other = std::panic::catch_unwind(|| std::panic::panic_any(7u8)).unwrap_err();
        assert_eq!(panic_message(&*other), "unknown panic");
    }
}
