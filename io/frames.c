/*
 * frames.c — a frame series for ParaView (include/millsim/io/frames.h):
 * the directory, the file names, the jar triangulation made once, and
 * run.pvd.
 *
 * Invariants: every file in the directory that run.pvd lists is complete
 * (vtk.c writes through a temporary and a rename); run.pvd is rewritten
 * every PVD_EVERY frames and at the end, so a run killed half-way leaves
 * a loadable series of its first frames. Names are media_NNNNNN.vtp and
 * jar_NNNNNN.vtp, NNNNNN the frame index (FRAMES_MAX_COUNT < 10^6).
 */
#include "millsim/io/frames.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "millsim/dem/surface.h"
#include "millsim/io/vtk.h"
#include "millsim/util/pathname.h"

#define PVD_EVERY 100
/* Room a frame's file name and its temporary take after the directory:
 * "/.media_000000.vtp.<pid>-<n>.tmp". */
#define FRAMES_NAME_ROOM 96

struct frames {
    char dir[PATHNAME_MAX - FRAMES_NAME_ROOM];
    struct ms_surface jar;
    double *t; /* time of each frame written */
    long n, cap;
    char err[PATHNAME_MAX + 200];
};

/* Bytes of one frame's two files: base64 (4/3) of the media's 12 doubles
 * (position, velocity, spin, force) + radius, id and two cell ints, plus
 * the jar and the XML around them. */
static double frame_bytes(long media)
{
    double per = 13.0 * 8.0 + 3.0 * 4.0;
    double jar = 200.0 * FRAMES_JAR_SEGMENTS;
    return 4.0 / 3.0 * per * (double)media + jar + 4000.0;
}

double frames_bytes_estimate(const struct ms_spec *spec, double every_s)
{
    if (!(isfinite(every_s) && every_s > 0.0))
        return 0.0;
    return (double)ms_spec_frame_count(spec, every_s) *
           frame_bytes(spec->media_count);
}

int frames_check(const struct ms_spec *spec, double every_s, long max_count,
                 double max_bytes, char *msg, size_t msglen)
{
    if (!(isfinite(every_s) && every_s > 0.0)) {
        snprintf(msg, msglen, "must be a finite number of seconds > 0");
        return -1;
    }
    long count = ms_spec_frame_count(spec, every_s);
    if (count > max_count) {
        snprintf(msg, msglen,
                 "%g s gives %ld frames over the %g s of the job, more than "
                 "the limit of %ld; use a longer interval",
                 every_s, count,
                 spec->time.settle_s + spec->time.warmup_s +
                     spec->time.measure_s,
                 max_count);
        return -1;
    }
    double bytes = (double)count * frame_bytes(spec->media_count);
    if (bytes > max_bytes) {
        snprintf(msg, msglen,
                 "%ld frames of %d media make about %.3g GB, more than the "
                 "limit of %.3g GB; use a longer interval",
                 count, spec->media_count, bytes / 1e9, max_bytes / 1e9);
        return -1;
    }
    return 0;
}

/* dir exists (made if missing) and is a writable directory. */
static int check_dir(const char *dir, char *msg, size_t msglen)
{
    struct stat st;
    if (stat(dir, &st) != 0) {
        if (errno != ENOENT || mkdir(dir, 0777) != 0) {
            snprintf(msg, msglen, "%s: cannot create the directory: %s", dir,
                     strerror(errno));
            return -1;
        }
        if (stat(dir, &st) != 0) {
            snprintf(msg, msglen, "%s: %s", dir, strerror(errno));
            return -1;
        }
    }
    if (!S_ISDIR(st.st_mode)) {
        snprintf(msg, msglen, "%s: not a directory", dir);
        return -1;
    }
    if (access(dir, W_OK | X_OK) != 0) {
        snprintf(msg, msglen, "%s: directory not writable: %s", dir,
                 strerror(errno));
        return -1;
    }
    return 0;
}

struct frames *frames_open(const char *dir, const struct ms_spec *spec,
                           char *msg, size_t msglen)
{
    struct frames *fw = NULL;
    if (strlen(dir) >= sizeof fw->dir) {
        snprintf(msg, msglen, "%s: path too long", dir);
        return NULL;
    }
    if (check_dir(dir, msg, msglen) != 0)
        return NULL;
    fw = calloc(1, sizeof *fw);
    if (!fw) {
        snprintf(msg, msglen, "out of memory");
        return NULL;
    }
    snprintf(fw->dir, sizeof fw->dir, "%s", dir);
    if (ms_chamber_surface(spec, FRAMES_JAR_SEGMENTS, &fw->jar, msg, msglen) !=
        MS_OK) {
        free(fw);
        return NULL;
    }
    return fw;
}

static int write_pvd(struct frames *fw)
{
    struct vtk_pvd_entry *e =
        malloc(2 * (size_t)(fw->n ? fw->n : 1) * sizeof *e);
    char(*names)[40] = malloc(2 * (size_t)(fw->n ? fw->n : 1) * sizeof *names);
    char path[PATHNAME_MAX];
    int rc = -1;
    if (!e || !names) {
        snprintf(fw->err, sizeof fw->err, "%s/run.pvd: out of memory", fw->dir);
        goto out;
    }
    for (long k = 0; k < fw->n; k++)
        for (int p = 0; p < 2; p++) {
            size_t j = 2 * (size_t)k + (size_t)p;
            snprintf(names[j], sizeof names[j], "%s_%06ld.vtp",
                     p ? "jar" : "media", k);
            e[j] = (struct vtk_pvd_entry){
                .t = fw->t[k], .part = p, .file = names[j]};
        }
    (void)pathname_fmt(path, sizeof path, "%s/run.pvd", fw->dir); /* fits */
    rc = vtk_write_pvd(path, e, 2 * (size_t)fw->n, fw->err, sizeof fw->err);
out:
    free(e);
    free(names);
    return rc;
}

int frames_on_frame(void *ctx, const struct ms_frame *fr)
{
    struct frames *fw = ctx;
    char path[PATHNAME_MAX];
    if (fw->n >= 1000000) {
        snprintf(fw->err, sizeof fw->err,
                 "%s: more than 999999 frames cannot be named", fw->dir);
        return -1;
    }
    if (fw->n == fw->cap) {
        long cap = fw->cap ? 2 * fw->cap : 256;
        double *t = realloc(fw->t, (size_t)cap * sizeof *t);
        if (!t) {
            snprintf(fw->err, sizeof fw->err, "out of memory");
            return -1;
        }
        fw->t = t;
        fw->cap = cap;
    }
    (void)pathname_fmt(path, sizeof path, "%s/media_%06ld.vtp", fw->dir,
                       fw->n); /* fits: FRAMES_NAME_ROOM */
    if (vtk_write_media(path, fr, fw->err, sizeof fw->err) != 0)
        return -1;
    (void)pathname_fmt(path, sizeof path, "%s/jar_%06ld.vtp", fw->dir, fw->n);
    if (vtk_write_surface(path, &fw->jar, fr, fw->err, sizeof fw->err) != 0)
        return -1;
    fw->t[fw->n++] = fr->t_s;
    if (fw->n % PVD_EVERY == 0 && write_pvd(fw) != 0)
        return -1;
    return 0;
}

int frames_finish(struct frames *fw)
{
    return write_pvd(fw);
}

const char *frames_error(const struct frames *fw)
{
    return fw->err;
}

long frames_count(const struct frames *fw)
{
    return fw->n;
}

void frames_free(struct frames *fw)
{
    if (!fw)
        return;
    ms_surface_free(&fw->jar);
    free(fw->t);
    free(fw);
}
