//! `veer certs`: a secured cell's files — a test certificate authority, a certificate and key
//! per identity (each service, the recorder, the replay and the operator) and for the router,
//! a login per identity, and the Zenoh configurations of
//! `config/secure/` filled in (docs/guide/deployment.md).
//!
//! The CA is a test CA made on this machine (ECDSA P-256, `rcgen`): fine for a lab cell,
//! not a replacement for an organisation's PKI. Its key (`ca-key.pem`) signs nothing after
//! this command: keep it off the cell's machines, or delete it.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use clap::Args;
use protocol::Service;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
};

/// The identities of a cell: the services, as their liveliness tokens name them, and the
/// operator (who changes parameters, `veer param set`).
const SERVICES: [Service; 7] = Service::ALL;

const ROUTER_TEMPLATE: &str = include_str!("../config/secure/router.json5");
const SERVICE_TEMPLATE: &str = include_str!("../config/secure/service.json5");

/// `veer certs`.
#[derive(Args, Debug)]
pub struct CertsArgs {
    /// The cell the files are for (its keys `veer/<cell>/…` are the ones the ACL opens).
    #[arg(long, default_value = bus::DEFAULT_CELL)]
    pub cell: String,
    /// The router's QUIC endpoint (TLS 1.3 over UDP) as the services will connect to it,
    /// e.g. quic/192.168.1.10:7447; its host goes into the router's certificate.
    #[arg(long, default_value = "quic/127.0.0.1:7447", value_name = "ENDPOINT")]
    pub router: String,
    /// More names or addresses the router's certificate is valid for (repeatable).
    #[arg(long, value_name = "HOST")]
    pub san: Vec<String>,
    /// The folder to write into (made if missing; existing files are not overwritten
    /// unless --force).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Overwrite the files of an earlier run.
    #[arg(long)]
    pub force: bool,
}

/// Run `veer certs`.
pub fn run(args: CertsArgs) -> Result<(), crate::CliError> {
    let (host, port) = router_host_port(&args.router).map_err(crate::CliError::input)?;
    if args.cell.is_empty() || !args.cell.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        return Err(crate::CliError::input(anyhow!(
            "--cell `{}` is invalid here: letters, digits, - and _ only (it goes into certificate names)",
            args.cell
        )));
    }
    write_cell(&args, &host, port).map_err(crate::CliError::from)
}

