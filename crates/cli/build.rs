// With the `cuda` feature, the binary links libtorch_cuda.so even though no symbol of it is
// referenced: its static initialisers register the CUDA kernels and device, and the linker's
// default --as-needed would drop it (tch's torch-sys names it, but only as-needed). Without the
// feature the binary needs no CUDA library beyond the runtime libtorch_cpu loads.
fn main() {
    println!("cargo:rerun-if-env-changed=CARGO_FEATURE_CUDA");
    if std::env::var_os("CARGO_FEATURE_CUDA").is_some() {
        println!("cargo:rustc-link-arg-bins=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
    }
}
