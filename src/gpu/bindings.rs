//! The descriptor bindings and push constants every pass shares (`shaders/common.glsl`), and
//! how a recording's buffers are laid out over them: safe arithmetic, unit-tested here, that
//! decides every descriptor range and offset before anything is recorded.

use super::buffers::{BufferRange, IndexType, MeshInput, MeshOutput, OutputSizes, VertexStream};
use super::vulkan::{WindowCounts, BINDINGS, PARTS, USUAL};
use crate::error::{Error, Result};
use ash::vk;

/// The bindings of `shaders/common.glsl`, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Binding {
    IndexIn = 0,
    PositionIn,
    UvIn,
    NormalIn,
    VertexScratch,
    FaceScratch,
    TangentOut,
    IndexOut,
    InfoOut,
}

/// Declares [`Params`] and [`PARAMS_FIELDS`] from one list, so that the GLSL block
/// `gpu::contract` generates from the table is the struct, field for field.
macro_rules! params {
    ($( #[doc = $doc:literal] $name:ident : $ty:ty = $words:literal ),* $(,)?) => {
        /// Push constants of every pass (`params` in the shaders, generated into
        /// `shaders/generated/contract.glsl`). Offsets and strides are in 32-bit words.
        #[repr(C)]
        #[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub(super) struct Params {
            $( #[doc = $doc] pub(super) $name: $ty, )*
        }

        /// [`Params`]' fields: name, words, what it is (for the generated GLSL).
        #[cfg(test)]
        pub(super) const PARAMS_FIELDS: &[(&str, usize, &str)] =
            &[$( (stringify!($name), $words, $doc.trim_ascii()) ),*];
    };
}

params! {
    /// first item of this dispatch
    base: u32 = 1,
    /// items in this dispatch
    count: u32 = 1,
    /// V
    vertices: u32 = 1,
    /// F
    faces: u32 = 1,
    /// words per window, per binding
    window: [u32; 9] = 9,
    /// words, binding 0
    index_offset: u32 = 1,
    /// words, binding 1
    position_offset: u32 = 1,
    /// words
    position_stride: u32 = 1,
    /// words, binding 2
    uv_offset: u32 = 1,
    /// words
    uv_stride: u32 = 1,
    /// words, binding 3
    normal_offset: u32 = 1,
    /// words
    normal_stride: u32 = 1,
    /// words, binding 6
    tangent_offset: u32 = 1,
    /// words, binding 7
    index_out_offset: u32 = 1,
    /// words, binding 8
    info_offset: u32 = 1,
    /// 0 = adjacency of the input vertices, 1 = split prefix, 2 = welded adjacency (mikktspace)
    which: u32 = 1,
    /// test hook: scatter_corners files each row back to front
    reverse_rows: u32 = 1,
}

/// Input flags, the shaders' `INPUT_FLAGS` specialisation constant (`FLAG_*` in
/// `shaders/common.glsl`): compiled in, so the usual u32, v-up input pays for neither branch.
pub(super) const FLAG_UV_V_DOWN: u32 = 1;

pub(super) const FLAG_INDICES_U16: u32 = 2;

/// How the device lets a binding be laid out: offsets of bound ranges are multiples of
/// `alignment`, and one descriptor reaches at most `window_bytes` (a multiple of 256, from
/// `maxStorageBufferRange`). A binding longer than that is bound as up to [`PARTS`] windows, one
/// descriptor each, which the shaders index by word (`shaders/common.glsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct WindowLimits {
    pub(super) alignment: u64,
    pub(super) window_bytes: u64,
}

/// One binding's windows: the descriptors' byte ranges, how many windows the data needs, and
/// the words before the data in the first (it is bound from the aligned offset below it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Windows {
    /// `(offset, range)` of each descriptor; the descriptors past `count` repeat the last window.
    pub(super) descriptors: [(u64, u64); PARTS],
    pub(super) count: u64,
    pub(super) lead_words: u32,
}

