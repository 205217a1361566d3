//! `pendubot param list|get|set|describe|dump|load NODE ...`: `ros2 param` over the standard
//! `rcl_interfaces` services of any ROS 2 node on the domain (ours serve them from
//! `pendubot_nodes::params`). Output follows `ros2 param`'s.

use anyhow::{anyhow, bail, Context as _, Result};
use clap::{Args, Subcommand};
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::dds::{self, Network};
use pendubot_nodes::params::{service_qos, show, APPLY_AT};
use ros2_client::parameters::{raw, ParameterValue};
use ros2_client::rcl_interfaces as ri;
use ros2_client::service::{Client, ServiceMapping};
use ros2_client::{Name, Node, ServiceTypeName};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct ParamArgs {
    #[command(subcommand)]
    pub cmd: ParamCmd,
    /// Launch config of the running graph (namespace of relative node names, domain,
    /// localhost-only).
    #[arg(long, global = true, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// How long to wait for the node's answer [s] (discovery included).
    #[arg(long, global = true, default_value_t = 10.0)]
    pub timeout: f64,
}

#[derive(Subcommand)]
pub enum ParamCmd {
    /// Names of the node's parameters.
    List { node: String },
    /// A parameter's value.
    Get { node: String, name: String },
    /// Set a parameter (VALUE as YAML: 0.1 double, 2 integer, true, [1.0, 2.0], text).
    Set {
        node: String,
        name: String,
        #[arg(allow_hyphen_values = true)]
        value: String,
        /// Take effect at this simulation time [s] (sample round(T/Ts); deterministic in
        /// lockstep; refused when that sample has passed): sets `apply_at` in the same atomic
        /// request.
        #[arg(long)]
        at: Option<f64>,
        /// Send the request this many times from this one client, each after the answer to the
        /// previous (a burst for `docs/parameters.md`'s timing measurement); prints the
        /// answer times.
        #[arg(long, default_value_t = 1)]
        repeat: u32,
        /// With --repeat: every second request sends this value instead, so that each one is
        /// a real change (e.g. `nmpc.horizon 80 --alternate 100`: each request rebuilds and
        /// swaps the MPC's workspace).
        #[arg(long, allow_hyphen_values = true)]
        alternate: Option<String>,
    },
    /// Type, description and constraints of parameters.
    Describe { node: String, names: Vec<String> },
    /// Every parameter as a `ros2 param dump` YAML file (stdout, or --output FILE).
    Dump {
        node: String,
        #[arg(long, short)]
        output: Option<PathBuf>,
    },
    /// Set the parameters of a `ros2 param dump` file (read-only ones are skipped, as they are
    /// declared already); one atomic request with --atomic.
    Load {
        node: String,
        file: PathBuf,
        #[arg(long)]
        atomic: bool,
        /// As `set --at`.
        #[arg(long)]
        at: Option<f64>,
    },
}

/// A node of ours talking to the parameter services of another.
pub struct Remote {
    // (Fields drop in this order: the clients, the node, then the context.)
    /// Clients by service (made once: a new one must be discovered again).
    clients: std::collections::HashMap<String, Box<dyn std::any::Any>>,
    node: Node,
    _ctx: ros2_client::Context,
    pub fqn: String,
    timeout: Duration,
}

/// `NODE` as a fully qualified name (relative names live in the config's namespace).
pub fn qualify(node: &str, namespace: &str) -> String {
    if node.starts_with('/') {
        node.to_string()
    } else if namespace == "/" {
        format!("/{node}")
    } else {
        format!("{namespace}/{node}")
    }
}

impl Remote {
    pub fn connect(config: &std::path::Path, node: &str, timeout: f64) -> Result<Self> {
        if !(timeout.is_finite() && timeout > 0.0 && timeout <= 600.0) {
            bail!("--timeout: {timeout}: expected 0 < s <= 600");
        }
        let launch = LoadedLaunch::load(config)?;
        let c = &launch.config;
        let net = Network::resolve(c.domain_id, c.localhost_only)?;
        let ctx = dds::context(&net)?;
        let node_ = dds::tool_node(&ctx, "param")?;
        Ok(Self {
            _ctx: ctx,
            node: node_,
            fqn: qualify(node, &c.namespace),
            timeout: Duration::from_secs_f64(timeout),
            clients: std::collections::HashMap::new(),
        })
    }

