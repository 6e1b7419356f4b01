/* tbn: tangent frames for triangle meshes, on the CPU and with Vulkan compute.
 * Generated from capi/src by cbindgen; do not edit (capi/tests/header.rs checks it).
 *
 * Link: -ltbn (libtbn.a: add -lpthread -ldl -lm; or libtbn.so). Every function returns a
 * tbn_status (TBN_OK == 0) and never crashes on bad input it can detect; tbn_last_error()
 * gives the message of the last failure on the calling thread. */

#ifndef TBN_H
#define TBN_H

#include <stdint.h>
#include <stddef.h>

// `flags & TBN_ALGORITHM_MASK` names the algorithm: MikkTSpace (the default, 0).
#define TBN_ALGORITHM_MIKKTSPACE 0

// `flags & TBN_ALGORITHM_MASK` names the algorithm: Lengyel's method.
#define TBN_ALGORITHM_LENGYEL 1

// The low bits of `flags` that hold a `TBN_ALGORITHM_*` value (room for 256).
#define TBN_ALGORITHM_MASK 255

// The uvs' v axis points down, as glTF stores it.
#define TBN_UV_V_DOWN 256

// GPU input only: 16-bit indices.
#define TBN_INDICES_U16 512

// CPU entry points only: the call runs on the calling thread and starts no thread (without
// it, the work is spread over a pool of worker threads started by the first call large enough
// to gain from them; MikkTSpace meshes below 131,072 corners run on the calling thread either
// way).
#define TBN_SINGLE_THREAD 1024

// The major version of this header (`tbn_version()` gives the library's).
#define TBN_VERSION_MAJOR 0

// The minor version of this header.
#define TBN_VERSION_MINOR 1

// The patch version of this header.
#define TBN_VERSION_PATCH 0

// `tbn_pack_tangents` and `tbn_final_vertices.tangent_format`: four 32-bit floats.
#define TBN_TANGENT_FLOAT 0

// Normalized 16-bit integers ×4 (xyzw): 2 words.
#define TBN_TANGENT_SNORM16 1

// Normalized 8-bit integers ×4 (xyzw): 1 word.
#define TBN_TANGENT_SNORM8 2

// The direction octahedral in two snorm16 halves, the sign of w in the lowest bit: 1 word.
#define TBN_TANGENT_OCTAHEDRAL16 3

// The frame as a unit quaternion, snorm16 ×4, the sign of its w the bitangent sign: 2 words.
#define TBN_TANGENT_QTANGENT16 4

// Words of the info buffer's header; the split sources follow.
#define TBN_INFO_WORDS 12

// Most engine streams a `tbn_final_vertices` copies.
#define TBN_MAX_VERTEX_COPIES 8

// `tbn_final_vertices.flags`: write the tangents.
#define TBN_FINAL_TANGENTS 1

// `tbn_final_vertices.flags`: write the normals tbn replaced.
#define TBN_FINAL_NORMALS 2

// `tbn_final_vertices.flags`: write the `VkDrawIndexedIndirectCommand`.
#define TBN_FINAL_DRAW 4

