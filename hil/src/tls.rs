//! Mutual TLS on every link: who may reach the robot at all.
//!
//! Without it anyone who reaches the robot's port can publish `servo_jv` to it. With the
//! robot-connection file's `tls_ca`, `tls_cert` and `tls_key`, every endpoint is a secure
//! one, `quic/robot.lab:7447` (QUIC: TLS 1.3 over UDP, quinn) or `tls/robot.lab:7447` (TLS
//! over TCP, rustls), and both ends of each link show a certificate that the shared
//! authority signed: a listener refuses a peer without one or with one from another
//! authority during the handshake, before any Zenoh message; a dialling side checks that the
//! listener's certificate names the host it dialled (`verify_name_on_connect`), so the
//! robot's and the router's certificates carry their host names or addresses as subject
//! alternative names. One certificate and key serve a process both as listener and as
//! dialler.
//!
//! Prefer `quic/`: zenoh 1.10's `tls/` link reads and writes one rustls stream from two tasks
//! at once (eclipse-zenoh/zenoh#2557, open), and under the closed loop's two-way traffic its
//! links break within seconds ("TX task failed: handshake not complete"); its handshake, and
//! so who it lets in, is sound.
//!
//! TLS decides who may connect; the robot's allow-list (`[robot] allow`) decides which of
//! those connected may command it. How a lab makes its certificates: `docs/robot.md`.

use crate::error::HilError;
use crate::robot_config::TlsFiles;
use std::path::Path;

/// The schemes of Zenoh's endpoints that carry TLS: TLS over TCP, and QUIC (TLS 1.3 over
/// UDP, the same certificates).
pub const TLS_SCHEMES: [&str; 2] = ["tls/", "quic/"];

fn is_secure(endpoint: &str) -> bool {
    TLS_SCHEMES.iter().any(|s| endpoint.starts_with(s))
}

/// Set `config`'s TLS link for `tls`, after checking that the endpoints agree with it (all
/// `tls/` with TLS, none without) and that its three files hold what they should.
pub fn configure(
    config: &mut zenoh::Config,
    tls: Option<&TlsFiles>,
    endpoints: &[&String],
) -> Result<(), HilError> {
    let Some(tls) = tls else {
        if let Some(e) = endpoints.iter().find(|e| is_secure(e)) {
            return Err(HilError::Config(format!(
                "{e} is a TLS endpoint: give the robot-connection file's [transport] tls_ca, \
                 tls_cert and tls_key"
            )));
        }
        return Ok(());
    };
    if let Some(e) = endpoints.iter().find(|e| !is_secure(e)) {
        return Err(HilError::Config(format!(
            "{e}: with mutual TLS on ([transport] tls_ca, tls_cert, tls_key) every endpoint is \
             a quic/… or tls/… one (a plain tcp/ link would let anyone in)"
        )));
    }
    let ca = pem_path(&tls.ca, "tls_ca", "CERTIFICATE")?;
    let cert = pem_path(&tls.cert, "tls_cert", "CERTIFICATE")?;
    let key = pem_path(&tls.key, "tls_key", "PRIVATE KEY")?;
    let link = "transport/link/tls";
    let settings = [
        ("root_ca_certificate", ca.as_str()),
        ("listen_certificate", cert.as_str()),
        ("listen_private_key", key.as_str()),
        ("connect_certificate", cert.as_str()),
        ("connect_private_key", key.as_str()),
    ];
    for (name, value) in settings {
        insert(config, &format!("{link}/{name}"), &json_string(value))?;
    }
    insert(config, &format!("{link}/enable_mtls"), "true")?;
    insert(config, &format!("{link}/verify_name_on_connect"), "true")
}

fn insert(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), HilError> {
    config
        .insert_json5(key, value)
        .map_err(|e| HilError::Config(format!("{key} = {value}: {e}")))
}

