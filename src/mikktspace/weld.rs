//! Step 1: welding vertices with identical position, input normal and UV bits.

use crate::math::normalized;
use crate::parallel::map_indices;
use crate::view::{Attribute, Strided};
use glam::Vec3;

/// The normal each vertex welds on ([`Attribute::at`]): its input normal, bit for bit (MikkTSpace
/// compares what its callback returns, so copies whose normals differ in the last bit stay apart
/// even where they normalise to one vector). A zero input normal, which the math repairs, welds
/// as zero, with other zero-normal copies only: the repaired unit normal is made by division
/// and square root, whose last bits a device may round its own way, so welding on it would let
/// the device decide the topology. The unit normal is the key only where the mesh has no
/// normals at all. GPU twin: `weld_key` in `shaders/mikk_common.glsl`.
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
/// `-0.0` as `0.0`. GPU twin: `weld_key` in `shaders/mikk_common.glsl`.
pub(crate) fn weld_key(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    v: usize,
) -> [u32; 8] {
    let [px, py, pz] = positions.at(v);
    let [nx, ny, nz] = normals.at(v);
    let [u, w] = uvs.at(v);
    [px, py, pz, nx, ny, nz, u, w].map(|x| (x + 0.0).to_bits())
}

/// Step 1: for each vertex, the lowest-numbered vertex with the same [`weld_key`].
///
/// The vertices are sorted by a 32-bit hash of their key (`sort_by_hash` of one word per vertex:
/// the hash above the vertex number), so each run of equal hashes lists its vertices in
/// ascending order. Each vertex is first given the lowest vertex of its run; a pass in vertex
/// order (the keys read where they lie, not in hash order) then checks that every vertex's key
/// is that vertex's, and a run where some key differs (a hash collision) is settled by sorting
/// its members by key, so equal keys are adjacent and the first of each is the lowest vertex.
/// Sorting keeps the cost `n log n` whatever the keys (no hash-table worst case) and gives the
/// same answer on any thread count.
pub(crate) fn weld(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
) -> Vec<u32> {
    weld_by(positions, normals, uvs, key_hash)
}

/// [`weld`] with the key hash `hash` (the tests give one that collides).
fn weld_by(
    positions: impl Attribute<3>,
    normals: impl Attribute<3>,
    uvs: impl Attribute<2>,
    hash: impl Fn(&[u32; 8]) -> u64 + Sync,
) -> Vec<u32> {
    let key = |v: u32| weld_key(positions, normals, uvs, v as usize);
    let order = sort_by_hash(map_indices(positions.count(), |v| {
        hash(&key(v as u32)) & !u64::from(u32::MAX) | v as u64
    }));
    let vertex = |item: u64| item as u32;
    let mut welded = vec![0u32; positions.count()];
    for same_hash in order.chunk_by(|a, b| a >> 32 == b >> 32) {
        let first = vertex(same_hash[0]);
        for &item in same_hash {
            welded[vertex(item) as usize] = first;
        }
    }
    // The lowest vertex of every run whose members do not all share its key.
    let mismatched: Vec<u32> = {
        let differs = map_indices(welded.len(), |v| {
            let first = welded[v];
            first as usize != v && key(first) != key(v as u32)
        });
        let mut runs: Vec<u32> = (0..welded.len())
            .filter(|&v| differs[v])
            .map(|v| welded[v])
            .collect();
        runs.sort_unstable();
        runs.dedup();
        runs
    };
    if mismatched.is_empty() {
        return welded;
    }
    let mut run: Vec<([u32; 8], u32)> = Vec::new();
    for same_hash in order.chunk_by(|a, b| a >> 32 == b >> 32) {
        if mismatched.binary_search(&vertex(same_hash[0])).is_err() {
            continue;
        }
        run.clear();
        run.extend(
            same_hash
                .iter()
                .map(|&item| (key(vertex(item)), vertex(item))),
        );
        run.sort_unstable();
        for same_key in run.chunk_by(|a, b| a.0 == b.0) {
            for &(_, v) in same_key {
                welded[v as usize] = same_key[0].1;
            }
        }
    }
    welded
}

