/*
 * dem_team.c — the worker threads of one DEM engine (dem_team.h).
 *
 * Invariant: a call runs on workers 0 .. m-1 and returns only after all
 * of them passed the closing barrier; a helper thread runs only when the
 * caller signalled its own `go` for that call, so a helper outside the
 * call sleeps and costs nothing, and the parameters of a call (m, fn,
 * ctx) never change while any helper of it still runs.
 *
 * Waiting (the busy-machine problem of issue 23): every wait — a helper
 * for its next call, a worker at a stage barrier — spins briefly
 * (TEAM_SPIN pause instructions, some microseconds: a stage of a step of
 * a few hundred media ends within that when both threads run), then
 * yields the core TEAM_YIELDS times, then sleeps on a condition
 * variable. A thread whose partner was preempted by another process
 * hence gives its core back within tens of microseconds instead of
 * spinning a whole time slice against that process. (libgomp's own
 * barrier spins up to GOMP_SPINCOUNT, 300,000 pauses; its OMP_WAIT_POLICY
 * and GOMP_SPINCOUNT are read once, when the library is loaded, so a
 * program cannot set them for itself — hence a team of our own.)
 *
 * How many threads run a call: the block count of the engine is fixed,
 * the threads sharing the blocks are not. The team keeps a running mean
 * of the wall time per step for m = 1 and m = n (an exponential mean,
 * weight TEAM_EMA of the newest call) and runs the faster. It starts on
 * one thread, which is never slow (two blocks on one thread cost about
 * one block: dem.c), and tries m = n on TEAM_TRY_STEPS steps (a call cut
 * short: a slow choice must not cost a whole call) once the calls so far
 * took TEAM_TRY_EVERY times what that try is expected to cost: the steps
 * on one thread plus TEAM_WAKE_S for waking a helper (0.7-4 ms beside a
 * busy loop on this project's 2-core machine, docs/validation.md); from
 * then on the slower choice is retried once the calls since its last try
 * took TEAM_TRY_EVERY times its measured cost. So trying costs at most
 * about 1 % of the run, however slow the other choice is, and a job too
 * short to pay for a try runs on one thread. Two threads of a small
 * charge (a barrier costs more than a stage) and two threads beside a
 * busy process (every barrier waits for a preempted partner) thus stay
 * on one thread after one try, and a large charge takes the second
 * thread when it pays. Starting the helpers is not timed.
 */
#define _GNU_SOURCE
#include "dem_team.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>

#include <time.h>

#define TEAM_SPIN         2000 /* pause instructions before yielding */
#define TEAM_YIELDS       16   /* sched_yield calls before sleeping */
#define TEAM_EMA          0.5
#define TEAM_TRY_EVERY    100 /* a try costs at most 1 % of the run */
#define TEAM_IDLE_SAMPLES 5
#define TEAM_TRY_STEPS    8    /* steps of a call that times the other m */
#define TEAM_WAKE_S       1e-3 /* s: waking a helper beside a busy process */

/* A generation counter a thread can wait on (spin, yield, sleep). */
struct team_sig {
    _Atomic unsigned gen;
    _Atomic int sleepers;
    pthread_mutex_t mu;
    pthread_cond_t cv;
};

struct team_helper {
    _Alignas(64) struct team_sig go;
    pthread_t tid;
    int idx, started;
    struct dem_team *t;
};

struct dem_team {
    int n, spawned;
    struct team_helper *h; /* n entries; h[0] unused (the caller) */
    /* the running call */
    int m, quit;
    dem_team_fn fn;
    void *ctx;
    /* the stage barrier */
    _Alignas(64) _Atomic int arrived;
    struct team_sig bar;
    /* the choice of m */
    double cost[2]; /* s per step with m = 1, m = n; 0: not timed yet */
    double since;   /* wall time of the calls since the last try */
    int forced;     /* > 0: every call uses this m (dem_team_force) */
    long calls, steps_full, steps_all;
};

/* Monotonic seconds (not run.c's ms_mono_s: run.c calls this file). */
static double team_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline void team_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

