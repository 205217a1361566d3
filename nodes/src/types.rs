//! The message types this build knows (the list in `pendubot_msgs::for_all_messages`), behind
//! a type-erased interface: what `bag record`/`bag play` and `topic echo`/`hz` use for a topic
//! whose type is only known at run time.

use crate::dds::{self, Reactor};
use crate::warn_limited;
use anyhow::{anyhow, Result};
use pendubot_msgs::RosMessage;
use ros2_client::{Node, Publisher, QosProfile, Subscription};
use std::cell::Cell;
use std::marker::PhantomData;

/// One received sample, type-erased.
pub struct Taken {
    pub cdr: Vec<u8>,
    pub source_ns: Option<i64>,
    pub received_ns: Option<i64>,
    pub writer: String,
    pub sequence: i64,
}

pub trait DynSub {
    fn register(&mut self, reactor: &Reactor, token: usize) -> Result<()>;
    /// The next sample; a sample that cannot be read or re-serialized is logged, counted
    /// ([`Self::errors`]) and skipped (`None` for this call).
    fn take(&self) -> Option<Taken>;
    /// Samples lost so far: (read errors, re-serialization errors).
    fn errors(&self) -> (u64, u64);
}

pub trait DynPub {
    fn publish_cdr(&self, bytes: &[u8]) -> Result<()>;
}

/// A message type known at compile time, behind a type-erased interface.
pub trait DynType {
    fn full_name(&self) -> String;
    fn schema_text(&self) -> String;
    fn subscribe(&self, node: &mut Node, topic: &str, qos: &QosProfile) -> Result<Box<dyn DynSub>>;
    fn publisher(&self, node: &mut Node, topic: &str, qos: &QosProfile) -> Result<Box<dyn DynPub>>;
    /// Decodes a sample to JSON (for `topic echo`).
    fn to_json(&self, cdr: &[u8]) -> Result<serde_json::Value>;
}

struct Typed<M>(PhantomData<M>);
struct TypedSub<M: 'static> {
    sub: Subscription<M>,
    topic: String,
    read_errors: Cell<u64>,
    serialize_errors: Cell<u64>,
}
struct TypedPub<M: serde::Serialize>(Publisher<M>);

impl<M: RosMessage + 'static> DynSub for TypedSub<M> {
    fn register(&mut self, reactor: &Reactor, token: usize) -> Result<()> {
        reactor.register(&mut self.sub, token)
    }
    fn take(&self) -> Option<Taken> {
        match self.sub.take() {
            Ok(Some((m, info))) => {
                let cdr = match pendubot_bag::to_cdr(&m) {
                    Ok(cdr) => cdr,
                    Err(e) => {
                        self.serialize_errors.set(self.serialize_errors.get() + 1);
                        warn_limited!(
                            "{}: cannot re-serialize a sample: {e:#}; skipped",
                            self.topic
                        );
                        return None;
                    }
                };
                Some(Taken {
                    cdr,
                    source_ns: info.source_timestamp().map(|t| t.to_nanos()),
                    received_ns: info.received_timestamp().map(|t| t.to_nanos()),
                    writer: format!("{:?}", info.publisher_gid()),
                    sequence: info.sequence_number(),
                })
            }
            Ok(None) => None,
            Err(e) => {
                self.read_errors.set(self.read_errors.get() + 1);
                warn_limited!("{}: cannot read a sample: {e:?}; skipped", self.topic);
                None
            }
        }
    }
    fn errors(&self) -> (u64, u64) {
        (self.read_errors.get(), self.serialize_errors.get())
    }
}

impl<M: RosMessage + 'static> DynPub for TypedPub<M> {
    fn publish_cdr(&self, bytes: &[u8]) -> Result<()> {
        let m: M = pendubot_bag::from_cdr(bytes)?;
        self.0
            .publish(m)
            .map_err(|e| anyhow!("publish failed: {e}"))
    }
}

impl<M: RosMessage + 'static> DynType for Typed<M> {
    fn full_name(&self) -> String {
        M::full_name()
    }
    fn schema_text(&self) -> String {
        M::schema_text()
    }
    fn subscribe(&self, node: &mut Node, topic: &str, qos: &QosProfile) -> Result<Box<dyn DynSub>> {
        Ok(Box::new(TypedSub {
            sub: dds::subscription_at::<M>(node, topic, qos)?,
            topic: topic.to_string(),
            read_errors: Cell::new(0),
            serialize_errors: Cell::new(0),
        }))
    }
    fn publisher(&self, node: &mut Node, topic: &str, qos: &QosProfile) -> Result<Box<dyn DynPub>> {
        Ok(Box::new(TypedPub(dds::publisher_at::<M>(
            node, topic, qos,
        )?)))
    }
    fn to_json(&self, cdr: &[u8]) -> Result<serde_json::Value> {
        let m: M = pendubot_bag::from_cdr(cdr)?;
        Ok(serde_json::to_value(&m)?)
    }
}

macro_rules! find {
    ($($ty:ty),*) => {
        /// The type named `pkg/msg/T`, if this build knows it.
        pub fn known_type(full_name: &str) -> Option<Box<dyn DynType>> {
            $(if full_name == <$ty as RosMessage>::full_name() {
                return Some(Box::new(Typed::<$ty>(PhantomData)));
            })*
            None
        }
    };
}
pendubot_msgs::for_all_messages!(find);

/// The `pkg/msg/T` names of the types this build knows, for error messages.
pub fn known_type_names() -> Vec<String> {
    pendubot_msgs::all_definitions()
        .iter()
        .map(|d| d.full_name())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_type_of_the_msgs_crate_is_known() {
        for def in pendubot_msgs::all_definitions() {
            let ty = known_type(&def.full_name()).expect("known");
            assert_eq!(ty.full_name(), def.full_name());
            assert_eq!(ty.schema_text(), def.schema_text());
        }
        assert!(known_type("std_msgs/msg/Float64MultiArray").is_none());
        assert!(known_type("std_msgs/msg/String").is_some());
        assert!(known_type("tf2_msgs/msg/TFMessage").is_some());
        assert!(known_type_names().contains(&"sensor_msgs/msg/JointState".to_string()));
    }
}
