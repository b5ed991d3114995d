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
mod weights;
pub use batch_norm::{BATCH_NORM_MOMENTUM, batch_norm_config, recompute_batch_norm_statistics};
pub use init::{seeded_dropout, seeded_init};
pub use optim::Adam;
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn libtorch_computes_with_the_requested_threads() {
        let report = Runtime::cpu(2).self_check().unwrap();
        assert_eq!(report.threads, 2);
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
