//! DDS Security (SROS2-compatible keystores; docs/security.md).
//!
//! A keystore laid out as `ros2 security` lays it out:
//!
//! ```text
//! KEYSTORE/public/{ca,identity_ca,permissions_ca}.cert.pem
//! KEYSTORE/private/{ca,identity_ca,permissions_ca}.key.pem
//! KEYSTORE/enclaves/governance.{xml,p7s}
//! KEYSTORE/enclaves/<enclave path>/{identity_ca.cert.pem,cert.pem,key.pem,
//!     permissions_ca.cert.pem,governance.p7s,permissions.xml,permissions.p7s}
//! ```
//!
//! One CA (ECDSA P-256) is both identity and permissions CA, as `ros2 security create-keystore`
//! makes it; governance and permissions are S/MIME (PKCS#7, detached, SHA-256) signed by it.
//! Every process of a launch joins with its own enclave `/<namespace>/<process>`; the tools with
//! `/<namespace>/tools` (subscribe to everything) or `/<namespace>/operator` (also disturbance
//! requests and setpoints).

use crate::config::{LoadedLaunch, NodeKind};
use crate::dds::topics;
use anyhow::{anyhow, bail, Context as _, Result};
use std::path::{Path, PathBuf};

/// The files of an enclave RustDDS reads (`with_ros_default_names`).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// The security of one participant: its enclave directory and the strategy.
#[derive(Debug, Clone, PartialEq)]
pub struct Secure {
    /// Enclave path, e.g. `/pendubot/plant`.
    pub enclave: String,
    /// `<keystore>/enclaves<enclave>`.
    pub dir: PathBuf,
    /// Enforce: a missing or invalid enclave is an error; otherwise a warning and no security.
    pub enforce: bool,
}

/// Keystore and strategy of a launch config, else the ROS environment
/// (`ROS_SECURITY_ENABLE=true`, `ROS_SECURITY_KEYSTORE`, `ROS_SECURITY_STRATEGY=Enforce`).
pub fn keystore_of(launch: Option<&LoadedLaunch>) -> Result<Option<(PathBuf, bool)>> {
    if let Some(l) = launch {
        if let (Some(dir), Some(s)) = (l.keystore_path(), l.config.security.as_ref()) {
            return Ok(Some((dir, s.enforce)));
        }
    }
    let enabled = std::env::var("ROS_SECURITY_ENABLE").is_ok_and(|v| v.trim() == "true");
    if !enabled {
        return Ok(None);
    }
    let dir = std::env::var("ROS_SECURITY_KEYSTORE")
        .ok()
        .filter(|v| !v.trim().is_empty())
        .ok_or_else(|| {
            anyhow!("ROS_SECURITY_ENABLE=true needs ROS_SECURITY_KEYSTORE (the keystore directory)")
        })?;
    let enforce = match std::env::var("ROS_SECURITY_STRATEGY") {
        Ok(v) if v.trim() == "Enforce" => true,
        Ok(v) if v.trim() == "Permissive" || v.trim().is_empty() => false,
        Err(_) => false,
        Ok(v) => bail!("ROS_SECURITY_STRATEGY={v:?}: expected Enforce or Permissive"),
    };
    Ok(Some((PathBuf::from(dir), enforce)))
}

/// The enclave of a process of a launch: `/<namespace>/<process>`.
pub fn process_enclave(namespace: &str, process: &str) -> String {
    format!("{}/{process}", namespace.trim_end_matches('/'))
}

/// The security of process `process` of `launch` (None: the launch is not secured).
pub fn for_process(launch: &LoadedLaunch, process: &str) -> Result<Option<Secure>> {
    let Some((ks, enforce)) = keystore_of(Some(launch))? else {
        return Ok(None);
    };
    let enclave = process_enclave(&launch.config.namespace, process);
    Ok(Some(Secure {
        dir: enclave_dir(&ks, &enclave)?,
        enclave,
        enforce,
    }))
}