/// `quic/HOST:PORT` → (HOST, PORT).
fn router_host_port(endpoint: &str) -> anyhow::Result<(String, u16)> {
    let rest = endpoint.strip_prefix("quic/").ok_or_else(|| {
        anyhow!("--router {endpoint} is not a QUIC endpoint: quic/HOST:PORT, e.g. quic/192.168.1.10:7447")
    })?;
    let (host, port) =
        rest.rsplit_once(':').ok_or_else(|| anyhow!("--router {endpoint} has no port: quic/HOST:PORT"))?;
    let port: u16 =
        port.parse().map_err(|_| anyhow!("--router {endpoint}: port `{port}` is not a number from 1 to 65535"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() || port == 0 {
        bail!("--router {endpoint} needs a host and a port above 0");
    }
    Ok((host.to_string(), port))
}

fn write_cell(args: &CertsArgs, host: &str, port: u16) -> anyhow::Result<()> {
    let dir = &args.out;
    std::fs::create_dir_all(dir).with_context(|| format!("making {}", dir.display()))?;
    let dir = dir.canonicalize().with_context(|| format!("{}", dir.display()))?;
    let mut files = vec!["ca.pem".to_string(), "ca-key.pem".into(), "router.pem".into(), "router-key.pem".into()];
    files.extend(["users.txt".into(), "router.json5".into()]);
    for s in SERVICES {
        files.extend([format!("{s}.pem"), format!("{s}-key.pem"), format!("{s}.json5")]);
    }
    if let Some(f) = files.iter().find(|f| !args.force && dir.join(f).exists()) {
        bail!("{} exists: give --force to overwrite this cell's files, or another --out", dir.join(f).display());
    }
    let cell = &args.cell;
    // The CA.
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.distinguished_name.push(DnType::CommonName, format!("veer cell {cell} test CA"));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca_key = KeyPair::generate()?;
    let ca_cert = ca.self_signed(&ca_key)?;
    write(&dir, "ca.pem", &ca_cert.pem(), false)?;
    write(&dir, "ca-key.pem", &ca_key.serialize_pem(), true)?;
    let issuer = Issuer::new(ca, ca_key);
    // The router: a server certificate for its host.
    let mut names = vec![host.to_string()];
    names.extend(args.san.iter().cloned());
    for n in ["localhost", "127.0.0.1"] {
        if !names.iter().any(|x| x == n) {
            names.push(n.to_string());
        }
    }
    leaf(&dir, "router", &format!("router.{cell}"), names.clone(), ExtendedKeyUsagePurpose::ServerAuth, &issuer)?;
    // The services: client certificates, a login each.
    let mut users = String::new();
    let vars = |s: &str, password: &str| -> Vec<(&'static str, String)> {
        vec![
            ("${CELL}", cell.clone()),
            ("${DIR}", dir.display().to_string()),
            ("${ROUTER}", args.router.clone()),
            ("${SERVICE}", s.to_string()),
            ("${PASSWORD}", password.to_string()),
            ("${LISTEN}", format!("quic/0.0.0.0:{port}")),
        ]
    };
    for s in SERVICES {
        leaf(&dir, s.name(), &format!("{s}.{cell}"), Vec::new(), ExtendedKeyUsagePurpose::ClientAuth, &issuer)?;
        let password = password()?;
        users.push_str(&format!("{s}:{password}\n"));
        write(&dir, &format!("{s}.json5"), &fill(SERVICE_TEMPLATE, &vars(s.name(), &password)), true)?;
    }
    write(&dir, "users.txt", &users, true)?;
    write(&dir, "router.json5", &fill(&with_table_rules(ROUTER_TEMPLATE)?, &vars("router", "")), false)?;
    println!(
        "cell {cell}: a test CA, the router's certificate (for {}) and {} identities in {}",
        names.join(", "),
        SERVICES.len(),
        dir.display()
    );
    println!("  router:   veer router --zenoh-config {}", dir.join("router.json5").display());
    for s in SERVICES {
        let cfg = dir.join(format!("{s}.json5"));
        let cfg = cfg.display();
        let s = s.name();
        match s {
            "perceive" => println!("  {s:<9} veer perceive … --zenoh-config {cfg}"),
            "view" => println!("  {s:<9} veer view … --zenoh-config {cfg}"),
            "control" => println!("  {s:<9} veer control … --zenoh-config {cfg}"),
            "sim" => println!("  {s:<9} veer sim … --zenoh-config {cfg}   (and veer status, veer bench loop)"),
            "record" => println!("  {s:<9} veer record … --zenoh-config {cfg}   (subscribes only)"),
            "replay" => println!("  {s:<9} veer replay … --zenoh-config {cfg}   (puts perception's topics only)"),
            _ => println!(
                "  {s:<9} veer param get|set SERVICE … --zenoh-config {cfg}   (the only one that changes parameters)"
            ),
        }
    }
    println!("  copy ca.pem and each service's .pem, -key.pem and .json5 to its machine; keep ca-key.pem off the cell");
    Ok(())
}

/// A certificate `name.pem` with key `name-key.pem`, common name `cn`, signed by the CA.
fn leaf(
    dir: &Path,
    name: &str,
    cn: &str,
    sans: Vec<String>,
    usage: ExtendedKeyUsagePurpose,
    issuer: &Issuer<'_, KeyPair>,
) -> anyhow::Result<()> {
    let mut p = CertificateParams::new(sans).with_context(|| format!("the names of {name}'s certificate"))?;
    p.distinguished_name.push(DnType::CommonName, cn);
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
    p.extended_key_usages = vec![usage];
    p.use_authority_key_identifier_extension = true;
    let key = KeyPair::generate()?;
    let cert = p.signed_by(&key, issuer)?;
    write(dir, &format!("{name}.pem"), &cert.pem(), false)?;
    write(dir, &format!("{name}-key.pem"), &key.serialize_pem(), true)
}

/// `template` with every `(placeholder, value)` replaced, outside its comment lines (which
/// keep explaining the placeholders).
fn fill(template: &str, vars: &[(&str, String)]) -> String {
    let mut out = String::with_capacity(template.len());
    for line in template.lines() {
        if line.trim_start().starts_with("//") {
            out.push_str(line);
        } else {
            out.push_str(&vars.iter().fold(line.to_string(), |t, (k, v)| t.replace(k, v)));
        }
        out.push('\n');
    }
    out
}

/// 24 random hexadecimal digits (96 bits, from the kernel).
fn password() -> anyhow::Result<String> {
    use std::io::Read;
    let mut b = [0u8; 12];
    std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut b)).context("reading /dev/urandom")?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// Write `text` to `dir/name`; `secret` files are readable by their owner only.
fn write(dir: &Path, name: &str, text: &str, secret: bool) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
            .with_context(|| format!("{}: permissions", path.display()))?;
    }
    #[cfg(not(unix))]
    let _ = secret;
    Ok(())
}

