//! One text form per enum value, for everything the crate writes or reads (report JSON, the run
//! database, CLI values, messages).
//!
//! * A fieldless enum is declared with [`named_enum!`](crate::named_enum): each variant is listed
//!   once with its name, and that table is the only source of the name — `name()`, `Display`,
//!   serde (serialised as the bare string, read back only from it), `from_name` (used by the
//!   `FromStr` impls, which keep their own error messages) and, where asked, clap's `ValueEnum`.
//!   A new variant is one line of its table.
//! * An enum with values (a γ, a scale hint) writes its text form with `Display` and reads it
//!   with `FromStr`; [`serde_via_str!`](crate::serde_via_str) makes serde use exactly those.

/// Declares a fieldless enum and its names (see the module documentation). `clap` after the
/// enum's name also implements `clap::ValueEnum` with the same names.
///
/// ```
/// irfuse::named_enum! {
///     /// Where a frame came from.
///     #[derive(Default)]
///     pub enum Side {
///         #[default]
///         Left = "left",
///         Right = "right-hand",
///     }
/// }
/// assert_eq!(Side::Right.name(), "right-hand");
/// assert_eq!(Side::from_name("left"), Some(Side::Left));
/// assert_eq!(serde_json::to_string(&Side::Right).unwrap(), "\"right-hand\"");
/// ```
#[macro_export]
macro_rules! named_enum {
    (@clap $name:ident) => {
        impl ::clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                Self::ALL
            }
            fn to_possible_value(&self) -> Option<::clap::builder::PossibleValue> {
                Some(::clap::builder::PossibleValue::new(self.name()))
            }
        }
    };
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident $(: $clap:ident)? {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];
            /// Every name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($text),+];

            /// The value's one name (report, database, CLI, messages).
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }

            /// The value named exactly `s`.
            pub fn from_name(s: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|v| v.name() == s)
            }

            /// The value named `s`, ignoring surrounding spaces and ASCII case (user input).
            pub fn from_name_loose(s: &str) -> Option<Self> {
                let s = s.trim();
                Self::ALL.iter().copied().find(|v| v.name().eq_ignore_ascii_case(s))
            }

            /// The names joined with `sep`, for messages.
            pub fn names_joined(sep: &str) -> String {
                Self::NAMES.join(sep)
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::serde::Serialize for $name {
            fn serialize<S: ::serde::Serializer>(&self, s: S) -> ::std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> ::std::result::Result<Self, D::Error> {
                let s = <::std::borrow::Cow<'de, str> as ::serde::Deserialize>::deserialize(d)?;
                Self::from_name(&s)
                    .ok_or_else(|| ::serde::de::Error::unknown_variant(&s, Self::NAMES))
            }
        }

        $( $crate::named_enum!(@$clap $name); )?
    };
}

/// Serialises a type as its `Display` string and reads it back with its `FromStr`, so the text
/// form has one definition.
#[macro_export]
macro_rules! serde_via_str {
    ($name:ty) => {
        impl ::serde::Serialize for $name {
            fn serialize<S: ::serde::Serializer>(
                &self,
                s: S,
            ) -> ::std::result::Result<S::Ok, S::Error> {
                s.collect_str(self)
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(
                d: D,
            ) -> ::std::result::Result<Self, D::Error> {
                let s = <::std::borrow::Cow<'de, str> as ::serde::Deserialize>::deserialize(d)?;
                s.parse().map_err(::serde::de::Error::custom)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    crate::named_enum! {
        /// A test enum.
        enum Pet: clap {
            Cat = "cat",
            BigDog = "big dog",
        }
    }

    #[test]
    fn one_name_everywhere() {
        assert_eq!(Pet::BigDog.name(), "big dog");
        assert_eq!(Pet::BigDog.to_string(), "big dog");
        assert_eq!(serde_json::to_string(&Pet::BigDog).unwrap(), "\"big dog\"");
        assert_eq!(serde_json::from_str::<Pet>("\"cat\"").unwrap(), Pet::Cat);
        assert!(serde_json::from_str::<Pet>("\"Cat\"").is_err());
        assert_eq!(Pet::from_name_loose(" CAT "), Some(Pet::Cat));
        assert_eq!(Pet::from_name("dog"), None);
        assert_eq!(Pet::names_joined(", "), "cat, big dog");
        let v = <Pet as clap::ValueEnum>::from_str("big dog", false).unwrap();
        assert_eq!(v, Pet::BigDog);
    }
}
