//! Operator services of the loop nodes, served from the process's service thread (never the
//! loop thread) beside the parameter services (`params`):
//!
//! | service | node | type | effect |
//! |---|---|---|---|
//! | `~/calibrate` | supervisor | `std_srvs/srv/Trigger` | q = 4 (κ_0: rest, re-zero) by rule 16 |
//! | `~/hold` | plant (driver) | `std_srvs/srv/SetBool` | true: the safe torque whatever is sent; false: release |
//! | `~/redesign` | each controller | `std_srvs/srv/Trigger` | catch laws recomputed off the loop, swapped |
//! | `~/set_setpoint` | the controller computing nmpc | `pendubot_msgs/srv/SetSetpoint` | the NMPC's target |
//!
//! A request becomes one `Copy` [`LiveChange`] posted into the node's mailbox, the same path as
//! a parameter change: the loop applies it at the start of a sample, without waiting. It takes
//! effect at the next sample the node starts, or — deterministic, exact in lockstep — at sample
//! round(apply_at / Ts) when the request was preceded by a parameter request that set
//! `apply_at` alone on the same node (std_srvs requests have no field for it; `pendubot
//! service call ... --at T` does both), or by `SetSetpoint`'s own `apply_at` field.

use crate::config::NodeKind;
use crate::driver::Safety;
use crate::graph::Setup;
use crate::params::{LiveChange, Mailbox, NodeParams, Servers};
use anyhow::Result;
use pendubot_core::laws::Law;
use pendubot_core::mpc::SetpointTarget;
use pendubot_msgs::srv::pendubot_srvs::{SetSetpointRequest, SetSetpointResponse};
use pendubot_msgs::srv::std_srvs::{SetBoolRequest, SetBoolResponse, TriggerRequest, TriggerResponse};
use ros2_client::service::Server;
use ros2_client::Node;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use tracing::{info, warn};

/// A message type of `pendubot_msgs` on the wire (ros2-client's `Message` is a foreign trait).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Wire<T>(pub T);
impl<T: Serialize + DeserializeOwned> ros2_client::Message for Wire<T> {}

type Srv<Req, Resp> = Server<Wire<Req>, Wire<Resp>>;

/// The plant loop at the start of sample `k`: operator requests due now (`hold`).
#[inline]
pub fn plant_sample(mb: Option<&Mailbox>, k: u64, safety: &mut Safety) {
    if let Some(mb) = mb {
        mb.start_sample(k, &mut |c| {
            match *c {
                LiveChange::Hold(on) => safety.set_hold(on),
                // The driver's live `torque_limit` (lowering only unless the config allows).
                LiveChange::DriverLimit(l) => safety.set_limit(l),
                _ => {}
            }
        });
    }
}

/// The operator services of one node.
pub struct Operator {
    fqn: String,
    params: pendubot_core::model::Params,
    calibrate: Option<Srv<TriggerRequest, TriggerResponse>>,
    hold: Option<Srv<SetBoolRequest, SetBoolResponse>>,
    redesign: Option<Srv<TriggerRequest, TriggerResponse>>,
    setpoint: Option<Srv<SetSetpointRequest, SetSetpointResponse>>,
}

impl Operator {
    /// The services node `name` (of `kind`) offers; None if it offers none.
    pub fn new(setup: &Setup, name: &str, kind: NodeKind, fqn: &str, node: &mut Node) -> Result<Option<Self>> {
        let mut op = Self {
            fqn: fqn.to_string(),
            params: setup.params,
            calibrate: None,
            hold: None,
            redesign: None,
            setpoint: None,
        };
        let std = "std_srvs";
        match kind {
            NodeKind::Supervisor => op.calibrate = Some(crate::params::server(node, fqn, "calibrate", std, "Trigger")?),
            NodeKind::Plant => op.hold = Some(crate::params::server(node, fqn, "hold", std, "SetBool")?),
            NodeKind::Controller => {
                op.redesign = Some(crate::params::server(node, fqn, "redesign", std, "Trigger")?);
                if setup.launch.config.node(name)?.laws.contains(&Law::Mpc) {
                    op.setpoint = Some(crate::params::server(node, fqn, "set_setpoint", "pendubot_msgs", "SetSetpoint")?);
                }
            }
            NodeKind::Observer => return Ok(None),
        }
        Ok(Some(op))
    }

