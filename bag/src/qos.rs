//! Offered QoS profiles as rosbag2 stores them (`offered_qos_profiles`).
//!
//! Metadata versions 4–8 (Humble, Iron) store the profiles as *one YAML string* holding a list
//! with the rmw enums as integers and durations as `{sec, nsec}`; version 9 (Jazzy) stores a
//! YAML list with the enums as lower-case strings. [`offered_qos_yaml`] writes the 4–8 string
//! form (which Jazzy's parser also auto-detects), [`parse_offered_qos`] reads both.
//!
//! Integer codes are those of `rmw/types.h` (Humble and later; `BEST_AVAILABLE` exists from
//! Iron on).

use crate::{BagError, Result};
use serde_yaml::Value;
use std::fmt;

macro_rules! rmw_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $code:literal, $s:literal;)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($(#[$vm])* $v),* }

        impl $name {
            /// The `rmw/types.h` integer (metadata versions up to 8).
            pub fn code(self) -> i64 {
                match self { $(Self::$v => $code),* }
            }
            /// The `rmw_qos_*_to_str` name (metadata version 9).
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$v => $s),* }
            }
            pub fn from_code(code: i64) -> Option<Self> {
                match code { $($code => Some(Self::$v),)* _ => None }
            }
            pub fn from_name(name: &str) -> Option<Self> {
                let n = name.trim().to_ascii_lowercase();
                match n.as_str() { $($s => Some(Self::$v),)* _ => None }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

rmw_enum!(
    /// `rmw_qos_history_policy_t`.
    History {
        SystemDefault = 0, "system_default";
        KeepLast = 1, "keep_last";
        KeepAll = 2, "keep_all";
        Unknown = 3, "unknown";
    }
);
rmw_enum!(
    /// `rmw_qos_reliability_policy_t`.
    Reliability {
        SystemDefault = 0, "system_default";
        Reliable = 1, "reliable";
        BestEffort = 2, "best_effort";
        Unknown = 3, "unknown";
        BestAvailable = 4, "best_available";
    }
);
rmw_enum!(
    /// `rmw_qos_durability_policy_t`.
    Durability {
        SystemDefault = 0, "system_default";
        TransientLocal = 1, "transient_local";
        Volatile = 2, "volatile";
        Unknown = 3, "unknown";
        BestAvailable = 4, "best_available";
    }
);
rmw_enum!(
    /// `rmw_qos_liveliness_policy_t`.
    Liveliness {
        SystemDefault = 0, "system_default";
        Automatic = 1, "automatic";
        /// Deprecated in rmw.
        ManualByNode = 2, "manual_by_node";
        ManualByTopic = 3, "manual_by_topic";
        Unknown = 4, "unknown";
        BestAvailable = 5, "best_available";
    }
);

/// `rmw_time_t`: seconds and nanoseconds (both unsigned 64-bit in rmw).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct QosTime {
    pub sec: u64,
    pub nsec: u64,
}

impl QosTime {
    /// `RMW_DURATION_INFINITE` (Humble and later): what DDS reports for an unset deadline,
    /// lifespan or lease duration, and what `ros2 bag record` stores for them.
    pub const INFINITE: Self = Self {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
    /// `RMW_DURATION_UNSPECIFIED` / `RMW_QOS_DEADLINE_DEFAULT`.
    pub const ZERO: Self = Self { sec: 0, nsec: 0 };

    pub fn is_infinite(self) -> bool {
        self == Self::INFINITE
    }

    fn secs_f64(self) -> f64 {
        self.sec as f64 + self.nsec as f64 * 1e-9
    }
}

/// One offered QoS profile (a publisher's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Qos {
    pub history: History,
    pub depth: u32,
    pub reliability: Reliability,
    pub durability: Durability,
    pub deadline: QosTime,
    pub lifespan: QosTime,
    pub liveliness: Liveliness,
    pub liveliness_lease_duration: QosTime,
    pub avoid_ros_namespace_conventions: bool,
}

impl Default for Qos {
    /// rclcpp's default publisher profile: reliable, volatile, keep_last(10), with the timing
    /// policies unset (reported as infinite).
    fn default() -> Self {
        Self::keep_last(10)
    }
}