    /// One call of service `fqn/what` (`pkg/srv/ty`), re-sent each second until answered.
    pub fn call<Req, Resp>(&mut self, what: &str, pkg: &str, ty: &str, req: Req) -> Result<Resp>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let name = Name::new(&self.fqn, what)
            .map_err(|e| anyhow!("service name {}/{what}: {e:?}", self.fqn))?;
        if !self.clients.contains_key(what) {
            let client: Client<Req, Resp> = self
                .node
                .create_client(
                    ServiceMapping::Enhanced,
                    &name,
                    &ServiceTypeName::new(pkg, ty),
                    service_qos(),
                    service_qos(),
                )
                .map_err(|e| anyhow!("cannot create a client of {}/{what}: {e:?}", self.fqn))?;
            self.clients.insert(what.to_string(), Box::new(client));
            // Give discovery a moment before the first request (a request sent before the
            // server matched is lost).
            std::thread::sleep(Duration::from_millis(300));
        }
        let client = self
            .clients
            .get(what)
            .and_then(|c| c.downcast_ref::<Client<Req, Resp>>())
            .ok_or_else(|| anyhow!("{}/{what}: client of another type", self.fqn))?;
        let t0 = Instant::now();
        while t0.elapsed() < self.timeout {
            let id = client
                .send_request(req.clone())
                .map_err(|e| anyhow!("{}/{what}: request: {e:?}", self.fqn))?;
            let sent = Instant::now();
            while sent.elapsed() < Duration::from_secs(1) && t0.elapsed() < self.timeout {
                match client.receive_response() {
                    Ok(Some((rid, resp))) if rid == id => return Ok(resp),
                    Ok(_) => std::thread::sleep(Duration::from_millis(5)),
                    Err(e) => bail!("{}/{what}: reply: {e:?}", self.fqn),
                }
            }
        }
        bail!(
            "no answer from {}/{what} within {:.1} s (is the node running, on this domain?)",
            self.fqn,
            self.timeout.as_secs_f64()
        )
    }

    pub fn list(&mut self) -> Result<Vec<String>> {
        let r: ri::ListParametersResponse = self.call(
            "list_parameters",
            "rcl_interfaces",
            "ListParameters",
            ri::ListParametersRequest {
                prefixes: vec![],
                depth: 0,
            },
        )?;
        let mut names = r.result.names;
        names.sort();
        Ok(names)
    }

    pub fn get(&mut self, names: &[String]) -> Result<Vec<ParameterValue>> {
        let r: ri::GetParametersResponse = self.call(
            "get_parameters",
            "rcl_interfaces",
            "GetParameters",
            ri::GetParametersRequest {
                names: names.to_vec(),
            },
        )?;
        Ok(r.values.into_iter().map(ParameterValue::from).collect())
    }

    pub fn describe(&mut self, names: &[String]) -> Result<Vec<raw::ParameterDescriptor>> {
        let r: ri::DescribeParametersResponse = self.call(
            "describe_parameters",
            "rcl_interfaces",
            "DescribeParameters",
            ri::DescribeParametersRequest {
                names: names.to_vec(),
            },
        )?;
        Ok(r.values)
    }

    pub fn set(&mut self, params: Vec<raw::Parameter>) -> Result<Vec<raw::SetParametersResult>> {
        let r: ri::SetParametersResponse = self.call(
            "set_parameters",
            "rcl_interfaces",
            "SetParameters",
            ri::SetParametersRequest { parameter: params },
        )?;
        Ok(r.results)
    }

    pub fn set_atomically(&mut self, params: Vec<raw::Parameter>) -> Result<raw::SetParametersResult> {
        let r: ri::SetParametersAtomicallyResponse = self.call(
            "set_parameters_atomically",
            "rcl_interfaces",
            "SetParametersAtomically",
            ri::SetParametersRequest { parameter: params },
        )?;
        Ok(r.result)
    }
}

/// A command-line value as `ros2 param set` reads it (YAML).
pub fn parse_value(text: &str) -> ParameterValue {
    let v: serde_yaml::Value = serde_yaml::from_str(text).unwrap_or(serde_yaml::Value::String(text.into()));
    from_yaml(&v).unwrap_or_else(|| ParameterValue::String(text.into()))
}

