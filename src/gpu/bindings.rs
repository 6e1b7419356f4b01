//! The descriptor bindings and push constants every pass shares (`shaders/common.glsl`).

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

/// Push constants; `Params` in `shaders/common.glsl`. Offsets and strides are in 32-bit words.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Params {
    pub(super) base: u32,
    pub(super) count: u32,
    pub(super) vertices: u32,
    pub(super) faces: u32,
    pub(super) window: [u32; 9],
    pub(super) index_offset: u32,
    pub(super) position_offset: u32,
    pub(super) position_stride: u32,
    pub(super) uv_offset: u32,
    pub(super) uv_stride: u32,
    pub(super) normal_offset: u32,
    pub(super) normal_stride: u32,
    pub(super) tangent_offset: u32,
    pub(super) index_out_offset: u32,
    pub(super) info_offset: u32,
    pub(super) which: u32,
    pub(super) reverse_rows: u32,
}

/// Input flags, the shaders' `INPUT_FLAGS` specialisation constant (`FLAG_*` in
/// `shaders/common.glsl`): compiled in, so the usual u32, v-up input pays for neither branch.
pub(super) const FLAG_UV_V_DOWN: u32 = 1;

pub(super) const FLAG_INDICES_U16: u32 = 2;
