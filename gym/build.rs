//! Bakes MuJoCo's library folder into the rpath of this package's binaries and tests,
//! so they run without `LD_LIBRARY_PATH`. The folder comes from `MUJOCO_DYNAMIC_LINK_DIR`
//! (set by `.cargo/config.toml`; filled by `scripts/setup.sh`).
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