/// `path` as a string Zenoh can read, once its file is known to be a PEM file holding a
/// `what` block (Zenoh's own message for a missing or wrong file names neither the key nor
/// the file).
fn pem_path(path: &Path, key: &str, what: &str) -> Result<String, HilError> {
    let text = path.to_str().ok_or_else(|| {
        HilError::Config(format!(
            "[transport] {key}: {} is not valid UTF-8",
            path.display()
        ))
    })?;
    let bytes = std::fs::read(path).map_err(|e| {
        HilError::Config(format!(
            "[transport] {key}: cannot read {}: {e}",
            path.display()
        ))
    })?;
    let begin = format!("-----BEGIN {what}-----");
    let has_block = String::from_utf8_lossy(&bytes)
        .lines()
        .any(|l| l.trim() == begin || (what == "PRIVATE KEY" && is_key_line(l.trim())));
    if !has_block {
        return Err(HilError::Config(format!(
            "[transport] {key}: {} holds no PEM \"{what}\" block",
            path.display()
        )));
    }
    Ok(text.to_string())
}

/// PKCS#8 (`PRIVATE KEY`), RSA and SEC1 (`RSA PRIVATE KEY`, `EC PRIVATE KEY`): what rustls
/// reads.
fn is_key_line(line: &str) -> bool {
    line.starts_with("-----BEGIN ") && line.ends_with(" PRIVATE KEY-----")
}

/// A JSON string literal of `s`.
fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn files(dir: &Path, ca: &str, cert: &str, key: &str) -> TlsFiles {
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        TlsFiles {
            ca: write("ca.pem", ca),
            cert: write("me.pem", cert),
            key: write("me.key", key),
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ctwin-tls-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    const CERT: &str = "-----BEGIN CERTIFICATE-----\nAA==\n-----END CERTIFICATE-----\n";
    const KEY: &str = "-----BEGIN PRIVATE KEY-----\nAA==\n-----END PRIVATE KEY-----\n";

    #[test]
    fn a_tls_endpoint_without_certificates_is_an_error_naming_the_keys() {
        let e = configure(
            &mut zenoh::Config::default(),
            None,
            &[&"tls/127.0.0.1:7447".to_string()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("tls_ca"), "{e}");
        assert!(configure(&mut zenoh::Config::default(), None, &[&"tcp/a:1".into()]).is_ok());
    }

    #[test]
    fn with_tls_a_plain_tcp_endpoint_is_refused() {
        let dir = scratch("plain");
        let tls = files(&dir, CERT, CERT, KEY);
        let e = configure(
            &mut zenoh::Config::default(),
            Some(&tls),
            &[&"tcp/127.0.0.1:7447".to_string()],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("tcp/127.0.0.1:7447") && e.contains("tls/"),
            "{e}"
        );
    }

    #[test]
    fn a_missing_or_wrong_file_names_its_key() {
        let dir = scratch("wrong");
        let endpoint = "tls/127.0.0.1:7447".to_string();
        let mut tls = files(&dir, CERT, CERT, CERT);
        let e = configure(&mut zenoh::Config::default(), Some(&tls), &[&endpoint])
            .unwrap_err()
            .to_string();
        assert!(e.contains("tls_key") && e.contains("PRIVATE KEY"), "{e}");
        tls.ca = dir.join("nowhere.pem");
        let e = configure(&mut zenoh::Config::default(), Some(&tls), &[&endpoint])
            .unwrap_err()
            .to_string();
        assert!(e.contains("tls_ca") && e.contains("nowhere.pem"), "{e}");
    }

    #[test]
    fn good_files_set_mutual_tls() {
        let dir = scratch("good");
        let ec_key = "-----BEGIN EC PRIVATE KEY-----\nAA==\n-----END EC PRIVATE KEY-----\n";
        let tls = files(&dir, CERT, CERT, ec_key);
        let mut config = zenoh::Config::default();
        configure(
            &mut config,
            Some(&tls),
            &[&"tls/127.0.0.1:7447".to_string()],
        )
        .unwrap();
        let mtls = config.get_json("transport/link/tls/enable_mtls").unwrap();
        assert_eq!(mtls, "true");
        let ca = config
            .get_json("transport/link/tls/root_ca_certificate")
            .unwrap();
        assert_eq!(ca, json_string(tls.ca.to_str().unwrap()));
    }

    #[test]
    fn json_strings_escape_quotes_and_backslashes() {
        assert_eq!(json_string(r#"a"b\c"#), r#""a\"b\\c""#);
    }
}
