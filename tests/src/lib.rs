//! Helpers of the end-to-end tests (in `tests/tests/`), which run the real `overtop` binary.

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// Path of the `overtop` binary of this build profile, built once (a no-op when it is up to date).
pub fn overtop_binary() -> PathBuf {
    static BINARY: OnceLock<PathBuf> = OnceLock::new();
    BINARY
        .get_or_init(|| {
            // target/<profile>/deps/<test> → target/<profile>/overtop
            let exe = std::env::current_exe().expect("test executable path");
            let profile_dir = exe
                .parent()
                .and_then(|d| d.parent())
                .expect("target/<profile>");
            let release = profile_dir.file_name().is_some_and(|n| n == "release");
            let mut build = Command::new(env!("CARGO"));
            build.args(["build", "--quiet", "-p", "overtop-api", "--bin", "overtop"]);
            if release {
                build.arg("--release");
            }
            let status = build.status().expect("cargo runs");
            assert!(status.success(), "building overtop failed");
            profile_dir.join(format!("overtop{}", std::env::consts::EXE_SUFFIX))
        })
        .clone()
}

/// A command for the `overtop` binary.
pub fn overtop() -> Command {
    Command::new(overtop_binary())
}