// What an entry point did. `TBN_OK` is 0; every other value is a failure, described by
// `tbn_last_error`. The same problem gives the same status on the CPU and the GPU paths:
//
// | status | returned when |
// |---|---|
// | `TBN_OK` | the call did what it says |
// | `TBN_ERROR_NULL_POINTER` | a required pointer argument is NULL, or (`tbn_gpu_record`) a buffer handle in a range is 0 |
// | `TBN_ERROR_INVALID_ARGUMENT` | unknown bits or an unknown `TBN_ALGORITHM_*` value in `flags` (also in `tbn_final_vertices.flags`); a stride smaller than its attribute (CPU) or not a non-zero multiple of 4 (GPU); an index count that is not a multiple of 3; more than 2^32 - 1 vertices or indices; `TBN_INDICES_U16` on a CPU entry point; a capacity too small (`tbn_generate_tangents_split`, which then sets `*result_vertex_count` to what it needs); a buffer range smaller than what it must hold or not a multiple of 4, a scratch too small for the mesh (`tbn_gpu_record`); an unknown `TBN_TANGENT_*` format |
// | `TBN_ERROR_INDEX_OUT_OF_RANGE` | an index is not below the vertex count (CPU at the call; GPU in `tbn_info.problem`) |
// | `TBN_ERROR_NON_FINITE` | a position, uv or normal is NaN or infinite (CPU at the call; GPU in `tbn_info.problem`) |
// | `TBN_ERROR_EMPTY_MESH` | no triangles, or no vertices (CPU and `tbn_gpu_record`) |
// | `TBN_ERROR_OUT_OF_MEMORY` | host memory refused (checked before the work starts), device memory ran out, or a mesh larger than the algorithm handles (2^30 - 1 corners for MikkTSpace) |
// | `TBN_ERROR_UNSUPPORTED` | `tbn_gpu_create` on a device without what tbn needs |
// | `TBN_ERROR_DEVICE_LOST` | a Vulkan call reported the device lost |
// | `TBN_ERROR_VULKAN` | another Vulkan call failed, or a Vulkan function tbn needs could not be loaded through the caller's proc-address function |
// | `TBN_ERROR_USAGE` | a call out of order or on the wrong object: a pending scratch recorded again, a scratch of another `tbn_gpu`, pipelines without the algorithm asked for |
// | `TBN_ERROR_INTERNAL` | a bug in tbn (a panic), caught at the boundary |
typedef enum tbn_status {
  // Success.
  TBN_OK = 0,
  // A required pointer was NULL.
  TBN_ERROR_NULL_POINTER = 1,
  // An argument is out of its range (see the table above).
  TBN_ERROR_INVALID_ARGUMENT = 2,
  // An index is not below the vertex count.
  TBN_ERROR_INDEX_OUT_OF_RANGE = 3,
  // A position, uv or normal is NaN or infinite.
  TBN_ERROR_NON_FINITE = 4,
  // The mesh has no triangles.
  TBN_ERROR_EMPTY_MESH = 5,
  // Host or device memory ran out.
  TBN_ERROR_OUT_OF_MEMORY = 6,
  // The device lacks a version, limit or memory type tbn needs.
  TBN_ERROR_UNSUPPORTED = 7,
  // The device was lost.
  TBN_ERROR_DEVICE_LOST = 8,
  // Another Vulkan call failed.
  TBN_ERROR_VULKAN = 9,
  // A call out of order: a pending scratch recorded again, a scratch of other pipelines.
  TBN_ERROR_USAGE = 10,
  // A bug in tbn (a panic), caught at the boundary.
  TBN_ERROR_INTERNAL = 11,
} tbn_status;

// The compiled pipelines on one device (opaque). Thread-safe.
typedef struct tbn_gpu tbn_gpu;

// Scratch memory for one recorded mesh at a time (opaque).
typedef struct tbn_scratch tbn_scratch;

// `vkGetInstanceProcAddr`, as the loader (or volk, or the layer chain) gives it.
typedef void *(*tbn_get_instance_proc_addr)(void *instance, const char *name);

// Byte sizes of the three output ranges.
typedef struct tbn_output_sizes {
  // Tangents.
  uint64_t tangents;
  // Indices.
  uint64_t indices;
  // Info words.
  uint64_t info;
} tbn_output_sizes;

// A range of a `VkBuffer` (the handle as `uint64_t`); offset and size multiples of 4.
typedef struct tbn_buffer_range {
  // The `VkBuffer`.
  uint64_t buffer;
  // Start, in bytes.
  uint64_t offset;
  // Length, in bytes.
  uint64_t size;
} tbn_buffer_range;

// One vertex attribute of floats: `offset` bytes into `range`, `stride` bytes per vertex.
typedef struct tbn_vertex_stream {
  // The range holding the stream.
  struct tbn_buffer_range range;
  // Bytes from the range's start to the first vertex's value (a multiple of 4).
  uint64_t offset;
  // Bytes from one vertex to the next (a non-zero multiple of 4).
  uint64_t stride;
} tbn_vertex_stream;

