/*
 * dem_stream.c — the streaming loops of a step over a block's contiguous
 * media (the DRIFT and KICK stages of dem.c): half kicks and drift of the
 * velocity Verlet integrator (Swope et al., J. Chem. Phys. 76, 637 (1982),
 * dem.c's file-top comment), the jar-frame positions and the skin check.
 *
 * Each loop exists twice, from one inline body: compiled for the build's
 * baseline (SSE2 on x86-64) and for AVX2, chosen per engine with the pair
 * law's path (dem_simd.h: the AVX2 engine runs all of its AVX2 code, the
 * scalar engine none, so the scalar path runs on any CPU).
 *
 * Invariant: both copies give the same result bit for bit. Every element
 * is computed by the same IEEE operations in the same order (each element
 * on its own, no sum across elements), there is no fused multiply-add (the
 * target is "avx2" without "fma", and millsim_dem builds with
 * -ffp-contract=off), so a lane of a wider register rounds exactly as the
 * narrower one did.
 */
#include <stddef.h>

#include "dem_stream.h"
#include "dem_simd.h"
#include "vec.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define STREAM_AVX2 1
#define AVX2        __attribute__((target("avx2")))
#include <immintrin.h>
#endif

#define BODY static inline __attribute__((always_inline))

/* Elements a..b-1: v += F dt/2m (half kick), x += v dt (drift), and the
 * full-step estimate v_e = v + F dt/2m; the same for w with tau dt/2I.
 * Then F and tau are zeroed, ready for the force stage that follows (the
 * forces of the step are read only here; dem_forces() is read between
 * dem_step calls, after the second half kick).
 * (restrict: distinct allocations; saying so lets the loop vectorise.) */
BODY void kick_drift_body(size_t a, size_t b, double hm, double hi, double dt,
                          double *restrict v, double *restrict w,
                          double *restrict x, double *restrict ve,
                          double *restrict we, double *restrict f,
                          double *restrict tq)
{
    for (size_t k = a; k < b; k++) {
        v[k] += f[k] * hm;
        w[k] += tq[k] * hi;
        x[k] += v[k] * dt;
        ve[k] = v[k] + f[k] * hm;
        we[k] = w[k] + tq[k] * hi;
        f[k] = 0.0;
        tq[k] = 0.0;
    }
}

/* Elements a..b-1: the second half kick v += F dt/2m, w += tau dt/2I. */
BODY void kick_body(size_t a, size_t b, double hm, double hi,
                    double *restrict v, double *restrict w,
                    const double *restrict f, const double *restrict tq)
{
    for (size_t k = a; k < b; k++) {
        v[k] += f[k] * hm;
        w[k] += tq[k] * hi;
    }
}

/* Media i0..i1-1: xj = Q^T (x - c); 1 if one of them is farther than
 * sqrt(lim) from xb (NaN counts as farther). */
BODY int jar_frame_body(int i0, int i1, const struct ms_pose *pose, double lim,
                        const double *restrict x, double *restrict xj,
                        const double *restrict xb)
{
    const double *q = pose->rot, *c = pose->c;
    int need = 0;
    for (int i = i0; i < i1; i++) {
        const double *p = &x[3 * i];
        double *o = &xj[3 * i];
        const double *b = &xb[3 * i];
        /* as vrot_t of (x - c), the order of its sums kept */
        double p0 = p[0] - c[0], p1 = p[1] - c[1], p2 = p[2] - c[2];
        double o0 = q[0] * p0 + q[3] * p1 + q[6] * p2;
        double o1 = q[1] * p0 + q[4] * p1 + q[7] * p2;
        double o2 = q[2] * p0 + q[5] * p1 + q[8] * p2;
        o[0] = o0;
        o[1] = o1;
        o[2] = o2;
        double da = o0 - b[0], db = o1 - b[1], dc = o2 - b[2];
        need |= !(da * da + db * db + dc * dc <= lim);
    }
    return need;
}

#ifdef STREAM_AVX2
AVX2 static void kick_drift_avx2(size_t a, size_t b, double hm, double hi,
                                 double dt, double *restrict v,
                                 double *restrict w, double *restrict x,
                                 double *restrict ve, double *restrict we,
                                 double *restrict f, double *restrict tq)
{
    kick_drift_body(a, b, hm, hi, dt, v, w, x, ve, we, f, tq);
}

AVX2 static void kick_avx2(size_t a, size_t b, double hm, double hi,
                           double *restrict v, double *restrict w,
                           const double *restrict f, const double *restrict tq)
{
    kick_body(a, b, hm, hi, v, w, f, tq);
}

/* Four media's 3-vectors, 12 doubles from p (r0 = x0 y0 z0 x1, r1 = y1 z1
 * x2 y2, r2 = z2 x3 y3 z3), as the columns X, Y, Z (one medium per lane). */
#define LANE static inline __attribute__((always_inline, target("avx2")))
LANE void aos_to_soa(const double *p, __m256d o[3])
{
    const __m256d r0 = _mm256_loadu_pd(p), r1 = _mm256_loadu_pd(p + 4),
                  r2 = _mm256_loadu_pd(p + 8);
    const __m256d a = _mm256_blend_pd(r0, r2, 0xC);         /* x0 y0 y3 z3 */
    const __m256d b = _mm256_permute2f128_pd(r0, r2, 0x21); /* z0 x1 z2 x3 */
    /* r1 = y1 z1 x2 y2 */
    o[0] = _mm256_shuffle_pd(_mm256_blend_pd(a, r1, 0x4), b, 0xA);
    o[1] = _mm256_shuffle_pd(_mm256_blend_pd(a, r1, 0x8),
                             _mm256_blend_pd(r1, a, 0x4), 0x5);
    o[2] = _mm256_shuffle_pd(b, _mm256_blend_pd(r1, a, 0x8), 0xA);
}

