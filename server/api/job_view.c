/*
 * job_view.c — see job_view.h. The cache is direct-mapped by job id, one
 * mutex per slot, so readers of different jobs never contend.
 */
#include "job_view.h"

#include <jansson.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cost.h"
#include "millsim/codec/jsonout.h"
#include "util.h"

#define JOB_VIEW_CACHE_SLOTS 1024 /* ~4 KiB per job */

struct job_view_slot {
    pthread_mutex_t mu;
    int64_t id;
    char *text;
    size_t len;
    char etag[ETAG_LEN];
};

static struct job_view_slot job_view_cache[JOB_VIEW_CACHE_SLOTS];
static pthread_once_t job_view_cache_once = PTHREAD_ONCE_INIT;

static void job_view_cache_init(void)
{
    for (size_t i = 0; i < JOB_VIEW_CACHE_SLOTS; i++)
        pthread_mutex_init(&job_view_cache[i].mu, NULL);
}

char *job_view_cache_get(int64_t id, size_t *out_len, char out_etag[ETAG_LEN])
{
    struct job_view_slot *s;
    char *copy = NULL;

    pthread_once(&job_view_cache_once, job_view_cache_init);
    s = &job_view_cache[(uint64_t)id % JOB_VIEW_CACHE_SLOTS];
    pthread_mutex_lock(&s->mu);
    if (s->id == id && s->text != NULL) {
        copy = malloc(s->len + 1);
        if (copy != NULL) {
            memcpy(copy, s->text, s->len + 1);
            *out_len = s->len;
            memcpy(out_etag, s->etag, ETAG_LEN);
        }
    }
    pthread_mutex_unlock(&s->mu);
    return copy;
}

void job_view_cache_put(const struct store_job *job, const char *text,
                        size_t len, const char *etag)
{
    struct job_view_slot *s;
    char *copy;

    if (job->state != STORE_DONE || text == NULL)
        return;
    pthread_once(&job_view_cache_once, job_view_cache_init);
    copy = malloc(len + 1);
    if (copy == NULL)
        return;
    memcpy(copy, text, len + 1);
    s = &job_view_cache[(uint64_t)job->id % JOB_VIEW_CACHE_SLOTS];
    pthread_mutex_lock(&s->mu);
    free(s->text);
    s->id = job->id;
    s->text = copy;
    s->len = len;
    snprintf(s->etag, sizeof s->etag, "%s", etag);
    pthread_mutex_unlock(&s->mu);
}

void job_view_cache_clear(void)
{
    pthread_once(&job_view_cache_once, job_view_cache_init);
    for (size_t i = 0; i < JOB_VIEW_CACHE_SLOTS; i++) {
        pthread_mutex_lock(&job_view_cache[i].mu);
        free(job_view_cache[i].text);
        job_view_cache[i].text = NULL;
        job_view_cache[i].id = 0;
        pthread_mutex_unlock(&job_view_cache[i].mu);
    }
}

void job_view_cache_drop(int64_t id)
{
    struct job_view_slot *s;

    pthread_once(&job_view_cache_once, job_view_cache_init);
    s = &job_view_cache[(uint64_t)id % JOB_VIEW_CACHE_SLOTS];
    pthread_mutex_lock(&s->mu);
    if (s->id == id) {
        free(s->text);
        s->text = NULL;
        s->id = 0;
    }
    pthread_mutex_unlock(&s->mu);
}

/* Append s as a JSON string literal. */
static void job_view_sb_string(struct strbuf *sb, const char *s)
{
    json_t *j = json_string(s);
    char *t = j ? json_dumps(j, JSON_ENCODE_ANY) : NULL;

    strbuf_puts(sb, t ? t : "\"(not UTF-8)\"");
    free(t);
    json_decref(j);
}

static void job_view_sb_time(struct strbuf *sb, const char *key, int64_t ms)
{
    char ts[40];

    if (ms <= 0) {
        strbuf_printf(sb, ",\"%s\":null", key);
        return;
    }
    util_format_time(ms, ts, sizeof ts);
    strbuf_printf(sb, ",\"%s\":\"%s\"", key, ts);
}

/* Whether spec (the stored canonical text) asks for frames: its
 * output.frames is an object (docs/frames.md#the-service). */