/// The security of a command-line tool: `--enclave` (or `ROS_SECURITY_ENCLAVE_OVERRIDE`), else
/// `/<namespace>/<default_leaf>` (`tools`, or `operator` for tools that publish requests), in
/// the keystore of the launch config or environment.
pub fn for_tool(
    launch: Option<&LoadedLaunch>,
    enclave: Option<&str>,
    default_leaf: &str,
) -> Result<Option<Secure>> {
    let Some((ks, enforce)) = keystore_of(launch)? else {
        if let Some(e) = enclave {
            bail!("--enclave {e}: no keystore: set security.keystore in the launch config, or ROS_SECURITY_ENABLE=true and ROS_SECURITY_KEYSTORE");
        }
        return Ok(None);
    };
    let ns = launch.map_or("/pendubot", |l| l.config.namespace.as_str());
    let enclave = match enclave {
        Some(e) => e.to_string(),
        None => match std::env::var("ROS_SECURITY_ENCLAVE_OVERRIDE") {
            Ok(v) if !v.trim().is_empty() => v.trim().to_string(),
            _ => format!("{}/{default_leaf}", ns.trim_end_matches('/')),
        },
    };
    Ok(Some(Secure {
        dir: enclave_dir(&ks, &enclave)?,
        enclave,
        enforce,
    }))
}

/// `<keystore>/enclaves/<enclave>` for an enclave path `/a/b`.
pub fn enclave_dir(keystore: &Path, enclave: &str) -> Result<PathBuf> {
    let ok = enclave.starts_with('/')
        && enclave.len() > 1
        && !enclave.ends_with('/')
        && !enclave.contains("//")
        && enclave[1..]
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
    if !ok {
        bail!("enclave {enclave:?}: expected an absolute path of names, e.g. /pendubot/plant");
    }
    Ok(keystore.join("enclaves").join(&enclave[1..]))
}

/// What a participant may publish and subscribe to (DDS topic names or fnmatch patterns).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Policy {
    #[serde(default)]
    pub publish: Vec<String>,
    #[serde(default)]
    pub subscribe: Vec<String>,
}

impl Policy {
    fn add(&mut self, publish: &[String], subscribe: &[String]) {
        for p in publish {
            if !self.publish.contains(p) {
                self.publish.push(p.clone());
            }
        }
        for s in subscribe {
            if !self.subscribe.contains(s) {
                self.subscribe.push(s.clone());
            }
        }
    }
}

/// The DDS name of a ROS topic (`/a/b` → `rt/a/b`); patterns and DDS names pass through.
pub fn dds_topic(ros: &str) -> String {
    match ros.strip_prefix('/') {
        Some(rest) => format!("rt/{rest}"),
        None => ros.to_string(),
    }
}

/// What every participant of ours needs: discovery info, /rosout, /parameter_events,
/// /diagnostics, /clock, the parameter and lifecycle services of its nodes
/// (`rq/<ns>/<node>/...Request` in, `rr/...Reply` out) and their `transition_event`.
fn infrastructure(p: &mut Policy, ns: &str, nodes: &[String]) {
    let mut publish = vec![
        "ros_discovery_info".to_string(),
        "rt/rosout".into(),
        "rt/parameter_events".into(),
        "rt/diagnostics".into(),
    ];
    let mut subscribe = vec![
        "ros_discovery_info".to_string(),
        "rt/parameter_events".into(),
        "rt/clock".into(),
    ];
    for n in nodes {
        publish.push(format!("rr{ns}/{n}/*"));
        subscribe.push(format!("rq{ns}/{n}/*"));
        // Managed nodes (docs/parameters.md) announce their lifecycle transitions.
        publish.push(format!("rt{ns}/{n}/transition_event"));
    }
    p.add(&publish, &subscribe);
}