/// Where the key list of rule `id` of a router configuration is: the byte range inside
/// `key_exprs: [` … `]`.
fn rule_keys_span(config: &str, id: &str) -> Option<std::ops::Range<usize>> {
    let at = config.find(&format!("id: \"{id}\""))?;
    let open = at + config[at..].find("key_exprs: [")? + "key_exprs: [".len();
    let close = open + config[open..].find(']')?;
    Some(open..close)
}

/// `template` with each service's write rule (`<service>-writes`) listing the keys the topic
/// table says it writes ([`Service::writes`]): the rules come from `protocol::TOPICS`, not
/// from the template's copy of them (which a test holds to the table, for a reader).
fn with_table_rules(template: &str) -> anyhow::Result<String> {
    let mut config = template.to_string();
    for s in SERVICES.into_iter().filter(|s| *s != Service::Operator) {
        let id = format!("{s}-writes");
        let span = rule_keys_span(&config, &id).ok_or_else(|| anyhow!("the router template has no rule {id}"))?;
        let keys: Vec<String> = s.writes().iter().map(|k| format!("\"veer/${{CELL}}/{k}\"")).collect();
        config.replace_range(span, &keys.join(", "));
    }
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_router_endpoint_gives_host_and_port_or_a_clear_error() {
        assert_eq!(router_host_port("quic/10.0.0.1:7447").unwrap(), ("10.0.0.1".into(), 7447));
        assert_eq!(router_host_port("quic/[::1]:7000").unwrap(), ("::1".into(), 7000));
        let e = router_host_port("tcp/10.0.0.1:7447").unwrap_err().to_string();
        assert!(e.contains("not a QUIC endpoint"), "{e}");
        let e = router_host_port("quic/10.0.0.1:x").unwrap_err().to_string();
        assert!(e.contains("port `x`"), "{e}");
    }

    /// The quoted strings of the `key_exprs` list of rule `id` in router configuration `config`.
    fn rule_keys(config: &str, id: &str) -> Vec<String> {
        let span = rule_keys_span(config, id).unwrap_or_else(|| panic!("no rule {id} with key_exprs"));
        let body: String = config[span].lines().filter(|l| !l.trim_start().starts_with("//")).collect();
        body.split('"').skip(1).step_by(2).map(str::to_string).collect()
    }

    #[test]
    fn each_identity_writes_what_the_topic_table_says_and_no_more() {
        let written = with_table_rules(ROUTER_TEMPLATE).unwrap();
        for s in SERVICES.into_iter().filter(|s| *s != Service::Operator) {
            let mut want: Vec<String> = s.writes().iter().map(|k| format!("veer/${{CELL}}/{k}")).collect();
            want.sort();
            // What `veer certs` writes, and the committed template a reader sees: both the
            // table's (`veer bench loop` plays the simulator and `veer bench echo` runs beside
            // the controller: their raw keys are in the table as the sim's and control's).
            for (what, config) in [("written", written.as_str()), ("template", ROUTER_TEMPLATE)] {
                let mut got = rule_keys(config, &format!("{s}-writes"));
                got.sort();
                assert_eq!(got, want, "the router's {s}-writes rule ({what}) and protocol::TOPICS");
            }
        }
    }

    #[test]
    fn the_templates_are_filled_completely() {
        let v: Vec<(&str, String)> = ["${CELL}", "${DIR}", "${ROUTER}", "${SERVICE}", "${PASSWORD}", "${LISTEN}"]
            .iter()
            .map(|k| (*k, "x".to_string()))
            .collect();
        for t in [ROUTER_TEMPLATE, SERVICE_TEMPLATE] {
            let filled = fill(t, &v);
            let body: String = filled.lines().filter(|l| !l.trim_start().starts_with("//")).collect();
            assert!(!body.contains("${"), "a placeholder is left: {body}");
            assert!(filled.contains("// veer — "), "the comments are kept");
        }
    }
}
