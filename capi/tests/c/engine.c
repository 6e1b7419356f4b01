/* A C "engine" using tbn through include/tbn.h: the CPU entry points on interleaved 36-byte
 * vertices (position, normal, uv, an RGBA8 colour), then the GPU core on the engine's own
 * Vulkan instance, device, buffers and command buffer, under the validation layers.
 *
 *   engine <mesh.bin> <results.bin>
 *
 * mesh.bin: uint32 V, uint32 F, then V x (position, normal, uv) floats, then 3F uint32 indices.
 * results.bin: what capi/tests/c_api.rs compares with tbn's Rust results (see write_results).
 * Bad inputs are checked here: each must give its status. Exit status 0 only if all is well
 * and the validation layers said nothing. Vulkan is loaded with dlopen, as volk does. */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <vulkan/vulkan.h>

#include "tbn.h"

typedef struct Vertex {
    float position[3];
    float normal[3];
    float uv[2];
    uint8_t colour[4];
} Vertex;

static int failures = 0;
static int validation_messages = 0;

#define CHECK(condition, ...)                                   \
    do {                                                        \
        if (!(condition)) {                                     \
            fprintf(stderr, "engine.c:%d: ", __LINE__);         \
            fprintf(stderr, __VA_ARGS__);                       \
            fprintf(stderr, "\n");                              \
            failures++;                                         \
        }                                                       \
    } while (0)

