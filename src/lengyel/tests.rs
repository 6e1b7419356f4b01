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

/// A summed tangent nearly along the normal (a long sliver whose u runs almost along a vertex
/// normal): one projection leaves a tangent 0.4 degrees off the tangent plane; twice, it lies
/// in it, with the same bits from both lane kinds and the scalar statement.
#[test]
fn a_sum_nearly_along_the_normal_still_gives_an_orthogonal_tangent() {
    let n = Vec3::new(-0.000_906_100_15, 0.0, -0.607_292_6).normalize();
    let sum = Vec3::new(-1.5, 0.0, -990.937_56);
    let scalar = orthonormal_tangent(n, sum, 1.0);
    let t = Vec3::new(scalar[0], scalar[1], scalar[2]);
    assert_eq!(scalar[3], 1.0, "a computed tangent, not the fallback");
    assert!(dot(t, n).abs() < 1e-6, "t · n = {}", dot(t, n));
    assert!((t.length() - 1.0).abs() < 1e-6);
    crate::lanes::with_each_kind(|lanes| {
        let batch = lanes::run(Orthonormal {
            normals: [n.to_array(); LANES],
            sums: [[sum.x, sum.y, sum.z, 0.0]; LANES],
        });
        for frame in batch {
            assert_eq!(
                frame.map(f32::to_bits),
                scalar.map(f32::to_bits),
                "{lanes} lanes"
            );
        }
    });
}

/// [`orthonormal_lanes`] as a kernel, for the test above.
struct Orthonormal {
    normals: [[f32; 3]; LANES],
    sums: [[f32; 4]; LANES],
}

impl Kernel for Orthonormal {
    type Output = [[f32; 4]; LANES];
    fn run<L: Lanes>(self) -> Self::Output {
        orthonormal_lanes::<L>(&self.normals, &self.sums, 1.0)
    }
}
