/*
 * gap_next.c — what to measure next (gap_int.h: gap_separation,
 * gap_next_search; gap.h: next_experiments).
 *
 * QUESTIONS. The diagnosis leaves two kinds open:
 *   identify  an effect that is not identifiable with the set's
 *             observables (lambda < GAP_LAMBDA_MIN): A = the effect at its
 *             nominal strength, B = the null model; settled at lambda 16;
 *   leading   a significant gap whose two best hypotheses are not told
 *             apart: the cause (the compound cause) and the best other
 *             identifiable candidate (the null model included) lie within
 *             GAP_CAUSE_DCHI2 in held-out chi^2, or no effect is named and
 *             the best effect stands against the null model; both ways
 *             (A = either one at its fitted parameters, B = the other free),
 *             settled at 9, the smaller way counting.
 *
 * SEPARATION. S(A, B) is the noncentrality of the chi^2 test between the
 * two: B is fitted to noise-free pseudo-data made by A, with the
 * measurements' own relative uncertainties, and its chi^2 at the minimum
 * is what B would miss by on average beyond the noise (Cox and Hinkley,
 * Theoretical Statistics, §9.3: the expected likelihood-ratio statistic
 * is its noncentrality plus the degrees of freedom). When A re-runs the
 * DEM (friction, restitution) and B does not, the re-run signature's own
 * noise would give part of that chi^2 by itself; its expected share, the
 * variance of the re-run points and the baseline over the measurement's
 * variance times the smoothing leverage, is subtracted (lambda of
 * gap_diagnose.c is S for a single effect against the null model).
 *
 * ADDING MEASUREMENTS. For a candidate set M the separation is
 * S(M) = S_0 + dS(M): B's fit to the set at p_B, linearised in its
 * parameters u (on the unit box), takes the new measurements' standardised
 * residuals z_M and Jacobians G_M; the least-squares minimum of the
 * linearised problem grows by
 *
 *     dS(M) = z^T z - (G^T z)^T (I_0 + G^T G)^-1 (G^T z)
 *
 * (the update of a linear least-squares fit by new observations, Björck,
 * Numerical Methods for Least Squares Problems, §3.2: the normal equations
 * gain G^T G and G^T z), I_0 = J^T J the information the set already gives
 * about B's parameters; the sums over M are additive, so every subset
 * costs one small solve. The re-run noise share of the new measurements is
 * subtracted as above.
 *
 * THE MATERIAL. With the set's material fitted and A or B acting on size
 * data, B refits the material as well (gap_next_mat.c): its two log
 * parameters join u, the set's own gradient b_0 in them enters the update
 * as dS = z^T z - (b_0 + G^T z)^T (I_0 + G^T G)^-1 (b_0 + G^T z)
 * + b_0^T I_0^-1 b_0, so a size candidate counts only what the material
 * cannot absorb. Size rows carry no re-run noise share (the re-runs bring
 * no spectra).
 *
 * ROBUSTNESS. The diagnosis judges on held-out data: an effect whose only
 * evidence is one measurement cannot predict it when it is held out. A
 * question counts as settled by M only as far as it stays settled when
 * any one speed group or any one media-size group of M is left out, the
 * diagnosis' own folds: V(M) = min_g S(M \ M_g) (each measurement alone
 * when the set varies neither; S(M) when the set gives its holdout).
 *
 * WEIGHTS. A question matters as far as its hypotheses could explain the
 * observed gap. The held-out chi^2 of a hypothesis h is -2 ln of its
 * cross-validated predictive density up to a constant all hypotheses
 * share (Gaussian residuals with the stated sigma), so exp(-chi2_h / 2)
 * is its pseudo-likelihood (Geisser and Eddy, JASA 74 (1979) 153). Against
 * the raw DEM R (nothing to explain), at even prior odds,
 *
 *     P(h | h or R) = 1 / (1 + exp(-D_h / 2)),  D_h = chi2_R - chi2_h,
 *
 * and the weight of question q is the probability that its better
 * hypothesis explains part of the gap:
 *
 *     w_q = P = 1 / (1 + exp(-D_q / 2)),  D_q = max over A, B of D_h
 *
 * (identify: D of the effect's fit; leading: of the better of the two;
 * the null model's own D does not count for an identify question). An
 * effect that acts on no observable of the set fits as R does: D = 0,
 * w = 1/2, its prior: unknown, not irrelevant. Lindley's (Ann. Math.
 * Statist. 27 (1956) 986) information of a decisive answer would rank it
 * first instead: its two hypotheses are equally likely, the entropy of
 * their weights 1 bit. The search maximises an expected utility
 * (Chaloner and Verdinelli, Statist. Sci. 10 (1995) 273, §2) whose utility
 * of settling q is w_q: settling a question is worth the chance that its
 * answer is part of the explanation. Not 2P - 1 (the evidence beyond even
 * odds): that gives an unseen effect's question utility 0, so with the
 * weighted sums leading it is served only once no weighted question can
 * gain at all, which in gap_loop.py put every heat reading of round 1
 * where friction's question wanted them (one condition) and left
 * calorimetry, an effect on exactly those readings, nothing it could be
 * judged by on held-out conditions (docs/gap.md#next-experiments).
 *
 * SEARCH. Greedy over the candidates (gap_next_cand.c) up to the budget,
 * at most next_new_conditions of them at conditions without runs: each
 * step takes the candidate that most raises sum_q w_q min(V_q, T_q) / T_q
 * (settled questions count no more), ties broken by the same sum of S
 * without robustness, then by the two sums unweighted, then by the fewer
 * new conditions, then by sum_q S_q / T_q (the greedy rule of submodular
 * coverage, Nemhauser, Wolsey and Fisher, Math. Prog. 14 (1978) 265). It
 * stops early when every question is settled or no candidate adds
 * anything. Each item names the question it helps most.
 *
 * Invariants: reads the work record after the compound cause is known and
 * before the candidates are sorted (rep.cand[e] is effect e); the truth of
 * a virtual-lab set never enters; deterministic.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "stats.h"

#define ROWS_MAX (2 * GAP_SERIES_MAX + 2)
#define NP       GAP_COMBO_PARAMS
#define NK       (NP + GAP_MAT_NP) /* B's columns and the material's */

