//! `CTWIN_PROFILE`: the renderer's timing spans (`render_frame`, `render_regions`, per lens
//! `mesh`, `gpu`, `convert`) printed on stderr as each closes, with its busy time.
//!
//! `CTWIN_PROFILE=1` prints ctwin's spans at debug level; any other value is an
//! `EnvFilter` directive (`CTWIN_PROFILE=ctwin_render=debug,zenoh=info`). Without it, nothing
//! is installed here and zenoh's own `RUST_LOG` log is what a run may print.

use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::format::FmtSpan;

/// Install the span printer when `CTWIN_PROFILE` asks for it; whether it did.
pub(crate) fn from_env() -> bool {
    let Some(value) = std::env::var_os("CTWIN_PROFILE") else {
        return false;
    };
    let value = value.to_string_lossy();
    let directives = match value.trim() {
        "" | "1" | "true" => "ctwin_render=debug",
        other => other,
    };
    let filter = match EnvFilter::try_new(directives) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("warning: CTWIN_PROFILE={value}: {e}; profiling ctwin_render instead");
            EnvFilter::new("ctwin_render=debug")
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_span_events(FmtSpan::CLOSE)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init()
        .is_ok()
}
