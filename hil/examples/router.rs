//! A Zenoh router configured as ROS 2's `rmw_zenohd` is by default, for trying ctwin's client
//! mode without ROS: `cargo run --release -p ctwin-hil --example router -- tcp/127.0.0.1:7447`,
//! then `ctwin serve … --robot-config FILE --connect tcp/127.0.0.1:7447` and
//! `ctwin run … --robot tcp/127.0.0.1:7447 --robot-config FILE` with `mode = "client"`.
//! Ctrl-C (or end of input) stops it.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let listen = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "tcp/127.0.0.1:7447".into());
    let router = ctwin_hil::node::open_router(&listen)?;
    eprintln!("router {} listening on {listen}", router.zid());
    // Block until stdin closes or the process is stopped.
    let mut line = String::new();
    while std::io::stdin().read_line(&mut line)? > 0 {
        line.clear();
    }
    std::thread::sleep(std::time::Duration::from_secs(u64::MAX / 4));
    Ok(())
}
