//! The exact state of a trajectory in flight, as bytes: what a checkpoint holds so that a
//! resumed trajectory continues as if it had never stopped, bit for bit.
//!
//! Every field of a model is saved, the event calendar and the cell lists of MD included,
//! rather than the physical state alone with the rest rebuilt: a prediction re-made at the
//! resume would be computed from other intermediate floats and could round differently,
//! and the trajectory would then diverge (`../shared/notes/checkpoints.md`). Floats travel
//! as their bits.
//!
//! serde cannot derive for the engines' const-generic arrays (`[f64; D]`), hence a trait of
//! our own, with [`state_struct!`] for structs: it names every field twice, once in a
//! destructuring pattern and once in a struct literal, so that a field added to a struct
//! and forgotten here fails to compile rather than being silently dropped from the state.

use anyhow::{Result, bail};

/// A value saved and restored exactly.
pub trait State: Sized {
    fn put(&self, out: &mut Vec<u8>);
    fn take(input: &mut &[u8]) -> Result<Self>;
}

/// `value` as bytes.
pub fn save<T: State>(value: &T) -> Vec<u8> {
    let mut out = Vec::new();
    value.put(&mut out);
    out
}

/// A value from the bytes [`save`] made, every byte used.
pub fn restore<T: State>(mut bytes: &[u8]) -> Result<T> {
    let value = T::take(&mut bytes)?;
    if !bytes.is_empty() {
        bail!("a saved state with {} bytes left over", bytes.len());
    }
    Ok(value)
}

fn bytes<'a>(input: &mut &'a [u8], n: usize) -> Result<&'a [u8]> {
    if input.len() < n {
        bail!("a saved state ends early");
    }
    let (head, rest) = input.split_at(n);
    *input = rest;
    Ok(head)
}

macro_rules! state_number {
    ($($t:ty),*) => {$(
        impl State for $t {
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn take(input: &mut &[u8]) -> Result<Self> {
                let b = bytes(input, std::mem::size_of::<$t>())?;
                Ok(<$t>::from_le_bytes(b.try_into().expect("sized")))
            }
        }
    )*};
}
state_number!(u8, u16, u32, u64, u128, i8, i32, i64, f64);

impl State for usize {
    fn put(&self, out: &mut Vec<u8>) {
        (*self as u64).put(out);
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        Ok(usize::try_from(u64::take(input)?)?)
    }
}

impl State for bool {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        match u8::take(input)? {
            0 => Ok(false),
            1 => Ok(true),
            b => bail!("a saved state holds {b} for a bool"),
        }
    }
}

impl State for String {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        out.extend_from_slice(self.as_bytes());
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        let n = usize::take(input)?;
        Ok(String::from_utf8(bytes(input, n)?.to_vec())?)
    }
}

impl<T: State> State for Option<T> {
    fn put(&self, out: &mut Vec<u8>) {
        match self {
            None => out.push(0),
            Some(v) => {
                out.push(1);
                v.put(out);
            }
        }
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        Ok(match bool::take(input)? {
            false => None,
            true => Some(T::take(input)?),
        })
    }
}

impl<T: State> State for Vec<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        for v in self {
            v.put(out);
        }
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        let n = usize::take(input)?;
        // Every element takes a byte at least: a damaged length cannot allocate much.
        if n > input.len() {
            bail!(
                "a saved state announces {n} elements in {} bytes",
                input.len()
            );
        }
        (0..n).map(|_| T::take(input)).collect()
    }
}

impl<T: State, const N: usize> State for [T; N] {
    fn put(&self, out: &mut Vec<u8>) {
        for v in self {
            v.put(out);
        }
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        let v: Vec<T> = (0..N).map(|_| T::take(input)).collect::<Result<_>>()?;
        Ok(v.try_into().unwrap_or_else(|_| unreachable!("N elements")))
    }
}

macro_rules! state_tuple {
    ($($name:ident),+) => {
        impl<$($name: State),+> State for ($($name,)+) {
            #[allow(non_snake_case)]
            fn put(&self, out: &mut Vec<u8>) {
                let ($($name,)+) = self;
                $($name.put(out);)+
            }
            fn take(input: &mut &[u8]) -> Result<Self> {
                Ok(($($name::take(input)?,)+))
            }
        }
    };
}
state_tuple!(A, B);
state_tuple!(A, B, C);
state_tuple!(A, B, C, D);