#define VK(call)                                                                \
    do {                                                                        \
        VkResult result_ = (call);                                              \
        if (result_ != VK_SUCCESS) {                                            \
            fprintf(stderr, "engine.c:%d: %s = %d\n", __LINE__, #call, result_); \
            exit(2);                                                            \
        }                                                                       \
    } while (0)

static void expect_status(const char *what, tbn_status got, tbn_status want) {
    CHECK(got == want, "%s: status %d, expected %d (%s)", what, got, want, tbn_last_error());
    if (want != TBN_OK) {
        CHECK(strlen(tbn_last_error()) > 0, "%s: no message", what);
        printf("  %-34s -> %d: %s\n", what, got, tbn_last_error());
    }
}

/* ---- the CPU entry points ---- */

static tbn_status per_corner(float *result, const uint32_t *indices, size_t index_count,
                             const Vertex *vertices, size_t vertex_count, uint32_t flags) {
    return tbn_generate_tangents(result, indices, index_count, vertices[0].position,
                                 vertex_count, sizeof(Vertex), vertices[0].normal,
                                 sizeof(Vertex), vertices[0].uv, sizeof(Vertex), flags);
}

static void cpu_bad_inputs(const uint32_t *indices, size_t index_count, const Vertex *vertices,
                           uint32_t v) {
    float *result = malloc(sizeof(float) * 4 * index_count);
    uint32_t *bad = malloc(sizeof(uint32_t) * index_count);
    Vertex *broken = malloc(sizeof(Vertex) * v);
    expect_status("NULL positions",
                  tbn_generate_tangents(result, indices, index_count, NULL, v, sizeof(Vertex),
                                        NULL, 0, vertices[0].uv, sizeof(Vertex), 0),
                  TBN_ERROR_NULL_POINTER);
    expect_status("NULL result", per_corner(NULL, indices, index_count, vertices, v, 0),
                  TBN_ERROR_NULL_POINTER);
    expect_status("position stride 8",
                  tbn_generate_tangents(result, indices, index_count, vertices[0].position, v, 8,
                                        NULL, 0, vertices[0].uv, sizeof(Vertex), 0),
                  TBN_ERROR_INVALID_ARGUMENT);
    expect_status("index count 4", per_corner(result, indices, 4, vertices, v, 0),
                  TBN_ERROR_INVALID_ARGUMENT);
    expect_status("unknown flag", per_corner(result, indices, index_count, vertices, v, 1u << 20),
                  TBN_ERROR_INVALID_ARGUMENT);
    expect_status("unknown algorithm", per_corner(result, indices, index_count, vertices, v, 7),
                  TBN_ERROR_INVALID_ARGUMENT);
    expect_status("no triangles", per_corner(result, indices, 0, vertices, v, 0),
                  TBN_ERROR_EMPTY_MESH);
    /* The message of the last failure stays through a success. */
    expect_status("a success after a failure", per_corner(result, indices, index_count, vertices, v, 0),
                  TBN_OK);
    CHECK(strstr(tbn_last_error(), "no triangles") != NULL, "tbn_last_error() after a success: '%s'",
          tbn_last_error());
    uint32_t values[2] = {v, 0x3fffffffu};
    for (int k = 0; k < 2; k++) {
        memcpy(bad, indices, sizeof(uint32_t) * index_count);
        bad[7] = values[k];
        expect_status(k == 0 ? "index == vertex count" : "index 0x3fffffff",
                      per_corner(result, bad, index_count, vertices, v, 0),
                      TBN_ERROR_INDEX_OUT_OF_RANGE);
    }
    memcpy(broken, vertices, sizeof(Vertex) * v);
    broken[3].position[1] = NAN;
    expect_status("NaN position", per_corner(result, indices, index_count, broken, v, 0),
                  TBN_ERROR_NON_FINITE);
    memcpy(broken, vertices, sizeof(Vertex) * v);
    broken[5].uv[0] = INFINITY;
    expect_status("infinite uv", per_corner(result, indices, index_count, broken, v, TBN_ALGORITHM_LENGYEL),
                  TBN_ERROR_NON_FINITE);
    free(result);
    free(bad);
    free(broken);
}

/* ---- the GPU core on the engine's own Vulkan objects ---- */

static PFN_vkGetInstanceProcAddr get_instance_proc_addr;

/* Loader stubs that lose a command: tbn_gpu_create must answer with a status, not abort. */
static PFN_vkGetDeviceProcAddr real_get_device_proc_addr;
static PFN_vkVoidFunction VKAPI_CALL without_device_proc_addr(VkInstance instance,
                                                              const char *name) {
    if (strcmp(name, "vkGetDeviceProcAddr") == 0) return NULL;
    return get_instance_proc_addr(instance, name);
}
static PFN_vkVoidFunction VKAPI_CALL device_without_dispatch(VkDevice device, const char *name) {
    if (strcmp(name, "vkCmdDispatch") == 0) return NULL;
    return real_get_device_proc_addr(device, name);
}
static PFN_vkVoidFunction VKAPI_CALL without_dispatch(VkInstance instance, const char *name) {
    if (strcmp(name, "vkGetDeviceProcAddr") == 0) return (PFN_vkVoidFunction)device_without_dispatch;
    return get_instance_proc_addr(instance, name);
}

typedef struct Gpu {
    VkInstance instance;
    VkDebugUtilsMessengerEXT messenger;
    VkPhysicalDevice physical_device;
    VkDevice device;
    VkQueue queue;
    uint32_t family;
    VkCommandPool pool;
    VkPhysicalDeviceMemoryProperties memory;
} Gpu;

#define INSTANCE_FN(name) PFN_##name name = (PFN_##name)get_instance_proc_addr(gpu->instance, #name)
#define DEVICE_FN(name) PFN_##name name = (PFN_##name)get_instance_proc_addr(gpu->instance, #name)

static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                 VkDebugUtilsMessageTypeFlagsEXT types,
                                                 const VkDebugUtilsMessengerCallbackDataEXT *data,
                                                 void *user) {
    (void)severity;
    (void)types;
    (void)user;
    fprintf(stderr, "validation: %s\n", data->pMessage);
    validation_messages++;
    return VK_FALSE;
}