/* ------------------------------------------------------ separation */

/* The contact parameter a combination re-runs, GAP_RUN_BASE for none. */
static enum gap_run_kind rerun_of(const struct gap_combo *k)
{
    for (int j = 0; j < k->n; j++) {
        enum gap_run_kind r = gap_effect_get(k->e[j])->rerun;
        if (r != GAP_RUN_BASE)
            return r;
    }
    return GAP_RUN_BASE;
}

/* The expected chi^2 a re-run signature's own noise gives one measurement
 * of standardised scale sigma_log at condition cd (file top). */
static double rerun_noise(const struct gap_cond *cd, enum gap_run_kind kind,
                          int cf, double sigma_log)
{
    const struct gap_axis *ax = gap_cond_axis(cd, kind);
    double se = cf ? cd->cf_se_rel : cd->p_se_rel;
    double bval = kind == GAP_RUN_FRICTION ? cd->base_mu : cd->base_e;
    double rr = 0.0;
    int nrr = 0;

    for (int j = 0; j < ax->n; j++)
        if (ax->x[j] != bval) {
            double sj = cf ? ax->scf[j] : ax->sp[j];
            rr += sj * sj;
            nrr++;
        }
    if (nrr > 0)
        rr /= nrr;
    return ax->lev[cf] * (rr + se * se) / (sigma_log * sigma_log);
}

/* Noise share counted when A re-runs a contact parameter B does not. */
static enum gap_run_kind noise_kind(const struct gap_combo *a,
                                    const struct gap_combo *b)
{
    enum gap_run_kind ka = rerun_of(a);
    return ka != GAP_RUN_BASE && rerun_of(b) != ka ? ka : GAP_RUN_BASE;
}

/* Measurement *m made noise-free by state s at condition cd: the value
 * (keeping the relative sigma) or the series. */
static void pseudo_one(const struct gap_set *set, struct gap_measurement *m,
                       const struct gap_cond *cd, const struct gap_state *s,
                       double *pred)
{
    struct gap_dem d;
    double v;

    if (gap_observable_is_size(m->observable)) {
        gap_size_pseudo(set, cd, s, m);
        return;
    }
    gap_cond_dem(cd, s, &d);
    gap_predict(m, &d, s, &v, pred, NULL);
    if (m->observable == GAP_OBS_TEMPERATURE) {
        memcpy(m->temperature_c, pred, m->n_points * sizeof *pred);
    } else {
        m->sigma *= v / m->value;
        m->value = v;
    }
}

