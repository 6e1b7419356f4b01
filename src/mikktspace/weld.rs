//! Step 1: welding vertices with identical position, input normal and UV bits.

use crate::math::normalized;
use crate::parallel::map_indices;
use crate::view::{Attribute, Strided};
use glam::Vec3;

/// The normal each vertex welds on ([`Attribute::at`]): its input normal, bit for bit (MikkTSpace
/// compares what its callback returns, so copies whose normals differ in the last bit stay apart
/// even where they normalise to one vector). A vertex whose input normal is zero welds with no
/// other ([`weld_key`]). The unit normal is the key only where the mesh has no normals at all
/// (then no normal is zero). GPU twin: `weld_key` in `shaders/mikk_common.glsl`.
#[derive(Clone, Copy)]
pub(crate) struct WeldNormals<'a> {
    /// The mesh's own normals, when it has them.
    pub input: Option<Strided<'a, 3>>,
    /// The unit normals the math uses ([`crate::normals::unit_normals`]).
    pub unit: &'a [[f32; 3]],
}

impl Attribute<3> for WeldNormals<'_> {
    fn count(&self) -> usize {
        self.unit.len()
    }
    #[inline(always)]
    fn at(&self, v: usize) -> [f32; 3] {
        match self.input {
            Some(input) => input.get(v),
            None => self.unit[v],
        }
    }
}

impl WeldNormals<'_> {
    /// The normal of vertex `v` as a direction of any length: the input normal where it can be
    /// normalised, else the unit normal (repaired). What the exact "opposite" test projects on.
    /// GPU twin: `weld_normal` in `shaders/mikk_common.glsl`.
    pub(crate) fn direction(&self, v: usize) -> [f32; 3] {
        match self.input.map(|input| input.get(v)) {
            Some(n) if normalized(Vec3::from(n)).is_some() => n,
            _ => self.unit[v],
        }
    }
}

/// The weld key of vertex `v`: its position, weld normal ([`WeldNormals`]) and UV bits, with
/// `-0.0` as `0.0`. A zero normal (which the math repairs) gives a key of the vertex's own, its
/// normal words [`ZERO_NORMAL`] and `v`: the repair sums the vertex's own faces, and that
/// repaired normal is the one written, so a copy welded to another would take a tangent
/// orthogonal to the other copy's normal; welding on the repaired bits instead would let a
/// device's rounding of its division and square root decide the topology. GPU twin: `weld_key`
/// in `shaders/mikk_common.glsl`.
pub(crate) fn weld_key(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    v: usize,
) -> [u32; 8] {
    let [px, py, pz] = positions.at(v);
    let [nx, ny, nz] = normals.at(v);
    let [u, w] = uvs.at(v);
    let mut key = [px, py, pz, nx, ny, nz, u, w].map(|x| (x + 0.0).to_bits());
    if key[3] | key[4] | key[5] == 0 {
        (key[3], key[4]) = (ZERO_NORMAL, v as u32);
    }
    key
}

/// The first normal word of a zero normal's key ([`weld_key`]): NaN bits, which no input
/// normal has (they are finite). GPU twin: `ZERO_NORMAL` in `shaders/mikk_common.glsl`.
const ZERO_NORMAL: u32 = 0x7FC0_0000;

/// What [`weld`] gives: the welded vertices, each named by its lowest-numbered member (the
/// lowest vertex with its [`weld_key`]) and numbered in the order of those.
pub(crate) struct Weld {
    /// Each vertex's welded vertex, by number.
    pub class: Vec<u32>,
    /// Each welded vertex's lowest member, ascending.
    pub firsts: Vec<u32>,
    /// Whether every vertex has its welded vertex's position, normal and UV bits (no `-0.0`
    /// was taken as `0.0`).
    pub same_bits: bool,
}

impl Weld {
    /// Each vertex's welded vertex as its lowest member.
    pub(crate) fn welded(&self) -> Vec<u32> {
        crate::parallel::map_indices(self.class.len(), |v| self.firsts[self.class[v] as usize])
    }

    /// Whether every vertex is a welded vertex of its own.
    pub(crate) fn nothing_welded(&self) -> bool {
        self.firsts.len() == self.class.len()
    }

