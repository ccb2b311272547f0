//! The GPU tests need an adapter. Without one this test fails (as does every GPU test), with
//! the install command, unless `CCOGUIDE_ALLOW_NO_GPU=1` waives the GPU tests; then it passes
//! and says on the terminal that they did not run.

use crate::common;

#[test]
fn the_gpu_tests_have_an_adapter() {
    match common::gpu_adapter() {
        Ok(adapter) => eprintln!("GPU tests run on {adapter}"),
        Err(why) if common::no_gpu_allowed() => common::loud(&format!(
            "*** GPU TESTS NOT RUN ({}=1): {why}. The CPU/GPU equivalence, the GPU lockstep \
             Monte Carlo and the service's GPU fallback went unchecked; `{}` installs a driver. ***",
            common::ALLOW_NO_GPU,
            common::GPU_INSTALL
        )),
        Err(why) => panic!("{}", common::no_gpu_message("The GPU test suite", why)),
    }
}
