/*
 * store_meshes.c — see store_meshes.h. The rules are those at the top of
 * store.c. A mesh file is its meshes row (id, summary, client, bytes) and
 * its mesh_chunks rows (schema/0021_mesh_chunks.sql), all written in one
 * transaction: the chunks, in seq order 0, 1, ..., are the file's bytes,
 * each at most STORE_MESH_CHUNK_BYTES, and add up to meshes.bytes.
 */
#include "store_meshes.h"

#include <stdlib.h>
#include <string.h>

#include "log.h"
#include "store_int.h"

static const char *const q_sql[Q_COUNT] = {
    /* ON CONFLICT(id), not OR IGNORE: OR IGNORE also skips a NOT NULL
     * failure, and a blob whose bind failed (too big) is a NULL: the
     * mesh was answered "stored before" and never stored (issue 19,
     * defect 2). Only the same id is skipped now. */
    [Q_MESH_PUT] = "INSERT INTO meshes (id, summary, created_at, "
                   "client, bytes) "
                   "VALUES (?1, ?2, "
                   "strftime('%Y-%m-%dT%H:%M:%fZ', 'now'), ?3, ?4) "
                   "ON CONFLICT(id) DO NOTHING",
    [Q_MESH_CHUNK_PUT] = "INSERT INTO mesh_chunks (mesh_id, seq, data) "
                         "VALUES (?1, ?2, ?3)",
    [Q_MESH_LEN] = "SELECT bytes FROM meshes WHERE id = ?1",
    [Q_MESH_EXISTS] = "SELECT 1 FROM meshes WHERE id = ?1",
    [Q_MESH_BYTES_ALL] = "SELECT coalesce(sum(bytes), 0) FROM meshes",
    [Q_MESH_BYTES_CLIENT] = "SELECT coalesce(sum(bytes), 0) FROM meshes "
                            "WHERE client = ?1",
    [Q_BYTES_FRAMES] = "SELECT coalesce(sum(length(media) + length(jar)), 0) "
                       "FROM job_frames",
    [Q_BYTES_COLLISIONS] = "SELECT coalesce(sum(length(csv)), 0) "
                           "FROM job_collisions",
    [Q_MESH_SUMMARY] = "SELECT summary FROM meshes WHERE id = ?1",
    [Q_MESH_DATA] = "SELECT seq, data FROM mesh_chunks WHERE mesh_id = ?1 "
                    "ORDER BY seq",
};

#define STMT(c, q) store_stmt((c), (q), q_sql[q])

/* The one integer of query q (bound to text ?1 = arg when arg is not
 * NULL) into *out. */
static enum store_err one_int(struct store_conn *c, enum store_q q,
                              const char *arg, long long *out)
{
    sqlite3_stmt *s = STMT(c, q);
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    if (arg != NULL)
        sqlite3_bind_text(s, 1, arg, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW)
        *out = sqlite3_column_int64(s, 0);
    else
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "bytes");
    store_done(s);
    return err;
}

/* Whether mesh id is stored (*found) and, when it is not, whether len
 * more bytes stay within quota q: *over names the limit passed. */
static enum store_err check_quota(struct store_conn *c, const char *id,
                                  size_t len, const struct store_mesh_quota *q,
                                  enum store_mesh_over *over, int *found)
{
    long long v = 0;
    enum store_err err = one_int(c, Q_MESH_EXISTS, id, &v);

    *found = err == STORE_OK;
    if (err == STORE_ENOTFOUND)
        err = STORE_OK;
    if (err != STORE_OK || *found)
        return err;
    if ((err = one_int(c, Q_MESH_BYTES_ALL, NULL, &v)) != STORE_OK)
        return err;
    if (v + (long long)len > q->max_total) {
        *over = STORE_MESH_OVER_TOTAL;
        return STORE_EQUOTA;
    }
    if ((err = one_int(c, Q_MESH_BYTES_CLIENT, q->client, &v)) != STORE_OK)
        return err;
    if (v + (long long)len > q->max_client) {
        *over = STORE_MESH_OVER_CLIENT;
        return STORE_EQUOTA;
    }
    return STORE_OK;
}

/* The chunks of a new mesh's file, in the caller's transaction. Each is
 * bound in place (SQLITE_STATIC): no copy of the file is made. */
static enum store_err put_chunks(struct store_conn *c, const char *id,
                                 const void *data, size_t len)
{
    const unsigned char *p = data;
    enum store_err err;
    sqlite3_stmt *s;
    int rc;

    for (size_t off = 0, seq = 0; off < len; off += STORE_MESH_CHUNK_BYTES) {
        size_t n = len - off < STORE_MESH_CHUNK_BYTES ? len - off
                                                      : STORE_MESH_CHUNK_BYTES;
        if ((s = STMT(c, Q_MESH_CHUNK_PUT)) == NULL)
            return STORE_EIO;
        if ((rc = sqlite3_bind_text(s, 1, id, -1, SQLITE_STATIC)) !=
                SQLITE_OK ||
            (rc = sqlite3_bind_int64(s, 2, (sqlite3_int64)seq++)) !=
                SQLITE_OK ||
            (rc = sqlite3_bind_blob64(s, 3, p + off, n, SQLITE_STATIC)) !=
                SQLITE_OK) {
            store_done(s);
            err = store_map(c, rc, "mesh_chunk bind");
            return err == STORE_OK ? STORE_EIO : err;
        }
        if ((err = store_step_done(c, s, "mesh_chunk")) != STORE_OK)
            return err;
    }
    return STORE_OK;
}

