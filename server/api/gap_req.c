/*
 * gap_req.c — see gap_req.h.
 *
 * Queueing: runs go through jobs_submit one by one (each new job its own
 * short transaction, as a module's run: not client-requested), so
 * identical specs — within the plan, across diagnoses, or of earlier jobs
 * — reuse the stored job. A new diagnosis is first checked against the
 * cost limits (at most --max-jobs-per-request runs, each at most
 * --max-job-cost; 422, nothing queued). If the queue fills half-way, or
 * the client's queued cost reaches --max-client-cost, the answer is 429
 * and the jobs already queued stay; a retry reuses them.
 */
#include "gap_req.h"

#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cost.h"
#include "gap_settle.h"
#include "jobs.h"
#include "millsim/codec/gap_json.h"
#include "millsim/codec/jsonout.h"
#include "util.h"
#include "millsim/util/sha256.h"

int gap_req_set_parse(struct http_req *req, const json_t *root,
                      const char *prefix, struct gap_set *out)
{
    struct codec_error ce;
    char field[200];

    if (gap_json_set_from(root, out, &ce) == 0)
        return 0;
    if (ce.field[0] != '\0') {
        snprintf(field, sizeof field, "%s%s", prefix, ce.field);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field,
                           NULL, "%s: %s", field, ce.message);
        return -1;
    }
    /* A whole-set problem ("measurements: need at least 2 (got 1)"): the
     * path is the message's leading "name:", when it has one. */
    size_t n = strspn(ce.message, "abcdefghijklmnopqrstuvwxyz_");
    if (n > 0 && ce.message[n] == ':')
        snprintf(field, sizeof field, "%s%.*s", prefix, (int)n, ce.message);
    else
        snprintf(field, sizeof field, "%.*s", (int)strcspn(prefix, "."),
                 prefix);
    http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field, NULL,
                       "%s%s", prefix, ce.message);
    return -1;
}

int gap_req_exp_store(struct http_req *req, struct store_conn *c,
                      const json_t *root, const struct gap_set *set,
                      int64_t *out_id, int *out_existing)
{
    struct gap_opts o;
    struct gap_plan plan = {0};
    char *canon = NULL, *body = NULL, hash[65], msg[256];
    enum store_err e;
    int rc = -1;

    gap_opts_defaults(&o);
    if (gap_plan_make(set, &o, &plan, msg, sizeof msg) != MS_OK) {
        http_reply_problem(
            req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-plan", "measurements",
            NULL, "the DEM runs of this set cannot be planned: %s", msg);
        goto out;
    }
    canon = json_dumps(root,
                       JSON_COMPACT | JSON_SORT_KEYS | JSON_REAL_PRECISION(17));
    body = jsonout_dump(root, NULL);
    if (canon == NULL || body == NULL ||
        sha256_hex(canon, strlen(canon), hash) != 0) {
        http_reply_store_error(req, STORE_ENOMEM, "encode the experiment set");
        goto out;
    }
    e = store_gap_exp_put(c, set->name, body, hash, set->n, plan.n_conditions,
                          out_id, out_existing);
    if (e != STORE_OK) {
        http_reply_store_error(req, e, "store the experiment set");
        goto out;
    }
    rc = 0;
out:
    gap_plan_cleanup(&plan);
    free(canon);
    free(body);
    return rc;
}

static int gap_req_key_ok(const char *key, const char *const *keys)
{
    for (size_t i = 0; keys[i] != NULL; i++)
        if (strcmp(key, keys[i]) == 0)
            return 1;
    return 0;
}

int gap_req_decode(struct http_req *req, const json_t *body,
                   const char *const *keys, const char *keys_msg,
                   struct gap_req *r)
{
    const json_t *eid = json_object_get(body, "experiment_id");
    struct codec_error ce;
    const char *key;
    json_t *v;

    json_object_foreach((json_t *)body, key, v)
    {
        if (!gap_req_key_ok(key, keys)) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", key,
                               NULL, "%s: unknown field (%s)", key, keys_msg);
            return -1;
        }
    }
    r->inline_ = json_object_get(body, "experiment");
    if ((eid != NULL) == (r->inline_ != NULL)) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           "experiment_id", NULL,
                           "give exactly one of experiment_id (a stored set, "
                           "POST /v1/experiments) or experiment (the set "
                           "itself)");
        return -1;
    }
    if (eid != NULL && (!json_is_integer(eid) || json_integer_value(eid) < 1)) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           "experiment_id", NULL,
                           "experiment_id: expected an id (integer >= 1)");
        return -1;
    }
    r->exp_id = eid ? (int64_t)json_integer_value(eid) : 0;
    if (gap_json_opts_from(json_object_get(body, "options"), &r->opts, &ce) !=
        0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", ce.field,
                           NULL, "%s: %s", ce.field, ce.message);
        return -1;
    }
    if (r->inline_ != NULL &&
        gap_req_set_parse(req, r->inline_, "experiment.", &r->set) != 0)
        return -1;
    return 0;
}

