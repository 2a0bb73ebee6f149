/*
 * gap_select.c — the compound cause of a gap (gap_int.h:
 * gap_select_causes): which effects act together, their joint parameters,
 * the correlations of those parameters, and why every other effect was
 * left out.
 *
 * Stepwise selection on held-out data (Hastie, Tibshirani and Friedman,
 * The Elements of Statistical Learning, 2nd ed., §3.3.2, forward stepwise
 * selection, scored by cross-validation, §7.10). Only when the gap is
 * significant. From the raw DEM, each step tries every identifiable
 * effect that may join the combination (gap_combo_compatible: no second
 * DEM effect, never the null model): the combination plus that effect is
 * fitted jointly on the training measurements of every fold and scored on
 * the fold's held-out ones. The best addition is kept only if it lowers
 * the held-out chi^2, per held-out pass (each measurement is held out once
 * by speed and once by media size: the sum over folds counts it twice),
 * scaled by the dispersion the larger model leaves (below), by at least
 * the margin
 *
 *     q_k = chi^2_k quantile at 1 - 0.0027,
 *
 * k the effect's parameters: the likelihood-ratio test of nested models
 * (Wilks' theorem: the chi^2 a fit gains from k parameters that describe
 * nothing is chi^2_k distributed) at the two-sided 3-sigma level, the
 * level of the single-cause rule (Delta chi^2 >= 9 = q_1). q_1 = 9.0,
 * q_2 = 11.8. On held-out data a parameter that describes nothing gains
 * less than it would in-sample (it is fitted to other measurements), so
 * the test is conservative there. The first effect must also beat the null
 * model by its margin (a plain factor would explain as much otherwise).
 *
 * Dispersion. The stated sigmas of real DEM runs are batch-means errors of
 * short windows and understate the scatter; a gain in raw chi^2 then grows
 * with the size of the gap, and an effect that describes only the left-over
 * misfit of the others (a third cause) clears any fixed margin. The gain is
 * therefore the quasi-likelihood form of the test of nested models
 * (McCullagh and Nelder, Generalized Linear Models, 2nd ed., 1989, ch. 9:
 * the dispersion phi is estimated as Pearson's chi^2 over its rows, and the
 * chi^2 difference of two nested models is compared after division by
 * phi): the held-out
 * chi^2 splits into its level rows (one per measurement: they carry the
 * DEM's error of their condition whole) and the shape rows of a series
 * (only the readings' noise), two variance components each with its own
 * phi = max(1, chi^2 / rows) of the larger model, never below 1 (an
 * honest sigma is not shrunk). After the first effect an addition must
 * also lower the penalised held-out score, rms x (1 + 0.05 x parameters),
 * the single-cause rule of gap_diagnose.c, and backward elimination drops
 * a member whose removal does not raise it.
 * Forward steps stop at the first addition that misses its margin or at
 * opts.max_causes effects; then backward elimination drops, cheapest
 * first, any member whose removal costs less than its own margin (a member
 * of the final combination must still earn its place beside the others).
 *
 * Two effects or more: that is the compound cause, and its first effect
 * (the largest single gain) is the report's cause. One or none: the cause
 * stays that of the single-effect rule (gap_diagnose.c), unchanged, and
 * the compound cause is that effect alone.
 *
 * The shrink each effect adds is the held-out shrink of the combination up
 * to it less that of the one before it, in the order selected. The
 * parameters, their standard errors and correlations are those of the
 * joint fit on all training data (gap_combo.c: s^2 (J^T J)^-1, r_ij =
 * C_ij / sqrt(C_ii C_jj)); for a single cause they are the candidate's
 * own. Why any other effect is outside is said against the final
 * combination: not identifiable, not combinable, or the gain it would add
 * and the margin it misses.
 *
 * Invariants: reads the candidates in effect order (rep.cand[e] is effect
 * e) and the folds of gap_diagnose.c; writes only rep.cause and location
 * (compound causes), causes, n_causes, corr, n_corr, excluded, n_excluded,
 * passes, rms_after, w->cause_after and w->cause_hchi2; deterministic.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "stats.h"

#define GAP_MARGIN_P 0.0027 /* two-sided 3 sigma: q_1 = 9 */

/* A combination fitted and scored on the folds. */
struct scored {
    struct gap_combo k;
    struct gap_cbounds b;
    struct gap_cfit fit; /* on all training data */
    double hchi2;        /* held-out chi^2, summed over the folds */
    double hl, hs;       /* its level rows' part and its shape rows' */
    double nl, ns;       /* how many held-out rows of each */
    double rms;          /* held-out RMS of error_log */
    double score;        /* rms x (1 + GAP_PENALTY x parameters) */
    double *after;       /* [i]: held-out error_log^2, summed over folds */
};

