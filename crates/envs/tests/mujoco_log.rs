//! MuJoCo's warnings leave no `MUJOCO_LOG.TXT` in the working directory: a simulation
//! made unstable by a NaN action warns (on the console) and writes no file. A test binary
//! of its own, since it changes the process's working directory.

#[test]
fn an_unstable_simulation_writes_no_log_file_into_the_working_directory() {
    let dir = tempfile::tempdir().unwrap();
    std::env::set_current_dir(dir.path()).unwrap();
    let mut env = diffmorl_envs::make_env("MO-HalfCheetah-v2").unwrap();
    env.reset(0);
    let nan = vec![f64::NAN; env.spec().act_dim];
    for _ in 0..3 {
        env.step(&nan);
    }
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(
        left.is_empty(),
        "files left in the working directory: {left:?}"
    );
}
