/*
 * grind_json.c — see grind_json.h. docs/grinding.md is the contract: the
 * member names are fixed here and nowhere else.
 *
 * Invariant: a decoder either fills its output completely and checked
 * (grind_powder_check) or leaves it alone and names the one member that is
 * wrong.
 */
#include "millsim/codec/grind_json.h"

#include "codec_int.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static void fail(struct codec_error *err, const char *path, const char *key,
                 const char *message)
{
    if (path[0] != '\0' && key[0] != '\0')
        snprintf(err->field, sizeof err->field, "%.80s.%.40s", path, key);
    else
        snprintf(err->field, sizeof err->field, "%.80s%.40s", path, key);
    snprintf(err->message, sizeof err->message, "%s", message);
}

/* A finite number (required). */
static int get_num(const json_t *v, const char *path, const char *key,
                   double *out, struct codec_error *err)
{
    if (v == NULL || json_is_null(v)) {
        fail(err, path, key, "required number");
        return -1;
    }
    if (!json_is_number(v) || !isfinite(json_number_value(v))) {
        fail(err, path, key, "expected a finite number");
        return -1;
    }
    *out = json_number_value(v);
    return 0;
}

/* An array of at most max finite numbers. */
static int get_array(const json_t *v, const char *path, const char *key,
                     double *out, int max, int *n, struct codec_error *err)
{
    char sub[160], idx[32];
    size_t i;
    const json_t *e;

    if (!json_is_array(v) || json_array_size(v) == 0 ||
        json_array_size(v) > (size_t)max) {
        snprintf(sub, sizeof sub, "expected an array of 1 to %d numbers", max);
        fail(err, path, key, sub);
        return -1;
    }
    json_array_foreach(v, i, e)
    {
        if (!json_is_number(e) || !isfinite(json_number_value(e))) {
            snprintf(idx, sizeof idx, "%s[%zu]", key, i);
            fail(err, path, idx, "expected a finite number");
            return -1;
        }
        out[i] = json_number_value(e);
    }
    *n = (int)json_array_size(v);
    return 0;
}

/* Members of obj must all be in keys (NULL-terminated). */
static int only(const json_t *obj, const char *path, const char *const *keys,
                struct codec_error *err)
{
    const char *key;
    const json_t *v;

    if (!json_is_object(obj)) {
        fail(err, path, "", "expected an object");
        return -1;
    }
    json_object_foreach((json_t *)obj, key, v)
    {
        int known = 0;
        for (const char *const *k = keys; *k != NULL; k++)
            known |= strcmp(*k, key) == 0;
        if (!known) {
            fail(err, path, key, "unknown field");
            return -1;
        }
    }
    return 0;
}

static void join(char *buf, size_t len, const char *path, const char *key)
{
    snprintf(buf, len, "%s%s%s", path, path[0] ? "." : "", key);
}

static int decode_feed(const json_t *v, const char *path,
                       struct grind_powder *p, struct codec_error *err)
{
    static const char *const keys[] = {"sizes_um", "passing", NULL};
    char sub[128];
    int n = 0, m = 0;

    join(sub, sizeof sub, path, "feed");
    if (v == NULL) {
        fail(err, path, "feed", "required object {sizes_um, passing}");
        return -1;
    }
    if (only(v, sub, keys, err) != 0 ||
        get_array(json_object_get(v, "sizes_um"), sub, "sizes_um",
                  p->feed_sizes_um, GRIND_MAX_FEED, &n, err) != 0 ||
        get_array(json_object_get(v, "passing"), sub, "passing",
                  p->feed_passing, GRIND_MAX_FEED, &m, err) != 0)
        return -1;
    if (n != m) {
        fail(err, sub, "passing", "must have one value per size in sizes_um");
        return -1;
    }
    p->n_feed = n;
    return 0;
}

static int decode_active(const json_t *v, const char *path,
                         struct grind_powder *p, struct codec_error *err)
{
    static const char *const keys[] = {"model", "kg", NULL};
    char sub[128];
    const char *model = json_string_value(json_object_get(v, "model"));