static void gpu_open(Gpu *gpu, int sync_validation) {
    void *loader = dlopen("libvulkan.so.1", RTLD_NOW | RTLD_LOCAL);
    if (!loader) {
        fprintf(stderr, "no Vulkan loader: %s\n", dlerror());
        exit(2);
    }
    get_instance_proc_addr = (PFN_vkGetInstanceProcAddr)dlsym(loader, "vkGetInstanceProcAddr");
    PFN_vkCreateInstance vkCreateInstance =
        (PFN_vkCreateInstance)get_instance_proc_addr(NULL, "vkCreateInstance");
    VkApplicationInfo app = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
                             .pApplicationName = "tbn C engine",
                             .apiVersion = VK_API_VERSION_1_0};
    const char *layers[] = {"VK_LAYER_KHRONOS_validation"};
    const char *extensions[] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
    VkValidationFeatureEnableEXT sync = VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT;
    VkValidationFeaturesEXT features = {.sType = VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT,
                                        .enabledValidationFeatureCount = 1,
                                        .pEnabledValidationFeatures = &sync};
    VkInstanceCreateInfo info = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
                                 .pNext = sync_validation ? &features : NULL,
                                 .pApplicationInfo = &app,
                                 .enabledLayerCount = 1,
                                 .ppEnabledLayerNames = layers,
                                 .enabledExtensionCount = 1,
                                 .ppEnabledExtensionNames = extensions};
    VK(vkCreateInstance(&info, NULL, &gpu->instance));
    INSTANCE_FN(vkCreateDebugUtilsMessengerEXT);
    VkDebugUtilsMessengerCreateInfoEXT messenger = {
        .sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
        .messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
        .messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
        .pfnUserCallback = on_message};
    VK(vkCreateDebugUtilsMessengerEXT(gpu->instance, &messenger, NULL, &gpu->messenger));
    INSTANCE_FN(vkEnumeratePhysicalDevices);
    uint32_t count = 1;
    VkResult listed = vkEnumeratePhysicalDevices(gpu->instance, &count, &gpu->physical_device);
    if ((listed != VK_SUCCESS && listed != VK_INCOMPLETE) || count == 0) {
        fprintf(stderr, "no Vulkan device\n");
        exit(2);
    }
    INSTANCE_FN(vkGetPhysicalDeviceQueueFamilyProperties);
    VkQueueFamilyProperties families[16];
    uint32_t family_count = 16;
    vkGetPhysicalDeviceQueueFamilyProperties(gpu->physical_device, &family_count, families);
    gpu->family = UINT32_MAX;
    for (uint32_t i = 0; i < family_count && gpu->family == UINT32_MAX; i++) {
        if (families[i].queueFlags & VK_QUEUE_COMPUTE_BIT) gpu->family = i;
    }
    float priority = 1.0f;
    VkDeviceQueueCreateInfo queue = {.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
                                     .queueFamilyIndex = gpu->family,
                                     .queueCount = 1,
                                     .pQueuePriorities = &priority};
    VkDeviceCreateInfo device = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
                                 .queueCreateInfoCount = 1,
                                 .pQueueCreateInfos = &queue};
    INSTANCE_FN(vkCreateDevice);
    VK(vkCreateDevice(gpu->physical_device, &device, NULL, &gpu->device));
    INSTANCE_FN(vkGetPhysicalDeviceMemoryProperties);
    vkGetPhysicalDeviceMemoryProperties(gpu->physical_device, &gpu->memory);
    DEVICE_FN(vkGetDeviceQueue);
    vkGetDeviceQueue(gpu->device, gpu->family, 0, &gpu->queue);
    DEVICE_FN(vkCreateCommandPool);
    VkCommandPoolCreateInfo pool = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
                                    .queueFamilyIndex = gpu->family};
    VK(vkCreateCommandPool(gpu->device, &pool, NULL, &gpu->pool));
}

static void gpu_close(Gpu *gpu) {
    DEVICE_FN(vkDestroyCommandPool);
    DEVICE_FN(vkDestroyDevice);
    INSTANCE_FN(vkDestroyDebugUtilsMessengerEXT);
    INSTANCE_FN(vkDestroyInstance);
    vkDestroyCommandPool(gpu->device, gpu->pool, NULL);
    vkDestroyDevice(gpu->device, NULL);
    vkDestroyDebugUtilsMessengerEXT(gpu->instance, gpu->messenger, NULL);
    vkDestroyInstance(gpu->instance, NULL);
}

/* A host-visible, coherent buffer with STORAGE_BUFFER usage, mapped. */
typedef struct Buffer {
    VkBuffer buffer;
    VkDeviceMemory memory;
    void *mapped;
    VkDeviceSize size;
} Buffer;

static Buffer buffer_new(Gpu *gpu, VkDeviceSize size) {
    DEVICE_FN(vkCreateBuffer);
    DEVICE_FN(vkGetBufferMemoryRequirements);
    DEVICE_FN(vkAllocateMemory);
    DEVICE_FN(vkBindBufferMemory);
    DEVICE_FN(vkMapMemory);
    Buffer b = {.size = size};
    VkBufferCreateInfo info = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
                               .size = size,
                               .usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT};
    VK(vkCreateBuffer(gpu->device, &info, NULL, &b.buffer));
    VkMemoryRequirements requirements;
    vkGetBufferMemoryRequirements(gpu->device, b.buffer, &requirements);
    VkMemoryPropertyFlags want =
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
    uint32_t type = 0;
    while (type < gpu->memory.memoryTypeCount &&
           !((requirements.memoryTypeBits & (1u << type)) &&
             (gpu->memory.memoryTypes[type].propertyFlags & want) == want))
        type++;
    VkMemoryAllocateInfo allocate = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
                                     .allocationSize = requirements.size,
                                     .memoryTypeIndex = type};
    VK(vkAllocateMemory(gpu->device, &allocate, NULL, &b.memory));
    VK(vkBindBufferMemory(gpu->device, b.buffer, b.memory, 0));
    VK(vkMapMemory(gpu->device, b.memory, 0, VK_WHOLE_SIZE, 0, &b.mapped));
    return b;
}