static int job_view_has_frames(const char *spec)
{
    json_t *root = spec ? json_loads(spec, 0, NULL) : NULL;
    json_t *out = json_object_get(root, "output");
    int has = json_is_object(json_object_get(out, "frames"));

    json_decref(root);
    return has;
}

/* The job object from its "{" through links, without the closing "}". */
static void job_view_render_head_sb(const struct store_job *job,
                                    struct strbuf *sb)
{
    const char *state = store_state_name(job->state);
    int64_t cost;

    strbuf_printf(sb,
                  "{\"id\":%lld,\"state\":\"%s\",\"progress\":%.4g,"
                  "\"mill\":\"%s\"",
                  (long long)job->id, state ? state : "unknown", job->progress,
                  job->mill);
    job_view_sb_time(sb, "created_at", job->created_at);
    job_view_sb_time(sb, "started_at", job->started_at);
    job_view_sb_time(sb, "finished_at", job->finished_at);
    strbuf_printf(sb,
                  ",\"attempts\":%d,\"max_attempts\":%d,"
                  "\"cancel_requested\":%s",
                  job->attempts, job->max_attempts,
                  job->cancel_requested ? "true" : "false");
    cost = job->cost >= 0 ? job->cost : cost_of_json(job->spec);
    if (cost >= 0)
        strbuf_printf(sb, ",\"cost\":{\"particle_steps\":%lld}",
                      (long long)cost);
    else
        strbuf_puts(sb, ",\"cost\":null");
    if (job->state == STORE_QUEUED && job->queue_position > 0)
        strbuf_printf(sb, ",\"queue_position\":%lld",
                      (long long)job->queue_position);
    else
        strbuf_puts(sb, ",\"queue_position\":null");
    /* Where it runs (ran): null until claimed; the Slurm task's id once
     * sbatch's answer is stored. Both come from the database only. */
    strbuf_puts(sb, ",\"executor\":");
    if (job->executor[0] != '\0')
        job_view_sb_string(sb, job->executor);
    else
        strbuf_puts(sb, "null");
    /* the public name of the run id: only Slurm gives one (store.h) */
    strbuf_puts(sb, ",\"slurm_job_id\":");
    if (job->run_id[0] != '\0')
        job_view_sb_string(sb, job->run_id);
    else
        strbuf_puts(sb, "null");
    strbuf_puts(sb, ",\"error\":");
    if (job->error != NULL)
        job_view_sb_string(sb, job->error);
    else
        strbuf_puts(sb, "null");
    /* the collision log, only for a job that keeps one
     * (docs/collisions.md#the-service) */
    if (job->has_coll_log)
        strbuf_printf(sb,
                      ",\"collisions\":{\"events\":%lld,\"kept\":%lld,"
                      "\"truncated\":%s,\"complete\":%s}",
                      (long long)job->coll_events, (long long)job->coll_kept,
                      job->coll_kept < job->coll_events ? "true" : "false",
                      job->coll_complete ? "true" : "false");
    /* the frames and collision log were deleted by --retain-outputs
     * (docs/service.md#retention) */
    if (job->outputs_removed_at > 0) {
        strbuf_puts(sb, ",\"outputs_removed\":{\"by\":\"retention\"");
        job_view_sb_time(sb, "at", job->outputs_removed_at);
        strbuf_puts(sb, "}");
    }
    strbuf_printf(sb,
                  ",\"links\":{\"self\":\"/v1/jobs/%lld\","
                  "\"spectrum\":\"/v1/jobs/%lld/spectrum\"",
                  (long long)job->id, (long long)job->id);
    if (job->has_coll_log)
        strbuf_printf(sb, ",\"collisions\":\"/v1/jobs/%lld/collisions.csv\"",
                      (long long)job->id);
    /* every frame file in one tar; the single files are under
     * /v1/jobs/{id}/frames/ (run.pvd first); none once retention
     * removed them */
    if (job_view_has_frames(job->spec) && job->outputs_removed_at <= 0)
        strbuf_printf(sb, ",\"frames\":\"/v1/jobs/%lld/frames.tar\"",
                      (long long)job->id);
    strbuf_puts(sb, "}");
}