    /// The weld whose welded vertices are named by their lowest members in `welded`.
    fn of_lowest(welded: &[u32], same_bits: bool) -> Weld {
        let mut class = vec![0u32; welded.len()];
        let mut firsts = Vec::new();
        for (v, &first) in welded.iter().enumerate() {
            class[v] = if first as usize == v {
                firsts.push(first);
                firsts.len() as u32 - 1
            } else {
                class[first as usize]
            };
        }
        Weld {
            class,
            firsts,
            same_bits,
        }
    }
}

/// Step 1: for each vertex, the lowest-numbered vertex with the same [`weld_key`]. On one
/// thread ([`weld_in_order`]) one table of keys is filled in vertex order; across threads
/// ([`weld_partitioned`]) vertices are split by hash. Both give that answer, whatever the
/// thread count.
pub(crate) fn weld(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
) -> Weld {
    if crate::parallel::parts(positions.count()) == 1 {
        let seed = Seed::drawn();
        return weld_in_order(positions, normals, uvs, |key| seed.hash(key));
    }
    weld_partitioned(positions, normals, uvs, key_hash)
}

/// [`weld`] with `beside` (what a mesh with nothing to weld needs next) run at the same time,
/// where the vertices look distinct (the first [`KEY_SAMPLE`] keys all differ, as in an indexed
/// file) and workers may be used: one thread welds in vertex order ([`weld_in_order`], half the
/// work of [`weld_partitioned`], which would run no faster beside `beside`) while the others
/// run `beside`. Otherwise `weld` alone, and no result of `beside`. The weld is [`weld`]'s
/// either way.
pub(crate) fn weld_beside<R: Send>(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    beside: impl FnOnce() -> R + Send,
) -> (Weld, Option<R>) {
    let n = positions.count();
    let key = |v: usize| weld_key(positions, normals, uvs, v);
    if crate::parallel::parts(n) == 1 || distinct_in_sample(n, key) != Some(KEY_SAMPLE) {
        return (weld(positions, normals, uvs), None);
    }
    let seed = Seed::drawn();
    let (weld, beside) = crate::parallel::join(
        || weld_in_order(positions, normals, uvs, |key| seed.hash(key)),
        beside,
    );
    (weld, Some(beside))
}

/// [`weld`] on one thread: the vertices in order, each looked up by its whole key in one
/// [`KeyTable`] of the keys seen so far, so the first vertex of each key is the one that stays
/// and every later one is given it. The table is larger than the caches on large meshes, so
/// each block of vertices is hashed first and its slots asked for ahead of the lookups
/// ([`crate::lanes::prefetch`]). `hash` places keys in the table; [`weld`] gives one drawn for
/// each call ([`Seed`]), so no file can choose keys that pile into one probe run. The answer
/// does not depend on it.
fn weld_in_order(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    hash: impl Fn(&[u32; 8]) -> u64,
) -> Weld {
    /// Vertices hashed, and their slots asked for, ahead of their lookups.
    const AHEAD: usize = 32;
    let n = positions.count();
    let key = |v: usize| weld_key(positions, normals, uvs, v);
    let mut table = KeyTable::with_room_for(expected_keys(n, key));
    let (mut class, mut firsts) = (Vec::with_capacity(n), Vec::<u32>::new());
    let mut same_bits = true;
    let mut hashes = [0u64; AHEAD];
    for start in (0..n).step_by(AHEAD) {
        let block = start..(start + AHEAD).min(n);
        for (h, v) in hashes.iter_mut().zip(block.clone()) {
            *h = hash(&key(v));
            table.prefetch(*h);
        }
        for (&h, v) in hashes.iter().zip(block) {
            let new = firsts.len() as u32;
            let welded = table.find_or_insert(h, new, |w| {
                same_weld_key(positions, normals, uvs, firsts[w as usize] as usize, v)
            });
            if welded == new {
                firsts.push(v as u32);
            } else {
                same_bits &= same_raw_bits(positions, normals, uvs, firsts[welded as usize], v);
            }
            class.push(welded);
        }
    }
    Weld {
        class,
        firsts,
        same_bits,
    }
}

