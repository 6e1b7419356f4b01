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

/// [`weld`] on one thread: the vertices in order, each looked up by its whole key in one
/// open-addressing table of the keys seen so far (a slot holds a hash and a welded vertex), so
/// the first vertex of each key is the one that stays and every later one is given it. The table
/// is far larger than the caches, so each block of vertices is hashed first and its slots
/// asked for ahead of the lookups ([`crate::lanes::prefetch`]). `hash` places keys in the
/// table; [`weld`] gives one drawn for each call ([`Seed`]), so no file can choose keys that
/// pile into one probe run. The answer does not depend on it.
fn weld_in_order(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    hash: impl Fn(&[u32; 8]) -> u64,
) -> Weld {
    /// Vertices hashed, and their slots asked for, ahead of their lookups.
    const AHEAD: usize = 32;
    /// A slot with no key; a full one holds its key's hash (top 32 bits) and welded vertex.
    const EMPTY: u64 = u64::MAX;
    let n = positions.count();
    let key = |v: usize| weld_key(positions, normals, uvs, v);
    let bits = |v: usize| raw_bits(positions, normals, uvs, v);
    // A power of two of at least 1.25 slots per vertex: at most 0.8 full when no vertex
    // welds, an eighth when six corners share each vertex (an unindexed mesh).
    let slots = (n + n / 4).next_power_of_two().max(2);
    let (mask, shift) = (slots - 1, 64 - slots.trailing_zeros());
    let mut table = vec![EMPTY; slots];
    let (mut class, mut firsts) = (Vec::with_capacity(n), Vec::new());
    let mut same_bits = true;
    let mut hashes = [0u64; AHEAD];
    for start in (0..n).step_by(AHEAD) {
        let block = start..(start + AHEAD).min(n);
        for (h, v) in hashes.iter_mut().zip(block.clone()) {
            *h = hash(&key(v));
            crate::lanes::prefetch(&table[(*h >> shift) as usize]);
        }
        for (&h, v) in hashes.iter().zip(block) {
            let (key_v, tag) = (key(v), h >> 32);
            let mut slot = (h >> shift) as usize;
            let welded = loop {
                match table[slot] {
                    EMPTY => {
                        table[slot] = tag << 32 | firsts.len() as u64;
                        firsts.push(v as u32);
                        break firsts.len() - 1;
                    }
                    full if full >> 32 == tag
                        && key(firsts[full as u32 as usize] as usize) == key_v =>
                    {
                        let welded = full as u32 as usize;
                        same_bits &= bits(firsts[welded] as usize) == bits(v);
                        break welded;
                    }
                    _ => slot = (slot + 1) & mask,
                }
            };
            class.push(welded as u32);
        }
    }
    Weld {
        class,
        firsts,
        same_bits,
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

/// The bits of vertex `v`'s position, normal and UV as they are (`-0.0` kept).
fn raw_bits(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    v: usize,
) -> [u32; 8] {
    let ([px, py, pz], [nx, ny, nz], [u, w]) = (positions.at(v), normals.at(v), uvs.at(v));
    [px, py, pz, nx, ny, nz, u, w].map(f32::to_bits)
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
    let bits = |v: u32| raw_bits(positions, normals, uvs, v as usize);
    let mut welded =
        lowest_of_each_hash(positions.count(), |v| (hash(&key(v as u32)) >> 32) as u32);
    // Each vertex against its first vertex: the same bits, the same key only, or another key.
    const SAME_BITS: u8 = 0;
    const SAME_KEY: u8 = 1;
    const OTHER_KEY: u8 = 2;
    let against_first = map_indices(welded.len(), |v| {
        let first = welded[v];
        if first as usize == v || bits(first) == bits(v as u32) {
            SAME_BITS
        } else if key(first) == key(v as u32) {
            SAME_KEY
        } else {
            OTHER_KEY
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
            same_bits &= bits(v) == bits(lowest);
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
}
