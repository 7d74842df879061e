// The installed module finds MuJoCo in the `mujoco` wheel beside it (site-packages/mujoco),
// wherever the environment lives; a build inside the checkout also has the absolute rpath
// of .cargo/config.toml.
fn main() {
    println!("cargo:rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/../mujoco");
}