    join(sub, sizeof sub, path, "active_mass");
    if (v == NULL || json_is_null(v))
        return 0;
    if (only(v, sub, keys, err) != 0)
        return -1;
    if (model != NULL && strcmp(model, "layer") == 0) {
        if (json_object_get(v, "kg") != NULL) {
            fail(err, sub, "kg", "only with model \"given\"");
            return -1;
        }
        return 0;
    }
    if (model != NULL && strcmp(model, "given") == 0) {
        p->active_given = 1;
        return get_num(json_object_get(v, "kg"), sub, "kg", &p->active_kg, err);
    }
    fail(err, sub, "model", "expected \"layer\" or \"given\"");
    return -1;
}

static int decode_breakage(const json_t *v, const char *path,
                           struct grind_powder *p, struct codec_error *err)
{
    static const char *const vp[] = {"model", "f_mat_kg_per_j_m",
                                     "x_wmin_j_m_per_kg", NULL};
    static const char *const ca[] = {"model", "a", "m", "c_j_per_g", NULL};
    char sub[128];
    struct grind_breakage *b = &p->breakage;

    join(sub, sizeof sub, path, "breakage");
    if (!json_is_object(v)) {
        fail(err, path, "breakage", "expected an object with a model");
        return -1;
    }
    int model =
        grind_breakage_parse(json_string_value(json_object_get(v, "model")));
    if (model < 0) {
        fail(err, sub, "model", "expected \"vogel_peukert\" or \"cho_austin\"");
        return -1;
    }
    b->model = (enum grind_breakage_model)model;
    if (model == GRIND_VOGEL_PEUKERT)
        return only(v, sub, vp, err) ||
               get_num(json_object_get(v, "f_mat_kg_per_j_m"), sub,
                       "f_mat_kg_per_j_m", &b->f_mat_kg_per_j_m, err) ||
               get_num(json_object_get(v, "x_wmin_j_m_per_kg"), sub,
                       "x_wmin_j_m_per_kg", &b->x_wmin_j_m_per_kg, err);
    return only(v, sub, ca, err) ||
           get_num(json_object_get(v, "a"), sub, "a", &b->a, err) ||
           get_num(json_object_get(v, "m"), sub, "m", &b->m, err) ||
           get_num(json_object_get(v, "c_j_per_g"), sub, "c_j_per_g",
                   &b->c_j_per_g, err);
}

static int decode_bfun(const json_t *v, const char *path,
                       struct grind_powder *p, struct codec_error *err)
{
    static const char *const keys[] = {"phi", "gamma", "beta", NULL};
    char sub[128];
    double *dst[3] = {&p->bfun.phi, &p->bfun.gamma, &p->bfun.beta};

    if (v == NULL || json_is_null(v))
        return 0;
    join(sub, sizeof sub, path, "breakage_function");
    if (only(v, sub, keys, err) != 0)
        return -1;
    for (int k = 0; k < 3; k++) {
        const json_t *e = json_object_get(v, keys[k]);
        if (e != NULL && !json_is_null(e) &&
            get_num(e, sub, keys[k], dst[k], err) != 0)
            return -1;
    }
    return 0;
}

/* "field: problem" of the core, under path. */
static void core_error(struct codec_error *err, const char *path,
                       const char *msg)
{
    const char *sep = strstr(msg, ": ");
    char field[128];

    if (sep == NULL || (size_t)(sep - msg) >= sizeof field) {
        fail(err, path, "", msg);
        return;
    }
    memcpy(field, msg, (size_t)(sep - msg));
    field[sep - msg] = '\0';
    fail(err, path, field, sep + 2);
}

int grind_json_powder(const json_t *obj, const char *path, int need_breakage,
                      struct grind_powder *out, struct codec_error *err)
{
    static const char *const keys[] = {
        "mass_g",   "density_kg_m3",     "bulk_porosity",
        "feed",     "min_size_um",       "active_mass",
        "breakage", "breakage_function", NULL};
    struct grind_powder p;
    char msg[256];
    const json_t *v;

