/*
 * dem_simd.c — the media–media pair law four contacts at a time (AVX2),
 * and the choice between it and the scalar law of dem.c.
 *
 * The AVX2 path splits FORCES of a block in two. First (here) the rows of
 * the half list are scanned for entries in contact (centre distance below
 * 2r), and those are packed in list order into lanes of four: positions,
 * velocities, spins and the spring history (xi and its energy, adjacent in
 * struct pair) are gathered by masked loads and a 4 x 4 transpose, the
 * Hertz–Mindlin law with its tangential spring and EDEM type A rolling
 * friction is evaluated lane-wise (dem_contact.h gives the equations and
 * their references; the branches of the scalar law become blends), the
 * springs are written back and each contact's force, torques, dissipation
 * and energy go to a lane of a struct pair_res4. Then dem.c's loop walks the
 * rows as before and hands each contact to pair_apply, the bookkeeping the
 * scalar path runs too (events, the collision log, the sums into f and tq).
 *
 * Invariant: the two paths give the same result bit for bit. The lane law
 * performs the same IEEE operations as pair_law and contact_force, in the
 * same order (a + b + c is (a + b) + c in both; constant products such as
 * 4/3 E* are formed first in both; a blend keeps exactly the value the
 * branch would have kept), sqrt and division are correctly rounded in
 * both, and no fused multiply-add is allowed (the target is "avx2" without
 * "fma", and millsim_dem builds with -ffp-contract=off). pair_apply then
 * adds the contacts in the scalar path's order. So the choice of path
 * changes the speed only; tests/core/test_simd.c checks the identity on a
 * random charge per contact class, and the physics tests run on both paths.
 * A change of contact_force or pair_law is a change here.
 */
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dem_simd.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define DEM_HAVE_AVX2 1
#include <immintrin.h>
#endif

static int cpu_has_avx2(void)
{
#ifdef DEM_HAVE_AVX2
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
#else
    return 0;
#endif
}

int dem_simd_from_name(const char *name)
{
    if (strcmp(name, "auto") == 0)
        return DEM_SIMD_AUTO;
    if (strcmp(name, "scalar") == 0)
        return DEM_SIMD_SCALAR;
    if (strcmp(name, "avx2") == 0)
        return DEM_SIMD_AVX2;
    return -1;
}

int dem_simd_resolve(int requested, int *path, char *msg, size_t msglen)
{
    if (requested == DEM_SIMD_AUTO) {
        const char *env = getenv("MILLSIM_SIMD");
        int e = env && env[0] ? dem_simd_from_name(env) : DEM_SIMD_AUTO;
        if (e < 0) {
            snprintf(msg, msglen,
                     "MILLSIM_SIMD: unknown path '%.40s' (expected scalar, "
                     "avx2 or auto)",
                     env);
            return -1;
        }
        /* auto: AVX2 where the CPU has it (below). It took 5-16 % less
         * user CPU than scalar on every condition of a 12-condition
         * diagnosis and 1.13x on the Emax 5 mm bench case
         * (docs/validation.md, "The AVX2 step"), with the same result. */
        requested = e == DEM_SIMD_AUTO ? DEM_SIMD_AVX2 : e;
    }
    if (requested != DEM_SIMD_SCALAR && requested != DEM_SIMD_AVX2) {
        snprintf(msg, msglen,
                 "simd: unknown path %d (expected auto, scalar or avx2)",
                 requested);
        return -1;
    }
    *path = requested == DEM_SIMD_AVX2 && cpu_has_avx2() ? DEM_SIMD_AVX2
                                                         : DEM_SIMD_SCALAR;
    return 0;
}

int dem_simd_reserve(struct dem *d)
{
    if (!d->pres || d->npairs > d->cap_pres) {
        long cap = d->cap_pres ? d->cap_pres : 1024;
        while (cap < d->npairs)
            cap *= 2;
        /* Contents need not survive: every pass writes before it reads.
         * Four entries more than cap in the index arrays: the scan loads
         * and stores four at a time. */
        const size_t ni = (size_t)cap + 4;
        free(d->pres);
        free(d->pcand);
        free(d->prow);
        free(d->pend);
        free(d->pej);
        free(d->per);
        d->pres = malloc((size_t)(cap / 4 + d->threads + 1) * sizeof *d->pres);
        d->pcand = malloc(ni * sizeof *d->pcand);
        d->prow = malloc(ni * sizeof *d->prow);
        d->pend = malloc(ni * sizeof *d->pend);
        d->pej = malloc(ni * sizeof *d->pej);
        d->per = malloc(ni * sizeof *d->per);
        d->cap_pres =
            d->pres && d->pcand && d->prow && d->pend && d->pej && d->per ? cap
                                                                          : 0;
        if (!d->cap_pres)
            return -1;
    }
    for (int i = 0; i < d->n; i++)
        for (int e = d->nstart[i]; e < d->nstart[i + 1]; e++) {
            d->pej[e] = d->pairs[e].j;
            d->per[e] = i;
        }
    return 0;
}