static void buffer_free(Gpu *gpu, Buffer *b) {
    DEVICE_FN(vkDestroyBuffer);
    DEVICE_FN(vkFreeMemory);
    vkDestroyBuffer(gpu->device, b->buffer, NULL);
    vkFreeMemory(gpu->device, b->memory, NULL);
}

static tbn_buffer_range whole(const Buffer *b) {
    tbn_buffer_range r = {(uint64_t)b->buffer, 0, b->size};
    return r;
}

/* One mesh on the GPU: returns tbn_gpu_record's status; the outputs go to `tangents`,
 * `out_indices`, `sources` (room from tbn_gpu_output_sizes) and `info`. */
typedef struct Final {
    Vertex vertex;
    float tangent[4];
} Final;

typedef struct GpuResult {
    tbn_status recorded;
    tbn_info info;
    tbn_status decoded;
    uint32_t vertex_count;
    float *tangents;
    uint32_t *indices;
    uint32_t *sources;
} GpuResult;

/* Records tbn with the final vertex pass writing the tangents as `tangent_format`, runs it, and
 * checks the final vertices against their sources and, for a packed format, against
 * tbn_pack_tangents of the float tangents. */
/* A change to the inputs gpu_run records with: each row of the status table's GPU column. */
typedef void (*Tweak)(tbn_mesh_input *input, tbn_final_vertices *final);

static GpuResult gpu_run_tweaked(Gpu *gpu, tbn_gpu *core, tbn_scratch *scratch, uint32_t flags,
                                 uint32_t tangent_format, const Vertex *vertices, uint32_t v,
                                 const uint32_t *indices, uint32_t f, Tweak tweak);

static GpuResult gpu_run(Gpu *gpu, tbn_gpu *core, tbn_scratch *scratch, uint32_t flags,
                         uint32_t tangent_format, const Vertex *vertices, uint32_t v,
                         const uint32_t *indices, uint32_t f) {
    return gpu_run_tweaked(gpu, core, scratch, flags, tangent_format, vertices, v, indices, f, NULL);
}

static void odd_stride(tbn_mesh_input *input, tbn_final_vertices *final) {
    (void)final;
    input->positions.stride = 6;
}
static void null_index_buffer(tbn_mesh_input *input, tbn_final_vertices *final) {
    (void)final;
    input->indices.buffer = 0;
}
static void no_triangles(tbn_mesh_input *input, tbn_final_vertices *final) {
    (void)final;
    input->triangle_count = 0;
}
static void short_index_range(tbn_mesh_input *input, tbn_final_vertices *final) {
    (void)final;
    input->indices.size = 8;
}
static void unknown_final_flag(tbn_mesh_input *input, tbn_final_vertices *final) {
    (void)input;
    final->flags |= 1u << 9;
}

