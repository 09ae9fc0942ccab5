//! A Zenoh router configured as ROS 2's `rmw_zenohd` by default, for trying the client-mode
//! path without ROS: `cargo run --release -p ctwin-hil --example router -- [ENDPOINT]
//! [CA CERT KEY]` (default `tcp/127.0.0.1:7447`; with the three PEM files and a `quic/`
//! endpoint it takes only peers whose certificate the authority signed). It runs until
//! stopped.

use ctwin_hil::robot_config::TlsFiles;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let listen = args
        .first()
        .cloned()
        .unwrap_or_else(|| "tcp/127.0.0.1:7447".into());
    let tls = match &args[1.min(args.len())..] {
        [] => None,
        [ca, cert, key] => Some(TlsFiles {
            ca: ca.into(),
            cert: cert.into(),
            key: key.into(),
        }),
        _ => return Err("usage: router [ENDPOINT] [CA CERT KEY]".into()),
    };
    let router = ctwin_hil::node::open_router(&listen, tls.as_ref())?;
    eprintln!("router {} listening on {listen}", router.zid());
    // Block until stdin closes or the process is stopped.
    let mut line = String::new();
    while std::io::stdin().read_line(&mut line)? > 0 {
        line.clear();
    }
    std::thread::sleep(std::time::Duration::from_secs(u64::MAX / 4));
    Ok(())
}
