/*
 * dem_team.h — the worker threads of one DEM engine (dem_team.c): a
 * persistent team of POSIX threads, the stage barrier of dem.c's step,
 * and the choice of how many of them run each dem_step call.
 *
 * Private to core/dem. The team runs a function on workers 0 .. m-1
 * (worker 0 is the caller); m is chosen per call by timing: the engine's
 * block count never changes, only how many threads share its blocks, so
 * the choice changes no result (dem.c: "Workers, stages and determinism").
 */
#ifndef MILLSIM_DEM_TEAM_H
#define MILLSIM_DEM_TEAM_H

struct dem_team;

/* Work of worker k of a team of m (dem.c's worker_steps). */
typedef void (*dem_team_fn)(void *ctx, int k, int m);

/* A team of at most n threads (n >= 1; no thread is started before the
 * first call that needs one). NULL on allocation failure. */
struct dem_team *dem_team_new(int n);

/* Stop and join every thread; NULL-safe. */
void dem_team_free(struct dem_team *t);

/* How many workers the next call should use: 1 or n, whichever ran the
 * faster steps lately, the other tried now and then (dem_team.c); a try
 * lowers *nsteps (the steps wanted) to the few it is to run. */
int dem_team_pick(struct dem_team *t, long *nsteps);

/* Run fn on workers 0 .. m-1 (m clamped to 1 .. n; worker 0 on the
 * calling thread) and return when every one has returned; nsteps is the
 * call's step count, for the timing behind dem_team_pick. */
void dem_team_run(struct dem_team *t, int m, long nsteps, dem_team_fn fn,
                  void *ctx);

/* Called by every worker of the running call: wait until all of them
 * have called it (the barrier between two stages). No-op for m = 1. */
void dem_team_sync(struct dem_team *t);

/* From now on every call uses m workers (clamped to 1 .. n); m <= 0:
 * chosen again by timing. For tests: the result must not depend on it. */
void dem_team_force(struct dem_team *t, int m);

/* Steps run so far with the whole team of n, and in all. */
void dem_team_counts(const struct dem_team *t, long *full, long *all);

/* Cores this process may run on (sched_getaffinity), and of those the
 * ones no other runnable thread is using now (that count minus the
 * runnable threads of /proc/loadavg other than the caller, median of a
 * few samples; never below 0). */
int dem_cores(void);
int dem_idle_cores(void);

#endif /* MILLSIM_DEM_TEAM_H */
