//! RIHS01 type hashes (REP 2011, "ROS Interface Hashing Standard"), as ROS 2 Iron and later
//! (Jazzy) compute them at build time and announce them on discovery and in bags.
//!
//! The algorithm is the one of `rosidl_generator_type_description`:
//!
//! 1. Each message type gets an *individual type description*: its name `pkg/msg/Type` and its
//!    fields in definition order, each with a `type` of four numbers/strings — `type_id` (the
//!    constants of `type_description_interfaces/msg/FieldType`: element type, plus 48 for a
//!    fixed array, 96 for a bounded sequence, 144 for an unbounded sequence), `capacity` (array
//!    size or sequence bound, else 0), `string_capacity` (bound of a bounded string, else 0)
//!    and `nested_type_name` (`pkg/msg/Type` of a message-typed field, else empty). Constants,
//!    comments and default values are not part of the hash. A message without fields has
//!    rosidl's one field `uint8 structure_needs_at_least_one_member`.
//! 2. The *full* description is the type's individual description plus those of every type it
//!    refers to, directly or not, each once, sorted by name.
//! 3. That is written as JSON with Python's `json.dumps` layout (separators `", "` and `": "`,
//!    keys in the order above, ASCII only) — `{"type_description": {...},
//!    "referenced_type_descriptions": [...]}` — and hashed with SHA-256; the hash is printed
//!    as `RIHS01_` and 64 lower-case hex digits.
//!
//! The `.msg` syntax is read as `rosidl_adapter` reads it: `#` starts a comment, a line
//! `TYPE NAME=VALUE` is a constant, `TYPE NAME [DEFAULT]` a field; `bool` is `boolean`, `byte`
//! is `octet`, `char` is `uint8`, `float32`/`float64` are `float`/`double`; `string<=N`,
//! `T[N]`, `T[<=N]` and `T[]` are bounded strings, arrays, bounded and unbounded sequences; a
//! type without a package refers to the package of the message that uses it.

use crate::MsgDef;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::{self, Write as _};

/// Prefix of version-1 hash strings.
pub const RIHS01_PREFIX: &str = "RIHS01_";

/// `type_description_interfaces/msg/FieldType` ids of the element types (before the array /
/// sequence offsets).
pub mod field_type {
    pub const NESTED_TYPE: u8 = 1;
    pub const INT8: u8 = 2;
    pub const UINT8: u8 = 3;
    pub const INT16: u8 = 4;
    pub const UINT16: u8 = 5;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const INT64: u8 = 8;
    pub const UINT64: u8 = 9;
    pub const FLOAT: u8 = 10;
    pub const DOUBLE: u8 = 11;
    pub const BOOLEAN: u8 = 15;
    pub const BYTE: u8 = 16;
    pub const STRING: u8 = 17;
    pub const WSTRING: u8 = 18;
    pub const BOUNDED_STRING: u8 = 21;
    pub const BOUNDED_WSTRING: u8 = 22;
    /// Added to the element's id for a fixed-size array `T[N]`.
    pub const ARRAY_OFFSET: u8 = 48;
    /// Added for a bounded sequence `T[<=N]`.
    pub const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
    /// Added for an unbounded sequence `T[]`.
    pub const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;
}

/// Why a definition could not be described.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeHashError {
    /// `pkg/msg/Type` whose definition failed.
    pub type_name: String,
    pub reason: String,
}

impl fmt::Display for TypeHashError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "type hash of {}: {}", self.type_name, self.reason)
    }
}

impl std::error::Error for TypeHashError {}

/// `type_description_interfaces/msg/FieldType` (the hashed part).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    pub type_id: u8,
    pub capacity: u64,
    pub string_capacity: u64,
    /// `pkg/msg/Type` of a message-typed field, else empty.
    pub nested_type_name: String,
}

/// `type_description_interfaces/msg/Field` without its default value (not hashed).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub field_type: FieldType,
}

/// `type_description_interfaces/msg/IndividualTypeDescription`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IndividualTypeDescription {
    /// `pkg/msg/Type`.
    pub type_name: String,
    pub fields: Vec<Field>,
}

/// `type_description_interfaces/msg/TypeDescription`: a type and every type it refers to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeDescription {
    pub type_description: IndividualTypeDescription,
    /// Sorted by `type_name`, each referenced type once.
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

