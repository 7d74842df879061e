// Installed beside torch, the module finds libtorch in the torch wheel
// (site-packages/torch/lib) and its CUDA runtime in the nvidia wheel, so that `import torch`
// and `import diffmorl_agent` share one libtorch; MuJoCo comes from the mujoco wheel. A build
// inside the checkout also has the absolute rpath of .cargo/config.toml.
fn main() {
    for dir in ["torch/lib", "nvidia/cu13/lib", "mujoco"] {
        println!("cargo:rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/../{dir}");
    }
}