/// Whether vertices `a` and `b` have one [`weld_key`], compared as numbers: for finite values
/// (the mesh is validated) `x == y` exactly when `x + 0.0` and `y + 0.0` have the same bits, and
/// a zero normal's key is the vertex's own. Comparing the keys themselves loads each in 16-byte
/// halves from where its words were just stored one by one, which store forwarding cannot serve
/// (measured: a sixth of the one-thread weld's time on an unindexed mesh).
#[inline(always)]
fn same_weld_key(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    a: usize,
    b: usize,
) -> bool {
    let normal = normals.at(a);
    a == b
        || (positions.at(a) == positions.at(b)
            && normal == normals.at(b)
            && normal != [0.0; 3]
            && uvs.at(a) == uvs.at(b))
}

/// Whether vertices `a` and `b`, whose weld keys are equal, have the same position, normal and
/// UV bits as they are (`-0.0` kept): the words XORed in registers, for the reason
/// [`same_weld_key`] gives.
#[inline(always)]
fn same_raw_bits(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    a: u32,
    b: usize,
) -> bool {
    let differ = |x: &[f32], y: &[f32]| {
        x.iter()
            .zip(y)
            .fold(0, |d, (x, y)| d | (x.to_bits() ^ y.to_bits()))
    };
    let a = a as usize;
    differ(&positions.at(a), &positions.at(b))
        | differ(&normals.at(a), &normals.at(b))
        | differ(&uvs.at(a), &uvs.at(b))
        == 0
}

/// About how many distinct keys `n` vertices hold, from the first few thousand: an unindexed
/// file has a sixth as many keys as vertices, and a table sized by the vertices alone would be
/// six times the one it fills. The [`KeyTable`] grows where the guess is short.
fn expected_keys(n: usize, key: impl Fn(usize) -> [u32; 8]) -> usize {
    match distinct_in_sample(n, key) {
        // Half again the sample's share: a prefix can be denser in duplicates than the rest.
        Some(distinct) => (n / KEY_SAMPLE * distinct * 3 / 2).min(n),
        None => n,
    }
}

/// How many vertices [`distinct_in_sample`] reads.
const KEY_SAMPLE: usize = 4096;

/// How many distinct keys the first [`KEY_SAMPLE`] of `n` vertices hold, for a mesh of more
/// than 16 times that many (`None` for a smaller one: then the sample would be a large part of
/// the work it predicts).
fn distinct_in_sample(n: usize, key: impl Fn(usize) -> [u32; 8]) -> Option<usize> {
    if n <= 16 * KEY_SAMPLE {
        return None;
    }
    let distinct: std::collections::HashSet<[u32; 8]> = (0..KEY_SAMPLE).map(key).collect();
    Some(distinct.len())
}

/// [`weld_in_order`]'s open-addressing table: a slot holds a key's hash's top 32 bits and its
/// welded vertex's number, and a key's first slot is the top bits of its hash (linear probing
/// after it), so a doubled table takes the entries in about the order they lie (its first
/// slots are one bit more of the same hashes). It doubles when 0.8 full.
struct KeyTable {
    slots: Vec<u64>,
    /// log2 of the slot count.
    bits: u32,
    full: usize,
}

impl KeyTable {
    /// An empty slot (no welded vertex's number is `u32::MAX`).
    const EMPTY: u64 = u64::MAX;

    /// A table of at least 1.25 slots per key for `keys` keys.
    fn with_room_for(keys: usize) -> KeyTable {
        let slots = (keys + keys / 4).next_power_of_two().max(2);
        KeyTable {
            slots: vec![Self::EMPTY; slots],
            bits: slots.trailing_zeros(),
            full: 0,
        }
    }

    /// The first slot of a key with this 64-bit hash (its top `bits` bits; `bits` is at most 32,
    /// as vertex numbers are 32 bits, so an entry's stored top 32 bits give it too).
    fn first_slot(&self, hash: u64) -> usize {
        (hash >> (64 - self.bits)) as usize
    }

    /// Asks for the cache line of the first slot of `hash`.
    fn prefetch(&self, hash: u64) {
        crate::lanes::prefetch(&self.slots[self.first_slot(hash)]);
    }