impl Qos {
    /// Reliable, volatile, keep_last(`depth`), automatic liveliness, infinite durations.
    pub fn keep_last(depth: u32) -> Self {
        Self {
            history: History::KeepLast,
            depth,
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            deadline: QosTime::INFINITE,
            lifespan: QosTime::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: QosTime::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    pub fn keep_all() -> Self {
        Self {
            history: History::KeepAll,
            depth: 0,
            ..Self::keep_last(0)
        }
    }

    pub fn reliable(mut self) -> Self {
        self.reliability = Reliability::Reliable;
        self
    }

    pub fn best_effort(mut self) -> Self {
        self.reliability = Reliability::BestEffort;
        self
    }

    pub fn volatile(mut self) -> Self {
        self.durability = Durability::Volatile;
        self
    }

    pub fn transient_local(mut self) -> Self {
        self.durability = Durability::TransientLocal;
        self
    }

    /// Parses the short text of `pendubot_nodes::dds::QosClass::describe`, e.g.
    /// `"best_effort, volatile, keep_last(4)"` or `"reliable, transient_local, keep_last(100)"`.
    /// Items may come in any order; missing ones keep rclcpp's defaults (reliable, volatile,
    /// keep_last(10)).
    pub fn from_description(text: &str) -> Result<Self> {
        let mut q = Self::default();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let lower = item.to_ascii_lowercase();
            if let Some(rest) = lower.strip_prefix("keep_last") {
                let depth = rest
                    .trim()
                    .strip_prefix('(')
                    .and_then(|r| r.strip_suffix(')'))
                    .and_then(|d| d.trim().parse::<u32>().ok())
                    .ok_or_else(|| {
                        BagError::Qos(format!("{item:?}: expected keep_last(<depth>)"))
                    })?;
                q.history = History::KeepLast;
                q.depth = depth;
            } else if lower == "keep_all" {
                q.history = History::KeepAll;
                q.depth = 0;
            } else if let Some(r) = Reliability::from_name(&lower).filter(|_| {
                matches!(
                    lower.as_str(),
                    "reliable" | "best_effort" | "best_available"
                )
            }) {
                q.reliability = r;
            } else if let Some(d) = Durability::from_name(&lower)
                .filter(|_| matches!(lower.as_str(), "volatile" | "transient_local"))
            {
                q.durability = d;
            } else {
                return Err(BagError::Qos(format!(
                    "{item:?} in {text:?}: expected reliable/best_effort, volatile/transient_local \
                     or keep_last(N)/keep_all"
                )));
            }
        }
        Ok(q)
    }

    /// Short text like `"best_effort, volatile, keep_last(4)"` (the form of
    /// [`Self::from_description`]), with finite deadline/lifespan/lease appended.
    pub fn description(&self) -> String {
        let history = match self.history {
            History::KeepLast => format!("keep_last({})", self.depth),
            h => h.as_str().to_string(),
        };
        let mut s = format!("{}, {}, {}", self.reliability, self.durability, history);
        for (name, t) in [
            ("deadline", self.deadline),
            ("lifespan", self.lifespan),
            ("liveliness_lease_duration", self.liveliness_lease_duration),
        ] {
            if !t.is_infinite() && t != QosTime::ZERO {
                s.push_str(&format!(", {name} {}s", t.secs_f64()));
            }
        }
        if !matches!(
            self.liveliness,
            Liveliness::Automatic | Liveliness::SystemDefault
        ) {
            s.push_str(&format!(", liveliness {}", self.liveliness));
        }
        s
    }
}

impl fmt::Display for Qos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.description())
    }
}

/// The `offered_qos_profiles` string of metadata versions 4–8, exactly as rosbag2 (yaml-cpp
/// `YAML::Dump`) writes it for Humble/Iron: a block list, integer enums, `{sec, nsec}` times,
/// no trailing newline. An empty list is written as `[]`.
pub fn offered_qos_yaml(profiles: &[Qos]) -> String {
    if profiles.is_empty() {
        return "[]".to_string();
    }
    let mut lines = Vec::new();
    let time = |lines: &mut Vec<String>, name: &str, t: QosTime| {
        lines.push(format!("  {name}:"));
        lines.push(format!("    sec: {}", t.sec));
        lines.push(format!("    nsec: {}", t.nsec));
    };
    for q in profiles {
        lines.push(format!("- history: {}", q.history.code()));
        lines.push(format!("  depth: {}", q.depth));
        lines.push(format!("  reliability: {}", q.reliability.code()));
        lines.push(format!("  durability: {}", q.durability.code()));
        time(&mut lines, "deadline", q.deadline);
        time(&mut lines, "lifespan", q.lifespan);
        lines.push(format!("  liveliness: {}", q.liveliness.code()));
        time(
            &mut lines,
            "liveliness_lease_duration",
            q.liveliness_lease_duration,
        );
        lines.push(format!(
            "  avoid_ros_namespace_conventions: {}",
            q.avoid_ros_namespace_conventions
        ));
    }
    lines.join("\n")
}

/// Parses an `offered_qos_profiles` YAML text: the 4–8 form (integer enums) or the version 9
/// form (string enums), as a block or flow list. Empty text is no profile.
pub fn parse_offered_qos(text: &str) -> Result<Vec<Qos>> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let v: Value = serde_yaml::from_str(text)
        .map_err(|e| BagError::Qos(format!("offered_qos_profiles is not YAML: {e}")))?;
    parse_offered_qos_value(&v)
}

