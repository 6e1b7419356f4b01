use super::*;
use crate::gpu::buffers::{VertexCopy, VertexStream};
use crate::gpu::IndexType;
use ash::vk::Handle;

/// Windows of `window_bytes`, offsets aligned to 16.
fn limits(window_bytes: u64) -> WindowLimits {
    WindowLimits {
        alignment: 16,
        window_bytes,
    }
}

fn range(buffer: u64, offset: u64, size: u64) -> BufferRange {
    BufferRange {
        buffer: vk::Buffer::from_raw(buffer),
        offset,
        size,
    }
}

fn mesh(v: u32, f: u32) -> (MeshInput, MeshOutput) {
    let stream = |offset| VertexStream {
        range: range(1, 0, 36 * v as u64),
        offset,
        stride: 36,
    };
    (
        MeshInput {
            vertex_count: v,
            triangle_count: f,
            indices: range(2, 0, 12 * f as u64),
            index_type: IndexType::U32,
            uvs_v_down: false,
            positions: stream(0),
            uvs: stream(24),
            normals: stream(12),
        },
        MeshOutput {
            tangents: range(3, 0, 16 * (2 * v as u64)),
            indices: range(3, 4096, 12 * f as u64),
            info: range(3, 8192, 4 * (12 + v as u64)),
            vertices: None,
        },
    )
}

#[test]
fn an_interleaved_engine_vertex_is_one_copy_then_tangents_normals_and_the_draw() {
    let (input, output) = mesh(10, 8);
    let vertices = FinalVertices {
        copies: [
            Some(VertexCopy {
                source: range(1, 0, 360),
                source_stride: 36,
                destination: range(5, 256, 52 * 20),
                destination_stride: 52,
                words: 9,
            }),
            None,
            None,
            None,
            None,
            None,
            None,
            None,
        ],
        tangents: Some(VertexStream {
            range: range(5, 256, 52 * 20),
            offset: 36,
            stride: 52,
        }),
        normals: Some(VertexStream {
            range: range(5, 256, 52 * 20),
            offset: 12,
            stride: 52,
        }),
        draw: Some(range(6, 20, 20)),
        tangent_format: TangentFormat::Float,
    };
    let scratch = range(7, 0, 4096);
    let plan = FinalPlan::new(&input, &output, &vertices, &scratch, 20, limits(1 << 27)).unwrap();
    assert_eq!((plan.dispatches.len(), plan.copies, plan.items), (3, 1, 20));
    // A packed tangent needs only its own words after the last vertex's start: 8 bytes of
    // QTangent fit where 16 bytes of float do not.
    let packed = |format: TangentFormat| FinalVertices {
        tangents: Some(VertexStream {
            range: range(5, 0, 19 * 12 + 8),
            offset: 0,
            stride: 12,
        }),
        tangent_format: format,
        ..FinalVertices::default()
    };
    let qtangent = FinalPlan::new(
        &input,
        &output,
        &packed(TangentFormat::QTangent16),
        &scratch,
        20,
        limits(1 << 27),
    )
    .unwrap();
    assert_eq!(qtangent.dispatches[0].params.tangent_format, 4);
    assert!(FinalPlan::new(
        &input,
        &output,
        &packed(TangentFormat::Float),
        &scratch,
        20,
        limits(1 << 27)
    )
    .is_err());
    let [copy, tangents, normals] = [0, 1, 2].map(|k| plan.dispatches[k]);
    assert_eq!((copy.params.mode, copy.params.words), (0, 9));
    assert_eq!(
        (copy.params.source_stride, copy.params.destination_stride),
        (9, 13)
    );
    assert_eq!(copy.bindings[DESTINATION].windows[0].0, 256);
    // The tangent stream starts 36 bytes into the range: bound from 288 (aligned to 16).
    assert_eq!(tangents.bindings[DESTINATION].windows[0].0, 288);
    assert_eq!(tangents.params.destination_offset, 1);
    assert_eq!(
        tangents.params.draw_offset, 1,
        "20 bytes in: bound at 16, one word lead"
    );
    assert_eq!(tangents.bindings[DRAW].windows[0].0, 16);
    assert_eq!((normals.params.mode, normals.params.draw_offset), (2, NONE));
    // 12 bytes into a range at 256: bound from 256, three words of lead.
    assert_eq!(normals.bindings[DESTINATION].windows[0].0, 256);
    assert_eq!(normals.params.destination_offset, 3);
    assert_eq!(normals.params.input_normal_offset, 3);
    assert_eq!(normals.params.input_normal_stride, 9);
}

#[test]
fn ranges_too_small_bad_strides_and_oversized_bindings_are_refused() {
    let (input, output) = mesh(10, 8);
    let scratch = range(7, 0, 4096);
    let copy = VertexCopy {
        source: range(1, 0, 360),
        source_stride: 36,
        destination: range(5, 0, 36 * 20),
        destination_stride: 36,
        words: 9,
    };
    let with = |copy: VertexCopy| {
        let mut copies = [None; MAX_VERTEX_COPIES];
        copies[0] = Some(copy);
        FinalVertices {
            copies,
            ..FinalVertices::default()
        }
    };
    let plan = |v: &FinalVertices, max_range| {
        FinalPlan::new(&input, &output, v, &scratch, 20, limits(max_range)).map(|_| ())
    };
    assert!(plan(&with(copy), 1 << 20).is_ok());
    let short = VertexCopy {
        destination: range(5, 0, 36 * 19),
        ..copy
    };
    assert!(matches!(
        plan(&with(short), 1 << 20),
        Err(Error::InvalidArgument(_))
    ));
    let wide = VertexCopy { words: 10, ..copy };
    assert!(matches!(
        plan(&with(wide), 1 << 20),
        Err(Error::InvalidArgument(_))
    ));
    let odd = VertexCopy {
        source_stride: 38,
        source: range(1, 0, 400),
        ..copy
    };
    assert!(matches!(
        plan(&with(odd), 1 << 20),
        Err(Error::InvalidArgument(_))
    ));
    // A binding past one window takes more: 720 bytes of destination in windows of 256
    // are three; in windows of 128, six, more than a binding has.
    assert!(plan(&with(copy), 256).is_ok());
    assert!(matches!(plan(&with(copy), 128), Err(Error::Unsupported(_))));
    let draw_only = FinalVertices {
        draw: Some(range(6, 0, 20)),
        ..FinalVertices::default()
    };
    let only = FinalPlan::new(&input, &output, &draw_only, &scratch, 20, limits(1 << 20)).unwrap();
    assert_eq!(only.dispatches.len(), 1);
    assert_eq!(
        (
            only.dispatches[0].params.mode,
            only.dispatches[0].params.vertices
        ),
        (1, 0)
    );
}