static int team_sig_init(struct team_sig *s)
{
    atomic_init(&s->gen, 0);
    atomic_init(&s->sleepers, 0);
    if (pthread_mutex_init(&s->mu, NULL) != 0)
        return -1;
    if (pthread_cond_init(&s->cv, NULL) != 0) {
        pthread_mutex_destroy(&s->mu);
        return -1;
    }
    return 0;
}

static void team_sig_destroy(struct team_sig *s)
{
    pthread_cond_destroy(&s->cv);
    pthread_mutex_destroy(&s->mu);
}

/* Wait until s->gen differs from g. The sleeper count is raised under
 * the mutex before gen is read again, and team_sig_bump reads it after
 * raising gen (both sequentially consistent), so a wake-up is never
 * missed. */
static void team_sig_wait(struct team_sig *s, unsigned g)
{
    for (int k = 0; k < TEAM_SPIN; k++) {
        if (atomic_load_explicit(&s->gen, memory_order_acquire) != g)
            return;
        team_relax();
    }
    for (int k = 0; k < TEAM_YIELDS; k++) {
        if (atomic_load_explicit(&s->gen, memory_order_acquire) != g)
            return;
        sched_yield();
    }
    pthread_mutex_lock(&s->mu);
    atomic_fetch_add(&s->sleepers, 1);
    while (atomic_load(&s->gen) == g)
        pthread_cond_wait(&s->cv, &s->mu);
    atomic_fetch_sub(&s->sleepers, 1);
    pthread_mutex_unlock(&s->mu);
}

static void team_sig_bump(struct team_sig *s)
{
    atomic_fetch_add(&s->gen, 1);
    if (atomic_load(&s->sleepers) > 0) {
        pthread_mutex_lock(&s->mu);
        pthread_cond_broadcast(&s->cv);
        pthread_mutex_unlock(&s->mu);
    }
}

/* m is read once, before arriving: the caller resets t->m once the
 * closing barrier is complete, which may be before an earlier arriver
 * would read it again (it would then count itself last, and bump twice). */
void dem_team_sync(struct dem_team *t)
{
    const int m = t->m;
    if (m < 2)
        return;
    unsigned g = atomic_load(&t->bar.gen);
    if (atomic_fetch_add(&t->arrived, 1) == m - 1) {
        atomic_store(&t->arrived, 0);
        team_sig_bump(&t->bar);
    } else {
        team_sig_wait(&t->bar, g);
    }
}

static void *team_helper_main(void *arg)
{
    struct team_helper *h = arg;
    struct dem_team *t = h->t;
    unsigned seen = 0;

    for (;;) {
        team_sig_wait(&h->go, seen);
        seen++;
        if (t->quit)
            break;
        t->fn(t->ctx, h->idx, t->m);
        dem_team_sync(t);
    }
    return NULL;
}

struct dem_team *dem_team_new(int n)
{
    struct dem_team *t = calloc(1, sizeof *t);

    if (t == NULL)
        return NULL;
    t->n = n > 1 ? n : 1;
    t->m = 1;
    atomic_init(&t->arrived, 0);
    t->h = calloc((size_t)t->n, sizeof *t->h);
    if (t->h == NULL || team_sig_init(&t->bar) != 0) {
        free(t->h);
        free(t);
        return NULL;
    }
    return t;
}

/* Start the helpers 1 .. n-1 once; a failure leaves fewer (t->spawned). */
static void team_spawn(struct dem_team *t)
{
    if (t->spawned > 0)
        return;
    t->spawned = 1;
    for (int i = 1; i < t->n; i++) {
        struct team_helper *h = &t->h[i];
        h->idx = i;
        h->t = t;
        if (team_sig_init(&h->go) != 0)
            break;
        if (pthread_create(&h->tid, NULL, team_helper_main, h) != 0) {
            team_sig_destroy(&h->go);
            break;
        }
        h->started = 1;
        t->spawned++;
    }
}

void dem_team_free(struct dem_team *t)
{
    if (t == NULL)
        return;
    t->quit = 1;
    for (int i = 1; i < t->n; i++)
        if (t->h[i].started) {
            team_sig_bump(&t->h[i].go);
            pthread_join(t->h[i].tid, NULL);
            team_sig_destroy(&t->h[i].go);
        }
    team_sig_destroy(&t->bar);
    free(t->h);
    free(t);
}

