/*
 * slurm_spool.c — see slurm_spool.h.
 */
#define _XOPEN_SOURCE 700
#include "slurm_spool.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "log.h"
#include "millsim/util/wholefile.h"

#define SLURM_SPOOL_RESULT_MAX (64 * 1024 * 1024)

/* The batch script: a fixed text, no request field and no setting is
 * ever formatted into it. $1 the millsim command on the node, $2 the
 * batch directory, $3 the OpenMP threads of one job. */
const char slurm_spool_script[] =
    "#!/bin/sh\n"
    "# millsimd's Slurm batch script (server/exec/slurm_spool.c; rewritten at\n"
    "# every start of the daemon). $1: the millsim command, $2: the batch\n"
    "# directory, $3: threads. Array task N runs the spec in $2/tN/.\n"
    "PATH=/usr/bin:/bin\n"
    "export PATH\n"
    "t=\"${SLURM_ARRAY_TASK_ID:?not an array task}\"\n"
    "d=\"$2/t$t\"\n"
    "me=\"${SLURM_ARRAY_JOB_ID:?}_$t\"\n"
    "if [ ! -d \"$d\" ]; then\n"
    "  echo \"millsimd: $d not found on $(hostname): is the spool on\" \\\n"
    "       \"a filesystem shared with the nodes?\" >&2\n"
    "  exit 1\n"
    "fi\n"
    "if [ ! -f \"$d/spec.json\" ]; then\n"
    "  echo \"millsimd: no spec in $d: the job was cancelled\" >&2\n"
    "  exit 0\n"
    "fi\n"
    "# Claim the attempt: creating a symlink is atomic, also on NFS. Another\n"
    "# Slurm job of the same attempt finds the claim taken and does nothing;\n"
    "# Slurm's own restart of this same job may run it again.\n"
    "if ! ln -s \"$me\" \"$d/claim\" 2>/dev/null; then\n"
    "  owner=$(readlink \"$d/claim\")\n"
    "  if [ \"$owner\" != \"$me\" ]; then\n"
    "    echo \"millsimd: $d is claimed by Slurm job $owner:\" \\\n"
    "         \"$me does nothing\" >&2\n"
    "    exit 0\n"
    "  fi\n"
    "fi\n"
    "# A mesh chamber: $d/mesh links to the batch's copy of the stored mesh\n"
    "# file the spec names; --mesh reads it as the daemon's job_decode does.\n"
    "if [ -e \"$d/mesh\" ]; then\n"
    "  exec \"$1\" run --job \"$d/spec.json\" --mesh \"$d/mesh\" --json \\\n"
    "    --no-progress --threads \"$3\" --out \"$d/result.json\"\n"
    "fi\n"
    "exec \"$1\" run --job \"$d/spec.json\" --json --no-progress \\\n"
    "  --threads \"$3\" --out \"$d/result.json\"\n";

/* Write text to path atomically (util's wholefile), with exactly the
 * permission bits mode whatever the daemon's umask: the script must stay
 * executable. 0, or -1 with errno. */
static int slurm_spool_write_file(const char *path, const char *text,
                                  mode_t mode)
{
    struct wholefile wf;
    int saved;

    if (wholefile_open(&wf, path, mode, NULL, 0) != 0)
        return -1;
    if (fchmod(fileno(wf.f), mode) != 0 || fputs(text, wf.f) == EOF) {
        saved = errno;
        wholefile_abort(&wf);
        errno = saved;
        return -1;
    }
    return wholefile_commit(&wf, NULL, 0);
}

