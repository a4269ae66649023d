//! `rrtqx-ground keys init DIR`: a test certificate authority, a certificate
//! per role (ground, air, sim) and the Zenoh configuration of each role for
//! the secure profile — TLS with mutual authentication on every link, and
//! the access-control list of [`rrtqx_common::access`] — plus the lighter
//! user/password variant in `DIR/usrpwd/`.
//!
//! Each process then runs with `--zenoh-config DIR/<role>.json5` and `tls/`
//! endpoints. The CA key stays in DIR to issue more; for a fleet, use your
//! organisation's PKI and keep only the configuration files.

use anyhow::{bail, Context, Result};
use rand::RngExt;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use rrtqx_common::access::{access_control, Identity};
use rrtqx_common::keys::Role;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand, Debug)]
pub enum KeysAction {
    /// Make a test CA, a certificate and key per role (CN = ground, air,
    /// sim) and a Zenoh configuration per role: DIR/<role>.json5 (TLS with
    /// mutual authentication and the access-control list) and
    /// DIR/usrpwd/<role>.json5 (user/password and the same list).
    Init {
        /// Folder to write; created if missing.
        dir: PathBuf,
        /// A host name or address the certificates are valid for, besides
        /// localhost, 127.0.0.1 and ::1 (repeatable): the address a peer
        /// connects to, e.g. the vehicle's Wi-Fi address.
        #[arg(long = "host", value_name = "NAME")]
        hosts: Vec<String>,
        /// Overwrite files that exist.
        #[arg(long)]
        force: bool,
    },
}

const ROLES: [Role; 3] = [Role::Ground, Role::Air, Role::Sim];

pub fn run(action: &KeysAction) -> i32 {
    match action {
        KeysAction::Init { dir, hosts, force } => match init(dir, hosts, *force) {
            Ok(written) => {
                for f in written {
                    println!("{}", f.display());
                }
                0
            }
            Err(e) => {
                eprintln!("rrtqx-ground keys init: {e:#}");
                crate::commands::EXIT_BAD_INPUT
            }
        },
    }
}

