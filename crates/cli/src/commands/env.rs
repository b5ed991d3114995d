use anyhow::Context;

#[derive(Debug, clap::Args)]
pub struct EnvArgs {
    /// libtorch threads to use (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(args: EnvArgs) -> anyhow::Result<()> {
    let threads = args.threads.unwrap_or_else(|| coseg_nn::Runtime::threads_per_worker(1));
    let report = coseg_nn::Runtime::cpu(threads).self_check().context("libtorch self-check failed")?;
    println!("coseg {}", env!("CARGO_PKG_VERSION"));
    println!("libtorch: ok (CPU, {} threads, MKL {}, OpenMP {})", report.threads, report.mkl, report.openmp);
    // Where two hosts print different fingerprints, the same job gives them different labels.
    let numerics = coseg_nn::host_numerics().context("libtorch numerics check failed")?;
    println!(
        "libtorch numerics: {numerics} (one thread; a host that prints another rounds otherwise: its labels may differ)"
    );
    Ok(())
}
