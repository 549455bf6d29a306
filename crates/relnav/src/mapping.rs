//! Settings structs that deserialize from a mapping of keys only.
//!
//! serde's derived `Deserialize` of a struct also accepts a sequence and
//! reads it field by field, in declaration order: `filter: [1, 2]` would set
//! `filter.lag` and `filter.output_rate` without naming either. A settings
//! document names every value, so a sequence where a struct belongs is a
//! mistake. [`mapping_only!`] gives a struct derived with
//! `#[serde(remote = "Self")]` trait impls that refuse anything but a
//! mapping, with `expected a mapping of keys, got a list of N` (the front
//! end's words for the same mistake).
//!
//! The refusal goes through `deserialize_any`, so these structs read only
//! from self-describing formats (JSON, YAML), the only ones their documents
//! come in.

use alloc::format;
use core::fmt;

use serde::de::{self, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};

/// A deserializer whose structs read only from a mapping; anything else is
/// left to the wrapped deserializer.
pub struct Mapping<D>(pub D);

/// Hands a mapping to the struct's own visitor and refuses the rest.
struct MappingVisitor<V>(V);

impl<'de, V: Visitor<'de>> Visitor<'de> for MappingVisitor<V> {
    type Value = V::Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a mapping of keys")
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
        self.0.visit_map(map)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut n = 0usize;
        while seq.next_element::<IgnoredAny>()?.is_some() {
            n += 1;
        }
        Err(de::Error::custom(format!(
            "expected a mapping of keys, got a list of {n}"
        )))
    }
}

impl<'de, D: Deserializer<'de>> Deserializer<'de> for Mapping<D> {
    type Error = D::Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        self.0.deserialize_any(visitor)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Self::Error> {
        self.0.deserialize_any(MappingVisitor(visitor))
    }

    fn is_human_readable(&self) -> bool {
        self.0.is_human_readable()
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map enum identifier ignored_any
    }
}

/// `Serialize` and `Deserialize` for structs derived with
/// `#[serde(remote = "Self")]`: serialized as derived, deserialized only
/// from a mapping of keys (see the module's documentation).
#[macro_export]
macro_rules! mapping_only {
    ($($ty:ty),+ $(,)?) => {$(
        impl ::serde::Serialize for $ty {
            fn serialize<S: ::serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                <$ty>::serialize(self, serializer)
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $ty {
            fn deserialize<D: ::serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                <$ty>::deserialize($crate::mapping::Mapping(deserializer))
            }
        }
    )+};
}
