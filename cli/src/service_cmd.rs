//! `pendubot service list|type|call`: `ros2 service` over any ROS 2 graph on the domain
//! (ours: the operator services of `pendubot_nodes::services`). `call` takes the service
//! types this build knows (std_srvs/srv/Trigger, std_srvs/srv/SetBool,
//! pendubot_msgs/srv/SetSetpoint) and prints request and response as `ros2 service call` does.

use crate::param_cmd::Remote;
use anyhow::{anyhow, bail, Context as _, Result};
use clap::{Args, Subcommand};
use pendubot_msgs::srv::{all_services, RosService};
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::dds::Network;
use pendubot_nodes::params::APPLY_AT;
use pendubot_nodes::services::Wire;
use pendubot_nodes::topic_tools::discover;
use ros2_client::parameters::{raw, ParameterValue};
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct ServiceArgs {
    #[command(subcommand)]
    pub cmd: ServiceCmd,
    /// Launch config of the running graph (namespace of relative names, domain,
    /// localhost-only).
    #[arg(long, global = true, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// `call`: how long to wait for the answer [s] (discovery included).
    #[arg(long, global = true, default_value_t = 10.0)]
    pub timeout: f64,
    /// `list`/`type`: how long to listen to discovery first [s].
    #[arg(long, global = true, default_value_t = 2.0)]
    pub wait: f64,
}

#[derive(Subcommand)]
pub enum ServiceCmd {
    /// Services on the domain, each with its type (`/ns/node/name [pkg/srv/Type]`).
    List,
    /// The type of a service.
    Type { name: String },
    /// Call a service: NAME TYPE ['YAML request'], e.g. `call /pendubot/supervisor/calibrate
    /// std_srvs/srv/Trigger` or `call /pendubot/plant/hold std_srvs/srv/SetBool '{data: true}'`.
    Call {
        name: String,
        #[arg(value_name = "TYPE")]
        srv_type: String,
        #[arg(default_value = "{}")]
        request: String,
        /// Take effect at this simulation time [s] (sample round(T/Ts), exact in lockstep):
        /// sets the node's `apply_at` alone just before the call (SetSetpoint: its `apply_at`
        /// field).
        #[arg(long)]
        at: Option<f64>,
    },
}

/// (service name, type) of every service discovered: a server's request reader
/// `rq/<name>Request` of type `pkg::srv::dds_::Type_Request_`.
pub fn discovered(config: &std::path::Path, wait: f64) -> Result<BTreeMap<String, String>> {
    if !(wait.is_finite() && (0.0..=60.0).contains(&wait)) {
        bail!("--wait: {wait}: expected 0 <= s <= 60");
    }
    let launch = LoadedLaunch::load(config)?;
    let c = &launch.config;
    let net = Network::resolve(c.domain_id, c.localhost_only)?;
    let (_ctx, topics) = discover(&net, Duration::from_secs_f64(wait))?;
    let mut out = BTreeMap::new();
    for t in topics {
        let Some(name) = t.name.strip_prefix("rq").and_then(|n| n.strip_suffix("Request")) else {
            continue;
        };
        if t.subscribers.is_empty() {
            continue; // only clients: no server
        }
        let ty = match t.type_name.split_once("::srv::dds_::") {
            Some((pkg, ty)) => format!(
                "{pkg}/srv/{}",
                ty.strip_suffix("_Request_").unwrap_or(ty)
            ),
            None => t.type_name.clone(),
        };
        out.insert(name.to_string(), ty);
    }
    Ok(out)
}