enum store_err store_mesh_put(struct store_conn *c, const char *id,
                              const void *data, size_t len, const char *summary,
                              const struct store_mesh_quota *quota,
                              enum store_mesh_over *over, int *created)
{
    enum store_err err;
    sqlite3_stmt *s;
    int rc, found = 0;

    *over = STORE_MESH_OVER_NONE;
    *created = 0;

    if (len > STORE_MESH_MAX_BYTES) {
        log_msg(LOG_ERROR, "sqlite_error",
                "mesh_put: %zu bytes, over the store's %d (the caller must "
                "refuse it)",
                len, STORE_MESH_MAX_BYTES);
        return STORE_EIO;
    }
    if ((err = store_begin(c)) != STORE_OK)
        return err;
    /* The quota is read and charged in the one write transaction, so two
     * clients posting at once cannot both pass the last free byte. */
    if ((err = check_quota(c, id, len, quota, over, &found)) != STORE_OK) {
        store_rollback(c);
        return err;
    }
    if (found)
        return store_commit(c);
    if ((s = STMT(c, Q_MESH_PUT)) == NULL) {
        store_rollback(c);
        return STORE_EIO;
    }
    if ((rc = sqlite3_bind_text(s, 1, id, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_text(s, 2, summary, -1, SQLITE_STATIC)) !=
            SQLITE_OK ||
        (rc = sqlite3_bind_text(s, 3, quota->client ? quota->client : "", -1,
                                SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(s, 4, (sqlite3_int64)len)) != SQLITE_OK) {
        store_done(s);
        store_rollback(c);
        err = store_map(c, rc, "mesh_put bind");
        return err == STORE_OK ? STORE_EIO : err;
    }
    if ((err = store_step_done(c, s, "mesh_put")) != STORE_OK) {
        store_rollback(c);
        return err;
    }
    *created = sqlite3_changes(c->db) > 0;
    if (*created && (err = put_chunks(c, id, data, len)) != STORE_OK) {
        *created = 0;
        store_rollback(c);
        return err;
    }
    return store_commit(c);
}

/* Column 0 of the one row of query q for id, malloc'd (NUL-terminated). */
static enum store_err get_one(struct store_conn *c, enum store_q q,
                              const char *id, char **out, size_t *out_len)
{
    sqlite3_stmt *s = STMT(c, q);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_text(s, 1, id, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        err = store_blob_copy(s, 0, out, out_len);
    } else {
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "mesh");
    }
    store_done(s);
    return err;
}

enum store_err store_mesh_summary(struct store_conn *c, const char *id,
                                  char **out)
{
    return get_one(c, Q_MESH_SUMMARY, id, out, NULL);
}

enum store_err store_mesh_data(struct store_conn *c, const char *id, char **out,
                               size_t *out_len)
{
    long long len = 0;
    enum store_err err = one_int(c, Q_MESH_LEN, id, &len);
    size_t off = 0;
    long long next = 0;
    sqlite3_stmt *s;
    char *buf;
    int rc;

    if (err != STORE_OK)
        return err;
    if (len < 0 || len > STORE_MESH_MAX_BYTES)
        return STORE_EIO;
    /* one buffer of the file's length, filled chunk by chunk: the only
     * copy of the file this makes */
    if ((buf = malloc((size_t)len + 1)) == NULL)
        return STORE_ENOMEM;
    if ((s = STMT(c, Q_MESH_DATA)) == NULL) {
        free(buf);
        return STORE_EIO;
    }
    sqlite3_bind_text(s, 1, id, -1, SQLITE_STATIC);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        const void *b = sqlite3_column_blob(s, 1);
        size_t n = (size_t)sqlite3_column_bytes(s, 1);
        if (sqlite3_column_int64(s, 0) != next++ || n > (size_t)len - off) {
            rc = SQLITE_CORRUPT;
            break;
        }
        if (n > 0)
            memcpy(buf + off, b, n);
        off += n;
    }
    err = rc == SQLITE_DONE ? STORE_OK : store_map(c, rc, "mesh_data");
    store_done(s);
    if (err == STORE_OK && off != (size_t)len) {
        log_msg(LOG_ERROR, "sqlite_error",
                "mesh %.64s: its chunks hold %zu of its %lld bytes", id, off,
                len);
        err = STORE_EIO;
    }
    if (err != STORE_OK) {
        free(buf);
        return err;
    }
    buf[off] = '\0';
    *out = buf;
    if (out_len != NULL)
        *out_len = off;
    return STORE_OK;
}

enum store_err store_bytes_stored(struct store_conn *c,
                                  long long out[STORE_KIND_COUNT])
{
    static const enum store_q q[STORE_KIND_COUNT] = {
        [STORE_KIND_MESHES] = Q_MESH_BYTES_ALL,
        [STORE_KIND_FRAMES] = Q_BYTES_FRAMES,
        [STORE_KIND_COLLISIONS] = Q_BYTES_COLLISIONS,
    };
    enum store_err err = store_begin_read(c);

    if (err != STORE_OK)
        return err;
    for (int k = 0; k < STORE_KIND_COUNT && err == STORE_OK; k++)
        err = one_int(c, q[k], NULL, &out[k]);
    store_rollback(c);
    return err;
}