int slurm_spool_open(struct slurm_spool *sp, const char *root,
                     const char *instance, char *err, size_t errlen)
{
    struct stat sb;

    if (stat(root, &sb) != 0 || !S_ISDIR(sb.st_mode)) {
        snprintf(err, errlen,
                 "slurm-spool: %.200s is not a directory (make it on a "
                 "filesystem the nodes share, owned by this user, mode 0700)",
                 root);
        return -1;
    }
    if (access(root, W_OK | X_OK) != 0) {
        snprintf(err, errlen,
                 "slurm-spool: %.200s is not writable by this "
                 "user",
                 root);
        return -1;
    }
    if ((sb.st_mode & 0022) != 0 && !(sb.st_mode & S_ISVTX))
        log_msg(LOG_WARN, "slurm_spool",
                "%s can be written by other users; make it 0700 (or 0711) "
                "and owned by the daemon's user",
                root);
    if ((size_t)snprintf(sp->dir, sizeof sp->dir, "%s/%s", root, instance) >=
            sizeof sp->dir ||
        (size_t)snprintf(sp->script, sizeof sp->script, "%s/millsim-task.sh",
                         sp->dir) >= sizeof sp->script) {
        snprintf(err, errlen, "slurm-spool: path too long");
        return -1;
    }
    if (mkdir(sp->dir, 0700) != 0 && errno != EEXIST) {
        snprintf(err, errlen, "slurm-spool: cannot make %.200s: %s", sp->dir,
                 strerror(errno));
        return -1;
    }
    if (lstat(sp->dir, &sb) != 0 || !S_ISDIR(sb.st_mode) ||
        sb.st_uid != geteuid()) {
        snprintf(err, errlen,
                 "slurm-spool: %.200s must be a directory owned by this user",
                 sp->dir);
        return -1;
    }
    if (slurm_spool_write_file(sp->script, slurm_spool_script, 0700) != 0) {
        snprintf(err, errlen, "slurm-spool: cannot write %.200s: %s",
                 sp->script, strerror(errno));
        return -1;
    }
    return 0;
}

int slurm_spool_batch_dir(const struct slurm_spool *sp, int64_t batch,
                          char *out, size_t n)
{
    return (size_t)snprintf(out, n, "%s/b%" PRId64, sp->dir, batch) < n ? 0
                                                                        : -1;
}

int slurm_spool_path(const struct slurm_spool *sp, int64_t batch, int task,
                     const char *file, char *out, size_t n)
{
    int k = file != NULL ? snprintf(out, n, "%s/b%" PRId64 "/t%d/%s", sp->dir,
                                    batch, task, file)
                         : snprintf(out, n, "%s/b%" PRId64 "/t%d.log", sp->dir,
                                    batch, task);
    return k >= 0 && (size_t)k < n ? 0 : -1;
}

int slurm_spool_write_spec(const struct slurm_spool *sp, int64_t batch,
                           int task, const char *spec_json)
{
    char bdir[CONFIG_PATH_MAX], tdir[CONFIG_PATH_MAX + 16],
        path[CONFIG_PATH_MAX + 32];

    if (slurm_spool_batch_dir(sp, batch, bdir, sizeof bdir) != 0 ||
        (size_t)snprintf(tdir, sizeof tdir, "%s/t%d", bdir, task) >=
            sizeof tdir ||
        slurm_spool_path(sp, batch, task, "spec.json", path, sizeof path) !=
            0) {
        errno = ENAMETOOLONG;
        return -1;
    }
    if ((mkdir(bdir, 0700) != 0 && errno != EEXIST) ||
        (mkdir(tdir, 0700) != 0 && errno != EEXIST))
        return -1;
    return slurm_spool_write_file(path, spec_json, 0600);
}

/* 1 when s is a mesh id: 64 lowercase hex digits (it names a file). */
static int slurm_spool_is_mesh_id(const char *s)
{
    return s != NULL && strlen(s) == 64 && strspn(s, "0123456789abcdef") == 64;
}

int slurm_spool_mesh_path(const struct slurm_spool *sp, int64_t batch,
                          const char *mesh_id, char *out, size_t n)
{
    int k;

    if (!slurm_spool_is_mesh_id(mesh_id))
        return -1;
    k = snprintf(out, n, "%s/b%" PRId64 "/mesh-%s", sp->dir, batch, mesh_id);
    return k >= 0 && (size_t)k < n ? 0 : -1;
}