double gap_separation(const struct gap_ctx *c, const struct gap_cond *conds,
                      size_t nc, const struct gap_combo *a, const double *pa,
                      const struct gap_combo *b, struct gap_cfit *bfit)
{
    const struct gap_set *set = c->set;
    enum gap_run_kind kind = noise_kind(a, b);
    struct gap_set pseudo = *set;
    struct gap_state s, neutral;
    struct gap_cbounds cb;
    struct gap_cfit fit;
    double noise = 0.0, pred[GAP_SERIES_MAX];
    unsigned char *all = malloc(set->n);

    pseudo.m = malloc(set->n * sizeof *pseudo.m);
    if (pseudo.m == NULL || all == NULL) {
        free(pseudo.m);
        free(all);
        return NAN;
    }
    memcpy(pseudo.m, set->m, set->n * sizeof *pseudo.m);
    memset(all, 1, set->n);
    gap_combo_state(a, pa, &s);
    gap_state_neutral(&neutral);
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_cond *cd = &conds[c->mc[i]];
        pseudo_one(set, &pseudo.m[i], cd, &s, pred);
        /* the re-runs bring no spectra: no noise share on size rows */
        if (kind != GAP_RUN_BASE &&
            !gap_observable_is_size(set->m[i].observable)) {
            struct gap_mres r;
            gap_meas_resid(c, i, &neutral, c->z, &r);
            noise += rerun_noise(cd, kind,
                                 set->m[i].observable == GAP_OBS_COLLISION_FREQ,
                                 r.sigma_log);
        }
    }
    struct gap_ctx cp = *c;
    cp.set = &pseudo;
    gap_combo_bounds(&pseudo, conds, nc, b, &cb);
    gap_combo_fit(&cp, b, &cb, all, NULL, &fit);
    if (bfit)
        *bfit = fit;
    free(pseudo.m);
    free(all);
    return fit.chi2 - noise;
}

/* -------------------------------------------------- one direction */

/* B fitted to A's pseudo-data on the set, linearised for the candidates
 * (file top). */
struct dir {
    int k;         /* columns: B's parameters, then km of the material */
    int km;        /* GAP_MAT_NP when the material is refitted, else 0 */
    double s0;     /* exact separation over the set */
    double b0[NK]; /* the set's G^T z (the material's columns only) */
    double info[NK * NK];
    double *a, *b, *h, *noise; /* per candidate: z^T z, G^T z, G^T G */
};

static void dir_free(struct dir *d)
{
    free(d->a);
    free(d->b);
    free(d->h);
    free(d->noise);
}

/* Accumulate the rows of measurement i of *cx at p into (a, b, h): B's
 * columns, then km of the material (gap_next_mat.c; ps is cx's set). */
static void rows_into(const struct gap_ctx *cx, struct gap_set *ps,
                      const struct gap_combo *k, const struct gap_cbounds *cb,
                      const double *p, int km, size_t i, double *a, double *b,
                      double *h)
{
    double z[ROWS_MAX], g[ROWS_MAX * NP], gm[ROWS_MAX * GAP_MAT_NP];
    double row[NK];
    size_t m = gap_combo_rows(cx, k, cb, p, i, z, g);
    int n = cb->n, kk = n + km;

    if (km) {
        struct gap_state s;
        gap_combo_state(k, p, &s);
        gap_mat_cols(cx, ps, &s, i, m, gm);
    }
    for (size_t q = 0; q < m; q++) {
        for (int r = 0; r < n; r++)
            row[r] = g[q * (size_t)n + (size_t)r];
        for (int r = 0; r < km; r++)
            row[n + r] = gm[q * GAP_MAT_NP + (size_t)r];
        if (a)
            *a += z[q] * z[q];
        for (int r = 0; r < kk; r++) {
            if (b)
                b[r] += row[r] * z[q];
            for (int s = 0; s < kk; s++)
                h[r * kk + s] += row[r] * row[s];
        }
    }
}