/// Write everything; returns the files written.
pub fn init(dir: &Path, hosts: &[String], force: bool) -> Result<Vec<PathBuf>> {
    let hosts = hosts.iter().map(|h| host_name(h)).collect::<Result<Vec<_>>>()?;
    std::fs::create_dir_all(dir.join("usrpwd"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let dir = dir.canonicalize().with_context(|| format!("resolving {}", dir.display()))?;
    let mut files = Files { force, written: Vec::new() };
    // Refuse before writing anything, so nothing is half replaced.
    if !force {
        for name in planned_files() {
            let path = dir.join(&name);
            if path.exists() {
                bail!("{} exists (give --force to replace the whole set)", path.display());
            }
        }
    }

    let mut ca_params = CertificateParams::new(Vec::<String>::new())?;
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params.distinguished_name.push(DnType::CommonName, "rrtqx test CA");
    ca_params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_key = KeyPair::generate()?;
    let ca_cert = ca_params.self_signed(&ca_key)?;
    files.write(&dir.join("ca.pem"), &ca_cert.pem(), false)?;
    files.write(&dir.join("ca-key.pem"), &ca_key.serialize_pem(), true)?;
    let issuer = Issuer::new(ca_params, ca_key);

    let mut sans = vec!["localhost".to_string(), "127.0.0.1".into(), "::1".into()];
    sans.extend(hosts);
    let mut dictionary = String::new();
    for role in ROLES {
        let name = role.as_str();
        let mut params = CertificateParams::new(sans.clone())
            .with_context(|| format!("a host name in {sans:?}"))?;
        params.distinguished_name.push(DnType::CommonName, name);
        params.extended_key_usages =
            vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        params.use_authority_key_identifier_extension = true;
        let key = KeyPair::generate()?;
        let cert = params.signed_by(&key, &issuer)?;
        let cert_path = dir.join(format!("{name}.pem"));
        let key_path = dir.join(format!("{name}-key.pem"));
        files.write(&cert_path, &cert.pem(), false)?;
        files.write(&key_path, &key.serialize_pem(), true)?;
        let password: String =
            rand::rng().sample_iter(rand::distr::Alphanumeric).take(32).map(char::from).collect();
        dictionary.push_str(&format!("{name}:{password}\n"));
        let [tls, usrpwd] = role_configs(&dir, role, &password);
        files.write(&dir.join(format!("{name}.json5")), &tls, true)?;
        files.write(&dir.join(format!("usrpwd/{name}.json5")), &usrpwd, true)?;
    }
    files.write(&dir.join("usrpwd/passwords.txt"), &dictionary, true)?;
    Ok(files.written)
}

/// A `--host` as the certificates name it: an IP address (as Rust's
/// parser reads it: four decimal octets or IPv6, no octal or short forms),
/// or a DNS name the TLS client accepts (rustls' own check: letters,
/// digits, '-' and '_', labels of 1–63, at most 253 in all, not ending in
/// a number, no wildcard), without a trailing dot.
fn host_name(host: &str) -> Result<String> {
    if let Ok(ip) = host.parse::<std::net::IpAddr>() {
        return Ok(ip.to_string());
    }
    match rustls_pki_types::DnsName::try_from(host) {
        Ok(name) => Ok(name.as_ref().to_string()),
        Err(_) => bail!(
            "--host {host:?} is neither an IP address nor a DNS name (letters, digits, '-', \
             labels separated by '.')"
        ),
    }
}

fn planned_files() -> Vec<String> {
    let mut names = vec!["ca.pem".to_string(), "ca-key.pem".into(), "usrpwd/passwords.txt".into()];
    for role in ROLES {
        let n = role.as_str();
        names.extend([
            format!("{n}.pem"),
            format!("{n}-key.pem"),
            format!("{n}.json5"),
            format!("usrpwd/{n}.json5"),
        ]);
    }
    names
}

/// A role's two configurations, TLS and user/password, for keys in `dir`.
fn role_configs(dir: &Path, role: Role, password: &str) -> [String; 2] {
    let name = role.as_str();
    let (cert, key) = (dir.join(format!("{name}.pem")), dir.join(format!("{name}-key.pem")));
    let tls = tls_config(role, &dir.join("ca.pem"), &cert, &key);
    let usrpwd = usrpwd_config(role, password, &dir.join("usrpwd/passwords.txt"));
    [pretty(&tls), pretty(&usrpwd)]
}

/// What every role's configuration shares: peer mode, the list, and no
/// endpoint of its own. The profile is a star (common::access): air takes
/// `--listen tls/ADDR:PORT` (Zenoh's default, tcp on every interface,
/// would be refused), ground and sim only connect to it. Multicast
/// scouting is off: peers are named, not discovered.
fn base(by: Identity, role: Role) -> Value {
    json!({
        "mode": "peer",
        "listen": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false } },
        "access_control": access_control(by, role),
    })
}

fn tls_config(role: Role, ca: &Path, cert: &Path, key: &Path) -> Value {
    let mut c = base(Identity::CertCommonName, role);
    c["transport"] = json!({
        "link": {
            // TLS on every link: a tcp/ endpoint is refused.
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": ca,
                "listen_certificate": cert,
                "listen_private_key": key,
                "connect_certificate": cert,
                "connect_private_key": key,
                "enable_mtls": true,
                "verify_name_on_connect": true,
            },
        },
    });
    c
}

fn usrpwd_config(role: Role, password: &str, dictionary: &Path) -> Value {
    let mut c = base(Identity::Username, role);
    c["transport"] = json!({
        "auth": {
            "usrpwd": { "user": role.as_str(), "password": password, "dictionary_file": dictionary },
        },
    });
    c
}

fn pretty(v: &Value) -> String {
    // JSON is JSON5; Zenoh reads it as is.
    serde_json::to_string_pretty(v).unwrap_or_default() + "\n"
}

struct Files {
    force: bool,
    written: Vec<PathBuf>,
}