// What `tbn_gpu_record` reads: indices (32-bit, or 16-bit with `TBN_INDICES_U16`), `vec3`
// positions, `vec2` uvs (v-down with `TBN_UV_V_DOWN`) and `vec3` normals.
typedef struct tbn_mesh_input {
  // Vertices `V`.
  uint32_t vertex_count;
  // Triangles `F`.
  uint32_t triangle_count;
  // `3 F` indices.
  struct tbn_buffer_range indices;
  // Positions.
  struct tbn_vertex_stream positions;
  // Texture coordinates.
  struct tbn_vertex_stream uvs;
  // Normals.
  struct tbn_vertex_stream normals;
} tbn_mesh_input;

// One engine stream copied for every output vertex from its source vertex.
typedef struct tbn_vertex_copy {
  // The engine's input stream.
  struct tbn_buffer_range source;
  // Bytes between input vertices.
  uint64_t source_stride;
  // Where the output vertices go (room for the most output vertices).
  struct tbn_buffer_range destination;
  // Bytes between output vertices.
  uint64_t destination_stride;
  // Words per vertex copied.
  uint32_t words;
} tbn_vertex_copy;

// The final vertex buffer, written on the GPU after the passes: copies first, then the
// tangents and the normals tbn replaced over them, and the indirect draw.
typedef struct tbn_final_vertices {
  // Used entries of `copies`.
  uint32_t copy_count;
  // The engine's streams.
  struct tbn_vertex_copy copies[TBN_MAX_VERTEX_COPIES];
  // Where the tangents go (with `TBN_FINAL_TANGENTS`), stored as `tangent_format` says.
  struct tbn_vertex_stream tangents;
  // Where replaced normals go (with `TBN_FINAL_NORMALS`).
  struct tbn_vertex_stream normals;
  // A 20-byte `VkDrawIndexedIndirectCommand` (with `TBN_FINAL_DRAW`).
  struct tbn_buffer_range draw;
  // `TBN_FINAL_*` bits.
  uint32_t flags;
  // How the tangents are stored: a `TBN_TANGENT_*` value (0, `TBN_TANGENT_FLOAT`, is four
  // floats; the others are `tbn_pack_tangents`'s bits).
  uint32_t tangent_format;
} tbn_final_vertices;

// What `tbn_gpu_record` writes; sizes from `tbn_gpu_output_sizes`.
typedef struct tbn_mesh_output {
  // `vec4` tangents: the input vertices, then the split copies.
  struct tbn_buffer_range tangents;
  // `3 F` `uint32_t` indices into the output vertices.
  struct tbn_buffer_range indices;
  // `TBN_INFO_WORDS` header words, then the source vertex of each split copy.
  struct tbn_buffer_range info;
  // NULL, or the engine's final vertex buffer and indirect draw to write on the GPU.
  const struct tbn_final_vertices *vertices;
} tbn_mesh_output;

// The info header, decoded by `tbn_decode_info`.
typedef struct tbn_info {
  // Vertices added at splits; output vertex `V + k` copies input vertex
  // `info[TBN_INFO_WORDS + k]`.
  uint32_t split_vertices;
  // Output vertices with the fallback tangent.
  uint32_t fallback_vertices;
  // Faces with no usable tangent.
  uint32_t degenerate_faces;
  // Faces with mirrored uvs.
  uint32_t mirrored_faces;
  // `TBN_OK`, or the status the CPU entry points give for the same input
  // (`TBN_ERROR_INDEX_OUT_OF_RANGE`, `TBN_ERROR_NON_FINITE`).
  enum tbn_status problem;
} tbn_info;