/// The least-privilege policy of a process of a launch (the union of its nodes').
pub fn process_policy(launch: &LoadedLaunch, nodes: &[String]) -> Result<Policy> {
    let cfg = &launch.config;
    let ns = cfg.namespace.trim_end_matches('/');
    let t = |rel: (&str, crate::dds::QosClass)| dds_topic(&crate::dds::topic_name(ns, rel.0));
    let mut p = Policy::default();
    infrastructure(&mut p, ns, nodes);
    for n in nodes {
        let spec = cfg.node(n)?;
        let (publish, subscribe): (Vec<String>, Vec<String>) = match spec.kind {
            NodeKind::Plant => (
                vec![
                    t(topics::JOINT_STATES),
                    t(topics::TRUE_STATE),
                    t(topics::DISTURBANCE_ACK),
                    t(topics::CLOCK),
                ],
                vec![t(topics::TORQUE_COMMAND), t(topics::DISTURBANCE)],
            ),
            NodeKind::Observer => (
                vec![t(topics::STATE_ESTIMATE)],
                vec![t(topics::JOINT_STATES), t(topics::STATUS)],
            ),
            NodeKind::Supervisor => (
                vec![t(topics::STATUS), t(topics::JUMPS)],
                vec![t(topics::STATE_ESTIMATE)],
            ),
            NodeKind::Controller => {
                let mut sub = vec![t(topics::STATUS)];
                if spec.laws.contains(&pendubot_core::laws::Law::Mpc) {
                    sub.push(t(topics::SETPOINT));
                }
                (vec![t(topics::TORQUE_COMMAND)], sub)
            }
        };
        p.add(&publish, &subscribe);
    }
    Ok(p)
}

/// The tools' policy: subscribe to everything; publish only what every participant publishes,
/// service requests (`rq/*`) and the bridge's views, plus, for the operator, disturbance
/// requests and setpoints. (So `bag play` cannot replay loop topics into a secured graph.)
pub fn tools_policy(namespace: &str, operator: bool) -> Policy {
    let ns = namespace.trim_end_matches('/');
    let mut p = Policy::default();
    infrastructure(&mut p, ns, &[]);
    // The Foxglove bridge's robot_description and /tf (views, never read by the loop).
    p.add(
        &[
            "rq/*".into(),
            format!("rt{ns}/robot_description"),
            "rt/tf".into(),
        ],
        &["*".into()],
    );
    if operator {
        let t = |rel: (&str, crate::dds::QosClass)| dds_topic(&crate::dds::topic_name(ns, rel.0));
        p.add(&[t(topics::DISTURBANCE), t(topics::SETPOINT)], &[]);
    }
    p
}

/// How the loop topics are protected (`governance.xml`'s data and metadata protection kinds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Protection {
    /// AES-GCM encrypted and authenticated (ROS 2's default governance).
    #[default]
    Encrypt,
    /// Authenticated only (GMAC): readable on the wire, not forgeable.
    Sign,
}

impl std::str::FromStr for Protection {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "encrypt" => Ok(Self::Encrypt),
            "sign" => Ok(Self::Sign),
            other => bail!("protection {other:?}: expected encrypt or sign"),
        }
    }
}

impl Protection {
    fn kind(self) -> &'static str {
        match self {
            Self::Encrypt => "ENCRYPT",
            Self::Sign => "SIGN",
        }
    }
}