    /// The welded vertex of the key with `hash` for which `same_key` holds, or `new` inserted
    /// for it when there is none.
    fn find_or_insert(&mut self, hash: u64, new: u32, same_key: impl Fn(u32) -> bool) -> u32 {
        let (mask, tag) = (self.slots.len() - 1, hash >> 32);
        let mut slot = self.first_slot(hash);
        loop {
            match self.slots[slot] {
                Self::EMPTY => {
                    self.slots[slot] = tag << 32 | u64::from(new);
                    self.full += 1;
                    if self.full * 5 > self.slots.len() * 4 {
                        self.double();
                    }
                    return new;
                }
                entry if entry >> 32 == tag && same_key(entry as u32) => return entry as u32,
                _ => slot = (slot + 1) & mask,
            }
        }
    }

    /// The same entries in twice the slots.
    fn double(&mut self) {
        let doubled = vec![Self::EMPTY; 2 * self.slots.len()];
        let old = std::mem::replace(&mut self.slots, doubled);
        self.bits += 1;
        let mask = self.slots.len() - 1;
        for entry in old.into_iter().filter(|&entry| entry != Self::EMPTY) {
            let mut slot = self.first_slot(entry);
            while self.slots[slot] != Self::EMPTY {
                slot = (slot + 1) & mask;
            }
            self.slots[slot] = entry;
        }
    }
}

/// A key hash with multipliers drawn for one [`weld_in_order`] call: the four word pairs of a
/// key multiplied by drawn odd numbers, combined and mixed as in [`key_hash`].
struct Seed([u64; 4]);

impl Seed {
    fn drawn() -> Seed {
        use std::hash::BuildHasher;
        let state = std::collections::hash_map::RandomState::new();
        Seed([0u64, 1, 2, 3].map(|i| state.hash_one(i) | 1))
    }

    fn hash(&self, key: &[u32; 8]) -> u64 {
        mixed_pairs(key, &self.0)
    }
}

/// [`weld`] across threads, with the key hash `hash` (the tests give ones that collide).
///
/// Each vertex is first given the lowest vertex whose key has the same 32-bit hash
/// ([`lowest_of_each_hash`]); a pass in vertex order (the keys read where they lie) then checks
/// that every vertex's key is that vertex's, and the vertices of a hash where some key differs
/// (a collision) are settled by sorting them by key, so equal keys are adjacent and the first
/// of each is the lowest vertex.
fn weld_partitioned(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    hash: impl Fn(&[u32; 8]) -> u64 + Sync,
) -> Weld {
    let key = |v: u32| weld_key(positions, normals, uvs, v as usize);
    let bits = |a: u32, b: u32| same_raw_bits(positions, normals, uvs, a, b as usize);
    let mut welded =
        lowest_of_each_hash(positions.count(), |v| (hash(&key(v as u32)) >> 32) as u32);
    // Each vertex against its first vertex: the same bits, the same key only, or another key.
    const SAME_BITS: u8 = 0;
    const SAME_KEY: u8 = 1;
    const OTHER_KEY: u8 = 2;
    let against_first = map_indices(welded.len(), |v| {
        let first = welded[v];
        // Bits before keys would weld copies with a zero normal, whose keys are their own.
        if !same_weld_key(positions, normals, uvs, first as usize, v) {
            OTHER_KEY
        } else if bits(first, v as u32) {
            SAME_BITS
        } else {
            SAME_KEY
        }
    });
    // The first vertex of every hash whose vertices do not all share its key.
    let mismatched: Vec<u32> = {
        let mut firsts: Vec<u32> = (0..welded.len())
            .filter(|&v| against_first[v] == OTHER_KEY)
            .map(|v| welded[v])
            .collect();
        firsts.sort_unstable();
        firsts.dedup();
        firsts
    };
    let settled = |v: usize| mismatched.binary_search(&welded[v]).is_ok();
    let mut same_bits = (0..welded.len()).all(|v| against_first[v] == SAME_BITS || settled(v));
    if mismatched.is_empty() {
        return Weld::of_lowest(&welded, same_bits);
    }
    // Their vertices, by first vertex, key and number: each run of one key starts at its
    // lowest vertex.
    let mut colliding: Vec<(u32, [u32; 8], u32)> = (0..welded.len() as u32)
        .filter(|&v| settled(v as usize))
        .map(|v| (welded[v as usize], key(v), v))
        .collect();
    colliding.sort_unstable();
    for same_key in colliding.chunk_by(|a, b| (a.0, a.1) == (b.0, b.1)) {
        let lowest = same_key[0].2;
        for &(_, _, v) in same_key {
            welded[v as usize] = lowest;
            same_bits &= bits(lowest, v);
        }
    }
    Weld::of_lowest(&welded, same_bits)
}

