#[cfg(target_os = "linux")]
#[global_allocator]
static ALLOCATOR: coseg_nn::TensorAllocator = coseg_nn::TensorAllocator;

fn main() -> std::process::ExitCode {
    coseg_cli::run()
}