int gap_req_set(struct http_req *req, struct store_conn *c, struct gap_req *r)
{
    struct store_gap_exp e;
    struct codec_error ce;
    enum store_err err;
    json_t *root;
    int existing, bad;

    if (r->inline_ != NULL)
        return gap_req_exp_store(req, c, r->inline_, &r->set, &r->exp_id,
                                 &existing);
    if ((err = store_gap_exp_get(c, r->exp_id, &e)) != STORE_OK) {
        http_reply_store_problem(req, err, NULL, "experiment_id", NULL,
                                 err == STORE_ENOTFOUND
                                     ? "experiment_id: no experiment set %lld"
                                     : "could not read experiment set %lld",
                                 (long long)r->exp_id);
        return -1;
    }
    root = json_loads(e.body, 0, NULL);
    bad = root == NULL || gap_json_set_from(root, &r->set, &ce) != 0;
    json_decref(root);
    store_gap_exp_cleanup(&e);
    if (bad) {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           "experiment_id", NULL,
                           "experiment set %lld no longer validates: %s: %s",
                           (long long)r->exp_id, root ? ce.field : "",
                           root ? ce.message : "unreadable");
        return -1;
    }
    return 0;
}

/* The plan against the cost limits (cost.h), before any run is queued:
 * at most --max-jobs-per-request runs, each at most --max-job-cost. 0, or
 * -1 after replying 422. */
static int gap_req_cost_ok(struct http_req *req, const struct gap_plan *plan)
{
    if (cost_check_count(req, plan->n_runs, "options") != 0)
        return -1;
    for (size_t i = 0; i < plan->n_runs; i++) {
        char what[48];
        snprintf(what, sizeof what, "run %zu: ", i);
        if (cost_check_job(req, &plan->runs[i].spec, what, NULL) != 0)
            return -1;
    }
    return 0;
}

static const char *gap_run_kind_name(enum gap_run_kind k)
{
    return k == GAP_RUN_FRICTION      ? "friction"
           : k == GAP_RUN_RESTITUTION ? "restitution"
                                      : "base";
}

/* A run of the plan and its cost, for the queueing order. */
struct gap_req_cost {
    double cost;
    size_t i;
};

static int gap_req_cost_cmp(const void *a, const void *b)
{
    const struct gap_req_cost *x = a, *y = b;

    if (x->cost != y->cost)
        return x->cost > y->cost ? -1 : 1;
    return x->i < y->i ? -1 : x->i > y->i;
}

/* The plan's run indices, costliest first (ms_spec_particle_steps; ties
 * by index): the workers claim the lowest job id first, so queueing in
 * this order runs the longest jobs first and no worker idles through a
 * long tail (the longest-processing-time-first rule, as cli/runpool.c).
 * NULL when out of memory. */
static size_t *gap_req_order(const struct gap_plan *plan)
{
    struct gap_req_cost *c = calloc(plan->n_runs + 1, sizeof *c);
    size_t *order = calloc(plan->n_runs + 1, sizeof *order);

    if (c == NULL || order == NULL) {
        free(c);
        free(order);
        return NULL;
    }
    for (size_t i = 0; i < plan->n_runs; i++) {
        double k = ms_spec_particle_steps(&plan->runs[i].spec);
        c[i] = (struct gap_req_cost){k >= 0.0 ? k : 0.0, i};
    }
    qsort(c, plan->n_runs, sizeof *c, gap_req_cost_cmp);
    for (size_t i = 0; i < plan->n_runs; i++)
        order[i] = c[i].i;
    free(c);
    return order;
}

/* Queue every run of the plan (as a module's runs; the costliest first)
 * and store the diagnosis with its links, settled at once when its runs
 * are all final already. Its id into *out_id; -1 after replying. */