/* The margin effect e must gain: the chi^2 quantile of its parameters. */
static double margin_of(enum gap_effect e)
{
    return stats_chi2_quantile(1.0 - GAP_MARGIN_P, gap_effect_n_params(e));
}

/* One held-out measurement's standardised rows into the sums: the level
 * (z[0]) and the shape of a series (z[1..]). */
static void rows_add(struct scored *sc, const double *z, size_t nz)
{
    sc->hl += z[0] * z[0];
    sc->nl += 1.0;
    for (size_t j = 1; j < nz; j++) {
        sc->hs += z[j] * z[j];
        sc->ns += 1.0;
    }
    sc->hchi2 = sc->hl + sc->hs;
}

/*
 * The held-out chi^2 per pass that *big gains over *small (file top): the
 * F-test form, each part divided by the dispersion the larger model leaves
 * in it, phi = max(1, chi^2 / rows) of its level rows and of its shape
 * rows, two variance components (a level carries the DEM's error of its
 * condition whole, a shape only the readings' noise).
 */
static double gain(const struct scored *small, const struct scored *big,
                   double passes)
{
    double pl = big->nl > 0.0 ? fmax(1.0, big->hl / big->nl) : 1.0;
    double ps = big->ns > 0.0 ? fmax(1.0, big->hs / big->ns) : 1.0;
    return ((small->hl - big->hl) / pl + (small->hs - big->hs) / ps) / passes;
}

/* Fit k on every fold (starting at start, concatenated parameters) and
 * score it; out->after is allocated. Returns 0, 1 when some member has an
 * empty box (nothing fitted), -1 on no memory. */
static int score(struct gap_work *w, const struct gap_combo *k,
                 const double *start, struct scored *out)
{
    const unsigned char *train = gap_work_train(w);
    size_t nc = w->plan->n_conditions, hn = 0;
    double h2 = 0.0;

    memset(out, 0, sizeof *out);
    out->k = *k;
    if (gap_work_stopped(w)) /* the caller's stop: fails like ENOMEM */
        return -1;
    if (gap_combo_bounds(w->set, w->conds, nc, k, &out->b))
        return 1;
    out->after = calloc(w->n, sizeof *out->after);
    if (out->after == NULL)
        return -1;
    gap_combo_fit(&w->c, k, &out->b, train, start, &out->fit);
    for (int f = 0; f < w->nf; f++) {
        struct gap_cfit ff;
        struct gap_state s;
        if (w->given)
            ff = out->fit;
        else
            gap_combo_fit(&w->c, k, &out->b, w->folds[f].train, out->fit.p,
                          &ff);
        gap_combo_state(k, ff.p, &s);
        struct gap_ctx cx = w->c;
        cx.wmask = w->folds[f].test; /* its own rows (gap_white.c) */
        for (size_t i = 0; i < w->n; i++) {
            if (!w->folds[f].test[i])
                continue;
            struct gap_mres r;
            size_t nz = gap_meas_resid(&cx, i, &s, w->c.z, &r);
            rows_add(out, w->c.z, nz);
            h2 += r.error_log * r.error_log;
            hn++;
            out->after[i] += r.error_log * r.error_log;
        }
    }
    out->rms = hn ? sqrt(h2 / (double)hn) : NAN;
    out->score = out->rms * (1.0 + GAP_PENALTY * out->b.n);
    return 0;
}

static int in_combo(const struct gap_combo *k, enum gap_effect e)
{
    for (int j = 0; j < k->n; j++)
        if (k->e[j] == e)
            return 1;
    return 0;
}

/* Record (or replace) why e is not in the compound cause. */
static void exclude(struct gap_report *rep, enum gap_effect e,
                    const char *reason)
{
    struct gap_exclusion *x = NULL;
    for (int j = 0; j < rep->n_excluded; j++)
        if (rep->excluded[j].effect == e)
            x = &rep->excluded[j];
    if (x == NULL && rep->n_excluded < GAP_EFFECT_COUNT)
        x = &rep->excluded[rep->n_excluded++];
    if (x == NULL)
        return;
    x->effect = e;
    snprintf(x->reason, sizeof x->reason, "%s", reason);
}

/* Why e cannot join k at all (not identifiable, incompatible); 0 when it
 * may be tried. */