#ifdef DEM_HAVE_AVX2

/* xi[3] and ut are loaded and stored as one row of four doubles. */
_Static_assert(offsetof(struct pair, ut) ==
                   offsetof(struct pair, xi) + 3 * sizeof(double),
               "struct pair: ut must follow xi");

#define AVX2 __attribute__((target("avx2")))
#define LANE static inline __attribute__((always_inline, target("avx2")))

typedef __m256d v4;

/* The byte shuffle (pshufb) that packs the int32 lanes set in a 4-bit
 * mask to the front, in lane order (0x80: a zero byte). */
static const unsigned char pack_lut[16][16] __attribute__((aligned(16))) = {
    {0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80, 0x80},
    {4, 5, 6, 7, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80, 0x80},
    {0, 1, 2, 3, 4, 5, 6, 7, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80, 0x80},
    {0, 1, 2, 3, 8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {4, 5, 6, 7, 8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80},
    {12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80, 0x80},
    {0, 1, 2, 3, 12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80},
    {4, 5, 6, 7, 12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80},
    {0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80},
    {8, 9, 10, 11, 12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80,
     0x80},
    {0, 1, 2, 3, 8, 9, 10, 11, 12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80},
    {4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15},
};

LANE v4 bc(double a)
{
    return _mm256_set1_pd(a);
}

/* m ? a : b, lane by lane (m from a comparison: all ones or zero). */
LANE v4 sel(v4 m, v4 a, v4 b)
{
    return _mm256_blendv_pd(b, a, m);
}

LANE v4 gt(v4 a, v4 b)
{
    return _mm256_cmp_pd(a, b, _CMP_GT_OQ);
}

/* a . b as vdot: (a0 b0 + a1 b1) + a2 b2. */
LANE v4 dot(const v4 a[3], const v4 b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* a x b as vcross. */
LANE void cross(const v4 a[3], const v4 b[3], v4 o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* Rows r[0..3] (one per lane) <-> columns (one per component). */
LANE void transpose(v4 r[4])
{
    v4 t0 = _mm256_unpacklo_pd(r[0], r[1]), t1 = _mm256_unpackhi_pd(r[0], r[1]);
    v4 t2 = _mm256_unpacklo_pd(r[2], r[3]), t3 = _mm256_unpackhi_pd(r[2], r[3]);
    r[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
    r[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
    r[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
    r[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
}

/* The 3-vectors a[3 m[l]] of the four lanes, as three columns (masked
 * loads: the last medium's vector ends the array). */
LANE void gather3(const double *a, const int m[4], v4 o[3])
{
    const __m256i k3 = _mm256_set_epi64x(0, -1, -1, -1);
    v4 r[4];
    for (int l = 0; l < 4; l++)
        r[l] = _mm256_maskload_pd(&a[3 * (size_t)m[l]], k3);
    transpose(r);
    o[0] = r[0];
    o[1] = r[1];
    o[2] = r[2];
}

/* Columns c[0..3] as four rows, each stored at dst[l] (lanes l < nl). */
LANE void scatter4(v4 c0, v4 c1, v4 c2, v4 c3, double *const dst[4], int nl)
{
    v4 r[4] = {c0, c1, c2, c3};
    transpose(r);
    for (int l = 0; l < nl; l++)
        _mm256_storeu_pd(dst[l], r[l]);
}

/* The constants of the law, broadcast once per pass; each product is
 * formed in double as contact_force forms it. */
struct law4 {
    v4 r, two_r, rstar, mstar, half, dt;
    v4 k_fel;              /* (4/3) E* */
    v4 k_sn;               /* 2 E* */
    v4 k_st;               /* 8 G* */
    v4 cdamp;              /* -2 sqrt(5/6) beta */
    v4 mu_s, mu_r, dt_inv; /* dt_inv: dt (1/I_i + 1/I_j) */
    v4 zero, c04, c05;
    int roll;
};

/*
 * The law of four contacts (lanes l < nl real; the others repeat lane 0,
 * their springs are not written back): entries e4, rows i4, partners j4;
 * the results to out (with `log`, the collision log's fields too). The same
 * operations in the same order as pair_law + contact_force (dem.c,
 * dem_contact.h), whose comments give the equations: Hertz F_el = 4/3 E*
 * sqrt(R*) d^(3/2), S_n = 2 E* sqrt(R* d), S_t = 8 G* sqrt(R* d), g = cdamp
 * sqrt(S m*), Coulomb's cap |F_t| <= mu_s F_n, rolling |tau| = mu_r F_n R_c.
 */
LANE void law_lanes(struct dem *d, const struct law4 *k, const int e4[4],
                    const int i4[4], const int j4[4], int nl, int log,
                    struct pair_res4 *out)
{
    v4 xi[3], xj[3], dx[3], n[3], arm[3];
    gather3(d->x, i4, xi);
    gather3(d->x, j4, xj);
    for (int c = 0; c < 3; c++)
        dx[c] = xj[c] - xi[c];
    v4 dist = _mm256_sqrt_pd(dot(dx, dx));
    for (int c = 0; c < 3; c++)
        n[c] = dx[c] / dist;
    v4 delta = k->two_r - dist;
    v4 rc = k->r - k->half * delta;
    for (int c = 0; c < 3; c++)
        arm[c] = rc * n[c];

    /* Relative velocity of the contact points, i minus j. */
    v4 a[3], b[3], ws[3], wes[3], a1[3], a2[3], vh[3], ve[3], wr[3];
    gather3(d->w, i4, a);
    gather3(d->w, j4, b);
    for (int c = 0; c < 3; c++)
        ws[c] = a[c] + b[c];
    v4 wei[3], wej[3];
    gather3(d->we, i4, wei);
    gather3(d->we, j4, wej);
    for (int c = 0; c < 3; c++)
        wes[c] = wei[c] + wej[c];
    cross(ws, arm, a1);
    cross(wes, arm, a2);
    gather3(d->v, i4, a);
    gather3(d->v, j4, b);
    for (int c = 0; c < 3; c++)
        vh[c] = a[c] - b[c] + a1[c];
    gather3(d->ve, i4, a);
    gather3(d->ve, j4, b);
    for (int c = 0; c < 3; c++) {
        ve[c] = a[c] - b[c] + a2[c];
        wr[c] = wei[c] - wej[c];
    }

    /* History: xi and ut of each entry, one row of four. */
    v4 hr[4];
    for (int l = 0; l < 4; l++)
        hr[l] = _mm256_loadu_pd(d->pairs[e4[l]].xi);
    transpose(hr);
    v4 s3[3] = {hr[0], hr[1], hr[2]};
    const v4 ut = hr[3];

    /* contact_force, lane-wise. */
    const v4 sq = _mm256_sqrt_pd(k->rstar * delta);
    const v4 sn = k->k_sn * sq;
    const v4 fel = k->k_fel * sq * delta;
    const v4 gn = k->cdamp * _mm256_sqrt_pd(sn * k->mstar);
    const v4 vn = dot(ve, n);
    const v4 fn = fel + gn * vn;

    v4 xn = dot(s3, n), l0 = dot(s3, s3);
    for (int c = 0; c < 3; c++)
        s3[c] = s3[c] - xn * n[c];
    v4 l1 = dot(s3, s3);
    v4 keep = _mm256_and_pd(gt(l1, k->zero), gt(l0, l1));
    v4 rs = _mm256_sqrt_pd(l0 / l1);
    for (int c = 0; c < 3; c++)
        s3[c] = sel(keep, s3[c] * rs, s3[c]);
    v4 vhn = dot(vh, n), vte[3];
    for (int c = 0; c < 3; c++) {
        s3[c] = s3[c] + (vh[c] - vhn * n[c]) * k->dt;
        vte[c] = ve[c] - vn * n[c];
    }
    const v4 st = k->k_st * sq;
    const v4 gt_ = k->cdamp * _mm256_sqrt_pd(st * k->mstar);
    v4 ft[3];
    for (int c = 0; c < 3; c++)
        ft[c] = -st * s3[c] - gt_ * vte[c];
    v4 cap = k->mu_s * sel(gt(fn, k->zero), fn, k->zero);
    v4 ft2 = dot(ft, ft);
    v4 slide = gt(ft2, cap * cap);
    v4 sc = sel(gt(ft2, k->zero), cap / _mm256_sqrt_pd(ft2), k->zero);
    for (int c = 0; c < 3; c++) {
        ft[c] = sel(slide, ft[c] * sc, ft[c]);
        s3[c] = sel(slide, -ft[c] / st, s3[c]);
    }
    v4 ut_new = k->c05 * st * dot(s3, s3);
    v4 diss = gn * vn * vn * k->dt - dot(ft, vte) * k->dt - (ut_new - ut);
    v4 f[3], troll[3] = {k->zero, k->zero, k->zero};
    for (int c = 0; c < 3; c++)
        f[c] = -fn * n[c] + ft[c];
    if (k->roll) {
        v4 wr2 = dot(wr, wr);
        v4 on = _mm256_and_pd(gt(wr2, k->zero), gt(fn, k->zero));
        v4 wm = _mm256_sqrt_pd(wr2);
        v4 tm = k->mu_r * fn * rc;
        v4 tmax = wm / k->dt_inv;
        tm = sel(gt(tm, tmax), tmax, tm);
        for (int c = 0; c < 3; c++)
            troll[c] = sel(on, -tm * wr[c] / wm, k->zero);
        diss = sel(on, diss + tm * wm * k->dt, diss);
    }
    v4 uel = k->c04 * fel * delta + ut_new;

    /* pair_law's torques: F_t recovered as f + fn n, tc = arm x F_t. */
    v4 ftt[3], tc[3], tp[3], tn[3];
    for (int c = 0; c < 3; c++)
        ftt[c] = f[c] + fn * n[c];
    cross(arm, ftt, tc);
    for (int c = 0; c < 3; c++) {
        tp[c] = tc[c] + troll[c];
        tn[c] = tc[c] - troll[c];
    }

    double *dst[4];
    for (int l = 0; l < 4; l++)
        dst[l] = d->pairs[e4[l]].xi;
    scatter4(s3[0], s3[1], s3[2], ut_new, dst, nl);
    for (int c = 0; c < 3; c++) {
        _mm256_storeu_pd(out->f[c], f[c]);
        _mm256_storeu_pd(out->tp[c], tp[c]);
        _mm256_storeu_pd(out->tm[c], tn[c]);
    }
    _mm256_storeu_pd(out->fn, fn);
    _mm256_storeu_pd(out->diss, diss);
    _mm256_storeu_pd(out->uel, uel);
    _mm256_storeu_pd(out->vn, vn);
    if (log)
        for (int c = 0; c < 3; c++) {
            _mm256_storeu_pd(out->n[c], n[c]);
            _mm256_storeu_pd(out->ve[c], ve[c]);
            _mm256_storeu_pd(out->arm[c], arm[c]);
        }
}

AVX2 long dem_pairs_avx2(struct dem *d, const struct pair_k *pk, int i0, int i1,
                         long off, struct pair_res4 *res, long *nended)
{
    const double dt = d->p.dt;
    const struct law4 k = {
        .r = bc(pk->r),
        .two_r = bc(pk->two_r),
        .rstar = bc(pk->rstar),
        .mstar = bc(pk->mstar),
        .half = bc(0.5),
        .dt = bc(dt),
        .k_fel = bc((4.0 / 3.0) * d->p.e_star),
        .k_sn = bc(2.0 * d->p.e_star),
        .k_st = bc(8.0 * d->p.g_star),
        .cdamp = bc(d->cdamp),
        .mu_s = bc(d->p.mu_s),
        .mu_r = bc(d->p.mu_r),
        .dt_inv = bc(dt * pk->inv2),
        .zero = bc(0.0),
        .c04 = bc(0.4),
        .c05 = bc(0.5),
        .roll = d->p.mu_r > 0.0,
    };
    const double tr2 = pk->two_r * pk->two_r;
    int *ce = &d->pcand[off], *cr = &d->prow[off], *pe = &d->pend[off];
    const int log = d->ev != NULL;
    long nc = 0, nx = 0;
    /* Contacts of the rows and the contacts that end, in list order: four
     * entries at a time over the block's entries (their rows and partners
     * from per and pej), the distance as the scalar loop's
     * (a a + b b) + c c, the lanes in contact and those that end packed to
     * the front (pack_lut) and appended; then the last entries one by one.
     * Every store of four stays inside the block's share of the arrays
     * (nc, nx <= e - off). */
    const double *x = d->x;
    /* no pairs (a lone medium): no entries, and no member of NULL taken */
    const int *act = d->pairs != NULL ? &d->pairs[0].active : NULL;
    const int ie = (int)(sizeof(struct pair) / sizeof(int));
    const long e1 = d->nstart[i1];
    const v4 tr2v = bc(tr2);
    const __m128i three = _mm_set1_epi32(3), step = _mm_set1_epi32(ie),
                  iota = _mm_setr_epi32(0, 1, 2, 3), zero = _mm_setzero_si128();
    long e = off; /* nstart[i0] */
    (void)i0;
    for (; e + 4 <= e1; e += 4) {
        const __m128i jv = _mm_loadu_si128((const __m128i *)&d->pej[e]);
        const __m128i iv = _mm_loadu_si128((const __m128i *)&d->per[e]);
        const __m128i j3 = _mm_mullo_epi32(jv, three),
                      i3 = _mm_mullo_epi32(iv, three);
        const v4 a =
            _mm256_i32gather_pd(x, j3, 8) - _mm256_i32gather_pd(x, i3, 8);
        const v4 b = _mm256_i32gather_pd(x + 1, j3, 8) -
                     _mm256_i32gather_pd(x + 1, i3, 8);
        const v4 c = _mm256_i32gather_pd(x + 2, j3, 8) -
                     _mm256_i32gather_pd(x + 2, i3, 8);
        const int in = _mm256_movemask_pd(
            _mm256_cmp_pd(a * a + b * b + c * c, tr2v, _CMP_LT_OQ));
        const __m128i ev = _mm_add_epi32(_mm_set1_epi32((int)e), iota);
        const __m128i sh = _mm_load_si128((const __m128i *)pack_lut[in]);
        _mm_storeu_si128((__m128i *)&ce[nc], _mm_shuffle_epi8(ev, sh));
        _mm_storeu_si128((__m128i *)&cr[nc], _mm_shuffle_epi8(iv, sh));
        nc += __builtin_popcount((unsigned)in);
        if (in == 0xF)
            continue;
        const __m128i av =
            _mm_i32gather_epi32(act, _mm_mullo_epi32(ev, step), 4);
        const int on =
            0xF ^ _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(av, zero)));
        const int end = on & ~in & 0xF;
        const __m128i shx = _mm_load_si128((const __m128i *)pack_lut[end]);
        _mm_storeu_si128((__m128i *)&pe[nx], _mm_shuffle_epi8(ev, shx));
        nx += __builtin_popcount((unsigned)end);
    }
    for (; e < e1; e++) {
        const int i = d->per[e];
        const double *xi = &x[3 * i], *xk = &x[3 * d->pej[e]];
        double a = xk[0] - xi[0], b = xk[1] - xi[1], c = xk[2] - xi[2];
        const int in = a * a + b * b + c * c < tr2;
        ce[nc] = (int)e;
        cr[nc] = i;
        pe[nx] = (int)e;
        nc += in;
        nx += !in & (d->pairs[e].active != 0);
    }
    *nended = nx;
    for (long c = 0; c < nc; c += 4) {
        int nl = nc - c < 4 ? (int)(nc - c) : 4;
        int e4[4], i4[4], j4[4];
        for (int l = 0; l < 4; l++) {
            long s = c + (l < nl ? l : 0);
            e4[l] = ce[s];
            i4[l] = cr[s];
            j4[l] = d->pairs[ce[s]].j;
        }
        law_lanes(d, &k, e4, i4, j4, nl, log, &res[c / 4]);
    }
    return nc;
}

#else /* no AVX2 in this build: dem_simd_resolve never picks it */

long dem_pairs_avx2(struct dem *d, const struct pair_k *pk, int i0, int i1,
                    long off, struct pair_res4 *res, long *nended)
{
    *nended = 0;
    (void)d;
    (void)pk;
    (void)i0;
    (void)i1;
    (void)off;
    (void)res;
    abort();
}

#endif
