/*
 * gap_size_mat.c — the material of a set's size data
 * (docs/gap.md#size-distributions): given by the powder, or the Vogel-Peukert
 * f_mat and x W_m,min fitted once by core/grind's least squares (grind_fit_run,
 * docs/grinding.md#the-fit) to the training size data on the raw DEM,
 * shared by the whole set and then held fixed for every candidate; how
 * well it fits; and whether a refitted material absorbs a candidate.
 *
 * Invariant: the material is fitted here only; the residuals it is judged
 * by are the diagnosis' own (gap_meas_resid, whitened per condition,
 * gap_white.c), so its chi^2 is the raw DEM's on the training rows.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "millsim/grind/grind_fit.h"
#include "stats.h"

/* One size measurement as a measurement of grind_fit (x50_um: a single
 * point, passing 0.5 at x50 with sigma 0.5 sigma/x50, the slope of a
 * distribution of unit width in ln x). */
static void fit_meas(const struct gap_set *set, const struct gap_measurement *m,
                     int cond, struct grind_fit_meas *f)
{
    memset(f, 0, sizeof *f);
    f->condition = cond;
    f->powder = set->powder;
    f->t_s = m->t_grind_s;
    if (m->observable == GAP_OBS_X50) {
        f->n = 1;
        f->sizes_um[0] = m->value;
        f->passing[0] = 0.5;
        f->sigma[0] = 0.5 * m->sigma / m->value;
        return;
    }
    f->n = (int)m->n_sizes;
    for (size_t j = 0; j < m->n_sizes; j++) {
        f->sizes_um[j] = m->sizes_um[j];
        f->passing[j] = m->passing[j];
        f->sigma[j] = m->sigma_passing[j];
    }
}

/* How well the fitted material (now in set->powder) fits the training
 * size data on the raw DEM: chi^2 of their residuals, whitened with the
 * DEM's own error per condition as the diagnosis' are (gap_meas_resid,
 * gap_white.c), and its degrees of freedom (rows - 2 material
 * parameters). */
static void material_quality(const struct gap_set *set,
                             const struct gap_cond *conds, const size_t *mc,
                             const unsigned char *mask, struct gap_report *rep)
{
    struct gap_state s;
    struct gap_mres r;
    double z[GAP_PSD_MAX], chi2 = 0.0;
    struct gap_ctx cx = {.set = set, .conds = conds, .mc = mc, .wmask = mask};
    int rows = 0;

    gap_state_neutral(&s);
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        if (!gap_observable_is_size(m->observable) || !mask[i])
            continue;
        size_t nz = gap_meas_resid(&cx, i, &s, z, &r);
        for (size_t k = 0; k < nz; k++)
            chi2 += z[k] * z[k];
        rows += (int)nz;
    }
    rep->material_chi2 = chi2;
    rep->material_dof = rows - 2;
    rep->material_p = stats_chi2_sf(chi2, rows - 2);
}

ms_err gap_size_material(struct gap_set *set, const struct gap_cond *conds,
                         const size_t *mc, const unsigned char *mask,
                         struct gap_report *rep, char *msg, size_t msglen)
{
    struct grind_powder p;
    struct grind_mill *mills = NULL;
    struct grind_fit_meas *meas = NULL;
    struct grind_fit_result fr;
    size_t map[GRIND_FIT_MAX_CONDITIONS];
    int nmills = 0, nmeas = 0;
    char sub[256];
    ms_err err = MS_OK;

