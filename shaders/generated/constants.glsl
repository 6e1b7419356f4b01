// Generated from the Rust definitions by `gpu::contract` (src/gpu/contract.rs): do not
// edit. `TBN_BLESS=1 cargo test -p tbn --lib contract` writes it.

// windows per binding (`gpu::vulkan::PARTS`)
#define PARTS 3
// words per scan chunk (`gpu::vulkan::CHUNK`)
#define CHUNK 256u
// INPUT_FLAGS: uvs as glTF stores them, tbn reads 1 - v
#define FLAG_UV_V_DOWN 1u
// INPUT_FLAGS: two 16-bit indices per word, the first in the low half
#define FLAG_INDICES_U16 2u
// bindings (`gpu::bindings::Binding`)
#define INDEX_IN 0u
#define POSITION_IN 1u
#define UV_IN 2u
#define NORMAL_IN 3u
#define VERTEX_SCRATCH 4u
#define FACE_SCRATCH 5u
#define TANGENT_OUT 6u
#define INDEX_OUT 7u
#define INFO_OUT 8u
// info words (`gpu::info`)
#define INFO_SPLITS 0u
#define INFO_FALLBACKS 1u
#define INFO_DEGENERATE 2u
#define INFO_MIRRORED 3u
// four problem reports of two words: indices, positions, uvs, normals
#define INFO_PROBLEMS 4u
// then the source of each split vertex
#define INFO_REMAP 12u
// header words (`gpu::INFO_WORDS`)
#define INFO_WORDS 12u
// mikktspace face flags (`mikktspace::faces`)
#define PRESERVING 1u
#define GROUP_WITH_ANY 2u
#define DEGENERATE 4u
// mikktspace ids and their high bits
#define NO_NEIGHBOR 0xFFFFFFFFu
#define GROUP_ID 0x3FFFFFFFu
#define W_NEGATIVE 0x40000000u
#define FALLBACK 0x80000000u
// what a final-vertices dispatch writes (`gpu::final_vertices::mode`)
#define FINAL_COPY 0u
#define FINAL_TANGENTS 1u
#define FINAL_NORMALS 2u
// stored tangent formats (`gpu::final_vertices::format_code`)
#define TANGENT_FORMAT_FLOAT 0u
#define TANGENT_FORMAT_SNORM16 1u
#define TANGENT_FORMAT_SNORM8 2u
#define TANGENT_FORMAT_OCTAHEDRAL16 3u
#define TANGENT_FORMAT_QTANGENT16 4u