/// For vertices `0..n` with 32-bit hashes `hash_of(v)`, each vertex's lowest vertex with its
/// hash. Each worker hashes its share of the vertices and splits them by the hash's top bits
/// into partitions of a few thousand (the hash above the vertex number, vertex order kept,
/// the shares read in order); each partition (in parallel) then runs its vertices in order
/// through a hash table small enough to stay in cache, where the first vertex of each hash
/// stays and every later one is given it. A hash's slot is a multiply-shift by a multiplier
/// drawn for each call, so no file can choose hashes that pile into one slot (the cost stays
/// linear whatever the keys); the answer does not depend on the slots.
pub(super) fn lowest_of_each_hash(n: usize, hash_of: impl Fn(usize) -> u32 + Sync) -> Vec<u32> {
    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    const PARTITION_BITS: u32 = 8;
    const PARTITIONS: usize = 1 << PARTITION_BITS;
    let hash = |item: u64| (item >> 32) as u32;
    let partition = |item: u64| (hash(item) >> (32 - PARTITION_BITS)) as usize;
    let multiplier = {
        use std::hash::BuildHasher;
        std::collections::hash_map::RandomState::new().hash_one(n) | 1
    };
    let shares = crate::parallel::parts(n);
    let share = n.div_ceil(shares.max(1)).max(1);
    let split: Vec<Vec<Vec<u64>>> = map_indices(shares, |k| {
        // Grown as they fill (measured: faster than reserving each partition's share).
        let mut out: Vec<Vec<u64>> = (0..PARTITIONS).map(|_| Vec::new()).collect();
        for v in (k * share).min(n)..((k + 1) * share).min(n) {
            let item = u64::from(hash_of(v)) << 32 | v as u64;
            out[partition(item)].push(item);
        }
        out
    });
    // Each vertex is in one partition, so the partitions write disjoint entries.
    let lowest: Vec<AtomicU32> = map_indices(n, |_| AtomicU32::new(0));
    let run_partition = |p: usize, table: &mut Vec<u32>| {
        let members = || split.iter().flat_map(|parts| &parts[p]);
        let count: usize = split.iter().map(|parts| parts[p].len()).sum();
        // A power of two of at least twice the members: short probe runs.
        let slots = (2 * count).next_power_of_two().max(2);
        table.clear();
        table.resize(slots, u32::MAX);
        let (mask, shift) = (slots - 1, 64 - slots.trailing_zeros());
        let mut firsts: Vec<u64> = Vec::new();
        for &item in members() {
            let h = hash(item);
            let mut slot = (u64::from(h).wrapping_mul(multiplier) >> shift) as usize;
            let first = loop {
                match table[slot] {
                    u32::MAX => {
                        table[slot] = firsts.len() as u32;
                        firsts.push(item);
                        break item;
                    }
                    e if hash(firsts[e as usize]) == h => break firsts[e as usize],
                    _ => slot = (slot + 1) & mask,
                }
            };
            lowest[item as u32 as usize].store(first as u32, Relaxed);
        }
    };
    #[cfg(feature = "parallel")]
    if shares > 1 && crate::parallel::workers_allowed() {
        use rayon::prelude::*;
        (0..PARTITIONS)
            .into_par_iter()
            .for_each_init(Vec::new, |table, p| run_partition(p, table));
        return lowest.into_iter().map(AtomicU32::into_inner).collect();
    }
    let mut table = Vec::new();
    (0..PARTITIONS).for_each(|p| run_partition(p, &mut table));
    lowest.into_iter().map(AtomicU32::into_inner).collect()
}