    grind_powder_init(&p);
    if (only(obj, path, keys, err) != 0 ||
        get_num(json_object_get(obj, "mass_g"), path, "mass_g", &p.mass_g,
                err) ||
        get_num(json_object_get(obj, "density_kg_m3"), path, "density_kg_m3",
                &p.density_kg_m3, err) ||
        get_num(json_object_get(obj, "bulk_porosity"), path, "bulk_porosity",
                &p.bulk_porosity, err) ||
        decode_feed(json_object_get(obj, "feed"), path, &p, err) ||
        decode_active(json_object_get(obj, "active_mass"), path, &p, err) ||
        decode_bfun(json_object_get(obj, "breakage_function"), path, &p, err))
        return -1;
    v = json_object_get(obj, "min_size_um");
    if (v != NULL && !json_is_null(v) &&
        get_num(v, path, "min_size_um", &p.min_size_um, err) != 0)
        return -1;
    v = json_object_get(obj, "breakage");
    if (need_breakage && decode_breakage(v, path, &p, err) != 0)
        return -1;
    if (!need_breakage && v != NULL) {
        fail(err, path, "breakage",
             "the fit finds the breakage parameters: "
             "leave them out");
        return -1;
    }
    if (grind_powder_check(&p, need_breakage, msg, sizeof msg) != 0) {
        core_error(err, path, msg);
        return -1;
    }
    *out = p;
    return 0;
}

int grind_json_times(const json_t *arr, const char *path, double *times, int *n,
                     struct codec_error *err)
{
    double t[GRIND_MAX_TIMES];
    char idx[64];
    int m = 0;

    if (get_array(arr, "", path, t, GRIND_MAX_TIMES, &m, err) != 0)
        return -1;
    for (int k = 0; k < m; k++)
        if (!(t[k] >= 0.0 && t[k] <= 1e9)) {
            snprintf(idx, sizeof idx, "%s[%d]", path, k);
            fail(err, "", idx, "must be a time in [0, 1e9] s");
            return -1;
        }
    memcpy(times, t, sizeof t[0] * (size_t)m);
    *n = m;
    return 0;
}

/* ------------------------------------------------------------- encoders */

static json_t *array_of(const double *v, int n)
{
    json_t *a = json_array();
    for (int k = 0; a != NULL && k < n; k++)
        json_array_append_new(a, num(v[k]));
    return a;
}

static json_t *contact_json(const struct grind_report *r, int c)
{
    return json_pack("{s:o,s:o,s:o,s:o}", "kg",
                     num(r->contact[c].active_mass_kg), "effective_radius_m",
                     num(r->contact[c].effective_radius_m), "events_per_s",
                     num(r->contact[c].events_per_s), "captured_per_s",
                     num(r->contact[c].captured_per_s));
}

json_t *grind_json_report(const struct grind_report *r)
{
    json_t *o = json_object(), *classes = json_array(), *psd = json_array();
    json_t *warnings = json_array();

    if (o == NULL || classes == NULL || psd == NULL || warnings == NULL) {
        json_decref(o);
        json_decref(classes);
        json_decref(psd);
        json_decref(warnings);
        return NULL;
    }
    for (int i = 0; i < r->nsieve; i++)
        json_array_append_new(
            classes,
            json_pack("{s:o,s:o,s:o,s:o,s:o}", "upper_um", num(r->sieve_um[i]),
                      "lower_um",
                      num(i + 1 < r->nsieve ? r->sieve_um[i + 1] : NAN),
                      "size_um", num(r->size_um[i]), "feed_fraction",
                      num(r->feed_fraction[i]), "selection_per_s",
                      num(r->selection_per_s[i])));
    for (int t = 0; t < r->ntimes; t++) {
        const struct grind_psd *p = &r->psd[t];
        json_array_append_new(
            psd,
            json_pack("{s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:o}", "t_s",
                      num(p->t_s), "sizes_um", array_of(r->sieve_um, r->nsieve),
                      "passing", array_of(p->passing, r->nsieve), "x10_um",
                      num(p->x10_um), "x50_um", num(p->x50_um), "x90_um",
                      num(p->x90_um), "specific_energy_j_per_kg",
                      num(p->specific_energy_j_per_kg),
                      "specific_energy_normal_j_per_kg",
                      num(p->specific_energy_normal_j_per_kg),
                      "stressing_number", num(p->stressing_number)));
    }
    for (int w = 0; w < r->n_warnings; w++)
        json_array_append_new(warnings, json_pack("{s:s,s:s}", "code",
                                                  r->warnings[w].code, "detail",
                                                  r->warnings[w].detail));
    json_object_set_new(o, "stressing_energy", json_string("normal"));
    json_object_set_new(o, "bulk_density_kg_m3", num(r->bulk_density_kg_m3));
    json_object_set_new(o, "layer_thickness_m", num(r->layer_thickness_m));
    json_object_set_new(o, "active_mass",
                        json_pack("{s:o,s:o}", "media_media",
                                  contact_json(r, GRIND_MEDIA_MEDIA),
                                  "media_wall",
                                  contact_json(r, GRIND_MEDIA_WALL)));
    json_object_set_new(o, "classes", classes);
    json_object_set_new(o, "psd", psd);
    json_object_set_new(o, "target_x50_um", num(r->target_x50_um));
    json_object_set_new(o, "time_to_target_s", num(r->time_to_target_s));
    json_object_set_new(o, "energy_to_target_j_per_kg",
                        num(r->energy_to_target_j_per_kg));
    json_object_set_new(o, "energy_to_target_normal_j_per_kg",
                        num(r->energy_to_target_normal_j_per_kg));
    json_object_set_new(o, "warnings", warnings);
    return o;
}