#ifdef __cplusplus
extern "C" {
#endif // __cplusplus

// The library's version, `"MAJOR.MINOR.PATCH"` (static; compare with the `TBN_VERSION_*` of
// the header an engine was built with).
const char *tbn_version(void);

// The one-line message of the last failure on this thread (empty before any), kept through
// later successful calls. Valid until the next failing tbn call on this thread.
const char *tbn_last_error(void);

// Tangents per corner: `result` receives `index_count * 4` floats, the tangent xyz and w
// (glTF's sign) of each corner, MikkTSpace by default or Lengyel's method with
// `TBN_ALGORITHM_LENGYEL`. Strides are in bytes and at least the attribute's size. `indices` may be
// NULL (corner `i` is vertex `i`); `normals` may be NULL (tbn computes angle-weighted smooth ones).
// With `TBN_UV_V_DOWN` the uvs are read as glTF stores them.
//
// Returns `TBN_OK`, or a status with `tbn_last_error` set: NULL pointers, strides
// smaller than the attribute, an index count that is not a multiple of 3, indices out of
// range, non-finite input, out of memory.
//
// # Safety
// Each non-NULL pointer holds what its count and stride say, readable; `result` holds
// `index_count * 4` writable floats.
enum tbn_status tbn_generate_tangents(float *result,
                                      const uint32_t *indices,
                                      size_t index_count,
                                      const float *positions,
                                      size_t vertex_count,
                                      size_t positions_stride,
                                      const float *normals,
                                      size_t normals_stride,
                                      const float *uvs,
                                      size_t uvs_stride,
                                      uint32_t flags);

// The most output vertices `tbn_generate_tangents_split` can make for a mesh:
// `2 V` with `TBN_ALGORITHM_LENGYEL`, `V + index_count` with MikkTSpace.
size_t tbn_max_output_vertices(size_t index_count, size_t vertex_count, uint32_t flags);

// Tangents per vertex after tbn's split at mirrored-UV seams: `result_tangents` receives 4
// floats per output vertex, `result_indices` the `index_count` new indices, `result_sources`
// the input vertex each output vertex copies (the first `vertex_count` are the input's own),
// and `*result_vertex_count` the output vertex count. `capacity` is the room (in vertices) of
// `result_tangents` and `result_sources`: `tbn_max_output_vertices` is always enough; with
// less, a mesh that needs more fails with `TBN_ERROR_INVALID_ARGUMENT` and
// `*result_vertex_count` says how many it needs. The inputs are as for
// `tbn_generate_tangents`.
//
// # Safety
// As for `tbn_generate_tangents`; `result_tangents` holds `capacity * 4` writable floats,
// `result_sources` `capacity` and `result_indices` `index_count` writable `uint32_t`, and
// `result_vertex_count` one `size_t`.
enum tbn_status tbn_generate_tangents_split(float *result_tangents,
                                            uint32_t *result_indices,
                                            uint32_t *result_sources,
                                            size_t capacity,
                                            size_t *result_vertex_count,
                                            const uint32_t *indices,
                                            size_t index_count,
                                            const float *positions,
                                            size_t vertex_count,
                                            size_t positions_stride,
                                            const float *normals,
                                            size_t normals_stride,
                                            const float *uvs,
                                            size_t uvs_stride,
                                            uint32_t flags);

// 32-bit words per tangent stored in `format` (a `TBN_TANGENT_*` value): 4, 2, 1, 1, 2; 0 for
// an unknown value.
uint32_t tbn_tangent_format_words(uint32_t format);

// Packs `count` tangents (4 floats each: xyz and w, as `tbn_generate_tangents` gives them)
// into `result`, `tbn_tangent_format_words` words each, with the bits the GPU's final vertex
// pass writes. `normals` (3 floats each, `normals_stride` bytes apart, normalised as tbn's
// passes normalise them) are needed by `TBN_TANGENT_QTANGENT16` only and may be NULL
// otherwise; a normal that cannot be normalised (zero or not finite) is refused.
//
// # Safety
// `tangents` holds `4 * count` readable floats, `result` `words * count` writable words, and a
// non-NULL `normals` `count` normals `normals_stride` bytes apart.
enum tbn_status tbn_pack_tangents(uint32_t *result,
                                  uint32_t format,
                                  const float *tangents,
                                  const float *normals,
                                  size_t normals_stride,
                                  size_t count);

// Builds the pipelines of both algorithms on the engine's device, after checking it (Vulkan
// 1.0, 27 storage buffers per stage). `pipeline_cache` is a `VkPipelineCache` or 0.
//
// # Safety
// The handles are valid and related (the device made from the physical device of the
// instance), `get_instance_proc_addr` is the loader's, and the device outlives the result and
// every scratch made from it. `out` is writable.
enum tbn_status tbn_gpu_create(tbn_get_instance_proc_addr get_instance_proc_addr,
                               void *instance,
                               void *physical_device,
                               void *device,
                               uint64_t pipeline_cache,
                               struct tbn_gpu **out);

// Destroys the pipelines (NULL: nothing). Scratch objects still alive keep what they need.
//
// # Safety
// `gpu` came from `tbn_gpu_create` and is not used again.
void tbn_gpu_destroy(struct tbn_gpu *gpu);

// The output sizes a mesh needs (`TBN_ALGORITHM_LENGYEL` in `flags` for Lengyel's method).
struct tbn_output_sizes tbn_gpu_output_sizes(uint32_t flags,
                                             uint32_t vertex_count,
                                             uint32_t triangle_count);

// A scratch object for meshes of at most `max_vertices` and `max_triangles` (one device
// allocation, one descriptor pool), for the algorithm `flags` names.
//
// # Safety
// `gpu` came from `tbn_gpu_create`; `out` is writable.
enum tbn_status tbn_scratch_create(const struct tbn_gpu *gpu,
                                   uint32_t flags,
                                   uint32_t max_vertices,
                                   uint32_t max_triangles,
                                   struct tbn_scratch **out);

// Marks the scratch free for the next recording.
//
// # Safety
// Every command buffer recorded with it since it was last retired has completed (or will
// never run); `scratch` came from `tbn_scratch_create`.
enum tbn_status tbn_scratch_retire(struct tbn_scratch *scratch);

// Frees the scratch (NULL: nothing); a pending one is leaked instead, with the pipelines it
// uses, so that nothing the GPU may still use is destroyed.
//
// # Safety
// `scratch` came from `tbn_scratch_create` and is not used again.
void tbn_scratch_destroy(struct tbn_scratch *scratch);

// Records every pass for one mesh into the engine's `command_buffer` (a `VkCommandBuffer` in
// the recording state, on a queue with compute), with `scratch`, which becomes pending.
// `flags`: a `TBN_ALGORITHM_*` value, `TBN_UV_V_DOWN`, `TBN_INDICES_U16`. Refuses (recording
// nothing, with the status the table at `tbn_status` gives) a pending scratch, ranges smaller
// than what they must hold, offsets and strides that are not multiples of 4. Bad index or
// float values are not refused: the GPU reports them in the info header (`tbn_decode_info`)
// and stays in bounds.
//
// # Safety
// The buffers are valid `STORAGE_BUFFER` buffers of the device, bound to memory, holding their
// ranges (tbn cannot know a `VkBuffer`'s size: a range that runs past its buffer is the
// caller's error, not refused), outputs overlapping nothing; they and `scratch` stay alive until the command buffer
// completes, and the scratch is retired only then. `gpu`, `scratch`, `input` and `output` are
// live objects of tbn or readable structs.
enum tbn_status tbn_gpu_record(const struct tbn_gpu *gpu,
                               void *command_buffer,
                               struct tbn_scratch *scratch,
                               uint32_t flags,
                               const struct tbn_mesh_input *input,
                               const struct tbn_mesh_output *output);

// Decodes the first `TBN_INFO_WORDS` words of an info buffer (read back by the engine) for a
// mesh of `vertex_count` vertices into `out`. Returns `out->problem`: `TBN_OK`, or the status
// of the first problem of the input, with `tbn_last_error` the message the CPU would
// give.
//
// # Safety
// `words` holds `TBN_INFO_WORDS` readable words; `out` is writable.
enum tbn_status tbn_decode_info(const uint32_t *words, uint32_t vertex_count, struct tbn_info *out);

#ifdef __cplusplus
}  // extern "C"
#endif  // __cplusplus

#endif  /* TBN_H */
