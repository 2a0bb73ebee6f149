/*
 * jobs.c — see jobs.h. Duplicate submissions are the common case for
 * planning scripts that re-ask the same question, so a spec whose live job
 * exists (and, for a client, is marked as asked for already) is answered
 * from a read-only lookup, without taking the write lock; only a miss, a
 * first client ask of a module's job, or an Idempotency-Key (which must be
 * recorded) goes through store_job_submit's BEGIN IMMEDIATE transaction,
 * which repeats the lookup under the lock.
 */
#include "jobs.h"

#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "config.h"
#include "cost.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/util/spec_hash.h"
#include "executor.h"
#include "job_output.h"

int jobs_spec_encode(const struct ms_spec *spec, char **out_json,
                     char out_hash[65])
{
    char *canon = codec_spec_canonical(spec);
    json_t *obj = NULL;
    char *text = NULL;
    int rc = -1;

    if (canon == NULL)
        goto out;
    if (spec_hash(canon, out_hash) != 0)
        goto out;
    obj = codec_spec_to_json(spec);
    if (obj == NULL)
        goto out;
    text = jsonout_dump(obj, NULL);
    if (text == NULL)
        goto out;
    *out_json = text;
    rc = 0;
out:
    json_decref(obj);
    free(canon);
    return rc;
}

enum store_err jobs_submit(struct app *app, struct store_conn *c,
                           const struct ms_spec *spec,
                           const struct jobs_ask *ask,
                           struct jobs_submit_out *out)
{
    static const struct jobs_ask module = {.client = 0};
    struct store_conn *own = NULL;
    struct jobs_submit_out res = {0};
    struct store_submit_out so;
    char *json = NULL;
    char hash[65];
    enum store_err e;
    int client = 0;

    if (ask == NULL)
        ask = &module;
    if (jobs_spec_encode(spec, &json, hash) != 0)
        return STORE_ENOMEM;
    if (c == NULL)
        c = own = store_acquire(app->store);
    if (ask->idem_key == NULL) {
        e = store_job_find_live(c, hash, &res.id, &client);
        if (e == STORE_OK && (client || !ask->client)) {
            res.existing = 1;
            res.status = 200;
            goto out;
        }
        if (e != STORE_OK && e != STORE_ENOTFOUND)
            goto out;
    }
    {
        struct store_submit in = {
            .mill = spec->mill,
            .spec_json = json,
            .spec_hash = hash,
            .idem_principal =
                ask->idem_key ? (ask->principal ? ask->principal : "") : NULL,
            .idem_key = ask->idem_key,
            .max_queue = app->cfg->max_queue,
            .max_attempts = app->cfg->max_attempts,
            .idem_ttl_s = app->cfg->idempotency_ttl_s,
            .client = ask->client,
            .cost = cost_of(spec),
            .owner = ask->charge ? ask->charge->owner : NULL,
            .max_owner_cost = ask->charge ? ask->charge->max_owner_cost : 0,
            .out_quota = ask->charge ? ask->charge->out : NULL,
            .out_over = ask->charge ? ask->charge->over : NULL,
        };
        job_output_bytes(app->cfg, spec, in.out_bytes);
        e = store_job_submit(c, &in, &so);
    }
    if (e != STORE_OK)
        goto out;
    res.id = so.id;
    res.existing = so.outcome == STORE_EXISTING;
    res.replayed = so.replayed;
    /* the store says what happened; HTTP's words for it are ours */
    res.status = so.outcome == STORE_EXISTING ? 200 : 202;
    if (so.outcome == STORE_NEW && !so.replayed)
        executor_ring(app->exec);
out:
    if (own != NULL)
        store_release(app->store, own);
    free(json);
    if (e == STORE_OK)
        *out = res;
    return e;
}