    /// The services this node offers: (name, type).
    pub fn offered(&self) -> Vec<(String, &'static str)> {
        let mut v = Vec::new();
        let mut add = |on: bool, what: &str, ty: &'static str| {
            if on {
                v.push((format!("{}/{what}", self.fqn), ty));
            }
        };
        add(self.calibrate.is_some(), "calibrate", "std_srvs/srv/Trigger");
        add(self.hold.is_some(), "hold", "std_srvs/srv/SetBool");
        add(self.redesign.is_some(), "redesign", "std_srvs/srv/Trigger");
        add(self.setpoint.is_some(), "set_setpoint", "pendubot_msgs/srv/SetSetpoint");
        v
    }
}

fn serve_all<Req, Resp>(
    s: &Option<Srv<Req, Resp>>,
    what: &str,
    fqn: &str,
    mut answer: impl FnMut(Req) -> Resp,
) -> bool
where
    Req: Serialize + DeserializeOwned + Clone + 'static,
    Resp: Serialize + DeserializeOwned + 'static,
{
    let Some(s) = s else {
        return false;
    };
    let mut any = false;
    loop {
        let (id, Wire(req)) = match s.receive_request() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => {
                warn!("{fqn}: {what} request: {e:?}");
                break;
            }
        };
        any = true;
        let resp = answer(req);
        if let Err(e) = s.send_response(id, Wire(resp)) {
            warn!("{fqn}: {what} reply: {e:?}");
        }
    }
    any
}

fn trigger(r: Result<String, String>, fqn: &str, what: &str) -> TriggerResponse {
    match r {
        Ok(message) => TriggerResponse { success: true, message },
        Err(message) => {
            warn!("{fqn}: {what} refused: {message}");
            TriggerResponse { success: false, message }
        }
    }
}

impl crate::params::Extra for Operator {
    fn poll(&mut self) -> bool {
        false
    }

    fn poll_with(&mut self, nodes: &mut [(NodeParams, Servers)]) -> bool {
        let Some((np, _)) = nodes.iter_mut().find(|(p, _)| p.fqn == self.fqn) else {
            return false;
        };
        let fqn = self.fqn.clone();
        let mut any = false;
        any |= serve_all(&self.calibrate, "calibrate", &fqn, |_| {
            info!("{fqn}: calibrate requested (operator)");
            let r = np.post_operator(LiveChange::Calibrate, None, "calibrate: enter q = 4 (rule 16)");
            trigger(r, &fqn, "calibrate")
        });
        any |= serve_all(&self.hold, "hold", &fqn, |req| {
            let what = if req.data {
                "hold: the safe torque whatever the controllers send"
            } else {
                "hold released: the controllers' torque again"
            };
            match np.post_operator(LiveChange::Hold(req.data), None, what) {
                Ok(message) => SetBoolResponse { success: true, message },
                Err(message) => {
                    warn!("{fqn}: hold refused: {message}");
                    SetBoolResponse { success: false, message }
                }
            }
        });
        any |= serve_all(&self.redesign, "redesign", &fqn, |_| trigger(np.redesign(None), &fqn, "redesign"));
        let params = self.params;
        any |= serve_all(&self.setpoint, "set_setpoint", &fqn, |req| {
            let target = if req.name.is_empty() {
                SetpointTarget::Angles { phi1: req.phi1, phi2: req.phi2 }
            } else {
                SetpointTarget::Name(req.name.clone())
            };
            let refuse = |message: String| {
                warn!("{fqn}: set_setpoint refused: {message}");
                SetSetpointResponse { success: false, message, phi1: f64::NAN, phi2: f64::NAN, u_ref: f64::NAN }
            };
            if !req.apply_at.is_finite() {
                return refuse(format!("apply_at = {}: expected a time [s] (negative: the next sample)", req.apply_at));
            }
            let t = match target.resolve(&params) {
                Ok(t) => t,
                Err(e) => return refuse(format!("setpoint: {e}")),
            };
            let at = (req.apply_at >= 0.0).then(|| (req.apply_at / np.ts()).round() as u64);
            let what = format!(
                "setpoint {} (phi1 {:.4}, phi2 {:.4}, u_ref {:.3} N·m)",
                target.label(),
                t.phi1,
                t.phi2,
                t.u_ref
            );
            match np.post_operator(LiveChange::Setpoint(t), at, &what) {
                Ok(message) => SetSetpointResponse { success: true, message, phi1: t.phi1, phi2: t.phi2, u_ref: t.u_ref },
                Err(e) => refuse(e),
            }
        });
        any
    }
}