/// The governance document: authentication required (no unauthenticated participants), join
/// access control, discovery and liveliness encrypted, RTPS messages signed, every topic with
/// read and write access control and `protection` of the whole DATA submessage (metadata
/// protection, which covers the serialized payload too).
///
/// `data_protection_kind` (the separate payload transform) is NONE on purpose: RustDDS 0.15.1's
/// payload protection does not work between two or more secured participants (receivers
/// log `Could not find decode key materials` / ring `Unspecified` for the payloads and the
/// distributed graph stalls; bisected in docs/security.md), while submessage (metadata)
/// protection with ENCRYPT still encrypts and authenticates every sample's payload on the
/// wire. ROS 2's default governance sets both; a Fast DDS/Cyclone peer interoperates with
/// either.
pub fn governance_xml(protection: Protection) -> String {
    let k = protection.kind();
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range>
          <min>0</min>
          <max>232</max>
        </id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>{k}</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    )
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The permissions document of `enclave` (subject `CN=<enclave>`), valid `not_before` ..
/// `not_after` (`YYYY-MM-DDTHH:MM:SS`, UTC), default DENY.
pub fn permissions_xml(enclave: &str, policy: &Policy, not_before: &str, not_after: &str) -> String {
    let topics = |list: &[String]| {
        list.iter()
            .map(|t| format!("            <topic>{}</topic>\n", xml_escape(t)))
            .collect::<String>()
    };
    let mut rule = String::new();
    if !policy.publish.is_empty() {
        rule += &format!(
            "        <publish>\n          <topics>\n{}          </topics>\n        </publish>\n",
            topics(&policy.publish)
        );
    }
    if !policy.subscribe.is_empty() {
        rule += &format!(
            "        <subscribe>\n          <topics>\n{}          </topics>\n        </subscribe>\n",
            topics(&policy.subscribe)
        );
    }
    let e = xml_escape(enclave);
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{e}">
      <subject_name>CN={e}</subject_name>
      <validity>
        <not_before>{not_before}</not_before>
        <not_after>{not_after}</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id_range>
            <min>0</min>
            <max>232</max>
          </id_range>
        </domains>
{rule}      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#
    )
}

#[cfg(feature = "security")]
pub use keystore::*;

/// Without the `security` feature: every operation says so.
#[cfg(not(feature = "security"))]
mod keystore {
    use super::*;
    const NO: &str = "this pendubot was built without DDS Security (cargo feature `security`, needs OpenSSL): rebuild with default features";
    pub fn check_enclave(_s: &Secure) -> Result<()> {
        bail!(NO)
    }
    pub fn create_keystore(_dir: &Path, _p: Protection) -> Result<()> {
        bail!(NO)
    }
    pub fn create_enclave(_dir: &Path, _name: &str, _days: u32) -> Result<()> {
        bail!(NO)
    }
    pub fn create_permission(_dir: &Path, _name: &str, _policy: &Policy, _days: u32) -> Result<()> {
        bail!(NO)
    }
    pub fn set_governance(_dir: &Path, _p: Protection) -> Result<()> {
        bail!(NO)
    }
    pub fn participant_builder(
        b: rustdds::DomainParticipantBuilder,
        _s: &Secure,
    ) -> Result<rustdds::DomainParticipantBuilder> {
        let _ = b;
        bail!(NO)
    }
}

#[cfg(feature = "security")]
mod keystore {
    use super::*;
    use openssl::asn1::Asn1Time;
    use openssl::bn::{BigNum, MsbOption};
    use openssl::ec::{EcGroup, EcKey};
    use openssl::hash::MessageDigest;
    use openssl::nid::Nid;
    use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
    use openssl::pkey::{PKey, Private};
    use openssl::stack::Stack;
    use openssl::x509::extension::{BasicConstraints, KeyUsage};
    use openssl::x509::store::X509StoreBuilder;
    use openssl::x509::{X509Builder, X509NameBuilder, X509};

    const CA_DAYS: u32 = 3650;