int grind_json_measurement(const json_t *obj, const char *path,
                           struct grind_fit_meas *out,
                           const json_t **conditions, struct codec_error *err)
{
    static const char *const keys[] = {
        "conditions", "powder", "t_s", "sizes_um", "passing", "sigma", NULL};
    static struct grind_fit_meas zero;
    struct grind_fit_meas m = zero;
    char sub[160];
    int np = 0, ns = 0;
    const json_t *sigma;

    if (only(obj, path, keys, err) != 0)
        return -1;
    *conditions = json_object_get(obj, "conditions");
    if (*conditions == NULL ||
        !(json_is_object(*conditions) || json_is_integer(*conditions))) {
        fail(err, path, "conditions",
             "expected a job spec, {spec, result} or a job id");
        return -1;
    }
    join(sub, sizeof sub, path, "powder");
    if (grind_json_powder(json_object_get(obj, "powder"), sub, 0, &m.powder,
                          err) != 0 ||
        get_num(json_object_get(obj, "t_s"), path, "t_s", &m.t_s, err) ||
        get_array(json_object_get(obj, "sizes_um"), path, "sizes_um",
                  m.sizes_um, GRIND_FIT_MAX_POINTS, &m.n, err) ||
        get_array(json_object_get(obj, "passing"), path, "passing", m.passing,
                  GRIND_FIT_MAX_POINTS, &np, err))
        return -1;
    if (np != m.n) {
        fail(err, path, "passing", "must have one value per size in sizes_um");
        return -1;
    }
    sigma = json_object_get(obj, "sigma");
    if (json_is_array(sigma)) {
        if (get_array(sigma, path, "sigma", m.sigma, GRIND_FIT_MAX_POINTS, &ns,
                      err) != 0)
            return -1;
        if (ns != m.n) {
            fail(err, path, "sigma", "must be one number or one per size");
            return -1;
        }
    } else {
        double s;
        if (get_num(sigma, path, "sigma", &s, err) != 0)
            return -1;
        for (int k = 0; k < m.n; k++)
            m.sigma[k] = s;
    }
    m.condition = -1;
    *out = m;
    return 0;
}

int grind_json_fit_params(const json_t *v, const char *path,
                          struct grind_fit_params *out, struct codec_error *err)
{
    struct grind_fit_params p;
    char idx[64];
    size_t i;
    const json_t *e;