fn from_yaml(v: &serde_yaml::Value) -> Option<ParameterValue> {
    use serde_yaml::Value as Y;
    Some(match v {
        Y::Bool(b) => ParameterValue::Boolean(*b),
        Y::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64()?),
        Y::Number(n) => ParameterValue::Double(n.as_f64()?),
        Y::String(s) => ParameterValue::String(s.clone()),
        Y::Sequence(a) if a.is_empty() => ParameterValue::StringArray(vec![]),
        Y::Sequence(a) if a.iter().all(|x| x.is_bool()) => {
            ParameterValue::BooleanArray(a.iter().filter_map(|x| x.as_bool()).collect())
        }
        Y::Sequence(a) if a.iter().all(|x| x.is_i64()) => {
            ParameterValue::IntegerArray(a.iter().filter_map(|x| x.as_i64()).collect())
        }
        Y::Sequence(a) if a.iter().all(|x| x.is_number()) => {
            ParameterValue::DoubleArray(a.iter().filter_map(|x| x.as_f64()).collect())
        }
        Y::Sequence(a) if a.iter().all(|x| x.is_string()) => ParameterValue::StringArray(
            a.iter().filter_map(|x| x.as_str().map(str::to_string)).collect(),
        ),
        _ => return None,
    })
}

fn to_yaml(v: &ParameterValue) -> serde_yaml::Value {
    use serde_yaml::Value as Y;
    match v {
        ParameterValue::NotSet => Y::Null,
        ParameterValue::Boolean(b) => Y::Bool(*b),
        ParameterValue::Integer(i) => Y::from(*i),
        ParameterValue::Double(d) => Y::from(*d),
        ParameterValue::String(s) => Y::String(s.clone()),
        ParameterValue::ByteArray(a) => Y::Sequence(a.iter().map(|x| Y::from(*x)).collect()),
        ParameterValue::BooleanArray(a) => Y::Sequence(a.iter().map(|x| Y::Bool(*x)).collect()),
        ParameterValue::IntegerArray(a) => Y::Sequence(a.iter().map(|x| Y::from(*x)).collect()),
        ParameterValue::DoubleArray(a) => Y::Sequence(a.iter().map(|x| Y::from(*x)).collect()),
        ParameterValue::StringArray(a) => {
            Y::Sequence(a.iter().map(|x| Y::String(x.clone())).collect())
        }
    }
}

fn type_name(t: u8) -> &'static str {
    match t {
        1 => "boolean",
        2 => "integer",
        3 => "double",
        4 => "string",
        5 => "byte array",
        6 => "boolean array",
        7 => "integer array",
        8 => "double array",
        9 => "string array",
        _ => "not set",
    }
}

/// The `ros2 param dump` document of `values` of node `fqn` (dotted names nested).
pub fn dump_yaml(fqn: &str, values: &[(String, ParameterValue)]) -> Result<String> {
    use serde_yaml::{Mapping, Value as Y};
    let mut root = Mapping::new();
    for (name, v) in values {
        let mut cur = &mut root;
        let parts: Vec<&str> = name.split('.').collect();
        for part in &parts[..parts.len() - 1] {
            let key = Y::String(part.to_string());
            if !cur.get(&key).is_some_and(|x| x.is_mapping()) {
                cur.insert(key.clone(), Y::Mapping(Mapping::new()));
            }
            cur = match cur.get_mut(&key) {
                Some(Y::Mapping(m)) => m,
                _ => bail!("parameter {name}: cannot nest"),
            };
        }
        cur.insert(Y::String(parts[parts.len() - 1].to_string()), to_yaml(v));
    }
    let mut params = Mapping::new();
    params.insert(Y::String("ros__parameters".into()), Y::Mapping(root));
    let mut doc = Mapping::new();
    doc.insert(Y::String(fqn.into()), Y::Mapping(params));
    Ok(serde_yaml::to_string(&Y::Mapping(doc))?)
}