pub fn run(a: ServiceArgs) -> Result<bool> {
    match a.cmd {
        ServiceCmd::List => {
            for (name, ty) in discovered(&a.config, a.wait)? {
                println!("{name} [{ty}]");
            }
            Ok(true)
        }
        ServiceCmd::Type { name } => {
            let all = discovered(&a.config, a.wait)?;
            let launch = LoadedLaunch::load(&a.config)?;
            let full = crate::param_cmd::qualify(&name, &launch.config.namespace);
            match all.get(&full) {
                Some(ty) => {
                    println!("{ty}");
                    Ok(true)
                }
                None => bail!("service {full} not found on the domain (waited {:.1} s; `pendubot service list`)", a.wait),
            }
        }
        ServiceCmd::Call { name, srv_type, request, at } => {
            let launch = LoadedLaunch::load(&a.config)?;
            let full = crate::param_cmd::qualify(&name, &launch.config.namespace);
            let (node, what) = full
                .rsplit_once('/')
                .filter(|(n, w)| !n.is_empty() && !w.is_empty())
                .ok_or_else(|| anyhow!("service name {full}: expected /namespace/node/service"))?;
            use pendubot_msgs::srv::pendubot_srvs::SetSetpoint;
            use pendubot_msgs::srv::std_srvs::{SetBool, Trigger};
            let mut r = Remote::connect(&a.config, node, a.timeout)?;
            match srv_type.as_str() {
                "std_srvs/srv/Trigger" => call::<Trigger>(&mut r, what, &request, at, false),
                "std_srvs/srv/SetBool" => call::<SetBool>(&mut r, what, &request, at, false),
                "pendubot_msgs/srv/SetSetpoint" => call::<SetSetpoint>(&mut r, what, &request, at, true),
                other => bail!(
                    "unknown service type {other:?}: this build calls {}",
                    all_services().iter().map(|d| d.full_name()).collect::<Vec<_>>().join(", ")
                ),
            }
        }
    }
}

/// The request from YAML: the default request with the given fields replaced (unknown fields
/// and wrong types refused).
pub fn request_from_yaml<T: Serialize + DeserializeOwned + Default>(ty: &str, text: &str) -> Result<T> {
    let given: serde_yaml::Value =
        serde_yaml::from_str(text).with_context(|| format!("request {text:?}: not YAML"))?;
    let mut v = serde_yaml::to_value(T::default())?;
    let (serde_yaml::Value::Mapping(m), serde_yaml::Value::Mapping(base)) = (&given, &mut v) else {
        if given.is_null() {
            return Ok(T::default());
        }
        bail!("request {text:?}: expected a mapping of {ty}'s fields, e.g. '{{data: true}}'");
    };
    let fields: Vec<String> = base.keys().filter_map(|k| k.as_str().map(str::to_string)).collect();
    for (k, val) in m {
        let key = k.as_str().unwrap_or_default();
        if !fields.iter().any(|f| f == key) || key == "structure_needs_at_least_one_member" {
            bail!("request: {ty} has no field {key:?} (fields: {})", fields.join(", "));
        }
        let val = match (base.get(key), val) {
            // An integer for a double, as ros2 accepts.
            (Some(serde_yaml::Value::Number(n)), serde_yaml::Value::Number(x)) if n.is_f64() => {
                serde_yaml::Value::Number(serde_yaml::Number::from(x.as_f64().unwrap_or(f64::NAN)))
            }
            _ => val.clone(),
        };
        base.insert(k.clone(), val);
    }
    serde_yaml::from_value(v).map_err(|e| anyhow!("request for {ty}: {e}"))
}

/// A value as Python's repr writes it (ros2 service call prints the Python objects).
fn py(v: &serde_yaml::Value) -> String {
    use serde_yaml::Value as Y;
    match v {
        Y::Bool(true) => "True".into(),
        Y::Bool(false) => "False".into(),
        Y::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            if f.is_nan() {
                "nan".into()
            } else if f.fract() == 0.0 && f.abs() < 1e16 {
                format!("{f:.1}")
            } else {
                format!("{f}")
            }
        }
        Y::Number(n) => n.to_string(),
        Y::String(s) => format!("'{}'", s.replace('\\', "\\\\").replace('\'', "\\'")),
        Y::Null => "None".into(),
        other => format!("{other:?}"),
    }
}