static int gap_req_queue(struct http_req *req, struct store_conn *c,
                         int64_t exp_id, const char *options,
                         const struct gap_plan *plan, int64_t *out_id)
{
    struct store_gap_link *links = calloc(plan->n_runs, sizeof *links);
    size_t *order = gap_req_order(plan);
    enum store_err e = links && order ? STORE_OK : STORE_ENOMEM;
    struct store_charge charge = cost_charge(req);
    struct jobs_ask ask = {.client = 0, .charge = &charge};
    int rc = -1;

    for (size_t k = 0; e == STORE_OK && k < plan->n_runs; k++) {
        size_t i = order[k];
        struct jobs_submit_out so;
        e = jobs_submit(http_req_app(req), c, &plan->runs[i].spec, &ask, &so);
        if (e != STORE_OK) {
            http_reply_store_error(req, e,
                                   "queue the diagnosis's runs (those queued "
                                   "so far stay queued and a retry reuses "
                                   "them)");
            goto out;
        }
        links[i] = (struct store_gap_link){
            .job_id = so.id,
            .condition = (int64_t)plan->runs[i].condition,
            .kind = gap_run_kind_name(plan->runs[i].kind),
            .value = plan->runs[i].value,
        };
    }
    if (e == STORE_OK)
        e = store_gap_diag_create(c, exp_id, options, links, plan->n_runs,
                                  gap_settle_tx, NULL, out_id);
    if (e != STORE_OK) {
        http_reply_store_error(req, e, "store the diagnosis");
        goto out;
    }
    rc = 0;
out:
    free(links);
    free(order);
    return rc;
}

int gap_req_diagnosis(struct http_req *req, struct store_conn *c,
                      struct gap_req *r, int64_t *out_id, int *out_found)
{
    struct gap_plan plan = {0};
    json_t *oj = NULL;
    char *options = NULL, msg[256];
    enum store_err err;
    int rc = -1;

    if (gap_plan_make(&r->set, &r->opts, &plan, msg, sizeof msg) != MS_OK) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           "options", NULL,
                           "options: the DEM runs cannot be planned with "
                           "these options: %s",
                           msg);
        goto out;
    }
    oj = gap_json_opts_to(&r->opts);
    if ((options = oj ? jsonout_dump(oj, NULL) : NULL) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "encode the options");
        goto out;
    }
    err = store_gap_diag_find(c, r->exp_id, options, out_id);
    if (err == STORE_OK) {
        *out_found = 1;
        rc = 0;
        goto out;
    }
    if (err != STORE_ENOTFOUND) {
        http_reply_store_error(req, err, "look up the diagnoses");
        goto out;
    }
    if (gap_req_cost_ok(req, &plan) == 0 &&
        gap_req_queue(req, c, r->exp_id, options, &plan, out_id) == 0) {
        *out_found = 0;
        rc = 0;
    }
out:
    gap_plan_cleanup(&plan);
    json_decref(oj);
    free(options);
    return rc;
}

void gap_req_count(const struct store_gap_runs *r, struct gap_req_counts *k)
{
    memset(k, 0, sizeof *k);
    for (size_t i = 0; i < r->n; i++) {
        size_t j = 0;
        while (j < i && r->v[j].job_id != r->v[i].job_id)
            j++;
        if (j < i)
            continue; /* a job shared by two runs counts once */
        k->jobs++;
        if (r->v[i].state == STORE_QUEUED)
            k->queued++;
        else if (r->v[i].state == STORE_RUNNING)
            k->running++;
        else if (r->v[i].state == STORE_DONE)
            k->done++;
        else
            k->failed++;
    }
}

const char *gap_req_state(const struct store_gap_diag *d,
                          const struct gap_req_counts *k, double *progress)
{
    *progress = d->state == STORE_GAP_DONE ? 1.0
                : k->jobs                  ? (double)k->done / (double)k->jobs
                                           : 0.0;
    if (d->state == STORE_GAP_PENDING)
        return k->running + k->done > 0 ? "running" : "queued";
    return store_gap_state_name(d->state);
}

json_t *gap_req_job_ids(const struct store_gap_runs *runs)
{
    json_t *ids = json_array();

    for (size_t i = 0; i < runs->n; i++) {
        size_t j = 0;
        while (j < i && runs->v[j].job_id != runs->v[i].job_id)
            j++;
        if (j == i)
            json_array_append_new(ids,
                                  json_integer((json_int_t)runs->v[i].job_id));
    }
    return ids;
}

json_t *gap_req_warnings(const json_t *report)
{
    json_t *w = json_object_get(report, "warnings");

    if (report == NULL || json_is_null(report))
        return json_null();
    return json_is_array(w) ? json_deep_copy(w) : json_array();
}

json_t *gap_req_time(int64_t ms)
{
    char ts[32];

    if (ms <= 0)
        return json_null();
    util_format_time(ms, ts, sizeof ts);
    return json_string(ts);
}

void gap_req_cleanup(struct gap_req *r)
{
    gap_set_cleanup(&r->set);
}