static int cannot_join(struct gap_report *rep, const struct gap_combo *k,
                       enum gap_effect e)
{
    const struct gap_candidate *cd = &rep->cand[e];

    if (!cd->identifiable) {
        exclude(rep, e, cd->note);
        return 1;
    }
    if (!gap_combo_compatible(k, e)) {
        exclude(rep, e,
                "Not combined: it re-runs the DEM like an effect already in "
                "the combination, and the plan has no runs that vary both "
                "contact parameters jointly.");
        return 1;
    }
    return 0;
}

/* Parameters of k + e to start from: k's fit, then e's own fit. */
static void start_of(const struct scored *cur, const struct gap_candidate *cd,
                     double *start)
{
    memcpy(start, cur->fit.p, (size_t)cur->b.n * sizeof *start);
    for (int j = 0; j < cd->n_params; j++)
        start[cur->b.n + j] = cd->params[j];
}

/* The final combination into the report: causes' parameters and errors,
 * correlations. */
static void write_causes(struct gap_report *rep, const struct scored *fin)
{
    int n = fin->b.n;

    for (int j = 0; j < fin->k.n; j++) {
        struct gap_cause *c = &rep->causes[j];
        const struct gap_candidate *cd = &rep->cand[fin->k.e[j]];
        int off = fin->b.off[j];
        c->effect = fin->k.e[j];
        c->n_params = gap_effect_n_params(c->effect);
        for (int q = 0; q < GAP_PARAM_MAX; q++) {
            c->params[q] = q < c->n_params ? fin->fit.p[off + q] : NAN;
            c->param_stderr[q] = q < c->n_params ? fin->fit.se[off + q] : NAN;
            if (fin->k.n == 1) { /* the candidate itself */
                c->params[q] = cd->params[q];
                c->param_stderr[q] = cd->param_stderr[q];
            }
        }
    }
    rep->n_causes = fin->k.n;
    rep->n_corr = 0;
    for (int a = 0; a < n; a++)
        for (int b = a + 1; b < n && rep->n_corr < GAP_CORR_MAX; b++) {
            struct gap_corr *r = &rep->corr[rep->n_corr++];
            int ja = 0, jb = 0;
            while (ja + 1 < fin->k.n && fin->b.off[ja + 1] <= a)
                ja++;
            while (jb + 1 < fin->k.n && fin->b.off[jb + 1] <= b)
                jb++;
            r->effect_a = fin->k.e[ja];
            r->effect_b = fin->k.e[jb];
            r->param_a = a - fin->b.off[ja];
            r->param_b = b - fin->b.off[jb];
            double caa = fin->fit.cov[a * n + a], cbb = fin->fit.cov[b * n + b];
            r->r = caa > 0.0 && cbb > 0.0
                       ? fin->fit.cov[a * n + b] / sqrt(caa * cbb)
                       : NAN;
        }
}

/* One forward step from *cur: the best addition into *best (after
 * allocated) with its per-pass gain in gains[e] for every effect tried;
 * returns 1 when one was scored, 0 when no effect may join, -1 on no
 * memory. */
static int forward_step(struct gap_work *w, const struct scored *cur,
                        struct scored *best, double gains[GAP_EFFECT_COUNT])
{
    struct gap_report *rep = &w->rep;
    int found = 0;

    for (int e = 0; e < GAP_EFFECT_COUNT; e++) {
        struct gap_combo k = cur->k;
        struct scored sc;
        double start[GAP_COMBO_PARAMS];

        gains[e] = NAN;
        if (in_combo(&k, (enum gap_effect)e) || e == GAP_EFFECT_SCALE_FACTOR ||
            !rep->cand[e].identifiable ||
            !gap_combo_compatible(&k, (enum gap_effect)e))
            continue;
        start_of(cur, &rep->cand[e], start);
        k.e[k.n++] = (enum gap_effect)e;
        int rc = score(w, &k, start, &sc);
        if (rc < 0) {
            if (found)
                free(best->after);
            return -1;
        }
        if (rc > 0)
            continue; /* no re-runs: not evaluated */
        gains[e] = gain(cur, &sc, rep->passes);
        if (!found || gains[e] > gain(cur, best, rep->passes)) {
            if (found)
                free(best->after);
            *best = sc;
            found = 1;
        } else {
            free(sc.after);
        }
    }
    return found;
}