    rep->material = 0;
    rep->f_mat_kg_per_j_m = rep->x_wmin_j_m_per_kg = NAN;
    rep->f_mat_stderr = rep->x_wmin_stderr = NAN;
    rep->material_correlation = NAN;
    rep->material_chi2 = rep->material_p = NAN;
    rep->material_dof = rep->material_poor = 0;
    if (!gap_set_has_size(set))
        return MS_OK;
    if (!set->has_powder) {
        snprintf(msg, msglen,
                 "powder: a set with size measurements needs the powder "
                 "they grind");
        return MS_EINVAL;
    }
    p = set->powder;
    if (grind_powder_check(&p, 1, sub, sizeof sub) == 0) {
        rep->material = 1;
        rep->f_mat_kg_per_j_m = p.breakage.f_mat_kg_per_j_m;
        rep->x_wmin_j_m_per_kg = p.breakage.x_wmin_j_m_per_kg;
        return MS_OK;
    }
    mills = calloc(GRIND_FIT_MAX_CONDITIONS, sizeof *mills);
    meas = calloc(GRIND_FIT_MAX_MEAS, sizeof *meas);
    if (mills == NULL || meas == NULL) {
        err = MS_ENOMEM;
        goto out;
    }
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        int c = 0;
        if (!gap_observable_is_size(m->observable) || !mask[i])
            continue;
        while (c < nmills && map[c] != mc[i])
            c++;
        if (c == nmills) {
            if (nmills == GRIND_FIT_MAX_CONDITIONS) {
                snprintf(msg, msglen,
                         "powder.breakage: to fit the material, at most %d "
                         "conditions with size data (give breakage instead)",
                         GRIND_FIT_MAX_CONDITIONS);
                err = MS_EINVAL;
                goto out;
            }
            map[nmills] = mc[i];
            mills[nmills++] = conds[mc[i]].mill;
        }
        if (nmeas == GRIND_FIT_MAX_MEAS) {
            snprintf(msg, msglen,
                     "powder.breakage: to fit the material, at most %d size "
                     "measurements (give breakage instead)",
                     GRIND_FIT_MAX_MEAS);
            err = MS_EINVAL;
            goto out;
        }
        fit_meas(set, m, c, &meas[nmeas++]);
    }
    struct grind_fit_problem pr = {
        .nconditions = nmills, .mills = mills, .nmeas = nmeas, .meas = meas};
    if (grind_fit_run(&pr, &fr, sub, sizeof sub) != 0) {
        snprintf(msg, msglen, "powder.breakage: not given and not fitted: %s",
                 sub);
        err = MS_EINVAL;
        goto out;
    }
    set->powder.breakage.model = GRIND_VOGEL_PEUKERT;
    set->powder.breakage.f_mat_kg_per_j_m = fr.f_mat_kg_per_j_m;
    set->powder.breakage.x_wmin_j_m_per_kg = fr.x_wmin_j_m_per_kg;
    rep->material = 2;
    rep->f_mat_kg_per_j_m = fr.f_mat_kg_per_j_m;
    rep->x_wmin_j_m_per_kg = fr.x_wmin_j_m_per_kg;
    rep->f_mat_stderr = fr.f_mat_stderr;
    rep->x_wmin_stderr = fr.x_wmin_stderr;
    rep->material_correlation = fr.correlation;
    material_quality(set, conds, mc, mask, rep);
    rep->material_poor = fr.dof > 0 && rep->material_p < GAP_MATERIAL_P_POOR;
out:
    free(mills);
    free(meas);
    return err;
}

double gap_size_material_absorbs(const struct gap_ctx *c,
                                 const struct gap_state *s)
{
    const struct gap_set *set = c->set;
    struct grind_mill *mills = calloc(GRIND_FIT_MAX_CONDITIONS, sizeof *mills);
    struct grind_fit_meas *meas = calloc(GRIND_FIT_MAX_MEAS, sizeof *meas);
    struct gap_measurement *pm = malloc(sizeof *pm);
    struct grind_fit_result fr;
    size_t map[GRIND_FIT_MAX_CONDITIONS];
    int nmills = 0, nmeas = 0;
    char sub[256];
    double out = NAN;

    if (mills == NULL || meas == NULL || pm == NULL)
        goto done;
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        int k = 0;
        if (!gap_observable_is_size(m->observable) || m->holdout == 1)
            continue;
        while (k < nmills && map[k] != c->mc[i])
            k++;
        if (k == nmills) {
            if (nmills == GRIND_FIT_MAX_CONDITIONS)
                goto done;
            map[nmills] = c->mc[i];
            mills[nmills++] = c->conds[c->mc[i]].mill;
        }
        if (nmeas == GRIND_FIT_MAX_MEAS)
            goto done;
        *pm = *m;
        gap_size_pseudo(set, &c->conds[c->mc[i]], s, pm);
        fit_meas(set, pm, k, &meas[nmeas++]);
    }
    if (nmeas == 0) {
        out = INFINITY;
        goto done;
    }
    struct grind_fit_problem pr = {
        .nconditions = nmills, .mills = mills, .nmeas = nmeas, .meas = meas};
    if (grind_fit_run(&pr, &fr, sub, sizeof sub) == 0)
        out = fr.chi2;
done:
    free(mills);
    free(meas);
    free(pm);
    return out;
}