    memset(&p, 0, sizeof p);
    if (v != NULL && !json_is_null(v)) {
        if (!json_is_array(v)) {
            fail(err, "", path,
                 "expected an array of parameter names (\"phi\", "
                 "\"gamma\", \"beta\")");
            return -1;
        }
        json_array_foreach(v, i, e)
        {
            int k = grind_fit_param_parse(json_string_value(e));
            if (k < 0) {
                snprintf(idx, sizeof idx, "%.40s[%zu]", path, i);
                fail(err, "", idx,
                     "unknown parameter (phi, gamma, beta; f_mat_kg_per_j_m "
                     "and x_wmin_j_m_per_kg are always fitted)");
                return -1;
            }
            p.fit[k] = 1;
        }
    }
    *out = p;
    return 0;
}

/* The correlations of the fitted parameters: {parameters, matrix}. */
static json_t *fit_correlations(const struct grind_fit_result *f)
{
    json_t *names = json_array(), *rows = json_array();

    for (int a = 0; a < GRIND_FIT_NPARAM; a++) {
        if (!f->fitted[a])
            continue;
        json_t *row = json_array();
        json_array_append_new(
            names, json_string(grind_fit_param_name((enum grind_fit_param)a)));
        for (int b = 0; b < GRIND_FIT_NPARAM; b++)
            if (f->fitted[b])
                json_array_append_new(row, num(f->corr[a][b]));
        json_array_append_new(rows, row);
    }
    return json_pack("{s:o,s:o}", "parameters", names, "matrix", rows);
}

json_t *grind_json_fit(const struct grind_fit_result *f,
                       const struct grind_fit_problem *pr,
                       const struct grind_fit_curves *c)
{
    json_t *held = json_array();

    for (int k = 0; held != NULL && k < f->nheldout; k++)
        json_array_append_new(
            held,
            json_pack("{s:i,s:o,s:o}", "condition", f->heldout[k].condition,
                      "rms_passing", num(f->heldout[k].rms_passing),
                      "x50_rel_error", num(f->heldout[k].x50_rel_error)));
    json_t *fitted = json_array(), *curves = NULL;
    for (int i = 0; c != NULL && pr != NULL && i < c->nmeas; i++) {
        if (curves == NULL && (curves = json_array()) == NULL)
            break;
        json_array_append_new(
            curves,
            json_pack("{s:i,s:i,s:o,s:o,s:o}", "measurement", i, "condition",
                      pr->meas[i].condition, "t_s", num(pr->meas[i].t_s),
                      "sizes_um", array_of(c->size_um[i], c->n[i]), "passing",
                      array_of(c->passing[i], c->n[i])));
    }
    for (int a = 0; fitted != NULL && a < GRIND_FIT_NPARAM; a++)
        if (f->fitted[a])
            json_array_append_new(fitted, json_string(grind_fit_param_name(
                                              (enum grind_fit_param)a)));
    return json_pack(
        "{s:s,s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:o,s:i,s:i,s:i,s:o,s:o}",
        "model", "vogel_peukert", "f_mat_kg_per_j_m", num(f->f_mat_kg_per_j_m),
        "x_wmin_j_m_per_kg", num(f->x_wmin_j_m_per_kg), "breakage_function",
        json_pack("{s:o,s:o,s:o}", "phi", num(f->value[GRIND_FIT_PHI]), "gamma",
                  num(f->value[GRIND_FIT_GAMMA]), "beta",
                  num(f->value[GRIND_FIT_BETA])),
        "fitted", fitted, "stderr",
        json_pack("{s:o,s:o,s:o,s:o,s:o}", "f_mat_kg_per_j_m",
                  num(f->f_mat_stderr), "x_wmin_j_m_per_kg",
                  num(f->x_wmin_stderr), "phi", num(f->stderr_[GRIND_FIT_PHI]),
                  "gamma", num(f->stderr_[GRIND_FIT_GAMMA]), "beta",
                  num(f->stderr_[GRIND_FIT_BETA])),
        "correlation", num(f->correlation), "correlations", fit_correlations(f),
        "identifiable", json_boolean(f->identifiable), "not_identifiable",
        f->identifiable ? json_null() : json_string(f->why_not), "chi2",
        num(f->chi2), "reduced_chi2", num(f->dof > 0 ? f->chi2 / f->dof : NAN),
        "npoints", f->npoints, "dof", f->dof, "iterations", f->iterations,
        "heldout", held, "curves", curves ? curves : json_array());
}
