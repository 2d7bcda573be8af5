//! The memory layout of the samples a controller exchanges with the stack:
//! each field's name, type, offset and size, and the sample's iceoryx2
//! type name, taken from the Rust types themselves (`offset_of!`,
//! `size_of`, the `ZeroCopySend` derive's type name). The published
//! contract (`supervisor contract`, a ctypes module and a C header) is
//! generated from these, so it is never written twice.

use serde::Serialize;

/// A field's type as the contract spells it in C and in Python's ctypes.
pub trait CType {
    /// C: the element type; `len` its array length (1: not an array).
    const C: &'static str;
    const PYTHON: &'static str;
    const LEN: usize = 1;
}

impl CType for u64 {
    const C: &'static str = "uint64_t";
    const PYTHON: &'static str = "ctypes.c_uint64";
}

impl CType for u32 {
    const C: &'static str = "uint32_t";
    const PYTHON: &'static str = "ctypes.c_uint32";
}

impl CType for f64 {
    const C: &'static str = "double";
    const PYTHON: &'static str = "ctypes.c_double";
}

impl<const N: usize> CType for [f64; N] {
    const C: &'static str = "double";
    const PYTHON: &'static str = "ctypes.c_double";
    const LEN: usize = N;
}

/// One field of a sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Field {
    pub name: &'static str,
    /// The element's C type (`uint64_t`, `uint32_t`, `double`).
    pub c: &'static str,
    pub python: &'static str,
    /// Elements: 1, or the length of an array.
    pub len: usize,
    pub offset: usize,
    pub size: usize,
}

/// A sample's layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Layout {
    /// The Rust type's name, which the C struct and Python class take.
    pub name: &'static str,
    /// The iceoryx2 type name a port must declare to open the service.
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<Field>,
}

/// A sample whose layout the contract publishes.
pub trait SampleLayout {
    fn layout() -> Layout;
}

/// Implements [`SampleLayout`] for a `#[repr(C)]` sample from the list of
/// its fields and their types. The list must name every field with its
/// type, in order: a field left out or retyped fails to compile (the
/// destructuring below), and one out of order fails the layout's test.
#[macro_export]
macro_rules! sample_layout {
    ($t:ident { $($f:ident : $ft:ty),* $(,)? }) => {
        impl $crate::rigs::layout::SampleLayout for $t {
            fn layout() -> $crate::rigs::layout::Layout {
                #[allow(dead_code, clippy::unused_unit)]
                fn every_field(x: $t) {
                    let $t { $($f),* } = x;
                    $( let _: $ft = $f; )*
                }
                $crate::rigs::layout::Layout {
                    name: stringify!($t),
                    // SAFETY: `type_name` only returns the name the
                    // `ZeroCopySend` derive wrote; it touches no memory.
                    type_name: unsafe { <$t as $crate::rigs::ZeroCopySend>::type_name() },
                    size: ::core::mem::size_of::<$t>(),
                    align: ::core::mem::align_of::<$t>(),
                    fields: vec![$(
                        $crate::rigs::layout::Field {
                            name: stringify!($f),
                            c: <$ft as $crate::rigs::layout::CType>::C,
                            python: <$ft as $crate::rigs::layout::CType>::PYTHON,
                            len: <$ft as $crate::rigs::layout::CType>::LEN,
                            offset: ::core::mem::offset_of!($t, $f),
                            size: ::core::mem::size_of::<$ft>(),
                        }
                    ),*],
                }
            }
        }
    };
}

impl Layout {
    /// Whether the fields tile the sample in order, with no gap the C and
    /// ctypes rules would not also leave: each field at the next offset
    /// its alignment allows, the size rounded up to the alignment.
    pub fn is_natural(&self) -> bool {
        let mut at: usize = 0;
        for f in &self.fields {
            let align = f.size / f.len;
            at = at.div_ceil(align) * align;
            if f.offset != at {
                return false;
            }
            at += f.size;
        }
        at.div_ceil(self.align) * self.align == self.size
    }
}

#[cfg(test)]
mod tests {
    use crate::rigs::ball::{BallCommand, BallMeasurement};
    use crate::rigs::bearing::{BearingCommand, BearingMeasurement};
    use crate::rigs::layout::SampleLayout;
    use crate::rigs::pushpull::{PushPullCommand, PushPullMeasurement};
    use crate::rigs::suspension::{SuspensionCommand, SuspensionMeasurement};
    use crate::rigs::Drive;

    #[test]
    fn every_published_layout_tiles_its_sample_in_order() {
        for l in [
            Drive::layout(),
            SuspensionMeasurement::layout(),
            SuspensionCommand::layout(),
            PushPullMeasurement::layout(),
            PushPullCommand::layout(),
            BearingMeasurement::layout(),
            BearingCommand::layout(),
            BallMeasurement::layout(),
            BallCommand::layout(),
        ] {
            assert!(l.is_natural(), "{l:?}");
            assert!(l.type_name.starts_with("maglev::"), "{}", l.type_name);
        }
        let b = BearingMeasurement::layout();
        let gaps = b.fields.iter().find(|f| f.name == "gaps_m").expect("gaps");
        assert_eq!((gaps.len, gaps.size, gaps.c), (4, 32, "double"));
    }
}