/// The parameters of node `fqn` in a `ros2 param dump` document (also `/**` and the node's
/// base name as keys, as `ros2 param load` accepts).
pub fn read_dump(text: &str, fqn: &str) -> Result<Vec<(String, ParameterValue)>> {
    use serde_yaml::Value as Y;
    let doc: Y = serde_yaml::from_str(text)?;
    let Y::Mapping(m) = doc else {
        bail!("expected a mapping of node names");
    };
    let base = fqn.rsplit('/').next().unwrap_or(fqn);
    let entry = m
        .iter()
        .find(|(k, _)| k.as_str().is_some_and(|k| k == fqn || k == base || k == "/**"))
        .map(|(_, v)| v)
        .ok_or_else(|| anyhow!("no entry for {fqn} (or /**)"))?;
    let params = entry
        .get("ros__parameters")
        .ok_or_else(|| anyhow!("{fqn}: expected the key ros__parameters"))?;
    let mut out = Vec::new();
    fn walk(prefix: &str, v: &Y, out: &mut Vec<(String, ParameterValue)>) -> Result<()> {
        match v {
            Y::Mapping(m) => {
                for (k, v) in m {
                    let k = k.as_str().ok_or_else(|| anyhow!("{prefix}: non-string key"))?;
                    let name = if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
                    walk(&name, v, out)?;
                }
            }
            other => out.push((
                prefix.to_string(),
                from_yaml(other).ok_or_else(|| anyhow!("{prefix}: unsupported value {other:?}"))?,
            )),
        }
        Ok(())
    }
    walk("", params, &mut out)?;
    Ok(out)
}

fn at_param(at: Option<f64>) -> Result<Vec<raw::Parameter>> {
    match at {
        None => Ok(vec![]),
        Some(t) if t.is_finite() && t >= 0.0 => Ok(vec![raw::Parameter {
            name: APPLY_AT.into(),
            value: ParameterValue::Double(t).into(),
        }]),
        Some(t) => bail!("--at: {t}: expected a time >= 0 [s]"),
    }
}

