/*
 * frames.h — a frame series of one run written for ParaView
 * (docs/frames.md): in a directory, media_NNNNNN.vtp and jar_NNNNNN.vtp
 * per frame and run.pvd, the time index of both (part 0 media, part 1 the
 * jar). Plug frames_on_frame into ms_run_opts.frame.
 */
#ifndef MILLSIM_FRAMES_H
#define MILLSIM_FRAMES_H

#include <stddef.h>

#include "millsim/dem/millsim.h"

/* Default caps a caller checks before running (frames_check). */
#define FRAMES_MAX_COUNT 10000
#define FRAMES_MAX_BYTES (4.0 * 1024 * 1024 * 1024)
/* Segments per turn of the jar's curved walls in the jar files. */
#define FRAMES_JAR_SEGMENTS 64

struct frames;

/*
 * Check a frame request for a resolved spec before running: interval > 0
 * and finite, at most max_count frames and max_bytes of files (estimated
 * from the media count). 0, or -1 with a message saying what is wrong
 * (the caller prefixes the name of its field or flag).
 */
int frames_check(const struct ms_spec *spec, double every_s, long max_count,
                 double max_bytes, char *msg, size_t msglen);

/* The bytes frames_check estimates a series every_s apart takes: frames ×
 * (media arrays in base64 + a cylindrical jar + the XML). A mesh jar's
 * surface can be larger than the estimate's jar. */
double frames_bytes_estimate(const struct ms_spec *spec, double every_s);

/*
 * Start a series in dir (made if missing, one level; must be a writable
 * directory) for a resolved spec: triangulates its chamber. NULL with a
 * message naming the directory on error.
 */
struct frames *frames_open(const char *dir, const struct ms_spec *spec,
                           char *msg, size_t msglen);

/* A sink's frame member (struct ms_sink): write the frame's two files (and,
 * every 100 frames, the .pvd so far). Nonzero on error; frames_error() then
 * names the file. */
int frames_on_frame(void *ctx, const struct ms_frame *fr);

/* Write run.pvd listing every frame written. 0, or -1 (frames_error). */
int frames_finish(struct frames *fw);

/* The last error, "" if none. */
const char *frames_error(const struct frames *fw);

/* Frames written so far. */
long frames_count(const struct frames *fw);

void frames_free(struct frames *fw); /* NULL-safe */

#endif /* MILLSIM_FRAMES_H */