/// `impl State` for a struct, every field named (see the module doc).
///
/// `state_struct!(Name { a, b });` or, for a const-generic struct,
/// `state_struct!(Name<D> { a, b });`.
#[macro_export]
macro_rules! state_struct {
    ($name:ident < $d:ident > { $($field:ident),* $(,)? }) => {
        impl<const $d: usize> $crate::state::State for $name<$d> {
            fn put(&self, out: &mut Vec<u8>) {
                let $name { $($field),* } = self;
                $($crate::state::State::put($field, out);)*
            }
            fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
                Ok($name { $($field: $crate::state::State::take(input)?),* })
            }
        }
    };
    ($name:ident { $($field:ident),* $(,)? }) => {
        impl $crate::state::State for $name {
            fn put(&self, out: &mut Vec<u8>) {
                let $name { $($field),* } = self;
                $($crate::state::State::put($field, out);)*
            }
            fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
                Ok($name { $($field: $crate::state::State::take(input)?),* })
            }
        }
    };
}

/// `impl State` through serde and postcard (floats as their bits), for types that derive
/// serde already and hold no const-generic array.
#[macro_export]
macro_rules! state_by_serde {
    ($($t:ty),* $(,)?) => {$(
        impl $crate::state::State for $t {
            fn put(&self, out: &mut Vec<u8>) {
                let b = postcard::to_stdvec(self).expect("plain data encodes");
                $crate::state::State::put(&b, out);
            }
            fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
                let b: Vec<u8> = $crate::state::State::take(input)?;
                Ok(postcard::from_bytes(&b)?)
            }
        }
    )*};
}

state_by_serde!(
    crate::rng::TrajectoryRng,
    crate::model::ModelError,
    crate::theory::Dim
);

impl<T: State> State for std::collections::VecDeque<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        for v in self {
            v.put(out);
        }
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        Ok(Vec::<T>::take(input)?.into())
    }
}

/// A reference saves what it points to (an enum's variant beside its tag); it is never
/// restored as a reference.
impl<T: State> State for &T {
    fn put(&self, out: &mut Vec<u8>) {
        (**self).put(out);
    }
    fn take(_: &mut &[u8]) -> Result<Self> {
        bail!("a reference is saved, never restored")
    }
}

/// A heap keeps its layout: `BinaryHeap::from` of a vector that is a heap already moves
/// nothing (its sift-down stops at ties), so the pops that follow come in the same order.
impl<T: State + Ord + Clone> State for std::collections::BinaryHeap<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.clone().into_vec().put(out);
    }
    fn take(input: &mut &[u8]) -> Result<Self> {
        Ok(Vec::<T>::take(input)?.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[derive(Debug, PartialEq)]
    struct Two<const D: usize> {
        r: [f64; D],
        list: Vec<([u32; D], bool)>,
        name: Option<String>,
    }
    state_struct!(Two<D> { r, list, name });

    #[test]
    fn values_come_back_bit_for_bit_and_damage_is_refused() {
        let v = Two::<3> {
            r: [f64::MIN_POSITIVE, -0.0, f64::NAN],
            list: vec![([1, 2, u32::MAX], true), ([0; 3], false)],
            name: Some("état".into()),
        };
        let b = save(&v);
        let back: Two<3> = restore(&b).unwrap();
        assert_eq!(back.list, v.list);
        assert_eq!(back.name, v.name);
        for (x, y) in back.r.iter().zip(&v.r) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert!(restore::<Two<3>>(&b[..b.len() - 1]).is_err());
        let mut longer = b.clone();
        longer.push(0);
        assert!(restore::<Two<3>>(&longer).is_err());
        // The generator continues where it was.
        let mut rng = crate::rng::seeded(4);
        let _: f64 = rng.random();
        let mut copy: crate::rng::TrajectoryRng = restore(&save(&rng)).unwrap();
        assert_eq!(rng.random::<u64>(), copy.random::<u64>());
    }
}
