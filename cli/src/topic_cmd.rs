//! `pendubot topic list | info | echo | hz`.

use anyhow::Result;
use clap::{Args, Subcommand};
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::dds::Network;
use pendubot_nodes::topic_tools::{discover, run_on_topic, Action, Endpoint};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct TopicArgs {
    #[command(subcommand)]
    pub what: What,
    /// DDS domain (default: the launch config's, else $ROS_DOMAIN_ID, else 0).
    #[arg(long, global = true)]
    pub domain: Option<u16>,
    /// Launch config whose domain and localhost-only setting to use.
    #[arg(long, global = true, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// DDS Security enclave to join with (secured graphs; default: <namespace>/tools, see
    /// docs/security.md).
    #[arg(long, global = true)]
    pub enclave: Option<String>,
    /// Discovery time before answering [s].
    #[arg(long, global = true, default_value_t = 1.5)]
    pub wait: f64,
}

#[derive(Subcommand)]
pub enum What {
    /// Topics with their types and publisher/subscriber counts.
    List {
        #[arg(long)]
        json: bool,
    },
    /// A topic's type and every publisher and subscriber with its QoS.
    Info { topic: String },
    /// Print the samples of a topic (YAML like `ros2 topic echo`, or JSON lines).
    Echo {
        topic: String,
        /// One sample, then exit.
        #[arg(long)]
        once: bool,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
        /// Only this field (dotted path, indices allowed: `position.0`, `status.0.message`).
        #[arg(long)]
        field: Option<String>,
        /// Arrays longer than this are cut to a preview and their length.
        #[arg(long, default_value_t = 16)]
        max_array: usize,
    },
    /// Rate from the writers' source timestamps, period jitter, dropped samples.
    Hz {
        topic: String,
        /// Samples in the rate window.
        #[arg(long, default_value_t = 1000)]
        window: usize,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
    },
}

pub fn run(a: TopicArgs) -> Result<bool> {
    let launch = match LoadedLaunch::load(&a.config) {
        Ok(l) => Some(l),
        Err(_) if a.config == PathBuf::from("launch-configs/default.yaml") => None,
        Err(e) => return Err(e),
    };
    let (domain, local) = match &launch {
        Some(l) => (a.domain.or(l.config.domain_id), l.config.localhost_only),
        None => (a.domain, None),
    };
    let mut net = Network::resolve(domain, local)?;
    net.security =
        pendubot_nodes::security::for_tool(launch.as_ref(), a.enclave.as_deref(), "tools")?;
    let wait = Duration::from_secs_f64(a.wait.max(0.0));
    let stop = pendubot_nodes::stop_flag()?;
    match a.what {
        What::List { json } => {
            let (_ctx, topics) = discover(&net, wait)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&topics)?);
            } else {
                let w = topics
                    .iter()
                    .map(|t| t.name.len())
                    .max()
                    .unwrap_or(5)
                    .max(5);
                println!(
                    "{:<w$}  {:<38} {:>4} {:>4}",
                    "topic", "type", "pubs", "subs"
                );
                for t in &topics {
                    println!(
                        "{:<w$}  {:<38} {:>4} {:>4}",
                        t.name,
                        t.type_name,
                        t.publishers.len(),
                        t.subscribers.len()
                    );
                }
                if topics.is_empty() {
                    println!(
                        "(nothing discovered on domain {} within {:.1} s)",
                        net.domain_id,
                        wait.as_secs_f64()
                    );
                }
            }
        }
        What::Info { topic } => {
            let (_ctx, topics) = discover(&net, wait)?;
            let Some(t) = topics.iter().find(|t| t.name == topic) else {
                anyhow::bail!("topic {topic} not found on domain {}", net.domain_id);
            };
            // The RIHS01 hash of this build's definition of the type, to compare with what
            // ROS 2 (Iron and later) endpoints announce in their USER_DATA.
            let ours = pendubot_msgs::all_definitions()
                .into_iter()
                .find(|d| d.full_name() == t.type_name)
                .and_then(|d| d.type_hash().ok());
            println!(
                "Topic: {}\nType: {}\nType hash: {}\nPublisher count: {}",
                t.name,
                t.type_name,
                ours.as_deref().unwrap_or("(type unknown to this build)"),
                t.publishers.len()
            );
            let announced = |e: &Endpoint| match (&e.type_hash, &ours) {
                (None, _) => String::new(),
                (Some(h), Some(o)) if h == o => "  type hash: same".to_string(),
                (Some(h), Some(_)) => format!("  type hash: {h} DIFFERS from this build's"),
                (Some(h), None) => format!("  type hash: {h}"),
            };
            for p in &t.publishers {
                println!("  publisher {}  QoS: {}{}", p.guid, p.qos, announced(p));
            }
            println!("Subscription count: {}", t.subscribers.len());
            for s in &t.subscribers {
                println!("  subscriber {}  QoS: {}{}", s.guid, s.qos, announced(s));
            }
        }
        What::Echo {
            topic,
            once,
            json,
            field,
            max_array,
        } => {
            run_on_topic(
                &net,
                &topic,
                Action::Echo {
                    json,
                    once,
                    field,
                    max_array,
                },
                wait,
                &stop,
            )?;
        }
        What::Hz {
            topic,
            window,
            duration,
        } => {
            run_on_topic(
                &net,
                &topic,
                Action::Hz {
                    window: window.max(2),
                    duration,
                },
                wait,
                &stop,
            )?;
        }
    }
    Ok(true)
}