int dem_team_pick(struct dem_team *t, long *nsteps)
{
    int fast, slow;

    if (t->n == 1)
        return 1;
    if (t->forced > 0)
        return t->forced;
    if (t->cost[0] == 0.0)
        return 1; /* one thread first: never slow */
    if (t->cost[1] == 0.0) {
        /* the first try of m = n, once the run has taken 100 times what
         * it is expected to cost (TEAM_TRY_STEPS steps on one thread and
         * a helper's wake-up) */
        if (t->since <
            TEAM_TRY_EVERY * (TEAM_TRY_STEPS * t->cost[0] + TEAM_WAKE_S))
            return 1;
        t->since = 0.0;
        if (*nsteps > TEAM_TRY_STEPS)
            *nsteps = TEAM_TRY_STEPS;
        return t->n;
    }
    fast = t->cost[1] < t->cost[0];
    slow = !fast;
    if (t->since >= TEAM_TRY_EVERY * TEAM_TRY_STEPS * t->cost[slow]) {
        t->since = 0.0;
        if (*nsteps > TEAM_TRY_STEPS)
            *nsteps = TEAM_TRY_STEPS;
        return slow ? t->n : 1;
    }
    return fast ? t->n : 1;
}

void dem_team_run(struct dem_team *t, int m, long nsteps, dem_team_fn fn,
                  void *ctx)
{
    double t0, per;
    int k;

    if (m > 1)
        team_spawn(t);
    t0 = team_now(); /* a helper's start is not a cost of m */
    if (m > t->spawned)
        m = t->spawned > 0 ? t->spawned : 1;
    if (m < 1)
        m = 1;
    t->m = m;
    t->fn = fn;
    t->ctx = ctx;
    for (int i = 1; i < m; i++)
        team_sig_bump(&t->h[i].go);
    fn(ctx, 0, m);
    dem_team_sync(t);
    t->m = 1;
    t->calls++;
    t->steps_all += nsteps;
    if (m == t->n && t->n > 1)
        t->steps_full += nsteps;
    if (nsteps <= 0 || (m != 1 && m != t->n))
        return;
    k = m == t->n && t->n > 1;
    per = team_now() - t0;
    t->since += per;
    per /= (double)nsteps;
    t->cost[k] = t->cost[k] == 0.0
                     ? per
                     : (1.0 - TEAM_EMA) * t->cost[k] + TEAM_EMA * per;
}

void dem_team_force(struct dem_team *t, int m)
{
    t->forced = m > 0 ? (m < t->n ? m : t->n) : 0;
}

void dem_team_counts(const struct dem_team *t, long *full, long *all)
{
    *full = t->steps_full;
    *all = t->steps_all;
}

int dem_cores(void)
{
    cpu_set_t set;
    int n = 0;

    if (sched_getaffinity(0, sizeof set, &set) == 0)
        n = CPU_COUNT(&set);
    return n > 0 ? n : 1;
}

/* Runnable threads of the whole machine now (/proc/loadavg's fourth
 * field, "running/total"); -1 if unreadable. */
static int team_running(void)
{
    FILE *f = fopen("/proc/loadavg", "r");
    double a, b, c;
    int run = -1, total;

    if (f == NULL)
        return -1;
    if (fscanf(f, "%lf %lf %lf %d/%d", &a, &b, &c, &run, &total) != 5)
        run = -1;
    fclose(f);
    return run;
}

static int team_cmp_int(const void *a, const void *b)
{
    return *(const int *)a - *(const int *)b;
}

int dem_idle_cores(void)
{
    int s[TEAM_IDLE_SAMPLES], n = 0, cores = dem_cores(), idle;

    for (int k = 0; k < TEAM_IDLE_SAMPLES; k++) {
        int r = team_running();
        if (r >= 1)
            s[n++] = r - 1; /* the caller is running */
        sched_yield();
    }
    if (n == 0)
        return cores;
    qsort(s, (size_t)n, sizeof *s, team_cmp_int);
    idle = cores - s[n / 2];
    return idle > 0 ? idle : 0;
}
