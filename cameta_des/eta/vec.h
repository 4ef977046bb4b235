/* What the ETA model's C kernels share (gru.c, heat.c): eight-float vectors and a
 * vectorizable exp. */

#ifndef CAMETA_VEC_H
#define CAMETA_VEC_H

#include <stdint.h>
#include <string.h>

#if defined(__GNUC__) && defined(__x86_64__) && defined(__linux__) && !defined(__clang__)
#define CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define CLONES
#endif

typedef float v8 __attribute__((vector_size(32)));

static inline __attribute__((always_inline)) v8 load8(const float *p) {
    v8 v;
    memcpy(&v, p, sizeof v);
    return v;
}

static inline __attribute__((always_inline)) void store8(float *p, v8 v) {
    memcpy(p, &v, sizeof v);
}

/* exp(x) for every x of a row: Cephes' expf polynomial (about one ulp), without calls or
 * branches, so that the loop vectorizes. Below -87.3 it is 0, above 88.3 exp(88.3). */
static inline __attribute__((always_inline)) void exp_row(float *x, int n) {
    for (int j = 0; j < n; j++) {
        float v = x[j];
        v = v > 88.3f ? 88.3f : v;
        v = v < -87.3f ? -87.3f : v;
        float k = (v * 1.44269504088896341f + 12582912.0f) - 12582912.0f; /* round(v/ln 2) */
        float r = v - k * 0.693359375f;
        r = r - k * -2.12194440e-4f;
        float p = 1.9875691500e-4f;
        p = p * r + 1.3981999507e-3f;
        p = p * r + 8.3334519073e-3f;
        p = p * r + 4.1665795894e-2f;
        p = p * r + 1.6666665459e-1f;
        p = p * r + 5.0000001201e-1f;
        p = p * r * r + r + 1.0f;
        int32_t bits = ((int32_t)k + 127) << 23;
        float scale;
        memcpy(&scale, &bits, sizeof scale);
        x[j] = p * scale;
    }
}

#endif
