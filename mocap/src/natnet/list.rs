//! Lazily decoded lists over an already-validated region of a packet.
//!
//! Decoding a message walks every list once with an error-reporting reader (so a bad count or a
//! short item is reported with its offset), then keeps only the region's bytes and the count.
//! Iterating re-reads items from those bytes: no allocation, and no error can occur any more.

use std::fmt;
use std::marker::PhantomData;

use super::version::Version;
use super::wire::{Reader, Result};

/// An item that can be read from a packet (sealed: public only so [`List`]'s methods can
/// name it; it cannot be named or implemented outside this crate).
pub trait Item<'a>: Sized {
    /// A lower bound on the item's wire size in any version, ≥ 1; it bounds how many items
    /// a hostile count can claim.
    const MIN_SIZE: usize;
    /// Name of the item for errors about a whole run of fixed-size items.
    const WHAT: &'static str;
    fn read(r: &mut Reader<'a>, version: Version) -> Result<Self>;
    /// The item's exact wire size in `version`, if every item has the same size; lets a
    /// list be validated by its length alone instead of item by item.
    fn fixed_size(_version: Version) -> Option<usize> {
        None
    }
    /// Decodes one item of a fixed-size run from exactly its bytes. The default goes through
    /// [`Item::read`]; hot items override it with a check-once parse.
    fn parse_fixed(chunk: &'a [u8], version: Version) -> Option<Self> {
        Self::read(&mut Reader::validated(chunk), version).ok()
    }
}

/// `len` items of type `T` packed in `bytes`.
pub struct List<'a, T> {
    bytes: &'a [u8],
    len: usize,
    version: Version,
    _item: PhantomData<fn() -> T>,
}

// Manual impls: derive would demand `T: Clone`/`T: Copy`, but a list is just a slice.
impl<T> Clone for List<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for List<'_, T> {}

impl<T> Default for List<'_, T> {
    fn default() -> Self {
        List {
            bytes: &[],
            len: 0,
            version: Version::OLDEST_SUPPORTED,
            _item: PhantomData,
        }
    }
}

impl<'a, T: Item<'a>> List<'a, T> {
    /// Reads `count` items, validating each; the list keeps the bytes they occupy.
    pub(crate) fn read_items(r: &mut Reader<'a>, count: usize, version: Version) -> Result<Self> {
        let start = r.mark();
        match T::fixed_size(version) {
            // `count` was checked against the bytes left with MIN_SIZE ≥ 1, so this cannot
            // overflow; checked anyway, as it costs nothing.
            Some(size) => r.skip(count.saturating_mul(size), T::WHAT)?,
            None => {
                for _ in 0..count {
                    T::read(r, version)?;
                }
            }
        }
        Ok(List {
            bytes: r.since(start),
            len: count,
            version,
            _item: PhantomData,
        })
    }

    /// A list over bytes already validated to hold `len` items.
    pub(crate) fn from_validated(bytes: &'a [u8], len: usize, version: Version) -> Self {
        List {
            bytes,
            len,
            version,
            _item: PhantomData,
        }
    }

    /// Reads an i32 count, then the items.
    pub(crate) fn read_counted(
        r: &mut Reader<'a>,
        version: Version,
        count_field: &'static str,
    ) -> Result<Self> {
        let count = r.count(count_field, T::MIN_SIZE)?;
        Self::read_items(r, count, version)
    }

    pub fn iter(&self) -> ListIter<'a, T> {
        ListIter {
            reader: Reader::validated(self.bytes),
            remaining: self.len,
            version: self.version,
            fixed: T::fixed_size(self.version),
            _item: PhantomData,
        }
    }

    /// The item at `index`, decoding the items before it.
    pub fn get(&self, index: usize) -> Option<T> {
        self.iter().nth(index)
    }
}

impl<T> List<'_, T> {
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The wire bytes of the items (without count or size prefix).
    pub fn as_bytes(&self) -> &[u8] {
        self.bytes
    }
}

impl<'a, T: Item<'a>> IntoIterator for List<'a, T> {
    type Item = T;
    type IntoIter = ListIter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<'a, T: Item<'a>> IntoIterator for &List<'a, T> {
    type Item = T;
    type IntoIter = ListIter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<'a, T: Item<'a> + fmt::Debug> fmt::Debug for List<'a, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<'a, T: Item<'a> + PartialEq> PartialEq for List<'a, T> {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len && self.iter().eq(other.iter())
    }
}

/// Iterator over a [`List`].
pub struct ListIter<'a, T> {
    reader: Reader<'a>,
    remaining: usize,
    version: Version,
    fixed: Option<usize>,
    _item: PhantomData<fn() -> T>,
}

impl<'a, T: Item<'a>> Iterator for ListIter<'a, T> {
    type Item = T;

    fn next(&mut self) -> Option<T> {
        if self.remaining == 0 {
            return None;
        }
        let item = match self.fixed {
            Some(size) => self
                .reader
                .bytes(size, T::WHAT)
                .ok()
                .and_then(|chunk| T::parse_fixed(chunk, self.version)),
            None => T::read(&mut self.reader, self.version).ok(),
        };
        match item {
            Some(item) => {
                self.remaining -= 1;
                Some(item)
            }
            // Unreachable for a validated region; stopping is the safe answer anyway.
            None => {
                self.remaining = 0;
                None
            }
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.remaining, Some(self.remaining))
    }
}

impl<'a, T: Item<'a>> ExactSizeIterator for ListIter<'a, T> {}

/// Points (marker positions) are plain xyz triples.
impl<'a> Item<'a> for [f32; 3] {
    const MIN_SIZE: usize = 12;
    const WHAT: &'static str = "marker positions";
    fn fixed_size(_: Version) -> Option<usize> {
        Some(12)
    }
    fn read(r: &mut Reader<'a>, _: Version) -> Result<Self> {
        r.vec3("marker position")
    }
}

impl<'a> Item<'a> for f32 {
    const MIN_SIZE: usize = 4;
    const WHAT: &'static str = "samples";
    fn fixed_size(_: Version) -> Option<usize> {
        Some(4)
    }
    fn read(r: &mut Reader<'a>, _: Version) -> Result<Self> {
        r.f32("sample")
    }
}

impl<'a> Item<'a> for i32 {
    const MIN_SIZE: usize = 4;
    const WHAT: &'static str = "values";
    fn fixed_size(_: Version) -> Option<usize> {
        Some(4)
    }
    fn read(r: &mut Reader<'a>, _: Version) -> Result<Self> {
        r.i32("value")
    }
}