/// A 64-bit hash of a weld key: its four pairs of words multiplied by odd constants
/// independently (so the multiplications overlap), rotated apart and combined, then a final
/// avalanche (MurmurHash3's). Collisions cost time, never correctness: [`weld`] compares whole
/// keys within a hash.
fn key_hash(key: &[u32; 8]) -> u64 {
    const FACTORS: [u64; 4] = [
        0x9E37_79B9_7F4A_7C15,
        0xC2B2_AE3D_27D4_EB4F,
        0x1656_67B1_9E37_79F9,
        0x27D4_EB2F_1656_67C5,
    ];
    mixed_pairs(key, &FACTORS)
}

/// A key's four word pairs multiplied by the odd `factors`, rotated apart, combined and mixed.
#[inline(always)]
fn mixed_pairs(key: &[u32; 8], factors: &[u64; 4]) -> u64 {
    let pair = |i: usize| u64::from(key[2 * i]) | u64::from(key[2 * i + 1]) << 32;
    let mut h = pair(0).wrapping_mul(factors[0])
        ^ pair(1).wrapping_mul(factors[1]).rotate_left(17)
        ^ pair(2).wrapping_mul(factors[2]).rotate_left(34)
        ^ pair(3).wrapping_mul(factors[3]).rotate_left(51);
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every vertex welds to the lowest vertex with its key, also when the hashes collide (all
    /// equal, or equal for some keys): on one thread the table compares whole keys, across
    /// threads the vertex-order check finds the runs to settle by key.
    #[test]
    fn colliding_hashes_still_weld_by_key() {
        // 40 vertices over 7 distinct keys, duplicates far apart and in no order.
        let keys: Vec<usize> = (0..40).map(|v| (v * 5 + v / 3) % 7).collect();
        let positions: Vec<[f32; 3]> = keys.iter().map(|&k| [k as f32, 0.0, 1.0]).collect();
        let normals = vec![[0.0, 0.0, 1.0]; 40];
        let uvs = vec![[0.5, 0.5]; 40];
        let expected: Vec<u32> = (0..40)
            .map(|v| (0..40).find(|&u| keys[u] == keys[v]).unwrap() as u32)
            .collect();
        let some = |key: &[u32; 8]| u64::from(key[0] % 2) << 40;
        // The last vertex once as the others, once with a -0.0 its key takes as 0.0.
        let mut signed = positions.clone();
        signed[39][1] = -0.0;
        for (positions, same_bits) in [(&positions, true), (&signed, false)] {
            let (p, n, t) = (
                Strided::from_slice(positions),
                Strided::from_slice(&normals),
                Strided::from_slice(&uvs),
            );
            for (hash, name) in [
                (
                    &key_hash as &(dyn Fn(&[u32; 8]) -> u64 + Sync),
                    "the key hash",
                ),
                (&|_: &[u32; 8]| 0, "every hash equal"),
                (&some, "hashes shared by several keys"),
            ] {
                for (weld, path) in [
                    (weld_partitioned(p, n, t, hash), "partitioned"),
                    (weld_in_order(p, n, t, hash), "in order"),
                ] {
                    assert_eq!(weld.welded(), expected, "{name}, {path}");
                    assert!(
                        weld.firsts.windows(2).all(|w| w[0] < w[1]),
                        "{name}, {path}"
                    );
                    for (k, &first) in weld.firsts.iter().enumerate() {
                        assert_eq!(weld.class[first as usize], k as u32, "{name}, {path}");
                    }
                    assert_eq!(
                        weld.same_bits, same_bits,
                        "{name}, {path}, -0.0: {}",
                        !same_bits
                    );
                }
            }
        }
    }

    /// The table keeps every key as it doubles from one slot's room, also where keys share the
    /// stored top 32 bits of their hash or their first slot.
    #[test]
    fn the_key_table_keeps_every_key_as_it_doubles() {
        // Key k's hash: the top bits shared by runs of keys, the low bits its own.
        let hash = |k: u32| u64::from(k / 3) << 50 | u64::from(k % 5) << 32 | u64::from(k);
        let mut table = KeyTable::with_room_for(1);
        for round in 0..2 {
            for k in 0..5000u32 {
                // A key's number is the key itself, so `same_key` compares numbers.
                let found = table.find_or_insert(hash(k), k, |w| w == k);
                assert_eq!(found, k, "round {round}, key {k}");
            }
        }
        assert_eq!(table.full, 5000);
        assert!(table.slots.len() >= 5000 * 5 / 4);
    }

    /// A mesh whose first vertices are few keys many times over (the table is sized for few)
    /// and whose others are all distinct welds as the partitions do.
    #[test]
    fn a_short_guess_of_the_key_count_still_welds_by_key() {
        let n = 100_000;
        let positions: Vec<[f32; 3]> = (0..n)
            .map(|v| [if v < 8192 { v % 3 } else { v } as f32, 0.0, 1.0])
            .collect();
        assert!(expected_keys(n, |v| [positions[v][0].to_bits(); 8]) < n / 8);
        let normals = vec![[0.0, 0.0, 1.0]; n];
        let uvs = vec![[0.5, 0.5]; n];
        let (p, m, t) = (
            Strided::from_slice(&positions),
            Strided::from_slice(&normals),
            Strided::from_slice(&uvs),
        );
        let in_order = weld_in_order(p, m, t, key_hash);
        let partitioned = weld_partitioned(p, m, t, key_hash);
        assert_eq!(in_order.class, partitioned.class);
        assert_eq!(in_order.firsts, partitioned.firsts);
        assert_eq!(in_order.firsts.len(), 3 + (n - 8192));
    }

    /// Copies with a zero normal weld with no other vertex, also where their hashes collide
    /// (their bits are all the same: only the key keeps them apart), while the copies beside
    /// them with a normal weld.
    #[test]
    fn zero_normals_weld_with_none_whatever_the_hash() {
        let positions = vec![[1.0, 2.0, 3.0]; 6];
        let uvs = vec![[0.5, 0.5]; 6];
        // Mixed with copies that weld, and all zero (no key of the hash differs in its bits).
        for (normals, expected) in [
            (
                [[0.0; 3], [0.0, 0.0, 1.0], [0.0, -0.0, 0.0]].repeat(2),
                vec![0, 1, 2, 3, 1, 5],
            ),
            (vec![[0.0; 3]; 6], vec![0, 1, 2, 3, 4, 5]),
        ] {
            let (p, n, t) = (
                Strided::from_slice(&positions),
                Strided::from_slice(&normals),
                Strided::from_slice(&uvs),
            );
            for hash in [
                &key_hash as &(dyn Fn(&[u32; 8]) -> u64 + Sync),
                &|_: &[u32; 8]| 0,
            ] {
                for weld in [
                    weld_partitioned(p, n, t, hash),
                    weld_in_order(p, n, t, hash),
                ] {
                    assert_eq!(weld.welded(), expected);
                }
            }
        }
    }

    /// [`same_weld_key`] and [`same_raw_bits`] say what comparing [`weld_key`]s and the bits
    /// says, on values with signed zeros, subnormals and zero normals.
    #[test]
    fn the_vertex_comparisons_are_the_key_comparisons() {
        let values = [0.0, -0.0, 1.0, f32::from_bits(1), -f32::MIN_POSITIVE];
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        let mut uvs = Vec::new();
        for (i, &a) in values.iter().enumerate() {
            for &b in &values {
                positions.push([a, 0.0, b]);
                normals.push([b, 0.0, values[(i + 1) % values.len()] * a]);
                uvs.push([b, a]);
            }
        }
        let (p, n, t) = (
            Strided::from_slice(&positions),
            Strided::from_slice(&normals),
            Strided::from_slice(&uvs),
        );
        let count = positions.len();
        let raw = |v: usize| {
            let ([px, py, pz], [nx, ny, nz], [u, w]) = (p.at(v), n.at(v), t.at(v));
            [px, py, pz, nx, ny, nz, u, w].map(f32::to_bits)
        };
        for a in 0..count {
            for b in 0..count {
                let same_key = weld_key(p, n, t, a) == weld_key(p, n, t, b);
                assert_eq!(same_weld_key(p, n, t, a, b), same_key, "{a} {b}");
                if same_key {
                    assert_eq!(same_raw_bits(p, n, t, a as u32, b), raw(a) == raw(b));
                }
            }
        }
    }
}