void job_view_render_sb(const struct store_job *job, struct strbuf *sb)
{
    job_view_render_head_sb(job, sb);
    strbuf_puts(sb, ",\"spec\":");
    strbuf_puts(sb, job->spec ? job->spec : "null");
    strbuf_puts(sb, ",\"result\":");
    strbuf_puts(sb,
                job->state == STORE_DONE && job->result ? job->result : "null");
    strbuf_puts(sb, "}");
}

/* ------------------------------------------------------------ summary */

/* The members named in keys (NULL-terminated) of obj, those absent as
 * null; a nested "a.b" is not supported: callers pick objects whole. */
static json_t *job_view_pick(const json_t *obj, const char *const *keys)
{
    json_t *o = json_object();

    for (size_t i = 0; o != NULL && keys[i] != NULL; i++) {
        json_t *v = obj ? json_object_get(obj, keys[i]) : NULL;
        json_object_set_new(o, keys[i], v ? json_incref(v) : json_null());
    }
    return o;
}

/* The summary of a stored result: everything the list shows, without the
 * spectrum, the per-contact split and the performance block. */
static json_t *job_view_result_summary(const char *text)
{
    static const char *const top[] = {"media_count",
                                      "timestep_s",
                                      "collision_frequency_hz",
                                      "stressing_energy_j",
                                      "power_w",
                                      "stderr",
                                      "measured_s",
                                      "batches",
                                      "warnings",
                                      NULL};
    static const char *const eb[] = {"residual_rel", NULL};
    json_t *r = json_loads(text, 0, NULL), *o;

    if (r == NULL)
        return NULL;
    o = job_view_pick(r, top);
    if (o != NULL)
        json_object_set_new(
            o, "energy_balance",
            job_view_pick(json_object_get(r, "energy_balance"), eb));
    if (o != NULL && json_is_null(json_object_get(o, "warnings")))
        json_object_set_new(o, "warnings", json_array());
    json_decref(r);
    return o;
}

/* The setting of a stored spec: what tells two jobs of one list apart. */
static json_t *job_view_spec_summary(const char *text)
{
    static const char *const keys[] = {
        "mill",          "speed_rpm",   "media_diameter_mm",
        "filling_ratio", "media_count", "speed_ratio",
        "seed",          "time",        "contact",
        "chamber",       NULL};
    json_t *sp = json_loads(text, 0, NULL), *o;

    if (sp == NULL)
        return NULL;
    o = job_view_pick(sp, keys);
    json_decref(sp);
    return o;
}

void job_view_render_summary_sb(const struct store_job *job, struct strbuf *sb,
                                int64_t now_ms)
{
    json_t *spec = job->spec ? job_view_spec_summary(job->spec) : NULL;
    json_t *res = job->state == STORE_DONE && job->result
                      ? job_view_result_summary(job->result)
                      : NULL;
    char *st = spec ? jsonout_dump(spec, NULL) : NULL;
    char *rt = res ? jsonout_dump(res, NULL) : NULL;

    /* The job object up to its links, then the summaries instead. */
    job_view_render_head_sb(job, sb);
    if (job->state == STORE_RUNNING && job->started_at > 0 &&
        job->progress >= 0.01 && job->progress < 1.0) {
        double el = (double)(now_ms - job->started_at) / 1000.0;
        strbuf_printf(sb, ",\"eta_s\":%.1f",
                      el > 0 ? el * (1.0 - job->progress) / job->progress
                             : 0.0);
    } else {
        strbuf_puts(sb, ",\"eta_s\":null");
    }
    strbuf_printf(sb, ",\"warned\":%s,\"spec\":%s,\"result\":%s}",
                  job->warnings > 0 ? "true" : "false", st ? st : "null",
                  rt ? rt : "null");
    if ((job->spec && st == NULL) ||
        (job->state == STORE_DONE && job->result && rt == NULL))
        sb->failed = 1;
    free(st);
    free(rt);
    json_decref(spec);
    json_decref(res);
}

char *job_view_render(const struct store_job *job, size_t *out_len)
{
    struct strbuf sb;

    strbuf_init(&sb, 64 * 1024 * 1024);
    job_view_render_sb(job, &sb);
    return strbuf_finish(&sb, out_len);
}
