/*
 * slurm_spool.h — the Slurm executor's spool on the shared filesystem.
 *
 * Layout (every name built from integers, the database's instance name
 * and a stored mesh's id, never from request text):
 *
 *   ROOT/                     --slurm-spool, made by the administrator
 *     INSTANCE/               0700, one per database
 *       millsim-task.sh       the batch script (a fixed text)
 *       bB/                   batch B: one sbatch call, one job array
 *         tT.log              stdout+stderr of array task T
 *         tT/spec.json        the job's resolved spec
 *         tT/claim            symlink -> the Slurm job that runs it
 *         tT/result.json      the result (or {"error":...}), renamed in
 *                             place by millsim run --out after an fsync
 *         mesh-<ID>           a mesh chamber's file, the stored mesh of id
 *                             ID (the SHA-256 of its bytes, 64 hex
 *                             digits, checked), once per batch
 *         tT/mesh             symlink -> ../mesh-<ID> when task T's spec
 *                             names that mesh: the script runs millsim
 *                             run --job tT/spec.json --mesh tT/mesh
 *
 * The batch script (slurm_spool_script) is constant: sbatch passes it the
 * millsim path, the batch directory and the thread count as arguments.
 * Array task T claims tT/ by creating the claim symlink (atomic, also on
 * NFS); a second Slurm job of the same attempt — a submission the daemon
 * could not record before it died — finds the claim taken and exits
 * without running, so an attempt never runs twice.
 *
 * Files the daemon writes are written to a temporary name, fsync'd and
 * renamed; directories are fsync'd after a rename. Removal never follows
 * a symbolic link.
 *
 * Thread-safety: a struct slurm_spool is used by the dispatcher thread.
 */
#ifndef MS_SLURM_SPOOL_H
#define MS_SLURM_SPOOL_H

#include <stddef.h>
#include <stdint.h>

#include "config.h"

struct slurm_spool {
    char dir[CONFIG_PATH_MAX];    /* ROOT/INSTANCE */
    char script[CONFIG_PATH_MAX]; /* ROOT/INSTANCE/millsim-task.sh */
};

/* The batch script's text. */
extern const char slurm_spool_script[];

/*
 * Check ROOT (an existing directory, writable; a warning when others may
 * write to it), make ROOT/INSTANCE (0700) and write the batch script. 0,
 * or -1 with a one-line reason in err.
 */
int slurm_spool_open(struct slurm_spool *sp, const char *root,
                     const char *instance, char *err, size_t errlen);

/* Paths: the batch directory, and a file of task T ("spec.json",
 * "result.json", "claim") or its log (file NULL). 0, or -1 when too long. */
int slurm_spool_batch_dir(const struct slurm_spool *sp, int64_t batch,
                          char *out, size_t n);
int slurm_spool_path(const struct slurm_spool *sp, int64_t batch, int task,
                     const char *file, char *out, size_t n);

/* Write task T's spec (making the directories). 0, or -1 with errno. */
int slurm_spool_write_spec(const struct slurm_spool *sp, int64_t batch,
                           int task, const char *spec_json);
/* Remove task T's spec only (a job cancelled before its batch was
 * submitted: the task then has nothing to run). */
void slurm_spool_drop_spec(const struct slurm_spool *sp, int64_t batch,
                           int task);

/* A mesh chamber's file in batch B's directory (docs/cluster.md): the path
 * of bB/mesh-<ID> (0, or -1 when too long or mesh_id is not 64 lowercase
 * hex digits); whether it is there whole (1: a regular file, of len bytes
 * unless len is 0; written atomically, so one there is complete); write
 * it (atomically, util/wholefile; 0, or -1 with errno); and link task T's
 * tT/mesh to it (a relative symlink, replacing one there; 0, or -1 with
 * errno). */
int slurm_spool_mesh_path(const struct slurm_spool *sp, int64_t batch,
                          const char *mesh_id, char *out, size_t n);
int slurm_spool_has_mesh(const struct slurm_spool *sp, int64_t batch,
                         const char *mesh_id, size_t len);
int slurm_spool_write_mesh(const struct slurm_spool *sp, int64_t batch,
                           const char *mesh_id, const void *data, size_t len);
int slurm_spool_link_mesh(const struct slurm_spool *sp, int64_t batch, int task,
                          const char *mesh_id);

/* Task T's result file: 1 with its text (malloc'd, at most 64 MiB), 0
 * when there is none, -1 when it cannot be read. */
int slurm_spool_read_result(const struct slurm_spool *sp, int64_t batch,
                            int task, char **out);

/* Who claimed task T: the claim symlink's target into out. 1, 0 when
 * unclaimed, -1 on an error. */
int slurm_spool_claim(const struct slurm_spool *sp, int64_t batch, int task,
                      char *out, size_t n);

/* The last non-empty line of task T's log (up to n bytes; "" if none). */
void slurm_spool_log_tail(const struct slurm_spool *sp, int64_t batch, int task,
                          char *out, size_t n);

/* Remove task T's directory (spec, result, claim, mesh link) and log; a
 * batch directory with everything in it (its mesh files too). */
void slurm_spool_remove_task(const struct slurm_spool *sp, int64_t batch,
                             int task);
void slurm_spool_remove_batch(const struct slurm_spool *sp, int64_t batch);

/* Call keep(ctx, B) for every batch directory bB; remove the ones for
 * which it returns 0. Returns the number removed. */
int slurm_spool_sweep(const struct slurm_spool *sp,
                      int (*keep)(void *ctx, int64_t batch), void *ctx);

#endif /* MS_SLURM_SPOOL_H */
