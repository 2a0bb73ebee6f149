/*
 * store_meshes.h — chamber meshes (schema/0011_meshes.sql): a mesh file
 * stored once under the SHA-256 of its bytes, with the summary the API
 * answers with. SQL only, under the rules at the top of store.c.
 *
 * Threading: as store.h (one connection, one thread at a time).
 */
#ifndef MS_STORE_MESHES_H
#define MS_STORE_MESHES_H

#include <stddef.h>

#include "store.h"

/* The largest mesh file the store holds: 64 MiB, the core's reader's
 * limit (MS_MESH_MAX_BYTES, include/millsim/dem/mesh.h) and the ceiling of
 * --max-mesh-bytes. The file is kept in chunks of STORE_MESH_CHUNK_BYTES
 * (schema/0021_mesh_chunks.sql), each one value far below
 * SQLITE_LIMIT_LENGTH (store.h), which stays as it is for every other
 * value. */
#define STORE_MESH_MAX_BYTES   (64 * 1024 * 1024)
#define STORE_MESH_CHUNK_BYTES (1024 * 1024)

/* The storage quotas on meshes (--max-mesh-storage,
 * --max-client-mesh-storage): bytes of all meshes, and of the meshes one
 * client stored first. client is the identity the cost limits use
 * (http_req_client). */
struct store_mesh_quota {
    const char *client;
    long long max_total;
    long long max_client;
};

/* Which quota a refused mesh would have passed. */
enum store_mesh_over {
    STORE_MESH_OVER_NONE = 0,
    STORE_MESH_OVER_TOTAL,
    STORE_MESH_OVER_CLIENT
};

/* Store mesh id (64 hex digits) with its bytes (at most
 * STORE_MESH_MAX_BYTES, else EIO, logged) and summary JSON text, charged
 * to quota->client, in one transaction; a mesh already stored under id is
 * kept as it is and costs nothing (*created = 0), else *created = 1. A new
 * mesh that would pass a quota is not stored: EQUOTA, *over names which.
 * OK means the row is committed. */
STORE_MUST_CHECK enum store_err
store_mesh_put(struct store_conn *c, const char *id, const void *data,
               size_t len, const char *summary,
               const struct store_mesh_quota *quota, enum store_mesh_over *over,
               int *created);

/* The kinds of stored bytes /metrics shows. */
enum store_kind {
    STORE_KIND_MESHES = 0, /* mesh files */
    STORE_KIND_FRAMES,     /* frames' VTK files (media and jar) */
    STORE_KIND_COLLISIONS, /* collision logs' CSV chunks */
    STORE_KIND_COUNT
};

/* The bytes stored of each kind, out[kind], read in one snapshot. */
STORE_MUST_CHECK enum store_err
store_bytes_stored(struct store_conn *c, long long out[STORE_KIND_COUNT]);

/* The summary JSON text of mesh id, malloc'd. ENOTFOUND when none. */
STORE_MUST_CHECK enum store_err store_mesh_summary(struct store_conn *c,
                                                   const char *id, char **out);

/* The stored file of mesh id, malloc'd (NUL-terminated; *out_len its
 * length): its chunks joined into one buffer of meshes.bytes. ENOTFOUND
 * when none; EIO when the chunks do not add up (logged). */
STORE_MUST_CHECK enum store_err store_mesh_data(struct store_conn *c,
                                                const char *id, char **out,
                                                size_t *out_len);

#endif /* MS_STORE_MESHES_H */