impl Files {
    /// Write `text`, readable by the owner only when `secret`, atomically
    /// (a temporary file renamed into place).
    fn write(&mut self, path: &Path, text: &str, secret: bool) -> Result<()> {
        use std::io::Write;
        use std::os::unix::fs::OpenOptionsExt;
        if path.exists() && !self.force {
            bail!("{} exists (give --force to replace the whole set)", path.display());
        }
        let tmp = path.with_extension("tmp");
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(if secret { 0o600 } else { 0o644 })
            .open(&tmp)
            .with_context(|| format!("writing {}", tmp.display()))?;
        f.write_all(text.as_bytes()).with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all()?;
        std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
        self.written.push(path.to_path_buf());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_role_configs_are_valid_zenoh_configs_and_keys_are_private() {
        let dir = std::env::temp_dir().join(format!("rrtqx-keys-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let written = init(&dir, &["uav1.local".into()], false).unwrap();
        assert_eq!(written.len(), planned_files().len());
        for role in ROLES {
            for f in [format!("{}.json5", role.as_str()), format!("usrpwd/{}.json5", role.as_str())]
            {
                let c = zenoh::Config::from_file(dir.join(&f)).unwrap();
                assert_eq!(c.get_json("access_control/enabled").unwrap(), "true", "{f}");
                assert_eq!(rrtqx_common::link::exposure(&c), None, "{f}");
            }
            use std::os::unix::fs::PermissionsExt;
            let key = dir.join(format!("{}-key.pem", role.as_str()));
            assert_eq!(std::fs::metadata(key).unwrap().permissions().mode() & 0o777, 0o600);
        }
        let dictionary = std::fs::read_to_string(dir.join("usrpwd/passwords.txt")).unwrap();
        assert_eq!(dictionary.lines().count(), 3);
        // A second init does not overwrite the set.
        let again = init(&dir, &[], false).unwrap_err().to_string();
        assert!(again.contains("exists"), "{again}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_host_is_an_address_or_a_domain_name_and_nothing_is_written_otherwise() {
        assert_eq!(host_name("192.168.1.20").unwrap(), "192.168.1.20");
        assert_eq!(host_name("fe80::1").unwrap(), "fe80::1");
        assert_eq!(host_name("uav1.local").unwrap(), "uav1.local");
        assert_eq!(host_name("uav1.local.").unwrap(), "uav1.local");
        assert_eq!(host_name("xn--bcher-kva.example").unwrap(), "xn--bcher-kva.example");
        let dir = std::env::temp_dir().join(format!("rrtqx-keys-bad-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // (what a browser's URL parser reads as an address is refused, not
        // turned into another address: 10.1 would be 10.0.0.1, 192.168.1.020
        // 192.168.1.16)
        let long = "a".repeat(64);
        for bad in [
            "uav 1",
            "",
            "a..b",
            "uav1/x",
            "[::1",
            "a:b",
            "10.1",
            "192.168.1.020",
            "999",
            "0x7f.1",
            "*",
            "*.example.com",
            "a!b",
            "a-.b",
            "Bücher.example",
            &long,
        ] {
            let e = init(&dir, &[bad.into()], false).unwrap_err().to_string();
            assert!(e.contains("neither an IP address nor a DNS name"), "{bad:?}: {e}");
        }
        assert!(!dir.exists(), "a refused host left files behind");
    }

    /// `config/secure/` ships what `keys init /etc/rrtqx/keys` writes, the
    /// passwords left out; `RRTQX_BLESS=1` rewrites it after a change.
    #[test]
    fn the_shipped_examples_are_what_keys_init_writes() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/secure");
        let bless = std::env::var_os("RRTQX_BLESS").is_some();
        for role in ROLES {
            let configs = role_configs(Path::new("/etc/rrtqx/keys"), role, "FROM-keys-init");
            for (kind, text) in ["tls", "usrpwd"].iter().zip(configs) {
                let path = shipped.join(format!("{kind}/{}.json5", role.as_str()));
                if bless {
                    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                    std::fs::write(&path, &text).unwrap();
                }
                let file = std::fs::read_to_string(&path).unwrap_or_default();
                assert!(
                    file == text,
                    "{} differs from what keys init writes (RRTQX_BLESS=1 rewrites it)",
                    path.display()
                );
                zenoh::Config::from_file(&path).unwrap();
            }
        }
    }
}