/// `items` in ascending order, the result a full sort would give: each worker splits its share
/// of the items by their top 6 bits; then each of those 64 partitions (in parallel) is
/// gathered from the shares in their order, counting-sorted by the next 10 bits inside its
/// own part of the output (a few hundred kilobytes, so the scattered writes stay in cache),
/// and each of those small buckets sorted.
pub(super) fn sort_by_hash(mut items: Vec<u64>) -> Vec<u64> {
    const PARTITION_BITS: u32 = 6;
    const PARTITIONS: usize = 1 << PARTITION_BITS;
    const BUCKET_BITS: u32 = 10;
    let n = items.len();
    if n < 1 << 14 {
        items.sort_unstable();
        return items;
    }
    let partition = |hash: u64| (hash >> (64 - PARTITION_BITS)) as usize;
    let bucket = |hash: u64| {
        ((hash >> (64 - PARTITION_BITS - BUCKET_BITS)) & ((1 << BUCKET_BITS) - 1)) as usize
    };
    let shares = crate::parallel::parts(n);
    let share = n.div_ceil(shares);
    let split: Vec<Vec<Vec<u64>>> = map_indices(shares, |k| {
        // Grown as they fill (measured: faster than reserving each partition's share).
        let mut out: Vec<Vec<u64>> = (0..PARTITIONS).map(|_| Vec::new()).collect();
        for &item in &items[(k * share).min(n)..((k + 1) * share).min(n)] {
            out[partition(item)].push(item);
        }
        out
    });
    drop(items);
    let mut bounds = vec![0usize; PARTITIONS + 1];
    for p in 0..PARTITIONS {
        bounds[p + 1] = bounds[p] + split.iter().map(|parts| parts[p].len()).sum::<usize>();
    }
    let mut sorted = vec![0u64; n];
    crate::parallel::for_each_part(&mut sorted, &bounds, |p, out| {
        let members = || split.iter().flat_map(|parts| &parts[p]);
        let mut starts = vec![0usize; (1 << BUCKET_BITS) + 1];
        for &item in members() {
            starts[bucket(item) + 1] += 1;
        }
        for b in 0..1 << BUCKET_BITS {
            starts[b + 1] += starts[b];
        }
        let mut cursor = starts.clone();
        for &item in members() {
            let slot = &mut cursor[bucket(item)];
            out[*slot] = item;
            *slot += 1;
        }
        for b in 0..1 << BUCKET_BITS {
            out[starts[b]..starts[b + 1]].sort_unstable();
        }
    });
    sorted
}

/// A 64-bit hash of a weld key (multiply-rotate per word, then a final avalanche). Collisions
/// cost time, never correctness: [`weld`] compares whole keys within a run of equal hashes.
fn key_hash(key: &[u32; 8]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &word in key {
        h = (h ^ word as u64)
            .wrapping_mul(0x51_7c_c1_b7_27_22_0a_95)
            .rotate_left(29);
    }
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^ (h >> 33)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every vertex welds to the lowest vertex with its key, also when the hashes collide (all
    /// equal, or equal for some keys): the vertex-order check finds the runs to settle by key.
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
        let (p, n, t) = (
            Strided::from_slice(&positions),
            Strided::from_slice(&normals),
            Strided::from_slice(&uvs),
        );
        assert_eq!(weld_by(p, n, t, key_hash), expected);
        assert_eq!(weld_by(p, n, t, |_| 0), expected, "every hash equal");
        let some = |key: &[u32; 8]| u64::from(key[0] % 2) << 40;
        assert_eq!(
            weld_by(p, n, t, some),
            expected,
            "hashes shared by several keys"
        );
    }
}