/// `pkg.srv.Type_Request(a=1, b='x')`.
pub fn show<T: Serialize>(py_type: &str, msg: &T) -> String {
    let fields = match serde_yaml::to_value(msg) {
        Ok(serde_yaml::Value::Mapping(m)) => m
            .iter()
            .filter(|(k, _)| k.as_str() != Some("structure_needs_at_least_one_member"))
            .map(|(k, v)| format!("{}={}", k.as_str().unwrap_or_default(), py(v)))
            .collect::<Vec<_>>()
            .join(", "),
        _ => String::new(),
    };
    format!("{py_type}({fields})")
}

fn call<S: RosService>(r: &mut Remote, what: &str, yaml: &str, at: Option<f64>, at_field: bool) -> Result<bool>
where
    S::Request: 'static,
    S::Response: 'static,
{
    let def = S::DEF;
    let full = def.full_name();
    let mut req: S::Request = request_from_yaml(&full, yaml)?;
    if let Some(t) = at {
        if !(t.is_finite() && t >= 0.0) {
            bail!("--at: {t}: expected a simulation time >= 0 [s]");
        }
        if at_field {
            // SetSetpoint carries its own apply_at.
            let mut v = serde_yaml::to_value(&req)?;
            if let serde_yaml::Value::Mapping(m) = &mut v {
                m.insert("apply_at".into(), serde_yaml::Value::Number(serde_yaml::Number::from(t)));
            }
            req = serde_yaml::from_value(v)?;
        } else {
            let res = r.set_atomically(vec![raw::Parameter {
                name: APPLY_AT.into(),
                value: ParameterValue::Double(t).into(),
            }])?;
            if !res.successful {
                bail!("--at {t}: {}", res.reason);
            }
        }
    }
    let py_type = format!("{}.srv.{}", def.package, def.name);
    println!("requester: making request: {}\n", show(&format!("{py_type}_Request"), &req));
    let Wire(resp): Wire<S::Response> = r.call(what, def.package, def.name, Wire(req))?;
    println!("response:\n{}", show(&format!("{py_type}_Response"), &resp));
    // success: false is an answer (exit 1), as a refused parameter set.
    let ok = serde_yaml::to_value(&resp)
        .ok()
        .and_then(|v| v.get("success").and_then(|s| s.as_bool()))
        .unwrap_or(true);
    Ok(ok)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_msgs::srv::pendubot_srvs::SetSetpointRequest;
    use pendubot_msgs::srv::std_srvs::{SetBoolRequest, TriggerRequest, TriggerResponse};

    #[test]
    fn requests_from_yaml_and_printed_as_ros2_does() {
        let r: SetBoolRequest = request_from_yaml("std_srvs/srv/SetBool", "{data: true}").unwrap();
        assert!(r.data);
        assert_eq!(show("std_srvs.srv.SetBool_Request", &r), "std_srvs.srv.SetBool_Request(data=True)");
        let t: TriggerRequest = request_from_yaml("std_srvs/srv/Trigger", "{}").unwrap();
        assert_eq!(show("std_srvs.srv.Trigger_Request", &t), "std_srvs.srv.Trigger_Request()");
        let resp = TriggerResponse { success: true, message: "it's done".into() };
        assert_eq!(
            show("std_srvs.srv.Trigger_Response", &resp),
            "std_srvs.srv.Trigger_Response(success=True, message='it\\'s done')"
        );
        let s: SetSetpointRequest = request_from_yaml("x", "{name: up_up, phi1: 1}").unwrap();
        assert_eq!((s.name.as_str(), s.phi1, s.apply_at), ("up_up", 1.0, 0.0));
        let e = request_from_yaml::<SetBoolRequest>("std_srvs/srv/SetBool", "{value: true}").unwrap_err();
        assert_eq!(e.to_string(), "request: std_srvs/srv/SetBool has no field \"value\" (fields: data)");
        assert!(request_from_yaml::<SetBoolRequest>("std_srvs/srv/SetBool", "{data: 3}").is_err());
    }
}