static ms_err dir_make(const struct gap_work *w, const struct gap_xprob *x,
                       const struct gap_combo *A, const double *pa,
                       const struct gap_combo *B, struct dir *d)
{
    size_t nt = x->set.n, ns = x->n_set, ncand = x->n_cand;
    enum gap_run_kind kind = noise_kind(A, B);
    struct gap_set ps = x->set;
    struct gap_state s, neutral;
    struct gap_cbounds cb;
    struct gap_cfit fit;
    unsigned char *mask = calloc(nt, 1);
    ms_err err = MS_ENOMEM;

    memset(d, 0, sizeof *d);
    ps.m = malloc(nt * sizeof *ps.m);
    d->a = calloc(ncand + 1, sizeof *d->a);
    d->b = calloc((ncand + 1) * NK, sizeof *d->b);
    d->h = calloc((ncand + 1) * NK * NK, sizeof *d->h);
    d->noise = calloc(ncand + 1, sizeof *d->noise);
    if (!ps.m || !mask || !d->a || !d->b || !d->h || !d->noise)
        goto out;
    memcpy(ps.m, x->set.m, nt * sizeof *ps.m);
    gap_combo_state(A, pa, &s);
    gap_state_neutral(&neutral);
    for (size_t i = 0; i < nt; i++) {
        struct gap_measurement *m = &ps.m[i];
        if (i >= ns && m->observable != GAP_OBS_TEMPERATURE) {
            m->value = 1.0; /* scaled to A's value below */
            m->sigma = 1.0;
        }
        pseudo_one(&ps, m, &x->conds[x->mc[i]], &s, w->c.pred);
        if (i >= ns) {
            const struct gap_xcand *xc = &x->cand[i - ns];
            if (m->observable == GAP_OBS_TEMPERATURE)
                m->sigma_c = xc->sigma_rel;
            else if (m->observable == GAP_OBS_PSD)
                for (size_t k = 0; k < m->n_sizes; k++)
                    m->sigma_passing[k] =
                        fmax(xc->sigma_rel * m->passing[k], xc->sigma_abs);
            else
                m->sigma = hypot(xc->sigma_rel * m->value, xc->sigma_abs);
        }
    }
    struct gap_ctx cx = {.set = &ps,
                         .conds = x->conds,
                         .mc = x->mc,
                         .pred = w->c.pred,
                         .z = w->c.z,
                         /* each candidate whitened with the set alone */
                         .wcut = ns};
    gap_combo_bounds(w->set, w->conds, x->nc_plan, B, &cb);
    memset(mask, 1, ns);
    gap_combo_fit(&cx, B, &cb, mask, NULL, &fit);
    d->km = gap_mat_active(w, A, B) ? GAP_MAT_NP : 0;
    for (int round = 0; d->km && round < 2; round++) {
        /* B refits the material as well (gap_next_mat.c), alternately */
        struct gap_state sb;
        double p0[NP];
        memcpy(p0, fit.p, sizeof p0);
        gap_combo_state(B, fit.p, &sb);
        gap_mat_refit(&cx, &ps, &sb, ns);
        gap_combo_fit(&cx, B, &cb, mask, p0, &fit);
    }
    d->k = cb.n + d->km;
    d->s0 = fit.chi2;
    for (size_t i = 0; i < nt; i++) {
        double nz = 0.0;
        if (kind != GAP_RUN_BASE &&
            !gap_observable_is_size(ps.m[i].observable)) {
            struct gap_mres r;
            const struct gap_ctx *c0 = i < ns ? &w->c : &cx;
            gap_meas_resid(c0, i, &neutral, w->c.z, &r);
            nz = rerun_noise(&x->conds[x->mc[i]], kind,
                             ps.m[i].observable == GAP_OBS_COLLISION_FREQ,
                             r.sigma_log);
        }
        if (i < ns) {
            double b0[NK] = {0.0};
            d->s0 -= nz;
            rows_into(&cx, &ps, B, &cb, fit.p, d->km, i, NULL, b0, d->info);
            for (int r = cb.n; r < d->k; r++)
                d->b0[r] += b0[r];
            continue;
        }
        size_t j = i - ns;
        d->noise[j] = nz;
        rows_into(&cx, &ps, B, &cb, fit.p, d->km, i, &d->a[j], &d->b[j * NK],
                  &d->h[j * NK * NK]);
    }
    err = MS_OK;
out:
    free(ps.m);
    free(mask);
    return err;
}

/* b^T m^-1 b of the k x k information m (regularised: an undetermined
 * parameter adds nothing). */
static double quad_form(int k, const double *m0, const double *b)
{
    double m[NK * NK], inv[NK * NK], top = 0.0, q = 0.0;

    memcpy(m, m0, (size_t)(k * k) * sizeof *m);
    for (int r = 0; r < k; r++)
        top = fmax(top, m[r * k + r]);
    for (int r = 0; r < k; r++)
        m[r * k + r] += 1e-9 * (1.0 + top);
    if (k > 0 && stats_sym_inverse((size_t)k, m, inv) == 0)
        for (int r = 0; r < k; r++)
            for (int s = 0; s < k; s++)
                q += b[r] * inv[r * k + s] * b[s];
    return q;
}

/* dS of the candidates sel[0..n) (file top): with b0 the set's own
 * gradient (zero but for the material's columns), dS = a_M
 * - (b0 + b_M)^T (I_0 + H_M)^-1 (b0 + b_M) + b0^T I_0^-1 b0. */
static double dir_gain(const struct dir *d, const int *sel, int n)
{
    int k = d->k;
    double a = 0.0, nz = 0.0, b[NK], m[NK * NK];

    if (n == 0)
        return 0.0;
    memcpy(m, d->info, sizeof m);
    memcpy(b, d->b0, sizeof b);
    for (int t = 0; t < n; t++) {
        size_t j = (size_t)sel[t];
        a += d->a[j];
        nz += d->noise[j];
        for (int r = 0; r < k; r++) {
            b[r] += d->b[j * NK + (size_t)r];
            for (int s = 0; s < k; s++)
                m[r * k + s] += d->h[j * NK * NK + (size_t)(r * k + s)];
        }
    }
    return a - quad_form(k, m, b) + quad_form(k, d->info, d->b0) - nz;
}