    fn write(path: &Path, bytes: &[u8]) -> Result<()> {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
        }
        std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
    }

    fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
        write(path, bytes)?;
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
            .with_context(|| format!("cannot restrict {}", path.display()))
    }

    fn read(path: &Path) -> Result<Vec<u8>> {
        std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
    }

    fn ec_key() -> Result<PKey<Private>> {
        let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1)?;
        Ok(PKey::from_ec_key(EcKey::generate(&group)?)?)
    }

    /// A certificate for `cn` with `key`, signed by `issuer` (None: self-signed CA), valid from
    /// an hour ago for `days` days.
    fn certificate(
        cn: &str,
        key: &PKey<Private>,
        issuer: Option<(&X509, &PKey<Private>)>,
        days: u32,
    ) -> Result<X509> {
        let mut name = X509NameBuilder::new()?;
        name.append_entry_by_nid(Nid::COMMONNAME, cn)?;
        let name = name.build();
        let mut b = X509Builder::new()?;
        b.set_version(2)?;
        let mut serial = BigNum::new()?;
        serial.rand(63, MsbOption::MAYBE_ZERO, false)?;
        let serial = serial.to_asn1_integer()?;
        b.set_serial_number(&serial)?;
        b.set_subject_name(&name)?;
        b.set_pubkey(key)?;
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs() as i64);
        let (not_before, not_after) = (Asn1Time::from_unix(now - 3600)?, Asn1Time::days_from_now(days)?);
        b.set_not_before(&not_before)?;
        b.set_not_after(&not_after)?;
        match issuer {
            None => {
                b.set_issuer_name(&name)?;
                b.append_extension(BasicConstraints::new().critical().ca().build()?)?;
                b.append_extension(
                    KeyUsage::new()
                        .critical()
                        .key_cert_sign()
                        .crl_sign()
                        .digital_signature()
                        .build()?,
                )?;
                b.sign(key, MessageDigest::sha256())?;
            }
            Some((ca, ca_key)) => {
                b.set_issuer_name(ca.subject_name())?;
                b.append_extension(BasicConstraints::new().critical().build()?)?;
                b.append_extension(KeyUsage::new().critical().digital_signature().build()?)?;
                b.sign(ca_key, MessageDigest::sha256())?;
            }
        }
        Ok(b.build())
    }

    /// S/MIME (multipart/signed, detached PKCS#7, SHA-256) of `doc`, signed by the CA.
    fn sign_smime(ca: &X509, ca_key: &PKey<Private>, doc: &[u8]) -> Result<Vec<u8>> {
        let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
        let certs = Stack::new()?;
        let p7 = Pkcs7::sign(ca, ca_key, &certs, doc, flags)?;
        Ok(p7.to_smime(doc, flags)?)
    }

    struct Ca {
        cert: X509,
        key: PKey<Private>,
    }

    fn load_ca(keystore: &Path) -> Result<Ca> {
        let cp = keystore.join("public/permissions_ca.cert.pem");
        let kp = keystore.join("private/permissions_ca.key.pem");
        if !cp.exists() || !kp.exists() {
            bail!(
                "{}: not a keystore (no public/permissions_ca.cert.pem and private/permissions_ca.key.pem): create it with `pendubot security create-keystore {}`",
                keystore.display(),
                keystore.display()
            );
        }
        Ok(Ca {
            cert: X509::from_pem(&read(&cp)?).with_context(|| format!("{}", cp.display()))?,
            key: PKey::private_key_from_pem(&read(&kp)?)
                .with_context(|| format!("{}", kp.display()))?,
        })
    }

    /// `pendubot security create-keystore DIR`: the CA (public/private) and the governance.
    pub fn create_keystore(dir: &Path, protection: Protection) -> Result<()> {
        if dir.join("public/ca.cert.pem").exists() {
            bail!("{}: a keystore exists already (public/ca.cert.pem)", dir.display());
        }
        let key = ec_key()?;
        let cert = certificate("pendubot keystore CA", &key, None, CA_DAYS)?;
        let cert_pem = cert.to_pem()?;
        let key_pem = key.private_key_to_pem_pkcs8()?;
        for n in ["ca", "identity_ca", "permissions_ca"] {
            write(&dir.join(format!("public/{n}.cert.pem")), &cert_pem)?;
            write_private(&dir.join(format!("private/{n}.key.pem")), &key_pem)?;
        }
        set_governance(dir, protection)
    }

    /// Writes and signs `enclaves/governance.{xml,p7s}` and copies it into every enclave.
    pub fn set_governance(dir: &Path, protection: Protection) -> Result<()> {
        let ca = load_ca(dir)?;
        let xml = governance_xml(protection);
        let p7s = sign_smime(&ca.cert, &ca.key, xml.as_bytes())?;
        write(&dir.join("enclaves/governance.xml"), xml.as_bytes())?;
        write(&dir.join("enclaves/governance.p7s"), &p7s)?;
        for e in enclaves(&dir.join("enclaves"))? {
            write(&e.join("governance.p7s"), &p7s)?;
        }
        Ok(())
    }

    /// Enclave directories under `root` (those holding a cert.pem).
    fn enclaves(root: &Path) -> Result<Vec<PathBuf>> {
        let mut out = Vec::new();
        let Ok(rd) = std::fs::read_dir(root) else {
            return Ok(out);
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.join("cert.pem").exists() {
                    out.push(p.clone());
                }
                out.extend(enclaves(&p)?);
            }
        }
        Ok(out)
    }

    fn now_plus_days(days: i64) -> String {
        // UTC date-time without a time-zone suffix (the DDS Security XSD's xs:dateTime, UTC).
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs() as i64)
            + days * 86_400;
        let (days_since, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
        // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
        let z = days_since + 719_468;
        let era = z.div_euclid(146_097);
        let doe = z - era * 146_097;
        let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
        let y = yoe + era * 400;
        let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
        let mp = (5 * doy + 2) / 153;
        let d = doy - (153 * mp + 2) / 5 + 1;
        let m = if mp < 10 { mp + 3 } else { mp - 9 };
        let y = if m <= 2 { y + 1 } else { y };
        format!(
            "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}",
            rem / 3600,
            rem % 3600 / 60,
            rem % 60
        )
    }

    /// `pendubot security create-enclave DIR NAME`: identity key and certificate (`CN=NAME`),
    /// the CA certificates and the governance; permissions come from [`create_permission`].
    pub fn create_enclave(dir: &Path, name: &str, days: u32) -> Result<()> {
        let ca = load_ca(dir)?;
        let ed = enclave_dir(dir, name)?;
        let key = ec_key()?;
        let cert = certificate(name, &key, Some((&ca.cert, &ca.key)), days)?;
        write(&ed.join("cert.pem"), &cert.to_pem()?)?;
        write_private(&ed.join("key.pem"), &key.private_key_to_pem_pkcs8()?)?;
        let ca_pem = ca.cert.to_pem()?;
        write(&ed.join("identity_ca.cert.pem"), &ca_pem)?;
        write(&ed.join("permissions_ca.cert.pem"), &ca_pem)?;
        let gov = dir.join("enclaves/governance.p7s");
        write(&ed.join("governance.p7s"), &read(&gov)?)?;
        Ok(())
    }

    /// `pendubot security create-permission DIR NAME POLICY`: `permissions.{xml,p7s}` of
    /// enclave NAME, valid for `days` days from an hour ago.
    pub fn create_permission(dir: &Path, name: &str, policy: &Policy, days: u32) -> Result<()> {
        let ca = load_ca(dir)?;
        let ed = enclave_dir(dir, name)?;
        if !ed.join("cert.pem").exists() {
            bail!(
                "enclave {name}: no {}: create it with `pendubot security create-enclave {} {name}`",
                ed.join("cert.pem").display(),
                dir.display()
            );
        }
        let xml = permissions_xml(name, policy, &now_plus_days(-1), &now_plus_days(days as i64));
        write(&ed.join("permissions.xml"), xml.as_bytes())?;
        write(&ed.join("permissions.p7s"), &sign_smime(&ca.cert, &ca.key, xml.as_bytes())?)?;
        Ok(())
    }

    fn asn1_of_xml_time(s: &str) -> Option<Asn1Time> {
        // YYYY-MM-DDTHH:MM:SS[Z] → YYYYMMDDHHMMSSZ
        let digits: String = s.trim().trim_end_matches('Z').chars().filter(|c| c.is_ascii_digit()).collect();
        (digits.len() == 14)
            .then(|| Asn1Time::from_str(&format!("{digits}Z")).ok())
            .flatten()
    }

    fn tag<'a>(xml: &'a str, name: &str) -> Option<&'a str> {
        let open = format!("<{name}>");
        let close = format!("</{name}>");
        let a = xml.find(&open)? + open.len();
        let b = xml[a..].find(&close)? + a;
        Some(xml[a..b].trim())
    }

    /// Checks an enclave before the participant is built, with errors that say what is wrong
    /// and how to fix it: every file present, the identity certificate signed by the identity
    /// CA, within its validity, matching the private key; governance and permissions signed by
    /// the permissions CA, the permissions' grant for this certificate's subject and valid now.
    /// (RustDDS verifies the signatures and the grant again, but does not check certificate
    /// expiry.)
    pub fn check_enclave(s: &Secure) -> Result<()> {
        let d = &s.dir;
        let missing: Vec<&str> = ENCLAVE_FILES
            .iter()
            .copied()
            .filter(|f| !d.join(f).exists())
            .collect();
        if !missing.is_empty() {
            bail!(
                "enclave {} ({}): missing {}: create it with `pendubot security generate-artifacts KEYSTORE --config LAUNCH` (or create-enclave + create-permission)",
                s.enclave,
                d.display(),
                missing.join(", ")
            );
        }
        let f = |n: &str| d.join(n);
        let pem = |n: &str| -> Result<X509> {
            X509::from_pem(&read(&f(n))?)
                .map_err(|e| anyhow!("{}: not a PEM certificate: {e}", f(n).display()))
        };
        let ca = pem("identity_ca.cert.pem")?;
        let cert = pem("cert.pem")?;
        let pca = pem("permissions_ca.cert.pem")?;
        let ca_key = ca.public_key()?;
        if !cert.verify(&ca_key).unwrap_or(false) {
            bail!(
                "enclave {}: {} is not signed by identity_ca.cert.pem (tampered, or from another keystore)",
                s.enclave,
                f("cert.pem").display()
            );
        }
        let now = Asn1Time::days_from_now(0)?;
        if cert.not_after() < now {
            bail!(
                "enclave {}: the identity certificate {} expired on {}: re-create the enclave",
                s.enclave,
                f("cert.pem").display(),
                cert.not_after()
            );
        }
        if cert.not_before() > now {
            bail!(
                "enclave {}: the identity certificate {} is not valid before {}",
                s.enclave,
                f("cert.pem").display(),
                cert.not_before()
            );
        }
        let key = PKey::private_key_from_pem(&read(&f("key.pem"))?).map_err(|e| {
            anyhow!(
                "{}: not an unencrypted PEM private key (password-protected keys are not supported by RustDDS): {e}",
                f("key.pem").display()
            )
        })?;
        if !cert.public_key()?.public_eq(&key) {
            bail!(
                "enclave {}: key.pem does not belong to cert.pem",
                s.enclave
            );
        }
        let mut store = X509StoreBuilder::new()?;
        store.add_cert(pca.clone())?;
        let store = store.build();
        let verify = |n: &str| -> Result<String> {
            let text = read(&f(n))?;
            let (p7, content) = Pkcs7::from_smime(&text)
                .map_err(|e| anyhow!("enclave {}: {}: not S/MIME: {e}", s.enclave, f(n).display()))?;
            let mut out = Vec::new();
            let certs = Stack::new()?;
            p7.verify(
                &certs,
                &store,
                content.as_deref(),
                Some(&mut out),
                Pkcs7Flags::TEXT,
            )
            .map_err(|e| {
                anyhow!(
                    "enclave {}: {} is not signed by permissions_ca.cert.pem (tampered, or from another keystore): {e}",
                    s.enclave,
                    f(n).display()
                )
            })?;
            Ok(String::from_utf8_lossy(&out).into_owned())
        };
        verify("governance.p7s")?;
        let perms = verify("permissions.p7s")?;
        let subject = cert
            .subject_name()
            .entries_by_nid(Nid::COMMONNAME)
            .next()
            .map(|e| String::from_utf8_lossy(e.data().as_slice()).into_owned())
            .unwrap_or_default();
        let grant_subject = tag(&perms, "subject_name").unwrap_or("");
        if grant_subject != format!("CN={subject}") {
            bail!(
                "enclave {}: permissions.p7s grants {grant_subject:?}, but cert.pem is CN={subject}",
                s.enclave
            );
        }
        let (nb_text, na_text) = (
            tag(&perms, "not_before").unwrap_or(""),
            tag(&perms, "not_after").unwrap_or(""),
        );
        let (nb, na) = (asn1_of_xml_time(nb_text), asn1_of_xml_time(na_text));
        match (nb, na) {
            (Some(nb), Some(na)) => {
                if na < now {
                    bail!(
                        "enclave {}: the permissions expired on {na_text} (validity in permissions.p7s): re-create them with `pendubot security create-permission` or generate-artifacts",
                        s.enclave
                    );
                }
                if nb > now {
                    bail!("enclave {}: the permissions are not valid before {nb_text}", s.enclave);
                }
            }
            _ => bail!(
                "enclave {}: permissions.p7s has no readable validity (not_before/not_after)",
                s.enclave
            ),
        }
        Ok(())
    }

    /// The participant builder with RustDDS's built-in security plugins on enclave `s`.
    pub fn participant_builder(
        b: rustdds::DomainParticipantBuilder,
        s: &Secure,
    ) -> Result<rustdds::DomainParticipantBuilder> {
        Ok(b.builtin_security(
            rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(
                &s.dir,
                String::new(),
            ),
        ))
    }
}