int slurm_spool_has_mesh(const struct slurm_spool *sp, int64_t batch,
                         const char *mesh_id, size_t len)
{
    char path[CONFIG_PATH_MAX + 80];
    struct stat sb;

    return slurm_spool_mesh_path(sp, batch, mesh_id, path, sizeof path) == 0 &&
           lstat(path, &sb) == 0 && S_ISREG(sb.st_mode) &&
           (len == 0 || (size_t)sb.st_size == len);
}

int slurm_spool_write_mesh(const struct slurm_spool *sp, int64_t batch,
                           const char *mesh_id, const void *data, size_t len)
{
    char bdir[CONFIG_PATH_MAX], path[CONFIG_PATH_MAX + 80];

    if (slurm_spool_batch_dir(sp, batch, bdir, sizeof bdir) != 0 ||
        slurm_spool_mesh_path(sp, batch, mesh_id, path, sizeof path) != 0) {
        errno = EINVAL;
        return -1;
    }
    if (mkdir(bdir, 0700) != 0 && errno != EEXIST)
        return -1;
    return wholefile_write(path, data, len, 0600, NULL, 0);
}

int slurm_spool_link_mesh(const struct slurm_spool *sp, int64_t batch, int task,
                          const char *mesh_id)
{
    char path[CONFIG_PATH_MAX + 32], target[80];

    if (!slurm_spool_is_mesh_id(mesh_id) ||
        slurm_spool_path(sp, batch, task, "mesh", path, sizeof path) != 0) {
        errno = EINVAL;
        return -1;
    }
    /* relative, so the link means the same on every node that mounts the
     * spool, wherever it is mounted */
    snprintf(target, sizeof target, "../mesh-%s", mesh_id);
    if (unlink(path) != 0 && errno != ENOENT)
        return -1;
    return symlink(target, path);
}

void slurm_spool_drop_spec(const struct slurm_spool *sp, int64_t batch,
                           int task)
{
    char path[CONFIG_PATH_MAX + 32];

    if (slurm_spool_path(sp, batch, task, "spec.json", path, sizeof path) == 0)
        unlink(path);
}

int slurm_spool_read_result(const struct slurm_spool *sp, int64_t batch,
                            int task, char **out)
{
    char path[CONFIG_PATH_MAX + 32];
    struct stat sb;
    char *buf;
    size_t off = 0;
    int fd;

    if (slurm_spool_path(sp, batch, task, "result.json", path, sizeof path) !=
        0)
        return -1;
    fd = open(path, O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0)
        return errno == ENOENT ? 0 : -1;
    if (fstat(fd, &sb) != 0 || !S_ISREG(sb.st_mode) ||
        sb.st_size > SLURM_SPOOL_RESULT_MAX) {
        close(fd);
        return -1;
    }
    buf = malloc((size_t)sb.st_size + 1);
    if (buf == NULL) {
        close(fd);
        return -1;
    }
    while (off < (size_t)sb.st_size) {
        ssize_t k = read(fd, buf + off, (size_t)sb.st_size - off);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            break;
        off += (size_t)k;
    }
    close(fd);
    if (off != (size_t)sb.st_size) {
        free(buf);
        return -1;
    }
    buf[off] = '\0';
    *out = buf;
    return 1;
}

int slurm_spool_claim(const struct slurm_spool *sp, int64_t batch, int task,
                      char *out, size_t n)
{
    char path[CONFIG_PATH_MAX + 32];
    ssize_t k;

    if (n == 0 ||
        slurm_spool_path(sp, batch, task, "claim", path, sizeof path) != 0)
        return -1;
    k = readlink(path, out, n - 1);
    if (k < 0)
        return errno == ENOENT ? 0 : -1;
    out[k] = '\0';
    return 1;
}