/* ------------------------------------------------------- questions */

struct qwork {
    struct gap_question q;
    int ndir;
    struct dir dir[2];
};

/* The groups of the robustness rule (file top). */
struct groups {
    int mode; /* 0: none (given holdout), 1: speed and media, 2: each */
    int speed, media;
};

static double plain(const struct qwork *qw, const int *sel, int n)
{
    double v = INFINITY;
    for (int d = 0; d < qw->ndir; d++)
        v = fmin(v, qw->dir[d].s0 + dir_gain(&qw->dir[d], sel, n));
    return v;
}

/* Speed (var 0) or media size (var 1) of candidate j. */
static double group_of(const struct gap_xprob *x, int j, int var)
{
    const struct gap_cond *c = &x->conds[x->mc[x->n_set + (size_t)j]];
    return var ? c->d_mm : c->n_rpm;
}

static double robust(const struct qwork *qw, const struct gap_xprob *x,
                     const struct groups *g, const int *sel, int n)
{
    int rest[GAP_NEXT_MAX + 1];
    double v;

    if (g->mode == 0 || n == 0)
        return plain(qw, sel, n);
    v = INFINITY;
    for (int var = 0; var < 2; var++) {
        if (g->mode == 1 && !(var ? g->media : g->speed))
            continue;
        for (int t = 0; t < n; t++) {
            int m = 0;
            for (int u = 0; u < n; u++) {
                int same = g->mode == 2 ? u == t
                                        : fabs(group_of(x, sel[u], var) -
                                               group_of(x, sel[t], var)) < 1e-9;
                if (!same)
                    rest[m++] = sel[u];
            }
            v = fmin(v, plain(qw, rest, m));
        }
        if (g->mode == 2)
            break;
    }
    return v;
}

/* The weight of a question whose better hypothesis has held-out chi^2
 * hchi2: w = P(h | h or R) = 1 / (1 + exp(-(chi2_R - hchi2) / 2)), chi2_R
 * that of the raw DEM, with pseudo-likelihoods exp(-chi2 / 2) (Geisser and
 * Eddy 1979; file top, WEIGHTS). */
static double question_weight(const struct gap_work *w, double hchi2)
{
    double gain = w->raw_hchi2 - hchi2;
    return isfinite(gain) ? 1.0 / (1.0 + exp(-0.5 * gain)) : 0.5;
}

static ms_err add_question(const struct gap_work *w, const struct gap_xprob *x,
                           struct qwork *qws, int *nq,
                           enum gap_question_kind kind,
                           const struct gap_combo *a, const double *pa,
                           const struct gap_combo *b, const double *pb,
                           double hchi2)
{
    struct qwork *qw = &qws[*nq];
    ms_err err;

    if (*nq >= GAP_QUESTIONS_MAX)
        return MS_OK;
    memset(qw, 0, sizeof *qw);
    qw->q.kind = kind;
    qw->q.a = *a;
    qw->q.b = *b;
    qw->q.threshold = kind == GAP_Q_IDENTIFY ? GAP_LAMBDA_MIN : GAP_CAUSE_DCHI2;
    qw->q.weight = question_weight(w, hchi2);
    err = dir_make(w, x, a, pa, b, &qw->dir[qw->ndir++]);
    if (err == MS_OK && kind == GAP_Q_LEADING)
        err = dir_make(w, x, b, pb, a, &qw->dir[qw->ndir++]);
    qw->q.now = plain(qw, NULL, 0);
    (*nq)++;
    return err;
}

/* The nominal strength of e clamped into its box. */
static void nominal_in_box(const struct gap_work *w, enum gap_effect e,
                           double *p)
{
    struct gap_bounds b;
    gap_effect_bounds(w->set, w->conds, w->plan->n_conditions, e, &b);
    gap_effect_nominal(e, p);
    for (int k = 0; k < b.n; k++)
        p[k] = fmin(b.hi[k], fmax(b.lo[k], p[k]));
}

static int in_combo(const struct gap_combo *k, enum gap_effect e)
{
    for (int j = 0; j < k->n; j++)
        if (k->e[j] == e)
            return 1;
    return 0;
}

/* The leading question: the compound cause (or, with none, the best
 * identifiable effect) against the best other identifiable candidate,
 * when their held-out chi^2 lie within GAP_CAUSE_DCHI2. */