fn err(type_name: &str, reason: impl Into<String>) -> TypeHashError {
    TypeHashError {
        type_name: type_name.to_string(),
        reason: reason.into(),
    }
}

/// The element type of a field without array suffix: a primitive (id, string bound) or a
/// message type `pkg/msg/Type`.
fn base_type(
    spec: &str,
    package: &str,
    type_name: &str,
) -> Result<(u8, u64, String), TypeHashError> {
    use field_type::*;
    let primitive = match spec {
        "bool" => Some(BOOLEAN),
        "byte" => Some(BYTE),
        "char" | "uint8" => Some(UINT8),
        "int8" => Some(INT8),
        "int16" => Some(INT16),
        "uint16" => Some(UINT16),
        "int32" => Some(INT32),
        "uint32" => Some(UINT32),
        "int64" => Some(INT64),
        "uint64" => Some(UINT64),
        "float32" => Some(FLOAT),
        "float64" => Some(DOUBLE),
        "string" => Some(STRING),
        "wstring" => Some(WSTRING),
        _ => None,
    };
    if let Some(id) = primitive {
        return Ok((id, 0, String::new()));
    }
    for (prefix, id) in [("string<=", BOUNDED_STRING), ("wstring<=", BOUNDED_WSTRING)] {
        if let Some(bound) = spec.strip_prefix(prefix) {
            let bound = positive(bound)
                .ok_or_else(|| err(type_name, format!("string bound in {spec:?} is not > 0")))?;
            return Ok((id, bound, String::new()));
        }
    }
    let ident = |s: &str| {
        s.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    let nested = match spec.split('/').collect::<Vec<_>>()[..] {
        [pkg, name] if ident(pkg) && ident(name) => format!("{pkg}/msg/{name}"),
        [name] if ident(name) => format!("{package}/msg/{name}"),
        _ => return Err(err(type_name, format!("field type {spec:?} is not valid"))),
    };
    Ok((NESTED_TYPE, 0, nested))
}

fn positive(s: &str) -> Option<u64> {
    s.parse::<u64>().ok().filter(|&n| n > 0)
}

/// A field's type as `.msg` writes it (`float64[4]`, `string<=8[]`, `pkg/Type[<=3]`, ...).
fn parse_field_type(
    spec: &str,
    package: &str,
    type_name: &str,
) -> Result<FieldType, TypeHashError> {
    use field_type::*;
    let (base, offset, capacity) = match spec.strip_suffix(']') {
        None => (spec, 0, 0),
        Some(head) => {
            let open = head
                .rfind('[')
                .ok_or_else(|| err(type_name, format!("{spec:?} ends with ']' without '['")))?;
            let size = &head[open + 1..];
            let (offset, capacity) = if size.is_empty() {
                (UNBOUNDED_SEQUENCE_OFFSET, 0)
            } else if let Some(bound) = size.strip_prefix("<=") {
                let n = positive(bound).ok_or_else(|| {
                    err(type_name, format!("sequence bound in {spec:?} is not > 0"))
                })?;
                (BOUNDED_SEQUENCE_OFFSET, n)
            } else {
                let n = positive(size)
                    .ok_or_else(|| err(type_name, format!("array size in {spec:?} is not > 0")))?;
                (ARRAY_OFFSET, n)
            };
            (&head[..open], offset, capacity)
        }
    };
    let (id, string_capacity, nested_type_name) = base_type(base, package, type_name)?;
    Ok(FieldType {
        type_id: id + offset,
        capacity,
        string_capacity,
        nested_type_name,
    })
}

impl IndividualTypeDescription {
    /// The description of `package/msg/name` from its own `.msg` text.
    pub fn from_msg(package: &str, name: &str, text: &str) -> Result<Self, TypeHashError> {
        Self::from_text(&format!("{package}/msg/{name}"), package, text)
    }

    /// The description named `type_name` (e.g. `pkg/srv/Type_Request`) of a field list in
    /// `.msg` syntax whose package-less types refer to `package`.
    pub fn from_text(type_name: &str, package: &str, text: &str) -> Result<Self, TypeHashError> {
        let type_name = type_name.to_string();
        let mut fields = Vec::new();
        for raw in text.replace('\t', " ").lines() {
            let line = match raw.find('#') {
                Some(i) => &raw[..i],
                None => raw,
            };
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let (spec, rest) = line
                .split_once(' ')
                .map(|(s, r)| (s, r.trim_start()))
                .ok_or_else(|| err(&type_name, format!("line {line:?} has no field name")))?;
            if rest.contains('=') {
                continue; // a constant: `TYPE NAME=VALUE`
            }
            let field_name = rest.split(' ').next().unwrap_or_default();
            let valid_name = field_name
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_lowercase())
                && field_name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
            if !valid_name {
                return Err(err(
                    &type_name,
                    format!("{field_name:?} in line {line:?} is not a field name"),
                ));
            }
            fields.push(Field {
                name: field_name.to_string(),
                field_type: parse_field_type(spec, package, &type_name)?,
            });
        }
        if fields.is_empty() {
            fields.push(Field {
                name: "structure_needs_at_least_one_member".into(),
                field_type: FieldType {
                    type_id: field_type::UINT8,
                    capacity: 0,
                    string_capacity: 0,
                    nested_type_name: String::new(),
                },
            });
        }
        Ok(Self { type_name, fields })
    }

    fn nested_names(&self) -> impl Iterator<Item = &str> {
        self.fields
            .iter()
            .map(|f| f.field_type.nested_type_name.as_str())
            .filter(|n| !n.is_empty())
    }

    fn write_json(&self, o: &mut String) {
        o.push_str("{\"type_name\": ");
        json_string(o, &self.type_name);
        o.push_str(", \"fields\": [");
        for (i, f) in self.fields.iter().enumerate() {
            if i > 0 {
                o.push_str(", ");
            }
            o.push_str("{\"name\": ");
            json_string(o, &f.name);
            let t = &f.field_type;
            let _ = write!(
                o,
                ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \
                 \"nested_type_name\": ",
                t.type_id, t.capacity, t.string_capacity
            );
            json_string(o, &t.nested_type_name);
            o.push_str("}}");
        }
        o.push_str("]}");
    }
}

