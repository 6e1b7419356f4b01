// Generated from the Rust definitions by `gpu::contract` (src/gpu/contract.rs): do not
// edit. `TBN_BLESS=1 cargo test -p tbn --lib contract` writes it.

// Push constants (`gpu::bindings::Params`), offsets and strides in words.
layout(push_constant) uniform Params {
    uint base;            // first item of this dispatch
    uint count;           // items in this dispatch
    uint vertices;        // V
    uint faces;           // F
    uint window[9];       // words per window, per binding
    uint index_offset;    // words, binding 0
    uint position_offset; // words, binding 1
    uint position_stride; // words
    uint uv_offset;       // words, binding 2
    uint uv_stride;       // words
    uint normal_offset;   // words, binding 3
    uint normal_stride;   // words
    uint tangent_offset;  // words, binding 6
    uint index_out_offset;// words, binding 7
    uint info_offset;     // words, binding 8
    uint which;           // 0 = adjacency of the input vertices, 1 = split prefix, 2 = welded adjacency (mikktspace)
    uint reverse_rows;    // test hook: scatter_corners files each row back to front
} params;