void slurm_spool_log_tail(const struct slurm_spool *sp, int64_t batch, int task,
                          char *out, size_t n)
{
    char path[CONFIG_PATH_MAX + 32], buf[4096];
    ssize_t k = 0;
    off_t size;
    int fd;

    out[0] = '\0';
    if (slurm_spool_path(sp, batch, task, NULL, path, sizeof path) != 0 ||
        (fd = open(path, O_RDONLY | O_CLOEXEC | O_NOFOLLOW)) < 0)
        return;
    size = lseek(fd, 0, SEEK_END);
    if (size > 0 &&
        lseek(fd,
              size > (off_t)sizeof buf - 1 ? size - (off_t)sizeof buf + 1 : 0,
              SEEK_SET) >= 0)
        k = read(fd, buf, sizeof buf - 1);
    close(fd);
    if (k <= 0)
        return;
    buf[k] = '\0';
    {
        /* the last non-empty line, control characters blanked */
        char *end = buf + k;
        while (end > buf &&
               (end[-1] == '\n' || end[-1] == '\r' || end[-1] == ' '))
            *--end = '\0';
        char *start = strrchr(buf, '\n');
        start = start ? start + 1 : buf;
        snprintf(out, n, "%s", start);
        for (char *p = out; *p != '\0'; p++)
            if ((unsigned char)*p < 0x20)
                *p = ' ';
    }
}

/* Remove the temporaries a killed writer left in a task directory (dir
 * ends in '/'): wholefile's ".<name>.<pid>-<n>.tmp". */
static void slurm_spool_drop_temps(const char *dir)
{
    char path[CONFIG_PATH_MAX + 300];
    DIR *d = opendir(dir);
    struct dirent *e;

    if (d == NULL)
        return;
    while ((e = readdir(d)) != NULL) {
        size_t n = strlen(e->d_name);
        if (e->d_name[0] == '.' && n > 5 &&
            strcmp(e->d_name + n - 4, ".tmp") == 0 &&
            (size_t)snprintf(path, sizeof path, "%s%s", dir, e->d_name) <
                sizeof path)
            unlink(path);
    }
    closedir(d);
}

void slurm_spool_remove_task(const struct slurm_spool *sp, int64_t batch,
                             int task)
{
    static const char *const files[] = {"spec.json", "result.json", "claim",
                                        "mesh"};
    char path[CONFIG_PATH_MAX + 32];

    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++)
        if (slurm_spool_path(sp, batch, task, files[i], path, sizeof path) == 0)
            unlink(path);
    if (slurm_spool_path(sp, batch, task, "", path, sizeof path) == 0) {
        slurm_spool_drop_temps(path);
        path[strlen(path) - 1] = '\0'; /* ".../tT/" -> ".../tT" */
        if (rmdir(path) != 0 && errno != ENOENT)
            log_msg(LOG_WARN, "slurm_spool", "cannot remove %s: %s", path,
                    strerror(errno));
    }
    if (slurm_spool_path(sp, batch, task, NULL, path, sizeof path) == 0)
        unlink(path);
}

static int slurm_spool_rm_one(const char *path, const struct stat *sb, int type,
                              struct FTW *ftw)
{
    (void)sb;
    (void)ftw;
    if (type == FTW_DP)
        rmdir(path);
    else
        unlink(path); /* files and symlinks (never followed: FTW_PHYS) */
    return 0;
}

void slurm_spool_remove_batch(const struct slurm_spool *sp, int64_t batch)
{
    char bdir[CONFIG_PATH_MAX];

    if (slurm_spool_batch_dir(sp, batch, bdir, sizeof bdir) == 0)
        nftw(bdir, slurm_spool_rm_one, 8, FTW_DEPTH | FTW_PHYS);
}

int slurm_spool_sweep(const struct slurm_spool *sp,
                      int (*keep)(void *ctx, int64_t batch), void *ctx)
{
    DIR *d = opendir(sp->dir);
    struct dirent *e;
    int removed = 0;

    if (d == NULL)
        return 0;
    while ((e = readdir(d)) != NULL) {
        char *end = NULL;
        long long b;
        if (e->d_name[0] != 'b' || e->d_name[1] < '0' || e->d_name[1] > '9')
            continue;
        b = strtoll(e->d_name + 1, &end, 10);
        if (end == NULL || *end != '\0' || b <= 0)
            continue;
        if (!keep(ctx, (int64_t)b)) {
            slurm_spool_remove_batch(sp, (int64_t)b);
            removed++;
        }
    }
    closedir(d);
    return removed;
}