/// A JSON string as Python's `json.dumps(ensure_ascii=True)` writes it.
fn json_string(o: &mut String, s: &str) {
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\n' => o.push_str("\\n"),
            '\r' => o.push_str("\\r"),
            '\t' => o.push_str("\\t"),
            '\u{8}' => o.push_str("\\b"),
            '\u{c}' => o.push_str("\\f"),
            ' '..='~' => o.push(c),
            _ => {
                let mut units = [0u16; 2];
                for u in c.encode_utf16(&mut units) {
                    let _ = write!(o, "\\u{u:04x}");
                }
            }
        }
    }
    o.push('"');
}

impl TypeDescription {
    /// The full description of `type_name` (`pkg/msg/Type`): its own and every referenced
    /// individual description, looked up by name in `known` (which may hold more).
    pub fn assemble(
        type_name: &str,
        known: &BTreeMap<String, IndividualTypeDescription>,
    ) -> Result<Self, TypeHashError> {
        let top = known
            .get(type_name)
            .ok_or_else(|| err(type_name, "no definition"))?;
        let mut referenced = BTreeSet::new();
        let mut queue: Vec<&str> = top.nested_names().collect();
        while let Some(name) = queue.pop() {
            if referenced.insert(name.to_string()) {
                let d = known.get(name).ok_or_else(|| {
                    err(
                        type_name,
                        format!("no definition of the nested type {name}"),
                    )
                })?;
                queue.extend(d.nested_names());
            }
        }
        Ok(Self {
            type_description: top.clone(),
            // BTreeSet iterates in byte order, the order of Python's sorted() on these names.
            referenced_type_descriptions: referenced.iter().map(|n| known[n].clone()).collect(),
        })
    }

    /// The full description of a type of this crate.
    pub fn of(def: &MsgDef) -> Result<Self, TypeHashError> {
        let mut known = BTreeMap::new();
        for d in std::iter::once(def).chain(def.dependencies()) {
            let individual = IndividualTypeDescription::from_msg(d.package, d.name, d.text)?;
            known.insert(individual.type_name.clone(), individual);
        }
        Self::assemble(&def.full_name(), &known)
    }

