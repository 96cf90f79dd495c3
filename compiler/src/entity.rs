//! Dense typed keys, in the manner of cranelift's `entity` crate: a key is a small index
//! with a type of its own ([`EntityRef`], declared with `entity_ref!`), a
//! [`PrimaryMap`] hands out keys as it stores what they name, and a [`SecondaryMap`]
//! attaches more per-key state beside it. Both are vectors underneath: no hashing, no
//! ordered-map walks, and iteration in key order.

use std::marker::PhantomData;
use std::ops::{Index, IndexMut};

/// A dense index with a type of its own.
pub trait EntityRef: Copy + Eq {
    /// The key of index `i` (`i` below `u32::MAX`).
    fn new(i: usize) -> Self;
    /// The key's index.
    fn index(self) -> usize;
}

/// Declare a `u32` key type implementing [`EntityRef`], ordered like its index and shown
/// as `prefix` followed by the index.
macro_rules! entity_ref {
    ($(#[$attr:meta])* $vis:vis struct $name:ident, $prefix:literal;) => {
        $(#[$attr])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        $vis struct $name(u32);

        impl $crate::entity::EntityRef for $name {
            #[inline]
            fn new(i: usize) -> Self {
                debug_assert!(i < u32::MAX as usize);
                $name(i as u32)
            }

            #[inline]
            fn index(self) -> usize {
                self.0 as usize
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                write!(f, concat!($prefix, "{}"), self.0)
            }
        }
    };
}

pub(crate) use entity_ref;

/// The owner of a set of keys: `push` stores a value and returns its new key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PrimaryMap<K, V> {
    elems: Vec<V>,
    unused: PhantomData<K>,
}

impl<K: EntityRef, V> PrimaryMap<K, V> {
    pub fn new() -> Self {
        PrimaryMap {
            elems: Vec::new(),
            unused: PhantomData,
        }
    }

    pub fn push(&mut self, v: V) -> K {
        self.elems.push(v);
        K::new(self.elems.len() - 1)
    }

    pub fn len(&self) -> usize {
        self.elems.len()
    }

    pub fn is_empty(&self) -> bool {
        self.elems.is_empty()
    }

    /// Every key, in order.
    pub fn keys(&self) -> impl DoubleEndedIterator<Item = K> + ExactSizeIterator {
        (0..self.elems.len()).map(K::new)
    }

    /// The values, in key order.
    pub fn values(&self) -> std::slice::Iter<'_, V> {
        self.elems.iter()
    }

    /// (key, value) in key order.
    pub fn iter(&self) -> impl Iterator<Item = (K, &V)> {
        self.elems.iter().enumerate().map(|(i, v)| (K::new(i), v))
    }
}

impl<K: EntityRef, V> Default for PrimaryMap<K, V> {
    fn default() -> Self {
        PrimaryMap::new()
    }
}

impl<K: EntityRef, V> Index<K> for PrimaryMap<K, V> {
    type Output = V;

    #[inline]
    fn index(&self, k: K) -> &V {
        &self.elems[k.index()]
    }
}

impl<K: EntityRef, V> IndexMut<K> for PrimaryMap<K, V> {
    #[inline]
    fn index_mut(&mut self, k: K) -> &mut V {
        &mut self.elems[k.index()]
    }
}

/// State for the keys of a [`PrimaryMap`], made for a known number of keys: every key
/// below that holds a value (the default until set). Indexing a key beyond the length
/// is a bug and panics, as a vector does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SecondaryMap<K, V> {
    elems: Vec<V>,
    unused: PhantomData<K>,
}

impl<K: EntityRef, V: Clone> SecondaryMap<K, V> {
    /// `len` keys, each holding `v`.
    pub fn with_len(len: usize, v: V) -> Self {
        SecondaryMap {
            elems: vec![v; len],
            unused: PhantomData,
        }
    }
}

impl<K: EntityRef, V> SecondaryMap<K, V> {
    pub fn len(&self) -> usize {
        self.elems.len()
    }

    pub fn is_empty(&self) -> bool {
        self.elems.is_empty()
    }

    pub fn get(&self, k: K) -> Option<&V> {
        self.elems.get(k.index())
    }

    /// (key, value) in key order.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = (K, &V)> + ExactSizeIterator {
        self.elems.iter().enumerate().map(|(i, v)| (K::new(i), v))
    }

    /// The values, in key order.
    pub fn values(&self) -> std::slice::Iter<'_, V> {
        self.elems.iter()
    }

    pub fn values_mut(&mut self) -> std::slice::IterMut<'_, V> {
        self.elems.iter_mut()
    }
}

impl<K: EntityRef, V> Default for SecondaryMap<K, V> {
    /// No keys.
    fn default() -> Self {
        SecondaryMap {
            elems: Vec::new(),
            unused: PhantomData,
        }
    }
}

impl<K: EntityRef, V> FromIterator<V> for SecondaryMap<K, V> {
    /// The map whose key `i` holds the iterator's `i`-th item.
    fn from_iter<I: IntoIterator<Item = V>>(iter: I) -> Self {
        SecondaryMap {
            elems: iter.into_iter().collect(),
            unused: PhantomData,
        }
    }
}

impl<K: EntityRef, V> Index<K> for SecondaryMap<K, V> {
    type Output = V;

    #[inline]
    fn index(&self, k: K) -> &V {
        &self.elems[k.index()]
    }
}

impl<K: EntityRef, V> IndexMut<K> for SecondaryMap<K, V> {
    #[inline]
    fn index_mut(&mut self, k: K) -> &mut V {
        &mut self.elems[k.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::entity::entity_ref! {
        /// A key for the tests.
        struct Thing, "t";
    }

    #[test]
    fn primary_keys_are_dense_and_in_push_order() {
        let mut m: PrimaryMap<Thing, &str> = PrimaryMap::new();
        let (a, b) = (m.push("a"), m.push("b"));
        assert_eq!((a.index(), b.index()), (0, 1));
        assert!(a < b);
        assert_eq!(m[b], "b");
        assert_eq!(m.keys().collect::<Vec<_>>(), [a, b]);
        assert_eq!(
            m.iter().map(|(k, v)| (k, *v)).collect::<Vec<_>>(),
            [(a, "a"), (b, "b")]
        );
        assert_eq!(b.to_string(), "t1");
    }

    #[test]
    fn secondary_holds_the_default_until_set() {
        let mut s: SecondaryMap<Thing, Option<u8>> = SecondaryMap::with_len(3, None);
        s[Thing::new(2)] = Some(7);
        assert_eq!(
            s.values().copied().collect::<Vec<_>>(),
            [None, None, Some(7)]
        );
        assert_eq!(s.get(Thing::new(3)), None);
        let t: SecondaryMap<Thing, u32> = [4, 5].into_iter().collect();
        assert_eq!(t[Thing::new(1)], 5);
    }
}
