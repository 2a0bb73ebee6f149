/*
 * store_outputs.c — see store_outputs.h. The rules are those at the top of
 * store.c.
 */
#include "store_outputs.h"

#include "store_int.h"
#include "util.h"

static const char *const q_sql[Q_COUNT] = {
    /* both sums read only the rows of jobs_outputs_held (0019) */
    [Q_OUT_SUM_ALL] = "SELECT coalesce(sum(frames_bytes), 0), "
                      "coalesce(sum(collisions_bytes), 0) FROM jobs "
                      "WHERE frames_bytes + collisions_bytes > 0",
    [Q_OUT_SUM_OWNER] = "SELECT coalesce(sum(frames_bytes), 0), "
                        "coalesce(sum(collisions_bytes), 0) FROM jobs "
                        "WHERE frames_bytes + collisions_bytes > 0 "
                        "AND owner = ?1",
    [Q_OUT_EXPIRE_PICK] = "SELECT id, frames_bytes + collisions_bytes "
                          "FROM jobs WHERE frames_bytes + collisions_bytes > 0 "
                          "AND state IN ('done', 'failed') "
                          "AND finished_at < ?1 "
                          "ORDER BY finished_at LIMIT 1",
    [Q_OUT_EXPIRE_FRAMES] = "DELETE FROM job_frames WHERE job_id = ?1",
    [Q_OUT_EXPIRE_COLL] = "DELETE FROM job_collisions WHERE job_id = ?1",
    [Q_OUT_EXPIRE_LOG] = "DELETE FROM job_collision_logs WHERE job_id = ?1",
    [Q_OUT_EXPIRE_MARK] = "UPDATE jobs SET frames_bytes = 0, "
                          "collisions_bytes = 0, outputs_removed_at = ?2, "
                          "row_version = row_version + 1 WHERE id = ?1",
    [Q_OUT_REMOVED_AT] = "SELECT coalesce(outputs_removed_at, 0) FROM jobs "
                         "WHERE id = ?1",
};

#define STMT(c, q) store_stmt((c), (q), q_sql[q])

/* The (frames, collisions) bytes charged in total (owner NULL) or to
 * owner. */
static enum store_err sums(struct store_conn *c, const char *owner,
                           long long out[2])
{
    sqlite3_stmt *s = STMT(c, owner ? Q_OUT_SUM_OWNER : Q_OUT_SUM_ALL);
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    if (owner != NULL)
        sqlite3_bind_text(s, 1, owner, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        out[0] = sqlite3_column_int64(s, 0);
        out[1] = sqlite3_column_int64(s, 1);
    } else {
        err = store_map(c, rc, "outputs_sum");
        if (err == STORE_OK)
            err = STORE_EIO;
    }
    store_done(s);
    return err;
}

enum store_err store_outputs_check(struct store_conn *c, const char *owner,
                                   const struct store_out_quota *q,
                                   enum store_out_over *over)
{
    long long v[2];
    enum store_err err;
    enum store_out_over o = STORE_OUT_OVER_NONE;

    if (q == NULL)
        return STORE_OK;
    if ((err = sums(c, NULL, v)) != STORE_OK)
        return err;
    if (v[0] > q->max_frames)
        o = STORE_OUT_OVER_FRAMES;
    else if (v[1] > q->max_collisions)
        o = STORE_OUT_OVER_COLLISIONS;
    if (o == STORE_OUT_OVER_NONE && owner != NULL) {
        if ((err = sums(c, owner, v)) != STORE_OK)
            return err;
        if (v[0] > q->max_client_frames)
            o = STORE_OUT_OVER_CLIENT_FRAMES;
        else if (v[1] > q->max_client_collisions)
            o = STORE_OUT_OVER_CLIENT_COLLISIONS;
    }
    if (o == STORE_OUT_OVER_NONE)
        return STORE_OK;
    if (over != NULL)
        *over = o;
    return STORE_ESTORAGE;
}

/* Run one of the per-job statements of an expiry (?1 = id, ?2 = now). */
static enum store_err expire_step(struct store_conn *c, enum store_q q,
                                  int64_t id, int64_t now)
{
    sqlite3_stmt *s = STMT(c, q);

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    if (q == Q_OUT_EXPIRE_MARK)
        sqlite3_bind_int64(s, 2, now);
    return store_step_done(c, s, "outputs_expire");
}

enum store_err store_outputs_expire(struct store_conn *c, int64_t cutoff_ms,
                                    int64_t *out_id, long long *out_bytes)
{
    static const enum store_q steps[] = {Q_OUT_EXPIRE_FRAMES, Q_OUT_EXPIRE_COLL,
                                         Q_OUT_EXPIRE_LOG, Q_OUT_EXPIRE_MARK};
    enum store_err err;
    sqlite3_stmt *s;
    int64_t id = 0;
    long long bytes = 0;
    int rc;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    if ((s = STMT(c, Q_OUT_EXPIRE_PICK)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_int64(s, 1, cutoff_ms);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        id = sqlite3_column_int64(s, 0);
        bytes = sqlite3_column_int64(s, 1);
    } else {
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND
                                : store_map(c, rc, "outputs_pick");
    }
    store_done(s);
    if (err != STORE_OK)
        goto out;
    int64_t now = util_now_ms();
    for (size_t k = 0; k < sizeof steps / sizeof steps[0]; k++)
        if ((err = expire_step(c, steps[k], id, now)) != STORE_OK)
            goto out;
    if ((err = store_commit(c)) != STORE_OK)
        return err;
    *out_id = id;
    *out_bytes = bytes;
    return STORE_OK;
out:
    store_rollback(c);
    return err;
}

enum store_err store_outputs_removed_at(struct store_conn *c, int64_t id,
                                        int64_t *out_ms)
{
    sqlite3_stmt *s = STMT(c, Q_OUT_REMOVED_AT);
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW)
        *out_ms = sqlite3_column_int64(s, 0);
    else
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND
                                : store_map(c, rc, "outputs_removed_at");
    store_done(s);
    return err;
}