static ms_err leading_question(const struct gap_work *w,
                               const struct gap_xprob *x, struct qwork *qws,
                               int *nq)
{
    const struct gap_report *rep = &w->rep;
    struct gap_combo h1 = {0}, h2 = {0};
    double p1[NP], p2[NP], c1 = INFINITY, c2min = INFINITY;
    int best2 = -1, best2b = -1, off = 0;

    if (!rep->significant)
        return MS_OK;
    if (rep->cause >= 0 && rep->cause != GAP_EFFECT_SCALE_FACTOR) {
        for (int j = 0; j < rep->n_causes; j++) {
            h1.e[h1.n++] = rep->causes[j].effect;
            for (int q = 0; q < rep->causes[j].n_params; q++)
                p1[off++] = rep->causes[j].params[q];
        }
        c1 = w->cause_hchi2;
    } else {
        for (int e = 0; e < GAP_EFFECT_COUNT; e++) {
            const struct gap_candidate *cd = &rep->cand[e];
            if (e == GAP_EFFECT_SCALE_FACTOR || !cd->identifiable ||
                !isfinite(cd->holdout_chi2) || cd->holdout_chi2 >= c1)
                continue;
            c1 = cd->holdout_chi2;
            h1 = (struct gap_combo){.n = 1, .e = {(enum gap_effect)e}};
            memcpy(p1, cd->params, sizeof cd->params);
        }
        if (h1.n == 0)
            return MS_OK;
        best2 = GAP_EFFECT_SCALE_FACTOR;
    }
    for (int e = 0; best2 < 0 && e < GAP_EFFECT_COUNT; e++) {
        const struct gap_candidate *cd = &rep->cand[e];
        if (in_combo(&h1, (enum gap_effect)e) || !cd->identifiable ||
            !(cd->holdout_chi2 < c2min))
            continue;
        c2min = cd->holdout_chi2;
        best2b = e;
    }
    if (best2 < 0)
        best2 = best2b;
    if (best2 < 0)
        return MS_OK;
    const struct gap_candidate *c2 = &rep->cand[best2];
    if (rep->cause >= 0 && rep->cause != GAP_EFFECT_SCALE_FACTOR &&
        c2->holdout_chi2 - c1 >= GAP_CAUSE_DCHI2)
        return MS_OK; /* told apart already */
    h2 = (struct gap_combo){.n = 1, .e = {(enum gap_effect)best2}};
    memcpy(p2, c2->params, sizeof c2->params);
    return add_question(w, x, qws, nq, GAP_Q_LEADING, &h1, p1, &h2, p2,
                        fmin(c1, c2->holdout_chi2));
}

/* ---------------------------------------------------------- search */

struct search {
    const struct gap_xprob *x;
    struct qwork *qw;
    int nq;
    struct groups g;
};

static int new_used(const struct gap_xprob *x, const int *sel, int n, int j,
                    int *has_j);

#define NKEY 6 /* keys of the search rule */

/* The search rule (file top): the robust and the plain capped sums
 * weighted by the questions' weights, the same unweighted, the new
 * conditions used (fewer first: each costs DEM runs), the plain sum. */
static void objective(const struct search *s, const int *sel, int n,
                      double out[NKEY])
{
    int has;
    out[0] = out[1] = out[2] = out[3] = out[5] = 0.0;
    out[4] = -(double)new_used(s->x, sel, n, -1, &has);
    for (int q = 0; q < s->nq; q++) {
        double t = s->qw[q].q.threshold, wq = s->qw[q].q.weight;
        double v = robust(&s->qw[q], s->x, &s->g, sel, n);
        double p = plain(&s->qw[q], sel, n);
        out[0] += wq * fmin(v, t) / t;
        out[1] += wq * fmin(p, t) / t;
        out[2] += fmin(v, t) / t;
        out[3] += fmin(p, t) / t;
        out[5] += p / t;
    }
}

static int lex_better(const double *a, const double *b, int n)
{
    for (int k = 0; k < n; k++) {
        double tol = isfinite(b[k]) ? 1e-9 * (1.0 + fabs(b[k])) : 0.0;
        if (a[k] > b[k] + tol)
            return 1;
        if (a[k] < b[k] - tol)
            return 0;
    }
    return 0;
}

static int settled(const struct search *s, const int *sel, int n)
{
    for (int q = 0; q < s->nq; q++)
        if (robust(&s->qw[q], s->x, &s->g, sel, n) < s->qw[q].q.threshold)
            return 0;
    return 1;
}

/* 1 when adding the last of sel[0..n) raises the robust sum (weighted or
 * not), or some unsettled question's separation by at least 1 (one unit of
 * chi^2: less changes nothing a test could see). */
static int worth(const struct search *s, const int *sel, int n,
                 const double *before, const double *after)
{
    if (after[0] > before[0] + 1e-9 || after[2] > before[2] + 1e-9)
        return 1;
    for (int q = 0; q < s->nq; q++) {
        const struct qwork *qw = &s->qw[q];
        if (robust(qw, s->x, &s->g, sel, n - 1) >= qw->q.threshold)
            continue;
        if (plain(qw, sel, n) - plain(qw, sel, n - 1) >= 1.0)
            return 1;
    }
    return 0;
}