static GpuResult gpu_run_tweaked(Gpu *gpu, tbn_gpu *core, tbn_scratch *scratch, uint32_t flags,
                                 uint32_t tangent_format, const Vertex *vertices, uint32_t v,
                                 const uint32_t *indices, uint32_t f, Tweak tweak) {
    DEVICE_FN(vkAllocateCommandBuffers);
    DEVICE_FN(vkBeginCommandBuffer);
    DEVICE_FN(vkEndCommandBuffer);
    DEVICE_FN(vkCmdPipelineBarrier);
    DEVICE_FN(vkCreateFence);
    DEVICE_FN(vkQueueSubmit);
    DEVICE_FN(vkWaitForFences);
    DEVICE_FN(vkDestroyFence);
    DEVICE_FN(vkFreeCommandBuffers);
    GpuResult out = {0};
    Buffer vertex_buffer = buffer_new(gpu, sizeof(Vertex) * v);
    Buffer index_buffer = buffer_new(gpu, sizeof(uint32_t) * 3 * f);
    memcpy(vertex_buffer.mapped, vertices, sizeof(Vertex) * v);
    memcpy(index_buffer.mapped, indices, sizeof(uint32_t) * 3 * f);
    tbn_output_sizes sizes = tbn_gpu_output_sizes(flags, v, f);
    /* Flags naming no algorithm have no sizes (zeros): record with MikkTSpace's, to be refused. */
    if (sizes.tangents == 0) sizes = tbn_gpu_output_sizes(0, v, f);
    Buffer tangents = buffer_new(gpu, sizes.tangents);
    Buffer out_indices = buffer_new(gpu, sizes.indices);
    Buffer info = buffer_new(gpu, sizes.info);
    /* The final vertex buffer on the GPU: the engine's 36-byte vertex and the tangent. */
    uint64_t most = sizes.tangents / 16;
    Buffer final_vertices = buffer_new(gpu, sizeof(Final) * most);
    Buffer draw = buffer_new(gpu, 20);
    tbn_mesh_input input = {
        .vertex_count = v,
        .triangle_count = f,
        .indices = whole(&index_buffer),
        .positions = {whole(&vertex_buffer), offsetof(Vertex, position), sizeof(Vertex)},
        .uvs = {whole(&vertex_buffer), offsetof(Vertex, uv), sizeof(Vertex)},
        .normals = {whole(&vertex_buffer), offsetof(Vertex, normal), sizeof(Vertex)},
    };
    tbn_final_vertices final = {
        .copy_count = 1,
        .copies = {{whole(&vertex_buffer), sizeof(Vertex), whole(&final_vertices), sizeof(Final),
                    sizeof(Vertex) / 4}},
        .tangents = {whole(&final_vertices), offsetof(Final, tangent), sizeof(Final)},
        .normals = {whole(&final_vertices), offsetof(Final, vertex.normal), sizeof(Final)},
        .draw = whole(&draw),
        .flags = TBN_FINAL_TANGENTS | TBN_FINAL_NORMALS | TBN_FINAL_DRAW,
        .tangent_format = tangent_format,
    };
    if (tweak) tweak(&input, &final);
    tbn_mesh_output output = {whole(&tangents), whole(&out_indices), whole(&info), &final};
    VkCommandBufferAllocateInfo allocate = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
                                            .commandPool = gpu->pool,
                                            .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
                                            .commandBufferCount = 1};
    VkCommandBuffer cb;
    VK(vkAllocateCommandBuffers(gpu->device, &allocate, &cb));
    VkCommandBufferBeginInfo begin = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    VK(vkBeginCommandBuffer(cb, &begin));
    /* Host writes before vkQueueSubmit are visible to the device; no barrier before tbn. */
    out.recorded = tbn_gpu_record(core, cb, scratch, flags, &input, &output);
    /* Barrier: tbn's compute-shader writes, then the host reads them after the fence. */
    VkMemoryBarrier after = {.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
                             .srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT,
                             .dstAccessMask = VK_ACCESS_HOST_READ_BIT};
    vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0,
                         1, &after, 0, NULL, 0, NULL);
    VK(vkEndCommandBuffer(cb));
    if (out.recorded == TBN_OK) {
        VkFenceCreateInfo fence_info = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
        VkFence fence;
        VK(vkCreateFence(gpu->device, &fence_info, NULL, &fence));
        VkSubmitInfo submit = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
                               .commandBufferCount = 1,
                               .pCommandBuffers = &cb};
        VK(vkQueueSubmit(gpu->queue, 1, &submit, fence));
        VK(vkWaitForFences(gpu->device, 1, &fence, VK_TRUE, UINT64_MAX));
        vkDestroyFence(gpu->device, fence, NULL);
        expect_status("retire", tbn_scratch_retire(scratch), TBN_OK);
        const uint32_t *words = info.mapped;
        out.decoded = tbn_decode_info(words, v, &out.info);
        out.vertex_count = v + out.info.split_vertices;
        out.tangents = malloc(sizeof(float) * 4 * out.vertex_count);
        out.indices = malloc(sizeof(uint32_t) * 3 * f);
        out.sources = malloc(sizeof(uint32_t) * out.vertex_count);
        memcpy(out.tangents, tangents.mapped, sizeof(float) * 4 * out.vertex_count);
        memcpy(out.indices, out_indices.mapped, sizeof(uint32_t) * 3 * f);
        for (uint32_t i = 0; i < out.vertex_count; i++)
            out.sources[i] = i < v ? i : words[TBN_INFO_WORDS + i - v];
        /* The final vertices: each its source's vertex and its own tangent (the test mesh has
         * no normal for tbn to replace); the draw: every index, one instance. */
        const Final *written = final_vertices.mapped;
        uint32_t packed_words = tbn_tangent_format_words(tangent_format);
        int mismatches = 0;
        for (uint32_t i = 0; i < out.vertex_count && out.decoded == TBN_OK; i++) {
            uint32_t packed[4];
            const Vertex *source = &vertices[out.sources[i]];
            expect_status("tbn_pack_tangents",
                          tbn_pack_tangents(packed, tangent_format, out.tangents + 4 * i,
                                            source->normal, sizeof(Vertex), 1),
                          TBN_OK);
            if (memcmp(&written[i].vertex, source, sizeof(Vertex)) != 0 ||
                memcmp(written[i].tangent, packed, 4 * packed_words) != 0)
                mismatches++;
        }
        CHECK(mismatches == 0, "%d final vertices differ from their sources", mismatches);
        const uint32_t *command = draw.mapped;
        CHECK(command[0] == 3 * f && command[1] == 1 && command[2] == 0 && command[3] == 0 &&
                  command[4] == 0,
              "draw command %u %u %u %u %u", command[0], command[1], command[2], command[3],
              command[4]);
    }
    vkFreeCommandBuffers(gpu->device, gpu->pool, 1, &cb);
    Buffer *all[] = {&vertex_buffer, &index_buffer, &tangents, &out_indices, &info,
                     &final_vertices, &draw};
    for (int i = 0; i < 7; i++) buffer_free(gpu, all[i]);
    return out;
}

