// Bakes the MuJoCo library directory into the binaries and tests as an rpath, so they run
// without LD_LIBRARY_PATH (which cargo would override anyway).
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