/* The question the last of sel[0..n) helps most. */
static int attribute(const struct search *s, const int *sel, int n)
{
    int best = 0;
    double bk[5] = {-INFINITY, -INFINITY, -INFINITY, -INFINITY, -INFINITY};

    for (int q = 0; q < s->nq; q++) {
        const struct qwork *qw = &s->qw[q];
        double t = qw->q.threshold, k[5];
        double v1 = robust(qw, s->x, &s->g, sel, n);
        double v0 = robust(qw, s->x, &s->g, sel, n - 1);
        double p1 = plain(qw, sel, n), p0 = plain(qw, sel, n - 1);
        k[2] = (fmin(v1, t) - fmin(v0, t)) / t;
        k[3] = (fmin(p1, t) - fmin(p0, t)) / t;
        k[0] = qw->q.weight * k[2]; /* the search rule's order */
        k[1] = qw->q.weight * k[3];
        k[4] = (p1 - p0) / t;
        if (lex_better(k, bk, 5)) {
            memcpy(bk, k, sizeof bk);
            best = q;
        }
    }
    return best;
}

static int is_new(const struct gap_xprob *x, int j)
{
    return x->mc[x->n_set + (size_t)j] >= x->nc_plan;
}

/* How many distinct new conditions sel[0..n) uses, and whether j's is
 * one of them (j < 0: none asked). */
static int new_used(const struct gap_xprob *x, const int *sel, int n, int j,
                    int *has_j)
{
    int cnt = 0;
    *has_j = 0;
    for (int t = 0; t < n; t++) {
        if (!is_new(x, sel[t]))
            continue;
        int first = 1;
        for (int u = 0; u < t; u++)
            first &= x->mc[x->n_set + (size_t)sel[u]] !=
                     x->mc[x->n_set + (size_t)sel[t]];
        cnt += first;
        if (j >= 0)
            *has_j |=
                x->mc[x->n_set + (size_t)sel[t]] == x->mc[x->n_set + (size_t)j];
    }
    return cnt;
}

/* The greedy choice into sel; returns its length. */
static int greedy(const struct search *s, int budget, int max_new, int *sel)
{
    int n = 0;
    char *taken = calloc(s->x->n_cand + 1, 1);

    if (taken == NULL)
        return 0;
    while (n < budget && !settled(s, sel, n)) {
        double cur[NKEY], best[NKEY];
        int bj = -1;
        for (int k = 0; k < NKEY; k++)
            best[k] = -INFINITY;
        objective(s, sel, n, cur);
        for (size_t j = 0; j < s->x->n_cand; j++) {
            int has, jj = (int)j;
            double v[NKEY];
            if (taken[j])
                continue;
            if (is_new(s->x, jj) &&
                !(new_used(s->x, sel, n, jj, &has) < max_new || has))
                continue;
            sel[n] = jj;
            objective(s, sel, n + 1, v);
            if (lex_better(v, best, NKEY) && worth(s, sel, n + 1, cur, v)) {
                memcpy(best, v, sizeof best);
                bj = jj;
            }
        }
        if (bj < 0)
            break;
        sel[n++] = bj;
        taken[bj] = 1;
    }
    free(taken);
    return n;
}

/* The new conditions of the list as a plan (the runs a diagnosis of the
 * set with the new measurements would plan for them). */
static ms_err new_runs(const struct gap_work *w, const struct gap_xprob *x,
                       const int *sel, int n, struct gap_plan *out, char *msg,
                       size_t msglen)
{
    struct gap_set mini;
    size_t k = 0;
    ms_err err;

    memset(out, 0, sizeof *out);
    for (int t = 0; t < n; t++) {
        int has;
        if (is_new(x, sel[t]) && new_used(x, sel, t, sel[t], &has) >= 0 && !has)
            k++;
    }
    if (k == 0)
        return MS_OK;
    err = gap_set_init(&mini, k);
    if (err != MS_OK)
        return err;
    k = 0;
    for (int t = 0; t < n; t++) {
        int has;
        if (!is_new(x, sel[t]) || (new_used(x, sel, t, sel[t], &has), has))
            continue;
        struct gap_measurement *m = &mini.m[k++];
        *m = x->set.m[x->n_set + (size_t)sel[t]];
        m->observable = GAP_OBS_POWER;
        m->value = m->sigma = 1.0;
    }
    err = gap_plan_make(&mini, w->opts, out, msg, msglen);
    gap_set_cleanup(&mini);
    return err;
}