/* The raw DEM as the empty combination. */
static int score_raw(struct gap_work *w, struct scored *out)
{
    memset(out, 0, sizeof *out);
    out->after = malloc(w->n * sizeof *out->after);
    if (out->after == NULL)
        return -1;
    memcpy(out->after, w->hb, w->n * sizeof *out->after);
    for (int f = 0; f < w->nf; f++)
        for (size_t i = 0; i < w->n; i++)
            if (w->folds[f].test[i]) {
                struct gap_mres r;
                struct gap_ctx cx = w->c;
                cx.wmask = w->folds[f].test; /* its own rows (gap_white.c) */
                size_t nz = gap_meas_resid(&cx, i, &w->neutral, w->c.z, &r);
                rows_add(out, w->c.z, nz);
            }
    out->rms = w->rep.rms_before;
    out->score = out->rms;
    return 0;
}

/*
 * Forward selection from the raw DEM (file top): each step adds the
 * effect that lowers the held-out chi^2 most, if it gains its margin per
 * pass; the first must also beat the null model by its margin (else a
 * plain factor explains as much). Then backward elimination: a member
 * whose removal costs less than its margin is dropped, the cheapest first.
 * *cur arrives as the raw DEM. -1 on no memory.
 */
static int stepwise(struct gap_work *w, int max, const struct scored *null,
                    struct scored *cur)
{
    const struct gap_report *rep = &w->rep;
    double gains[GAP_EFFECT_COUNT];
    struct scored next;

    while (cur->k.n < max) {
        int rc = forward_step(w, cur, &next, gains);
        if (rc <= 0)
            return rc;
        enum gap_effect e = next.k.e[next.k.n - 1];
        int first = cur->k.n == 0;
        if (!(gains[e] >= margin_of(e)) ||
            (first && !(gain(null, &next, rep->passes) >= margin_of(e))) ||
            (!first && !(next.score < cur->score))) {
            free(next.after);
            break;
        }
        free(cur->after);
        *cur = next;
    }
    while (cur->k.n >= 2) {
        int drop = -1;
        double worst = 0.0;
        struct scored keep = {0};
        for (int m = 0; m < cur->k.n; m++) {
            struct gap_combo k = {.n = 0};
            double start[GAP_COMBO_PARAMS];
            int at = 0;
            struct scored sc;
            for (int j = 0; j < cur->k.n; j++) {
                int np = gap_effect_n_params(cur->k.e[j]);
                if (j != m) {
                    memcpy(&start[at], &cur->fit.p[cur->b.off[j]],
                           (size_t)np * sizeof *start);
                    at += np;
                    k.e[k.n++] = cur->k.e[j];
                }
            }
            if (score(w, &k, start, &sc) != 0) {
                free(sc.after);
                free(keep.after);
                return -1;
            }
            double loss = gain(&sc, cur, rep->passes) - margin_of(cur->k.e[m]);
            if (!(sc.score > cur->score)) /* no worse without it */
                loss = fmin(loss, -1e-300);
            if (loss < worst) {
                worst = loss;
                drop = m;
                free(keep.after);
                keep = sc;
            } else {
                free(sc.after);
            }
        }
        if (drop < 0)
            break;
        free(cur->after);
        *cur = keep;
    }
    return 0;
}

/* The causes of combination *fin in order: every prefix scored for the
 * shrink each member adds and its gain over the prefix before it. */
static int prefixes(struct gap_work *w, const struct scored *fin)
{
    struct gap_report *rep = &w->rep;
    struct scored prev = {0}, sc;
    double rms0 = rep->rms_before;

    for (int j = 0; j < fin->k.n; j++) {
        struct gap_cause *c = &rep->causes[j];
        struct gap_combo k = {.n = j + 1};
        memcpy(k.e, fin->k.e, (size_t)(j + 1) * sizeof *k.e);
        if (j + 1 < fin->k.n) {
            if (score(w, &k, fin->fit.p, &sc) != 0) {
                free(sc.after);
                free(prev.after);
                return -1;
            }
        } else {
            sc = *fin;
            sc.after = NULL; /* fin's own, not to be freed here */
        }
        c->shrink_added = (rms0 - sc.rms) / rep->rms_before;
        c->holdout_gain = j ? gain(&prev, &sc, rep->passes) : NAN;
        c->margin = j ? margin_of(fin->k.e[j]) : NAN;
        rms0 = sc.rms;
        free(prev.after);
        prev = sc;
    }
    free(prev.after);
    return 0;
}

