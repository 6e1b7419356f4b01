//! Any bytes as a mesh (counts, then floats and indices): validation accepts or rejects it, and
//! whatever it accepts gives, with both algorithms, finite unit tangents with |w| = 1; the same
//! mesh read through an interleaved, unaligned `MeshView` gives the same result, bit for bit.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let vertices = (data[0] as usize % 64) + 1;
    let with_normals = data[1] & 1 == 1;
    let words: Vec<u32> = data[2..].chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let mut next = words.iter().copied().cycle();
    if words.is_empty() {
        return;
    }
    let mut float = || f32::from_bits(next.next().unwrap_or(0));
    let positions: Vec<[f32; 3]> = (0..vertices).map(|_| [float(), float(), float()]).collect();
    let uvs: Vec<[f32; 2]> = (0..vertices).map(|_| [float(), float()]).collect();
    let normals = with_normals.then(|| (0..vertices).map(|_| [float(), float(), float()]).collect());
    let indices: Vec<u32> = words.iter().map(|w| w % (vertices as u32 + 1)).take(3 * 64).collect();
    let mesh = tbn::Mesh { positions, uvs, normals, indices };
    // One byte of padding first (unaligned), then position, uv and normal per 33-byte vertex.
    let stride = 33;
    let mut bytes = vec![0u8; 1 + vertices * stride];
    for v in 0..vertices {
        let normal = mesh.normals.as_ref().map_or([0.0; 3], |n| n[v]);
        let floats = mesh.positions[v].into_iter().chain(mesh.uvs[v]).chain(normal);
        for (k, f) in floats.enumerate() {
            let at = 1 + v * stride + 4 * k;
            bytes[at..at + 4].copy_from_slice(&f.to_ne_bytes());
        }
    }
    let view = tbn::MeshView {
        positions: tbn::Strided::new("POSITION", &bytes[1..], stride, vertices).unwrap(),
        uvs: tbn::Uvs::v_up(tbn::Strided::new("TEXCOORD", &bytes[13..], stride, vertices).unwrap()),
        normals: with_normals.then(|| tbn::Strided::new("NORMAL", &bytes[21..], stride, vertices).unwrap()),
        indices: &mesh.indices,
    };
    for algorithm in [tbn::Algorithm::Mikktspace, tbn::Algorithm::Lengyel] {
        let result = algorithm.compute_cpu(&mesh, "fuzz");
        let borrowed = algorithm.compute_cpu(view, "fuzz");
        assert_eq!(format!("{result:?}"), format!("{borrowed:?}"), "{algorithm:?}");
        if let Ok(out) = result {
            for t in &out.tangents {
                assert!(t.iter().all(|c| c.is_finite()), "{algorithm:?} {t:?}");
                let length = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
                assert!((length - 1.0).abs() < 1e-3, "{algorithm:?} length {length}");
                assert!(t[3] == 1.0 || t[3] == -1.0);
            }
        }
    }
});