static void write_items(const struct search *s, const int *sel, int n,
                        struct gap_next *out)
{
    const struct gap_xprob *x = s->x;

    for (int t = 0; t < n; t++) {
        struct gap_next_item *it = &out->item[t];
        const struct gap_xcand *xc = &x->cand[sel[t]];
        const struct gap_measurement *m = &x->set.m[x->n_set + (size_t)sel[t]];
        size_t c = x->mc[x->n_set + (size_t)sel[t]];
        int q = attribute(s, sel, t + 1);
        const struct qwork *qw = &s->qw[q];
        int one[1] = {sel[t]};

        it->observable = xc->observable;
        it->spec = m->spec;
        it->chambers = m->chambers;
        it->duration_s = xc->duration_s;
        it->t_s = xc->t_s;
        it->n_sizes = m->observable == GAP_OBS_PSD ? m->n_sizes : 0;
        memcpy(it->sizes_um, m->sizes_um, sizeof it->sizes_um);
        it->sigma = xc->sigma_rel;
        it->sigma_abs = xc->sigma_abs;
        it->sigma_assumed = xc->sigma_assumed;
        it->question = q;
        it->chi2_alone = plain(qw, one, 1) - plain(qw, NULL, 0);
        it->chi2_cumulative = robust(qw, x, &s->g, sel, t + 1);
        it->condition = c < x->nc_plan ? (int)c : -1;
        it->dem_interpolated = c >= x->nc_plan;
    }
    out->n = n;
}

/* The fold groups of the set (make_folds of gap_diagnose.c). */
static void set_groups(const struct gap_work *w, struct groups *g)
{
    g->speed = g->media = 0;
    for (size_t i = 1; i < w->n; i++) {
        g->speed |= fabs(w->set->m[i].spec.speed_rpm -
                         w->set->m[0].spec.speed_rpm) > 1e-9;
        g->media |= fabs(w->set->m[i].spec.media_diameter_mm -
                         w->set->m[0].spec.media_diameter_mm) > 1e-9;
    }
    g->mode = w->given ? 0 : (g->speed || g->media) ? 1 : 2;
}

ms_err gap_next_search(struct gap_work *w, char *msg, size_t msglen)
{
    const struct gap_opts *o = w->opts;
    struct gap_next *out = &w->rep.next;
    struct qwork qw[GAP_QUESTIONS_MAX];
    struct gap_xprob x;
    struct search s;
    int budget = o->next_budget > GAP_NEXT_MAX ? GAP_NEXT_MAX : o->next_budget;
    int nq = 0, sel[GAP_NEXT_MAX], n = 0;
    ms_err err;

    memset(out, 0, sizeof *out);
    if (budget <= 0)
        return MS_OK;
    err = gap_xprob_make(w, &x);
    for (int e = 0; err == MS_OK && e < GAP_EFFECT_COUNT; e++) {
        const struct gap_candidate *cd = &w->rep.cand[e];
        struct gap_combo a = {.n = 1, .e = {(enum gap_effect)e}};
        struct gap_combo null = {.n = 1, .e = {GAP_EFFECT_SCALE_FACTOR}};
        double p[NP] = {0.0};
        if (e == GAP_EFFECT_SCALE_FACTOR || cd->identifiable ||
            !isfinite(cd->score))
            continue;
        if (gap_work_stopped(w)) {
            err = MS_ECANCELLED;
            break;
        }
        nominal_in_box(w, (enum gap_effect)e, p);
        err = add_question(w, &x, qw, &nq, GAP_Q_IDENTIFY, &a, p, &null, NULL,
                           cd->holdout_chi2);
    }
    if (err == MS_OK)
        err = leading_question(w, &x, qw, &nq);
    if (err == MS_OK && nq > 0) {
        s = (struct search){.x = &x, .qw = qw, .nq = nq};
        set_groups(w, &s.g);
        n = greedy(&s, budget, o->next_new_conditions, sel);
        write_items(&s, sel, n, out);
        out->n_questions = nq;
        for (int q = 0; q < nq; q++) {
            out->q[q] = qw[q].q;
            out->q[q].after = robust(&qw[q], &x, &s.g, sel, n);
        }
        err = new_runs(w, &x, sel, n, &out->runs, msg, msglen);
    }
    for (int q = 0; q < nq; q++)
        for (int d = 0; d < qw[q].ndir; d++)
            dir_free(&qw[q].dir[d]);
    gap_xprob_free(&x);
    if (err != MS_OK)
        gap_next_cleanup(out);
    return err;
}

void gap_next_cleanup(struct gap_next *next)
{
    if (next == NULL)
        return;
    gap_plan_cleanup(&next->runs);
    memset(next, 0, sizeof *next);
}