/// `pendubot security generate-artifacts DIR --config LAUNCH`: the keystore (if absent), the
/// governance with `protection`, and an enclave with least-privilege permissions for every
/// process of the launch, plus the tools' and the operator's enclaves. Returns the enclaves.
pub fn generate_artifacts(
    dir: &Path,
    launch: &LoadedLaunch,
    protection: Protection,
    days: u32,
) -> Result<Vec<(String, Policy)>> {
    if !dir.join("public/permissions_ca.cert.pem").exists() {
        create_keystore(dir, protection)?;
    } else {
        set_governance(dir, protection)?;
    }
    let ns = launch.config.namespace.trim_end_matches('/').to_string();
    let mut made = Vec::new();
    for p in launch.config.processes() {
        made.push((process_enclave(&ns, &p.name), process_policy(launch, &p.nodes)?));
    }
    made.push((format!("{ns}/tools"), tools_policy(&ns, false)));
    made.push((format!("{ns}/operator"), tools_policy(&ns, true)));
    for (enclave, policy) in &made {
        create_enclave(dir, enclave, days)?;
        create_permission(dir, enclave, policy, days)?;
    }
    Ok(made)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enclave_paths_are_checked() {
        let ks = Path::new("/ks");
        assert_eq!(
            enclave_dir(ks, "/pendubot/plant").unwrap(),
            PathBuf::from("/ks/enclaves/pendubot/plant")
        );
        for bad in ["pendubot", "/", "/a//b", "/a/", "/a/../b"] {
            assert!(enclave_dir(ks, bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn ros_names_map_to_dds_topics() {
        assert_eq!(dds_topic("/pendubot/torque_command"), "rt/pendubot/torque_command");
        assert_eq!(dds_topic("ros_discovery_info"), "ros_discovery_info");
    }

    #[test]
    fn governance_protects_data_as_asked() {
        let enc = governance_xml(Protection::Encrypt);
        assert!(enc.contains("<metadata_protection_kind>ENCRYPT</metadata_protection_kind>"));
        // Payload protection is off (RustDDS multi-participant bug); the submessage
        // protection above covers the payload.
        assert!(enc.contains("<data_protection_kind>NONE</data_protection_kind>"));
        let sign = governance_xml(Protection::Sign);
        assert!(sign.contains("<metadata_protection_kind>SIGN</metadata_protection_kind>"));
        assert!(sign.contains("<data_protection_kind>NONE</data_protection_kind>"));
        assert!(sign.contains("<allow_unauthenticated_participants>false"));
    }
}
