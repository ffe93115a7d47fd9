//! The keys whose value is one of a few names (`reorder.order`,
//! `gatherer.arbitration`, `memory.dram_model`, `sampling`, ...) are enums,
//! and each enum's names are written once: in its serde attributes
//! (`rename_all = "kebab-case"` or a `rename`), which `config.toml` and
//! `--set` read. [`Choice`] lists an enum's values and reads each one's
//! name back from serde, so the registry's allowed values, `pmsim keys`,
//! the error messages and the experiments' axes all use those names and
//! no other copy of them.

use serde::Serialize;
use serde::ser::Impossible;

use super::chip::{DramModel, DramPart, Kernel, Policy};
use super::types::{Binning, IrradianceCacheKind, Order, Sampling};
use crate::memory::layout::PhotonLayout;
use crate::photon::order::KdLayout;

/// An enum a configuration key takes, named as serde names it.
pub trait Choice: Serialize + Copy + PartialEq + 'static {
    /// Every value, in the order `pmsim keys` lists them.
    const ALL: &'static [Self];

    /// Its name in `config.toml` and `--set`: its serde name.
    fn name(self) -> &'static str {
        self.serialize(VariantName)
            .expect("a choice is an enum of unit variants")
    }

    /// The names of [`Choice::ALL`], in that order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }
}

/// `Choice` for an enum and its variants; the `match` fails to compile
/// when the enum gains a variant the list lacks.
macro_rules! choice {
    ($enum:ident { $($variant:ident),+ $(,)? }) => {
        impl Choice for $enum {
            const ALL: &'static [Self] = &[$($enum::$variant),+];
        }

        const _: fn($enum) = |v| match v {
            $($enum::$variant)|+ => {}
        };
    };
}

choice!(Sampling {
    Brdf,
    Photon,
    CisMixture,
    CisProduct
});
choice!(IrradianceCacheKind {
    PerTile,
    Sequential
});
choice!(Order {
    Naive,
    Tiled,
    Bins,
    Hashed,
    Both,
    Hilbert
});
choice!(Binning {
    Regenerate,
    Sort,
    BinFirst
});
choice!(Policy {
    RoundRobin,
    Priority
});
choice!(KdLayout {
    Heap,
    DepthFirst,
    Veb
});
choice!(PhotonLayout { Split, Jensen20 });
choice!(DramModel { Fixed, Dramsim3 });
choice!(DramPart { Ddr3_1600, Hbm2 });
choice!(Kernel { Event, Reference });

/// A serde serializer that accepts a unit variant only and gives its name.
struct VariantName;

#[derive(Debug)]
struct NotAUnitVariant;

impl std::fmt::Display for NotAUnitVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("not a unit variant")
    }
}

impl std::error::Error for NotAUnitVariant {}

impl serde::ser::Error for NotAUnitVariant {
    fn custom<T: std::fmt::Display>(_: T) -> Self {
        NotAUnitVariant
    }
}

type Refused = Impossible<&'static str, NotAUnitVariant>;

/// Serializer methods that refuse their value.
macro_rules! refuse {
    ($($method:ident($($arg:ty),*) -> $ok:ty;)+) => {
        $(fn $method(self, $(_: $arg),*) -> Result<$ok, NotAUnitVariant> {
            Err(NotAUnitVariant)
        })+
    };
}

impl serde::Serializer for VariantName {
    type Ok = &'static str;
    type Error = NotAUnitVariant;
    type SerializeSeq = Refused;
    type SerializeTuple = Refused;
    type SerializeTupleStruct = Refused;
    type SerializeTupleVariant = Refused;
    type SerializeMap = Refused;
    type SerializeStruct = Refused;
    type SerializeStructVariant = Refused;

    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> Result<&'static str, NotAUnitVariant> {
        Ok(variant)
    }

    refuse! {
        serialize_bool(bool) -> &'static str;
        serialize_i8(i8) -> &'static str;
        serialize_i16(i16) -> &'static str;
        serialize_i32(i32) -> &'static str;
        serialize_i64(i64) -> &'static str;
        serialize_u8(u8) -> &'static str;
        serialize_u16(u16) -> &'static str;
        serialize_u32(u32) -> &'static str;
        serialize_u64(u64) -> &'static str;
        serialize_f32(f32) -> &'static str;
        serialize_f64(f64) -> &'static str;
        serialize_char(char) -> &'static str;
        serialize_str(&str) -> &'static str;
        serialize_bytes(&[u8]) -> &'static str;
        serialize_none() -> &'static str;
        serialize_unit() -> &'static str;
        serialize_unit_struct(&'static str) -> &'static str;
        serialize_seq(Option<usize>) -> Refused;
        serialize_tuple(usize) -> Refused;
        serialize_tuple_struct(&'static str, usize) -> Refused;
        serialize_tuple_variant(&'static str, u32, &'static str, usize) -> Refused;
        serialize_map(Option<usize>) -> Refused;
        serialize_struct(&'static str, usize) -> Refused;
        serialize_struct_variant(&'static str, u32, &'static str, usize) -> Refused;
    }

    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<&'static str, NotAUnitVariant> {
        Err(NotAUnitVariant)
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: &T,
    ) -> Result<&'static str, NotAUnitVariant> {
        Err(NotAUnitVariant)
    }

    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<&'static str, NotAUnitVariant> {
        Err(NotAUnitVariant)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each name reads back, through serde, as its own value.
    fn round_trips<T: Choice + serde::de::DeserializeOwned + std::fmt::Debug>() {
        for &v in T::ALL {
            let back: T = toml::Value::String(v.name().into())
                .try_into()
                .expect("a name deserialises");
            assert_eq!(back, v);
        }
    }

    #[test]
    fn every_name_is_its_serde_name() {
        round_trips::<Sampling>();
        round_trips::<IrradianceCacheKind>();
        round_trips::<Order>();
        round_trips::<Binning>();
        round_trips::<Policy>();
        round_trips::<KdLayout>();
        round_trips::<PhotonLayout>();
        round_trips::<DramModel>();
        round_trips::<DramPart>();
        round_trips::<Kernel>();
        assert_eq!(
            Order::names(),
            ["naive", "tiled", "bins", "hashed", "both", "hilbert"]
        );
        assert_eq!(DramPart::names(), ["DDR3_1600", "HBM2"]);
        assert_eq!(Order::ALL, <Order as Choice>::ALL);
    }

    /// The layouts' own `name` (in files of their own) agrees with serde.
    #[test]
    fn the_layouts_own_names_are_their_serde_names() {
        for &l in KdLayout::ALL {
            assert_eq!(l.name(), Choice::name(l));
        }
        for &l in PhotonLayout::ALL {
            assert_eq!(l.name(), Choice::name(l));
        }
    }
}