/* The inverse: columns X, Y, Z back to 12 doubles at p. */
LANE void soa_to_aos(const __m256d v[3], double *p)
{
    const __m256d a = _mm256_shuffle_pd(_mm256_blend_pd(v[0], v[1], 0x8),
                                        _mm256_blend_pd(v[1], v[2], 0x8), 0xC);
    const __m256d b = _mm256_shuffle_pd(v[2], v[0], 0xA);
    const __m256d c = _mm256_shuffle_pd(_mm256_blend_pd(v[1], v[0], 0x4),
                                        _mm256_blend_pd(v[2], v[1], 0x4), 0x3);
    _mm256_storeu_pd(p, _mm256_permute2f128_pd(a, b, 0x20));
    _mm256_storeu_pd(p + 4, c);
    _mm256_storeu_pd(p + 8, _mm256_permute2f128_pd(b, a, 0x31));
}

/* jar_frame_body four media at a time (lane l: medium i + l), the same
 * operations lane-wise; the last (i1 - i0) % 4 media by the body. */
AVX2 static int jar_frame_avx2(int i0, int i1, const struct ms_pose *pose,
                               double lim, const double *restrict x,
                               double *restrict xj, const double *restrict xb)
{
    const double *q = pose->rot, *c = pose->c;
    __m256d qk[9], ck[3];
    for (int k = 0; k < 9; k++)
        qk[k] = _mm256_set1_pd(q[k]);
    for (int k = 0; k < 3; k++)
        ck[k] = _mm256_set1_pd(c[k]);
    const __m256d lim4 = _mm256_set1_pd(lim);
    __m256d far = _mm256_setzero_pd();
    int i = i0;
    for (; i + 4 <= i1; i += 4) {
        __m256d p[3], o[3], b[3];
        aos_to_soa(&x[3 * i], p);
        for (int k = 0; k < 3; k++)
            p[k] = p[k] - ck[k];
        for (int k = 0; k < 3; k++)
            o[k] = qk[k] * p[0] + qk[3 + k] * p[1] + qk[6 + k] * p[2];
        soa_to_aos(o, &xj[3 * i]);
        aos_to_soa(&xb[3 * i], b);
        for (int k = 0; k < 3; k++)
            b[k] = o[k] - b[k];
        const __m256d d2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
        far = _mm256_or_pd(far, _mm256_cmp_pd(d2, lim4, _CMP_NLE_UQ));
    }
    int need = _mm256_movemask_pd(far) != 0;
    return jar_frame_body(i, i1, pose, lim, x, xj, xb) | need;
}
#endif

static void kick_drift_base(size_t a, size_t b, double hm, double hi, double dt,
                            double *restrict v, double *restrict w,
                            double *restrict x, double *restrict ve,
                            double *restrict we, double *restrict f,
                            double *restrict tq)
{
    kick_drift_body(a, b, hm, hi, dt, v, w, x, ve, we, f, tq);
}

static void kick_base(size_t a, size_t b, double hm, double hi,
                      double *restrict v, double *restrict w,
                      const double *restrict f, const double *restrict tq)
{
    kick_body(a, b, hm, hi, v, w, f, tq);
}

static int jar_frame_base(int i0, int i1, const struct ms_pose *pose,
                          double lim, const double *restrict x,
                          double *restrict xj, const double *restrict xb)
{
    return jar_frame_body(i0, i1, pose, lim, x, xj, xb);
}

static int use_avx2(const struct dem *d)
{
#ifdef STREAM_AVX2
    return d->simd == DEM_SIMD_AVX2;
#else
    (void)d;
    return 0;
#endif
}

void dem_stream_kick_drift(struct dem *d, int i0, int i1)
{
    const double dt = d->p.dt, h = 0.5 * dt;
    const double hm = h / d->m, hi = h / d->inertia;
    const size_t a = 3 * (size_t)i0, b = 3 * (size_t)i1;
#ifdef STREAM_AVX2
    if (use_avx2(d)) {
        kick_drift_avx2(a, b, hm, hi, dt, d->v, d->w, d->x, d->ve, d->we, d->f,
                        d->tq);
        return;
    }
#endif
    kick_drift_base(a, b, hm, hi, dt, d->v, d->w, d->x, d->ve, d->we, d->f,
                    d->tq);
}

void dem_stream_kick(struct dem *d, int i0, int i1)
{
    const double h = 0.5 * d->p.dt;
    const double hm = h / d->m, hi = h / d->inertia;
    const size_t a = 3 * (size_t)i0, b = 3 * (size_t)i1;
#ifdef STREAM_AVX2
    if (use_avx2(d)) {
        kick_avx2(a, b, hm, hi, d->v, d->w, d->f, d->tq);
        return;
    }
#endif
    kick_base(a, b, hm, hi, d->v, d->w, d->f, d->tq);
}

int dem_stream_jar_frame(struct dem *d, int i0, int i1,
                         const struct ms_pose *pose)
{
    const double lim = 0.25 * d->skin * d->skin; /* (skin/2)^2 */
    int need = d->pairs == NULL;
#ifdef STREAM_AVX2
    if (use_avx2(d))
        return jar_frame_avx2(i0, i1, pose, lim, d->x, d->xj, d->xb) | need;
#endif
    return jar_frame_base(i0, i1, pose, lim, d->x, d->xj, d->xb) | need;
}