pub fn run(a: ParamArgs) -> Result<bool> {
    let node = match &a.cmd {
        ParamCmd::List { node }
        | ParamCmd::Get { node, .. }
        | ParamCmd::Set { node, .. }
        | ParamCmd::Describe { node, .. }
        | ParamCmd::Dump { node, .. }
        | ParamCmd::Load { node, .. } => node.clone(),
    };
    let mut r = Remote::connect(&a.config, &node, a.timeout)?;
    match a.cmd {
        ParamCmd::List { .. } => {
            for n in r.list()? {
                println!("  {n}");
            }
            Ok(true)
        }
        ParamCmd::Get { name, .. } => {
            let v = r.get(std::slice::from_ref(&name))?;
            match v.first() {
                Some(ParameterValue::NotSet) | None => {
                    println!("Parameter not set.");
                    Ok(false)
                }
                Some(v) => {
                    println!("{}", show(v));
                    Ok(true)
                }
            }
        }
        ParamCmd::Set { name, value, at, repeat, alternate, .. } => {
            let alt = alternate.map(|a| raw::Parameter {
                name: name.clone(),
                value: parse_value(&a).into(),
            });
            let p = raw::Parameter {
                name,
                value: parse_value(&value).into(),
            };
            if repeat > 1 {
                let mut times = Vec::with_capacity(repeat as usize);
                let mut failed = 0;
                for i in 0..repeat {
                    let t = Instant::now();
                    let one = match &alt {
                        Some(a) if i % 2 == 1 => a.clone(),
                        _ => p.clone(),
                    };
                    let res = r.set(vec![one])?;
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                    if !res.first().is_some_and(|x| x.successful) {
                        failed += 1;
                    }
                }
                let mut sorted = times.clone();
                sorted.sort_by(|a, b| a.total_cmp(b));
                println!(
                    "{repeat} set_parameters calls: {} successful, answer time p50 {:.1} ms, max {:.1} ms",
                    repeat - failed,
                    sorted[sorted.len() / 2],
                    sorted[sorted.len() - 1]
                );
                return Ok(failed == 0);
            }
            let res = if at.is_some() {
                let mut ps = at_param(at)?;
                ps.push(p);
                r.set_atomically(ps)?
            } else {
                r.set(vec![p])?
                    .into_iter()
                    .next()
                    .ok_or_else(|| anyhow!("empty answer"))?
            };
            if res.successful {
                println!("Set parameter successful");
                Ok(true)
            } else {
                println!("Setting parameter failed: {}", res.reason);
                Ok(false)
            }
        }
        ParamCmd::Describe { names, .. } => {
            let names = if names.is_empty() { r.list()? } else { names };
            for d in r.describe(&names)? {
                println!("Parameter name: {}", d.name);
                println!("  Type: {}", type_name(d.r#type));
                if !d.description.is_empty() {
                    println!("  Description: {}", d.description);
                }
                println!("  Constraints:");
                if d.read_only {
                    println!("    Read only: true");
                }
                for f in &d.floating_point_range {
                    println!("    Min value: {:?}", f.from_value);
                    println!("    Max value: {:?}", f.to_value);
                    if f.step != 0.0 {
                        println!("    Step: {:?}", f.step);
                    }
                }
                if !d.additional_constraints.is_empty() {
                    println!("    Additional constraints: {}", d.additional_constraints);
                }
            }
            Ok(true)
        }
        ParamCmd::Dump { output, .. } => {
            let names = r.list()?;
            let values = r.get(&names)?;
            let pairs: Vec<(String, ParameterValue)> = names.into_iter().zip(values).collect();
            let text = dump_yaml(&r.fqn, &pairs)?;
            match output {
                Some(p) => {
                    std::fs::write(&p, &text).with_context(|| format!("cannot write {}", p.display()))?;
                    println!("Saving to:  {}", p.display());
                }
                None => print!("{text}"),
            }
            Ok(true)
        }
        ParamCmd::Load { file, atomic, at, .. } => {
            let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
            let values = read_dump(&text, &r.fqn).with_context(|| format!("{}", file.display()))?;
            let names: Vec<String> = values.iter().map(|(n, _)| n.clone()).collect();
            let ro: BTreeMap<String, bool> = r
                .describe(&names)?
                .into_iter()
                .map(|d| (d.name, d.read_only))
                .collect();
            let mut ps = at_param(at)?;
            let mut skipped = 0;
            for (n, v) in values {
                if ro.get(&n).copied().unwrap_or(false) || n == APPLY_AT {
                    skipped += 1;
                    continue;
                }
                ps.push(raw::Parameter { name: n, value: v.into() });
            }
            let mut ok = true;
            if atomic || at.is_some() {
                let res = r.set_atomically(ps)?;
                if res.successful {
                    println!("Set parameters successful");
                } else {
                    println!("Setting parameters failed: {}", res.reason);
                    ok = false;
                }
            } else {
                let names: Vec<String> = ps.iter().map(|p| p.name.clone()).collect();
                for (n, res) in names.iter().zip(r.set(ps)?) {
                    if res.successful {
                        println!("Set parameter {n} successful");
                    } else {
                        println!("Set parameter {n} failed: {}", res.reason);
                        ok = false;
                    }
                }
            }
            if skipped > 0 {
                println!("({skipped} read-only parameters left as they are)");
            }
            Ok(ok)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_as_ros2_param_set_reads_them() {
        assert_eq!(parse_value("0.1"), ParameterValue::Double(0.1));
        assert_eq!(parse_value("2"), ParameterValue::Integer(2));
        assert_eq!(parse_value("true"), ParameterValue::Boolean(true));
        assert_eq!(parse_value("[1.0, 2]"), ParameterValue::DoubleArray(vec![1.0, 2.0]));
        assert_eq!(parse_value("abc"), ParameterValue::String("abc".into()));
    }

    #[test]
    fn dump_then_read_round_trips() {
        let vals = vec![
            ("ts".to_string(), ParameterValue::Double(0.001)),
            ("thresholds.c_u".to_string(), ParameterValue::Double(0.08)),
            ("thresholds.c_r".to_string(), ParameterValue::Double(0.2)),
            ("catch_weights.q".to_string(), ParameterValue::DoubleArray(vec![13.0, 5.0, 5.0, 3.0])),
            ("use_sim_time".to_string(), ParameterValue::Boolean(true)),
        ];
        let text = dump_yaml("/pendubot/supervisor", &vals).unwrap();
        assert!(text.starts_with("/pendubot/supervisor:\n  ros__parameters:\n"), "{text}");
        let back = read_dump(&text, "/pendubot/supervisor").unwrap();
        let mut a = vals.clone();
        a.sort_by(|x, y| x.0.cmp(&y.0));
        let mut b = back;
        b.sort_by(|x, y| x.0.cmp(&y.0));
        assert_eq!(a, b);
    }
}
