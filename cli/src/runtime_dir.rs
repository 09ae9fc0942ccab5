//! A private runtime folder for the Vulkan loader.
//!
//! On a machine without a desktop session (CI, containers, ssh) `XDG_RUNTIME_DIR` is unset,
//! and the loader's Wayland probe prints `error: XDG_RUNTIME_DIR is invalid or not set in the
//! environment.` twice before every render, the first thing a new user reads. It is no error
//! of ours and hides nothing when silenced this way: `ctwin` gives the loader what it asks for,
//! a private folder (`$TMPDIR/ctwin-runtime-UID`, mode 0700), by running itself once more with
//! the variable set. Everything else the loader or the driver prints still comes through.

/// Set when the process was started again by [`ensure`], so that it happens once at most.
const RESTARTED: &str = "CTWIN_RUNTIME_DIR_SET";

/// Make sure `XDG_RUNTIME_DIR` names a folder; when it does not, run this process again with
/// it set (does not return then). Anything that fails leaves the process as it was.
pub fn ensure() {
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt};
        use std::os::unix::process::CommandExt;
        let usable = std::env::var_os("XDG_RUNTIME_DIR")
            .map(std::path::PathBuf::from)
            .is_some_and(|p| p.is_absolute() && p.is_dir());
        if usable || std::env::var_os(RESTARTED).is_some() {
            return;
        }
        let Ok(uid) = std::fs::metadata("/proc/self").map(|m| m.uid()) else {
            return;
        };
        let dir = std::env::temp_dir().join(format!("ctwin-runtime-{uid}"));
        let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        // Only a folder of our own, closed to others, will do.
        let private = std::fs::symlink_metadata(&dir)
            .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o077 == 0);
        let Ok(exe) = std::env::current_exe() else {
            return;
        };
        if private {
            // `exec` returns only if it failed; then carry on as we are.
            let _ = std::process::Command::new(exe)
                .args(std::env::args_os().skip(1))
                .env("XDG_RUNTIME_DIR", &dir)
                .env(RESTARTED, "1")
                .exec();
        }
    }
}