/* Why every effect outside the final combination is outside it. */
static int reasons(struct gap_work *w, const struct scored *fin, int max)
{
    struct gap_report *rep = &w->rep;

    for (int e = 0; e < GAP_EFFECT_COUNT; e++) {
        char why[GAP_NOTE_MAX];
        if (in_combo(&fin->k, (enum gap_effect)e) ||
            e == GAP_EFFECT_SCALE_FACTOR ||
            !gap_effect_applies(w->set, (enum gap_effect)e) ||
            cannot_join(rep, &fin->k, (enum gap_effect)e))
            continue;
        if (fin->k.n == 1 && fin->k.e[0] == GAP_EFFECT_SCALE_FACTOR) {
            exclude(rep, (enum gap_effect)e,
                    "Not tried: no effect beats the null model, so the cause "
                    "is the null model alone.");
            continue;
        }
        struct gap_combo k = fin->k;
        double start[GAP_COMBO_PARAMS];
        struct scored sc;
        start_of(fin, &rep->cand[e], start);
        k.e[k.n++] = (enum gap_effect)e;
        int rc = score(w, &k, start, &sc);
        if (rc < 0)
            return -1;
        if (rc > 0) {
            exclude(rep, (enum gap_effect)e,
                    "Not evaluated: the plan has no DEM re-runs for it.");
            continue;
        }
        double g = gain(fin, &sc, rep->passes);
        double s1 = sc.score;
        free(sc.after);
        if (g >= margin_of((enum gap_effect)e) && !(s1 < fin->score))
            snprintf(why, sizeof why,
                     "Gains %.1f in held-out chi^2 per pass (margin %.1f) but "
                     "the held-out score with it, %.4f, is not below %.4f "
                     "without it (%.0f %% penalty per parameter).",
                     g, margin_of((enum gap_effect)e), s1, fin->score,
                     100.0 * GAP_PENALTY);
        else if (g >= margin_of((enum gap_effect)e) && fin->k.n >= max)
            snprintf(why, sizeof why,
                     "Gains %.1f in held-out chi^2 per pass, but the "
                     "combination holds the most effects the options allow "
                     "(max_causes %d).",
                     g, max);
        else
            snprintf(why, sizeof why,
                     "Gains %.1f in held-out chi^2 per pass beside the "
                     "selected effects, short of the margin %.1f for its %d "
                     "parameter(s) (3 sigma).",
                     g, margin_of((enum gap_effect)e),
                     gap_effect_n_params((enum gap_effect)e));
        exclude(rep, (enum gap_effect)e, why);
    }
    return 0;
}

ms_err gap_select_causes(struct gap_work *w)
{
    struct gap_report *rep = &w->rep;
    struct scored cur;
    double held = 0.0, cnt = 0.0;
    int max = w->opts->max_causes < 1               ? 1
              : w->opts->max_causes > GAP_COMBO_MAX ? GAP_COMBO_MAX
                                                    : w->opts->max_causes;

    for (size_t i = 0; i < w->n; i++)
        if (w->hcount[i] > 0) {
            held += w->hcount[i];
            cnt += 1.0;
        }
    rep->passes = cnt > 0.0 ? held / cnt : 1.0;
    rep->n_causes = rep->n_corr = rep->n_excluded = 0;
    if (rep->cause < 0)
        return MS_OK;
    if (score_raw(w, &cur) != 0)
        return MS_ENOMEM;
    if (max >= 2) {
        struct gap_combo kn = {.n = 1, .e = {GAP_EFFECT_SCALE_FACTOR}};
        struct scored null;
        int rc =
            score(w, &kn, rep->cand[GAP_EFFECT_SCALE_FACTOR].params, &null);
        if (rc != 0 || stepwise(w, max, &null, &cur) != 0) {
            free(null.after);
            free(cur.after);
            return MS_ENOMEM;
        }
        free(null.after);
    }
    if (cur.k.n >= 2) {
        /* A compound cause: its first effect leads. */
        rep->cause = (int)cur.k.e[0];
        rep->location = gap_effect_location(cur.k.e[0]);
    } else {
        /* One effect at most: the cause of the single-effect rule. */
        struct gap_combo k0 = {.n = 1, .e = {(enum gap_effect)rep->cause}};
        free(cur.after);
        int rc = score(w, &k0, rep->cand[rep->cause].params, &cur);
        if (rc != 0) {
            free(cur.after);
            return rc < 0 ? MS_ENOMEM : MS_OK;
        }
    }
    if (prefixes(w, &cur) != 0 || reasons(w, &cur, max) != 0) {
        free(cur.after);
        return MS_ENOMEM;
    }
    write_causes(rep, &cur);
    memcpy(w->cause_after, cur.after, w->n * sizeof *cur.after);
    rep->rms_after = cur.rms;
    w->cause_hchi2 = cur.hchi2;
    free(cur.after);
    return MS_OK;
}