/// Parses `offered_qos_profiles` as found in metadata.yaml: a string (versions 4–8) or a list
/// (version 9).
pub(crate) fn parse_offered_qos_value(v: &Value) -> Result<Vec<Qos>> {
    match v {
        Value::Null => Ok(Vec::new()),
        Value::String(s) => parse_offered_qos(s),
        Value::Sequence(items) => items.iter().map(parse_profile).collect(),
        other => Err(BagError::Qos(format!(
            "offered_qos_profiles: expected a list or a string, got {other:?}"
        ))),
    }
}

fn parse_profile(v: &Value) -> Result<Qos> {
    let field = |name: &str| {
        v.get(name)
            .ok_or_else(|| BagError::Qos(format!("QoS profile without {name:?}")))
    };
    fn policy<T>(
        v: &Value,
        name: &str,
        from_code: fn(i64) -> Option<T>,
        from_name: fn(&str) -> Option<T>,
    ) -> Result<T> {
        let parsed = match v {
            Value::Number(n) => n.as_i64().and_then(from_code),
            Value::String(s) => from_name(s),
            _ => None,
        };
        parsed.ok_or_else(|| BagError::Qos(format!("QoS {name}: unknown value {v:?}")))
    }
    let time = |name: &str| -> Result<QosTime> {
        let t = field(name)?;
        let part = |p: &str| {
            t.get(p)
                .and_then(Value::as_u64)
                .ok_or_else(|| BagError::Qos(format!("QoS {name}.{p}: expected an integer")))
        };
        Ok(QosTime {
            sec: part("sec")?,
            nsec: part("nsec")?,
        })
    };
    Ok(Qos {
        history: policy(
            field("history")?,
            "history",
            History::from_code,
            History::from_name,
        )?,
        depth: field("depth")?
            .as_u64()
            .and_then(|d| u32::try_from(d).ok())
            .ok_or_else(|| BagError::Qos("QoS depth: expected an integer".into()))?,
        reliability: policy(
            field("reliability")?,
            "reliability",
            Reliability::from_code,
            Reliability::from_name,
        )?,
        durability: policy(
            field("durability")?,
            "durability",
            Durability::from_code,
            Durability::from_name,
        )?,
        deadline: time("deadline")?,
        lifespan: time("lifespan")?,
        liveliness: policy(
            field("liveliness")?,
            "liveliness",
            Liveliness::from_code,
            Liveliness::from_name,
        )?,
        liveliness_lease_duration: time("liveliness_lease_duration")?,
        avoid_ros_namespace_conventions: field("avoid_ros_namespace_conventions")?
            .as_bool()
            .ok_or_else(|| {
                BagError::Qos("QoS avoid_ros_namespace_conventions: expected a bool".into())
            })?,
    })
}

/// Short text of a list of profiles (`"; "`-separated), for `bag info`.
pub fn describe_profiles(profiles: &[Qos]) -> String {
    if profiles.is_empty() {
        return "unknown".to_string();
    }
    profiles
        .iter()
        .map(Qos::description)
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn description_round_trip() {
        for text in [
            "best_effort, volatile, keep_last(4)",
            "reliable, transient_local, keep_last(100)",
            "reliable, volatile, keep_last(16)",
            "reliable, volatile, keep_last(10)",
        ] {
            let q = Qos::from_description(text).unwrap();
            assert_eq!(q.description(), text);
        }
        let q = Qos::from_description("best_effort, volatile, keep_last(4)").unwrap();
        assert_eq!(q, Qos::keep_last(4).best_effort());
        assert!(Qos::from_description("fast, volatile").is_err());
        assert!(Qos::from_description("keep_last(x)").is_err());
    }

    #[test]
    fn v8_string_form() {
        let q = Qos::keep_last(100).transient_local();
        let s = offered_qos_yaml(&[q]);
        assert_eq!(
            s,
            "- history: 1\n  depth: 100\n  reliability: 1\n  durability: 1\n  deadline:\n    \
             sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    \
             nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    \
             sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        );
        assert_eq!(parse_offered_qos(&s).unwrap(), vec![q]);
        assert_eq!(offered_qos_yaml(&[]), "[]");
        assert!(parse_offered_qos("[]").unwrap().is_empty());
        assert!(parse_offered_qos("").unwrap().is_empty());
    }

    #[test]
    fn v9_list_form() {
        // As Jazzy writes it (rosbag2_storage/qos.cpp, version 9).
        let text = "- history: keep_last\n  depth: 4\n  reliability: best_effort\n  \
                    durability: volatile\n  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    \
                    sec: 0\n    nsec: 0\n  liveliness: automatic\n  liveliness_lease_duration:\n    \
                    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false\n";
        let q = parse_offered_qos(text).unwrap();
        assert_eq!(q.len(), 1);
        assert_eq!(q[0].reliability, Reliability::BestEffort);
        assert_eq!(q[0].durability, Durability::Volatile);
        assert_eq!((q[0].history, q[0].depth), (History::KeepLast, 4));
        assert_eq!(q[0].deadline, QosTime::ZERO);
    }
}
