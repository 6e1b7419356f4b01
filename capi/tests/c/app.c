/* A program as an engine's build makes one from the installed package alone (include/tbn.h and
 * the library, found through CMake or pkg-config): checks the version, that TBN_SINGLE_THREAD
 * starts no thread, and that the default pool gives the same bits. Exit 0 when all holds. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tbn.h"

#define N 160 /* quads per side: 51,200 triangles, enough for tbn to use its worker threads */

/* This process's thread count, from /proc/self/status (-1 where there is none). */
static int threads(void) {
    FILE *status = fopen("/proc/self/status", "r");
    char line[256];
    int count = -1;
    while (status && fgets(line, sizeof line, status))
        if (sscanf(line, "Threads: %d", &count) == 1) break;
    if (status) fclose(status);
    return count;
}

int main(void) {
    char expected[64];
    snprintf(expected, sizeof expected, "%d.%d.%d", TBN_VERSION_MAJOR, TBN_VERSION_MINOR,
             TBN_VERSION_PATCH);
    if (strcmp(tbn_version(), expected) != 0) {
        fprintf(stderr, "tbn_version() is %s, the header says %s\n", tbn_version(), expected);
        return 1;
    }
    size_t v = (N + 1) * (N + 1), n = 6 * N * N;
    float *vertices = malloc(sizeof(float) * 8 * v); /* position, normal, uv */
    uint32_t *indices = malloc(sizeof(uint32_t) * n);
    float *single = malloc(sizeof(float) * 4 * n), *pooled = malloc(sizeof(float) * 4 * n);
    for (size_t y = 0, k = 0; y <= N; y++)
        for (size_t x = 0; x <= N; x++, k++) {
            float u = (float)x / N, w = (float)y / N;
            float *p = vertices + 8 * k;
            p[0] = u, p[1] = w, p[2] = 0.1f * sinf(7.0f * u) * cosf(5.0f * w);
            p[3] = 0, p[4] = 0, p[5] = 1;
            p[6] = x < N / 2 ? u : 1.0f - u, p[7] = w; /* mirrored halves: a seam to split */
        }
    for (size_t y = 0, c = 0; y < N; y++)
        for (size_t x = 0; x < N; x++) {
            uint32_t a = (uint32_t)(y * (N + 1) + x), b = a + 1, d = a + N + 1, e = d + 1;
            uint32_t quad[6] = {a, b, e, a, e, d};
            memcpy(indices + c, quad, sizeof quad);
            c += 6;
        }
    int before = threads();
    tbn_status status = tbn_generate_tangents(single, indices, n, vertices, v, 32, vertices + 3, 32,
                                              vertices + 6, 32,
                                              TBN_ALGORITHM_MIKKTSPACE | TBN_SINGLE_THREAD);
    int after_single = threads();
    if (status != TBN_OK || after_single != before) {
        fprintf(stderr, "TBN_SINGLE_THREAD: status %d (%s), threads %d -> %d\n", status,
                tbn_last_error(), before, after_single);
        return 1;
    }
    status = tbn_generate_tangents(pooled, indices, n, vertices, v, 32, vertices + 3, 32,
                                   vertices + 6, 32, TBN_ALGORITHM_MIKKTSPACE);
    int after_pool = threads();
    if (status != TBN_OK || memcmp(single, pooled, sizeof(float) * 4 * n) != 0) {
        fprintf(stderr, "the pool: status %d, or results that differ from one thread's\n", status);
        return 1;
    }
    if (before > 0 && after_pool <= before) {
        fprintf(stderr, "the default pool started no thread (%d -> %d)\n", before, after_pool);
        return 1;
    }
    for (size_t c = 0; c < n; c++) {
        const float *t = single + 4 * c;
        float length = sqrtf(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
        if (fabsf(length - 1.0f) > 1e-5f || (t[3] != 1.0f && t[3] != -1.0f)) {
            fprintf(stderr, "corner %zu: %g %g %g %g\n", c, t[0], t[1], t[2], t[3]);
            return 1;
        }
    }
    printf("tbn %s: %zu corners, threads %d -> %d (single) -> %d (pool)\n", tbn_version(), n,
           before, after_single, after_pool);
    free(vertices);
    free(indices);
    free(single);
    free(pooled);
    return 0;
}