static void write_split(FILE *file, uint32_t count, const float *tangents,
                        const uint32_t *indices, size_t index_count, const uint32_t *sources) {
    fwrite(&count, 4, 1, file);
    fwrite(tangents, sizeof(float), 4 * (size_t)count, file);
    fwrite(indices, sizeof(uint32_t), index_count, file);
    fwrite(sources, sizeof(uint32_t), count, file);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: engine <mesh.bin> <results.bin>\n");
        return 2;
    }
    FILE *in = fopen(argv[1], "rb");
    uint32_t v = 0, f = 0;
    if (!in || fread(&v, 4, 1, in) != 1 || fread(&f, 4, 1, in) != 1) return 2;
    Vertex *vertices = calloc(v, sizeof(Vertex));
    uint32_t *indices = malloc(sizeof(uint32_t) * 3 * f);
    for (uint32_t i = 0; i < v; i++) {
        float attributes[8];
        if (fread(attributes, sizeof(float), 8, in) != 8) return 2;
        memcpy(vertices[i].position, attributes, sizeof(float) * 3);
        memcpy(vertices[i].normal, attributes + 3, sizeof(float) * 3);
        memcpy(vertices[i].uv, attributes + 6, sizeof(float) * 2);
        memset(vertices[i].colour, 0xff, 4);
    }
    if (fread(indices, sizeof(uint32_t), 3 * (size_t)f, in) != 3 * (size_t)f) return 2;
    fclose(in);
    size_t n = 3 * (size_t)f;
    FILE *out = fopen(argv[2], "wb");

    printf("CPU entry points\n");
    float *corners = malloc(sizeof(float) * 4 * n);
    expect_status("per corner, mikktspace", per_corner(corners, indices, n, vertices, v, 0), TBN_OK);
    fwrite(corners, sizeof(float), 4 * n, out);
    expect_status("per corner, lengyel",
                  per_corner(corners, indices, n, vertices, v, TBN_ALGORITHM_LENGYEL), TBN_OK);
    fwrite(corners, sizeof(float), 4 * n, out);
    /* Unindexed input: every corner its own vertex; the same per-corner tangents. */
    Vertex *unindexed = malloc(sizeof(Vertex) * n);
    for (size_t c = 0; c < n; c++) unindexed[c] = vertices[indices[c]];
    float *flat = malloc(sizeof(float) * 4 * n);
    expect_status("unindexed, mikktspace", per_corner(flat, NULL, n, unindexed, n, 0), TBN_OK);
    expect_status("per corner, mikktspace", per_corner(corners, indices, n, vertices, v, 0), TBN_OK);
    CHECK(memcmp(flat, corners, sizeof(float) * 4 * n) == 0,
          "unindexed tangents differ from indexed ones");
    size_t capacity = tbn_max_output_vertices(n, v, 0), count = 0;
    float *split_tangents = malloc(sizeof(float) * 4 * capacity);
    uint32_t *split_indices = malloc(sizeof(uint32_t) * n);
    uint32_t *split_sources = malloc(sizeof(uint32_t) * capacity);
    expect_status("split, mikktspace",
                  tbn_generate_tangents_split(split_tangents, split_indices, split_sources,
                                              capacity, &count, indices, n,
                                              vertices[0].position, v, sizeof(Vertex),
                                              vertices[0].normal, sizeof(Vertex),
                                              vertices[0].uv, sizeof(Vertex), 0),
                  TBN_OK);
    write_split(out, (uint32_t)count, split_tangents, split_indices, n, split_sources);
    expect_status("split, capacity V",
                  tbn_generate_tangents_split(split_tangents, split_indices, split_sources, v,
                                              &count, indices, n, vertices[0].position, v,
                                              sizeof(Vertex), vertices[0].normal, sizeof(Vertex),
                                              vertices[0].uv, sizeof(Vertex), 0),
                  TBN_ERROR_INVALID_ARGUMENT);
    cpu_bad_inputs(indices, n, vertices, v);

    printf("GPU core\n");
    const char *validation = getenv("TBN_VALIDATION");
    Gpu gpu;
    gpu_open(&gpu, validation && strcmp(validation, "sync") == 0);
    tbn_gpu *core = NULL;
    expect_status("tbn_gpu_create",
                  tbn_gpu_create((tbn_get_instance_proc_addr)get_instance_proc_addr, gpu.instance,
                                 gpu.physical_device, gpu.device, 0, &core),
                  TBN_OK);
    tbn_scratch *scratch = NULL;
    expect_status("tbn_scratch_create", tbn_scratch_create(core, 0, v, f, &scratch), TBN_OK);
    uint32_t flags[2] = {0, TBN_ALGORITHM_LENGYEL};
    for (int k = 0; k < 2; k++) {
        GpuResult r = gpu_run(&gpu, core, scratch, flags[k], TBN_TANGENT_FLOAT, vertices, v, indices, f);
        expect_status("gpu record", r.recorded, TBN_OK);
        expect_status("gpu info", r.decoded, TBN_OK);
        write_split(out, r.vertex_count, r.tangents, r.indices, n, r.sources);
        free(r.tangents);
        free(r.indices);
        free(r.sources);
    }
    /* Packed tangents from the final vertex pass: the bits tbn_pack_tangents gives. */
    uint32_t packed_formats[4] = {TBN_TANGENT_SNORM16, TBN_TANGENT_SNORM8, TBN_TANGENT_OCTAHEDRAL16,
                                  TBN_TANGENT_QTANGENT16};
    for (int k = 0; k < 4; k++) {
        GpuResult r = gpu_run(&gpu, core, scratch, TBN_ALGORITHM_LENGYEL, packed_formats[k], vertices, v,
                              indices, f);
        expect_status("gpu record, packed", r.recorded, TBN_OK);
        free(r.tangents);
        free(r.indices);
        free(r.sources);
    }
    expect_status("tbn_pack_tangents, unknown format",
                  tbn_pack_tangents(packed_formats, 9, vertices[0].normal, NULL, 0, 1),
                  TBN_ERROR_INVALID_ARGUMENT);
    expect_status("tbn_pack_tangents, QTangent without normals",
                  tbn_pack_tangents(packed_formats, TBN_TANGENT_QTANGENT16, vertices[0].normal, NULL,
                                    0, 1),
                  TBN_ERROR_NULL_POINTER);
    /* Bad values on the GPU: reported in the info header, outputs in bounds. */
    uint32_t *bad = malloc(sizeof(uint32_t) * n);
    memcpy(bad, indices, sizeof(uint32_t) * n);
    bad[5] = 0x3fffffffu;
    GpuResult r = gpu_run(&gpu, core, scratch, 0, TBN_TANGENT_FLOAT, vertices, v, bad, f);
    expect_status("gpu record, bad index", r.recorded, TBN_OK);
    expect_status("gpu info, index 0x3fffffff", r.decoded, TBN_ERROR_INDEX_OUT_OF_RANGE);
    for (size_t c = 0; c < n; c++)
        CHECK(r.indices[c] < r.vertex_count, "output index %u past %u", r.indices[c], r.vertex_count);
    free(r.tangents);
    free(r.indices);
    free(r.sources);
    Vertex *broken = malloc(sizeof(Vertex) * v);
    memcpy(broken, vertices, sizeof(Vertex) * v);
    broken[2].normal[0] = NAN;
    r = gpu_run(&gpu, core, scratch, TBN_ALGORITHM_LENGYEL, TBN_TANGENT_FLOAT, broken, v, indices, f);
    expect_status("gpu info, NaN normal", r.decoded, TBN_ERROR_NON_FINITE);
    free(r.tangents);
    free(r.indices);
    free(r.sources);
    /* A scratch of a smaller capacity refuses the mesh; NULL arguments are refused. */
    tbn_scratch *small = NULL;
    expect_status("tbn_scratch_create, small", tbn_scratch_create(core, 0, 3, 1, &small), TBN_OK);
    r = gpu_run(&gpu, core, small, 0, TBN_TANGENT_FLOAT, vertices, v, indices, f);
    expect_status("gpu record, scratch too small", r.recorded, TBN_ERROR_INVALID_ARGUMENT);
    /* The status table, GPU column: the CPU's statuses for the same problems. */
    struct {
        const char *what;
        Tweak tweak;
        uint32_t flags;
        tbn_status want;
    } rows[] = {
        {"gpu record, position stride 6", odd_stride, 0, TBN_ERROR_INVALID_ARGUMENT},
        {"gpu record, index buffer 0", null_index_buffer, 0, TBN_ERROR_NULL_POINTER},
        {"gpu record, no triangles", no_triangles, 0, TBN_ERROR_EMPTY_MESH},
        {"gpu record, index range too small", short_index_range, 0, TBN_ERROR_INVALID_ARGUMENT},
        {"gpu record, unknown final flag", unknown_final_flag, 0, TBN_ERROR_INVALID_ARGUMENT},
        {"gpu record, unknown algorithm", NULL, 7, TBN_ERROR_INVALID_ARGUMENT},
        {"gpu record, TBN_SINGLE_THREAD is for the CPU", NULL, TBN_SINGLE_THREAD,
         TBN_ERROR_INVALID_ARGUMENT},
    };
    for (size_t k = 0; k < sizeof rows / sizeof rows[0]; k++) {
        r = gpu_run_tweaked(&gpu, core, scratch, rows[k].flags, TBN_TANGENT_FLOAT, vertices, v,
                            indices, f, rows[k].tweak);
        expect_status(rows[k].what, r.recorded, rows[k].want);
    }
    expect_status("gpu record, NULL input", tbn_gpu_record(core, gpu.device, scratch, 0, NULL, NULL),
                  TBN_ERROR_NULL_POINTER);
    expect_status("tbn_gpu_create, NULL device",
                  tbn_gpu_create((tbn_get_instance_proc_addr)get_instance_proc_addr, gpu.instance,
                                 gpu.physical_device, NULL, 0, &core),
                  TBN_ERROR_NULL_POINTER);
    real_get_device_proc_addr =
        (PFN_vkGetDeviceProcAddr)get_instance_proc_addr(gpu.instance, "vkGetDeviceProcAddr");
    tbn_gpu *never = NULL;
    expect_status("tbn_gpu_create, no vkGetDeviceProcAddr",
                  tbn_gpu_create((tbn_get_instance_proc_addr)without_device_proc_addr,
                                 gpu.instance, gpu.physical_device, gpu.device, 0, &never),
                  TBN_ERROR_VULKAN);
    CHECK(strstr(tbn_last_error(), "vkGetDeviceProcAddr") != NULL, "message: %s", tbn_last_error());
    expect_status("tbn_gpu_create, no vkCmdDispatch",
                  tbn_gpu_create((tbn_get_instance_proc_addr)without_dispatch, gpu.instance,
                                 gpu.physical_device, gpu.device, 0, &never),
                  TBN_ERROR_VULKAN);
    CHECK(strstr(tbn_last_error(), "vkCmdDispatch") != NULL, "message: %s", tbn_last_error());
    CHECK(never == NULL, "a failed tbn_gpu_create wrote its result");
    tbn_scratch_destroy(small);
    tbn_scratch_destroy(scratch);
    tbn_gpu_destroy(core);
    gpu_close(&gpu);
    fclose(out);
    printf("%d failures, %d validation messages\n", failures, validation_messages);
    return failures == 0 && validation_messages == 0 ? 0 : 1;
}