/// The windows that reach `needed` bytes from the start of `range`, whose buffer holds `held`
/// bytes (its memory requirements). `name` names the binding in errors.
pub(super) fn windows(
    range: &BufferRange,
    needed: u64,
    held: u64,
    limits: WindowLimits,
    name: &str,
) -> Result<Windows> {
    if range
        .offset
        .checked_add(needed)
        .is_none_or(|end| end > held)
    {
        return Err(Error::InvalidArgument(format!(
            "the {name} range ends past its buffer ({needed} bytes at offset {}, the buffer holds at most {held})",
            range.offset
        )));
    }
    let WindowLimits {
        alignment,
        window_bytes,
    } = limits;
    // Bind from the aligned offset below the range; the data starts `lead` bytes in.
    let bind_offset = range.offset / alignment * alignment;
    let lead = range.offset - bind_offset;
    let reach = lead + needed;
    let count = reach.div_ceil(window_bytes).max(1);
    if count > PARTS as u64 {
        return Err(Error::Unsupported(format!(
            "the {name} binding needs {count} windows of maxStorageBufferRange ({window_bytes} bytes), more than {PARTS}"
        )));
    }
    let end = bind_offset + reach;
    Ok(Windows {
        descriptors: std::array::from_fn(|p| {
            let offset = bind_offset + (p as u64).min(count - 1) * window_bytes;
            (offset, window_bytes.min(end - offset))
        }),
        count,
        lead_words: (lead / 4) as u32,
    })
}

/// Every binding of one recording laid out: the descriptors to write, the push constants that
/// locate the data in them, and the window count of each binding (the pipelines are specialised
/// for it), with the input flags in the last entry.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct BindingLayout {
    pub(super) descriptors: [[(vk::Buffer, u64, u64); PARTS]; BINDINGS],
    pub(super) params: Params,
    pub(super) window_counts: WindowCounts,
    /// The most windows any binding needed.
    pub(super) windows_needed: u32,
}

/// The two regions of the scratch buffer this recording uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct ScratchRanges {
    pub(super) vertex: BufferRange,
    pub(super) face: BufferRange,
}