    /// The full description of `type_name` (`pkg/msg/Type`) from a complete definition in the
    /// MCAP / rosbag2 `ros2msg` encoding: the root `.msg` text, then each dependency after a
    /// line of `=` and a line `MSG: pkg/Type` (or `MSG: pkg/msg/Type`).
    pub fn from_schema(type_name: &str, schema: &str) -> Result<Self, TypeHashError> {
        let (package, name) = match type_name.split('/').collect::<Vec<_>>()[..] {
            [p, "msg", n] => (p, n),
            _ => return Err(err(type_name, "not of the form pkg/msg/Type")),
        };
        let mut known = BTreeMap::new();
        let mut blocks = Vec::new();
        let mut current = (package.to_string(), name.to_string(), String::new());
        let mut lines = schema.lines();
        while let Some(line) = lines.next() {
            let trimmed = line.trim_end();
            if trimmed.len() >= 3 && trimmed.bytes().all(|b| b == b'=') {
                let header = lines.next().unwrap_or_default().trim();
                let full = header
                    .strip_prefix("MSG:")
                    .map(str::trim)
                    .unwrap_or_default();
                let (p, n) = match full.split('/').collect::<Vec<_>>()[..] {
                    [p, n] | [p, "msg", n] if !p.is_empty() && !n.is_empty() => (p, n),
                    _ => {
                        return Err(err(
                            type_name,
                            format!("schema block header {header:?} is not \"MSG: pkg/Type\""),
                        ))
                    }
                };
                blocks.push(std::mem::replace(
                    &mut current,
                    (p.to_string(), n.to_string(), String::new()),
                ));
            } else {
                current.2.push_str(line);
                current.2.push('\n');
            }
        }
        blocks.push(current);
        for (p, n, text) in blocks {
            let individual = IndividualTypeDescription::from_msg(&p, &n, &text)?;
            known.insert(individual.type_name.clone(), individual);
        }
        Self::assemble(type_name, &known)
    }

    /// The JSON text that is hashed (Python `json.dumps` layout, default values left out).
    pub fn hashable_json(&self) -> String {
        let mut o = String::from("{\"type_description\": ");
        self.type_description.write_json(&mut o);
        o.push_str(", \"referenced_type_descriptions\": [");
        for (i, d) in self.referenced_type_descriptions.iter().enumerate() {
            if i > 0 {
                o.push_str(", ");
            }
            d.write_json(&mut o);
        }
        o.push_str("]}");
        o
    }

    /// `RIHS01_<sha256 of the hashable JSON, 64 hex digits>`.
    pub fn rihs01(&self) -> String {
        let digest = Sha256::digest(self.hashable_json().as_bytes());
        let mut s = String::with_capacity(RIHS01_PREFIX.len() + 64);
        s.push_str(RIHS01_PREFIX);
        for b in digest {
            let _ = write!(s, "{b:02x}");
        }
        s
    }
}

impl MsgDef {
    /// The type's full type description.
    pub fn type_description(&self) -> Result<TypeDescription, TypeHashError> {
        TypeDescription::of(self)
    }

    /// The type's RIHS01 hash (`RIHS01_` + 64 hex digits), as Jazzy announces it.
    pub fn type_hash(&self) -> Result<String, TypeHashError> {
        Ok(self.type_description()?.rihs01())
    }
}

/// The RIHS01 hash of `type_name` (`pkg/msg/Type`) from its `ros2msg` schema text (see
/// [`TypeDescription::from_schema`]).
pub fn schema_type_hash(type_name: &str, schema: &str) -> Result<String, TypeHashError> {
    Ok(TypeDescription::from_schema(type_name, schema)?.rihs01())
}

/// `true` for a well-formed version-1 hash string.
pub fn is_rihs01(s: &str) -> bool {
    s.strip_prefix(RIHS01_PREFIX).is_some_and(|hex| {
        hex.len() == 64
            && hex
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    })
}

/// The USER_DATA QoS text with which ROS 2 (Iron and later, `rmw_dds_common`) announces an
/// endpoint's type hash on discovery: `typehash=RIHS01_…;`.
pub fn user_data_for(hash: &str) -> String {
    format!("typehash={hash};")
}

/// The type hash in a discovered endpoint's USER_DATA (`key=value;` pairs, as `rmw_dds_common`
/// writes them), if it announces a well-formed one.
pub fn hash_from_user_data(user_data: &[u8]) -> Option<String> {
    let text = std::str::from_utf8(user_data).ok()?;
    text.split(';')
        .filter_map(|pair| pair.split_once('='))
        .find(|(key, _)| key.trim() == "typehash")
        .map(|(_, value)| value.trim().trim_end_matches('\0').to_string())
        .filter(|h| is_rihs01(h))
}
