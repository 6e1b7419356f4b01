use super::*;

fn bits(t: &Tangents) -> Vec<[u32; 4]> {
    t.tangents.iter().map(|v| v.map(f32::to_bits)).collect()
}

/// `compute` fuses steps 2-4 and skips the adjacency; its output must be the bits of
/// the four documented steps run one after the other, with the adjacency.
#[test]
fn lengyel_fused_path_gives_the_bits_of_the_steps_one_by_one() {
    // A mirrored grid (a split seam), a noisy one (a few faces
    // flipped by the noise), a torus, and a mesh with slivers, a face with repeated vertices and
    // an unused vertex; large enough to use several vertex ranges.
    let mut slivers = crate::generate::grid(60, 2.0, true);
    for face in (0..slivers.indices.len() / 3).step_by(97) {
        let k = face * 3;
        slivers.indices[k + 1] = slivers.indices[k];
    }
    slivers.indices.extend_from_slice(&[5, 5, 5]);
    slivers.positions.push([9.0, 9.0, 9.0]);
    slivers.uvs.push([0.5, 0.5]);
    let meshes = [
        (
            "mirrored grid",
            crate::generate::grid(71, 1.0, true).with_smooth_normals(),
        ),
        (
            "noisy grid",
            crate::generate::grid(70, 40.0, false).with_smooth_normals(),
        ),
        ("torus", crate::generate::mirrored_torus(64, 32)),
        ("slivers", slivers),
    ];
    for (name, mesh) in meshes {
        let prepared = crate::normals::prepare(&mesh, name).unwrap();
        let adjacency = crate::mesh::Adjacency::build(&mesh.indices, mesh.vertex_count());
        let faces = 0..mesh.triangle_count();
        let records: Vec<_> = faces
            .clone()
            .map(|f| {
                let view = crate::MeshView::from(&mesh);
                face_record(view.positions, view.uvs, &prepared.normals, view.indices, f)
            })
            .collect();
        let orientations: Vec<f32> = faces
            .map(|f| resolve_orientation(&records, &mesh.indices, &adjacency, f))
            .collect();
        let slots: Vec<_> = (0..mesh.vertex_count())
            .map(|v| vertex_slots(&prepared.normals, &records, &orientations, &adjacency, v))
            .collect();
        let expected = assemble(&mesh.indices, &orientations, &slots);
        let fused = compute(&mesh, name).unwrap();
        assert_eq!(bits(&fused), bits(&expected), "{name}");
        assert_eq!(fused.indices, expected.indices, "{name}");
        assert_eq!(fused.source, expected.source, "{name}");
        assert_eq!(fused.fallback, expected.fallback, "{name}");
        assert_eq!(fused.stats, expected.stats, "{name}");
        if name == "slivers" {
            assert!(fused.stats.degenerate_faces > 0 && fused.stats.fallback_vertices > 0);
        }
        assert!(fused.stats.split_vertices > 0, "{name}: {:?}", fused.stats);
    }
}

#[test]
fn seed_formula_on_a_flat_quad_gives_known_t_b_n_and_matrix() {
    // u runs 0 -> 1 over 2 units of x, v 0 -> 1 over 1 unit of y: t = dP/du = (2, 0, 0),
    // b = dP/dv = (0, 1, 0), n = p x q = (0, 0, 2).
    let f = face_frame(
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
        ],
        [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
        ],
    );
    assert_eq!(f.t, Vec3::new(2.0, 0.0, 0.0));
    assert_eq!(f.b, Vec3::new(0.0, 1.0, 0.0));
    assert_eq!(f.n, Vec3::new(0.0, 0.0, 2.0));
    assert_eq!(f.det, 1.0);
    // The seed's matrix has rows t, n, b: it maps t's direction to x, n's to y, b's to z.
    let m = f.tangent_space_matrix();
    assert_eq!(m.row(0), f.t);
    assert_eq!(m.row(1), f.n);
    assert_eq!(m.row(2), f.b);
    // A world vector along t lands on tangent-space x, one along n on y, one along b on z.
    assert_eq!(m * Vec3::X, Vec3::new(2.0, 0.0, 0.0));
    assert_eq!(m * Vec3::Z, Vec3::new(0.0, 2.0, 0.0));
    assert_eq!(m * Vec3::Y, Vec3::new(0.0, 0.0, 1.0));
}

#[test]
fn equal_uvs_give_a_zero_determinant() {
    let f = face_frame(
        [Vec3::ZERO, Vec3::X, Vec3::Y],
        [Vec2::splat(0.5), Vec2::splat(0.5), Vec2::splat(0.5)],
    );
    assert_eq!(f.det, 0.0);
}