/// Checks and lays out the bindings of a recording of `input` into `output` (whose sizes are
/// `sizes`) with `scratch`: every range large enough, aligned and inside its buffer, streams
/// with offsets and strides the shaders can address. `held(buffer)` gives a buffer's size (its
/// memory requirements); it is asked only about non-null buffers.
pub(super) fn lay_out(
    input: &MeshInput,
    output: &MeshOutput,
    scratch: ScratchRanges,
    sizes: &OutputSizes,
    limits: WindowLimits,
    mut held: impl FnMut(vk::Buffer) -> u64,
) -> Result<BindingLayout> {
    let vertices = input.vertex_count as u64;
    let faces = input.triangle_count as u64;
    // The bytes each binding must reach from the start of its range.
    let stream_end =
        |s: &VertexStream, words: u64| s.offset + (vertices - 1) * s.stride + 4 * words;
    let index_bytes = match input.index_type {
        IndexType::U32 => 12 * faces,
        IndexType::U16 => (6 * faces).div_ceil(4) * 4,
    };
    let bindings: [(Binding, BufferRange, u64, &str); BINDINGS] = [
        (Binding::IndexIn, input.indices, index_bytes, "indices"),
        (
            Binding::PositionIn,
            input.positions.range,
            stream_end(&input.positions, 3),
            "positions",
        ),
        (
            Binding::UvIn,
            input.uvs.range,
            stream_end(&input.uvs, 2),
            "uvs",
        ),
        (
            Binding::NormalIn,
            input.normals.range,
            stream_end(&input.normals, 3),
            "normals",
        ),
        (
            Binding::VertexScratch,
            scratch.vertex,
            scratch.vertex.size,
            "scratch",
        ),
        (
            Binding::FaceScratch,
            scratch.face,
            scratch.face.size,
            "scratch",
        ),
        (
            Binding::TangentOut,
            output.tangents,
            sizes.tangents,
            "tangents",
        ),
        (
            Binding::IndexOut,
            output.indices,
            sizes.indices,
            "output indices",
        ),
        (Binding::InfoOut, output.info, sizes.info, "info"),
    ];
    for stream in [&input.positions, &input.uvs, &input.normals] {
        if stream.offset % 4 != 0 || stream.stride % 4 != 0 || stream.stride == 0 {
            return Err(Error::InvalidArgument(
                "vertex stream offsets and strides must be non-zero multiples of 4".into(),
            ));
        }
    }
    let mut layout = BindingLayout {
        descriptors: [[(vk::Buffer::null(), 0, 0); PARTS]; BINDINGS],
        params: Params {
            vertices: vertices as u32,
            faces: faces as u32,
            position_stride: (input.positions.stride / 4) as u32,
            uv_stride: (input.uvs.stride / 4) as u32,
            normal_stride: (input.normals.stride / 4) as u32,
            ..Params::default()
        },
        window_counts: USUAL,
        windows_needed: 1,
    };
    layout.window_counts[BINDINGS] = if input.uvs_v_down { FLAG_UV_V_DOWN } else { 0 }
        | match input.index_type {
            IndexType::U32 => 0,
            IndexType::U16 => FLAG_INDICES_U16,
        };
    for (binding, range, needed, name) in bindings {
        if range.offset % 4 != 0 || range.size < needed {
            return Err(Error::InvalidArgument(format!(
                "the {name} range holds {} bytes at offset {}, {needed} needed (offsets multiples of 4)",
                range.size, range.offset
            )));
        }
        if range.buffer == vk::Buffer::null() {
            return Err(Error::NullHandle(format!("{name} buffer")));
        }
        let windows = windows(&range, needed, held(range.buffer), limits, name)?;
        let b = binding as usize;
        layout.windows_needed = layout.windows_needed.max(windows.count as u32);
        layout.window_counts[b] = windows.count as u32;
        layout.descriptors[b] = windows
            .descriptors
            .map(|(offset, size)| (range.buffer, offset, size));
        layout.params.window[b] = (limits.window_bytes / 4) as u32;
        let lead = windows.lead_words;
        let params = &mut layout.params;
        match binding {
            Binding::IndexIn => params.index_offset = lead,
            Binding::PositionIn => {
                params.position_offset = lead + (input.positions.offset / 4) as u32
            }
            Binding::UvIn => params.uv_offset = lead + (input.uvs.offset / 4) as u32,
            Binding::NormalIn => params.normal_offset = lead + (input.normals.offset / 4) as u32,
            Binding::TangentOut => params.tangent_offset = lead,
            Binding::IndexOut => params.index_out_offset = lead,
            Binding::InfoOut => params.info_offset = lead,
            Binding::VertexScratch | Binding::FaceScratch => {}
        }
    }
    Ok(layout)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ash::vk::Handle;

    const LIMITS: WindowLimits = WindowLimits {
        alignment: 16,
        window_bytes: 256,
    };

    fn buffer(n: u64) -> vk::Buffer {
        vk::Buffer::from_raw(n)
    }

    fn range(n: u64, offset: u64, size: u64) -> BufferRange {
        BufferRange {
            buffer: buffer(n),
            offset,
            size,
        }
    }

    #[test]
    fn a_range_inside_one_window_is_one_descriptor_from_the_aligned_offset() {
        // 40 bytes at offset 20: bound from 16, the data one word in.
        let w = windows(&range(1, 20, 40), 40, 1 << 20, LIMITS, "x").unwrap();
        assert_eq!(w.count, 1);
        assert_eq!(w.lead_words, 1);
        assert_eq!(w.descriptors, [(16, 44); PARTS]);
    }

    #[test]
    fn a_long_range_takes_consecutive_windows_and_the_last_is_cut_at_its_end() {
        // 600 bytes from offset 4: 604 bytes from the bound offset 0, three windows of 256.
        let w = windows(&range(1, 4, 600), 600, 1 << 20, LIMITS, "x").unwrap();
        assert_eq!(w.count, 3);
        assert_eq!(w.lead_words, 1);
        assert_eq!(w.descriptors, [(0, 256), (256, 256), (512, 92)]);
        // Two windows: the third descriptor repeats the second.
        let w = windows(&range(1, 0, 300), 300, 1 << 20, LIMITS, "x").unwrap();
        assert_eq!(w.count, 2);
        assert_eq!(w.descriptors, [(0, 256), (256, 44), (256, 44)]);
    }

    #[test]
    fn past_three_windows_or_past_the_buffer_is_refused() {
        let more = windows(&range(1, 0, 800), 800, 1 << 20, LIMITS, "positions").unwrap_err();
        assert!(
            matches!(&more, Error::Unsupported(m) if m.contains("positions binding needs 4 windows")),
            "{more}"
        );
        let past = windows(&range(1, 64, 100), 100, 128, LIMITS, "uvs").unwrap_err();
        assert!(
            matches!(&past, Error::InvalidArgument(m) if m.contains("uvs range ends past its buffer")),
            "{past}"
        );
        let wraps = windows(&range(1, u64::MAX - 3, 8), 8, u64::MAX, LIMITS, "info").unwrap_err();
        assert!(matches!(wraps, Error::InvalidArgument(_)));
    }

    /// A mesh of `v` vertices and `f` triangles, interleaved: positions, uvs and normals in one
    /// buffer of 32-byte vertices, each output in its own buffer.
    fn mesh(v: u32, f: u32) -> (MeshInput, MeshOutput, ScratchRanges, OutputSizes) {
        let vertices = range(2, 64, 32 * v as u64);
        let stream = |offset| VertexStream {
            range: vertices,
            offset,
            stride: 32,
        };
        let sizes = crate::gpu::output_sizes(crate::Algorithm::default(), v, f);
        let input = MeshInput {
            vertex_count: v,
            triangle_count: f,
            indices: range(1, 0, 12 * f as u64),
            index_type: IndexType::U32,
            uvs_v_down: true,
            positions: stream(0),
            uvs: stream(12),
            normals: stream(20),
        };
        let output = MeshOutput {
            tangents: range(3, 0, sizes.tangents),
            indices: range(4, 0, sizes.indices),
            info: range(5, 0, sizes.info),
            vertices: None,
        };
        let scratch = ScratchRanges {
            vertex: range(6, 0, 4 * 12 * v as u64),
            face: range(6, 4096 * 1024, 4 * 8 * f as u64),
        };
        (input, output, scratch, sizes)
    }

    #[test]
    fn interleaved_streams_share_a_binding_range_at_their_word_offsets() {
        let (input, output, scratch, sizes) = mesh(4, 2);
        let layout = lay_out(&input, &output, scratch, &sizes, LIMITS, |_| 1 << 30).unwrap();
        let p = layout.params;
        // The vertex range starts at 64 (aligned): no lead; streams 0, 3 and 5 words in.
        assert_eq!((p.position_offset, p.uv_offset, p.normal_offset), (0, 3, 5));
        assert_eq!((p.position_stride, p.uv_stride, p.normal_stride), (8, 8, 8));
        assert_eq!((p.vertices, p.faces), (4, 2));
        assert_eq!(p.window, [64; BINDINGS]);
        assert_eq!(layout.window_counts[..BINDINGS], [1; BINDINGS]);
        assert_eq!(layout.window_counts[BINDINGS], FLAG_UV_V_DOWN);
        assert_eq!(layout.windows_needed, 1);
        let positions = layout.descriptors[Binding::PositionIn as usize][0];
        // 3 vertices of 32 bytes, then the last position's 12 bytes.
        assert_eq!(positions, (buffer(2), 64, 3 * 32 + 12));
        assert_eq!(
            layout.descriptors[Binding::FaceScratch as usize][0].1,
            4096 * 1024
        );
    }

    #[test]
    fn u16_indices_set_their_flag_and_need_half_the_bytes_rounded_to_a_word() {
        let (mut input, output, scratch, sizes) = mesh(4, 1);
        input.index_type = IndexType::U16;
        input.indices.size = 8;
        let layout = lay_out(&input, &output, scratch, &sizes, LIMITS, |_| 1 << 30).unwrap();
        assert_eq!(
            layout.window_counts[BINDINGS],
            FLAG_UV_V_DOWN | FLAG_INDICES_U16
        );
        assert_eq!(
            layout.descriptors[Binding::IndexIn as usize][0],
            (buffer(1), 0, 8)
        );
    }

    #[test]
    fn bad_ranges_and_streams_are_refused_and_null_buffers_are_never_queried() {
        let (input, output, scratch, sizes) = mesh(4, 2);
        let refused = |input: MeshInput, output: MeshOutput| {
            lay_out(&input, &output, scratch, &sizes, LIMITS, |b| {
                assert_ne!(b, vk::Buffer::null(), "a null buffer was queried");
                1 << 30
            })
            .unwrap_err()
            .to_string()
        };
        let mut short = output;
        short.tangents.size -= 4;
        assert!(refused(input, short).contains("tangents range holds"));
        let mut null = output;
        null.info.buffer = vk::Buffer::null();
        assert!(refused(input, null).contains("info buffer is null"));
        let mut unaligned = output;
        unaligned.indices.offset = 2;
        assert!(refused(input, unaligned).contains("output indices range"));
        let mut stride = input;
        stride.uvs.stride = 30;
        assert!(refused(stride, output).contains("strides must be non-zero multiples of 4"));
        let mut zero = input;
        zero.normals.stride = 0;
        assert!(refused(zero, output).contains("strides"));
    }
}
