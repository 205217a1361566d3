//! `pendubot security`: SROS2-style keystores (docs/security.md).

use anyhow::{Context as _, Result};
use clap::{Args, Subcommand};
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::security::{self, Policy, Protection};
use std::path::PathBuf;

#[derive(Args)]
pub struct SecurityArgs {
    #[command(subcommand)]
    what: What,
}

#[derive(Subcommand)]
enum What {
    /// A new keystore: one ECDSA P-256 CA (identity and permissions, public/ and private/) and
    /// the signed governance (enclaves/governance.p7s).
    CreateKeystore {
        dir: PathBuf,
        /// Protection of topic data and metadata: encrypt (AES-GCM) or sign (GMAC only).
        #[arg(long, default_value = "encrypt")]
        protection: Protection,
    },
    /// An enclave: identity key and certificate (CN=NAME) signed by the keystore's CA, the CA
    /// certificates and the governance, in DIR/enclaves/NAME.
    CreateEnclave {
        dir: PathBuf,
        /// Enclave path, e.g. /pendubot/plant.
        name: String,
        /// Certificate validity [days].
        #[arg(long, default_value_t = 365)]
        days: u32,
    },
    /// The signed permissions of enclave NAME from a policy file (YAML: `publish: [...]`,
    /// `subscribe: [...]`, DDS topic names or fnmatch patterns; `/a/b` means `rt/a/b`).
    CreatePermission {
        dir: PathBuf,
        name: String,
        policy: PathBuf,
        /// Validity of the grant [days].
        #[arg(long, default_value_t = 365)]
        days: u32,
    },
    /// Everything a launch config needs: the keystore (if absent), the governance, one enclave
    /// per process with least-privilege permissions, the tools' and the operator's enclaves.
    GenerateArtifacts {
        dir: PathBuf,
        /// Launch config whose processes are enrolled.
        #[arg(long, default_value = "launch-configs/default.yaml")]
        config: PathBuf,
        #[arg(long, default_value = "encrypt")]
        protection: Protection,
        #[arg(long, default_value_t = 365)]
        days: u32,
    },
    /// Re-sign the governance of a keystore with another protection (copied into every enclave).
    SetGovernance {
        dir: PathBuf,
        #[arg(long)]
        protection: Protection,
    },
    /// Check an enclave as a node does before it starts (files, signatures, validity).
    Check { dir: PathBuf, name: String },
}

pub fn run(a: SecurityArgs) -> Result<bool> {
    match a.what {
        What::CreateKeystore { dir, protection } => {
            security::create_keystore(&dir, protection)?;
            println!("keystore {} created", dir.display());
        }
        What::CreateEnclave { dir, name, days } => {
            security::create_enclave(&dir, &name, days)?;
            println!("enclave {name} created in {}", security::enclave_dir(&dir, &name)?.display());
        }
        What::CreatePermission {
            dir,
            name,
            policy,
            days,
        } => {
            let text = std::fs::read_to_string(&policy)
                .with_context(|| format!("cannot read {}", policy.display()))?;
            let mut p: Policy = pendubot_nodes::files::parse_yaml(&text, &policy)?;
            p.publish = p.publish.iter().map(|t| security::dds_topic(t)).collect();
            p.subscribe = p.subscribe.iter().map(|t| security::dds_topic(t)).collect();
            security::create_permission(&dir, &name, &p, days)?;
            println!("permissions of {name} signed");
        }
        What::GenerateArtifacts {
            dir,
            config,
            protection,
            days,
        } => {
            let launch = LoadedLaunch::load(&config)?;
            for (enclave, p) in security::generate_artifacts(&dir, &launch, protection, days)? {
                println!(
                    "{enclave}: publish {}; subscribe {}",
                    p.publish.join(" "),
                    p.subscribe.join(" ")
                );
            }
        }
        What::SetGovernance { dir, protection } => security::set_governance(&dir, protection)?,
        What::Check { dir, name } => {
            let s = security::Secure {
                dir: security::enclave_dir(&dir, &name)?,
                enclave: name.clone(),
                enforce: true,
            };
            security::check_enclave(&s)?;
            println!("enclave {name}: valid");
        }
    }
    Ok(true)
}
