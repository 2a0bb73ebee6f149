/*
 * runpool.c — parallel DEM runs through the cache (see runpool.h).
 *
 * A fixed set of worker threads takes the next run under one mutex, the
 * costliest first (ms_spec_particle_steps, ties by index: the longest-
 * processing-time-first rule, so the last runs to start are the short
 * ones and no worker idles through a long tail; a diagnosis' plan lists
 * its runs by condition, whose costs differ up to tenfold); every result
 * goes to its own slot, so the output never depends on the schedule. The
 * cache is consulted by the worker before it runs.
 */
#include "runpool.h"

#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli.h"
#include "runcache.h"

static volatile sig_atomic_t interrupted;

static void on_sigint(int sig)
{
    (void)sig;
    interrupted = 1;
}

struct pool {
    const struct ms_spec *const *specs;
    size_t *order; /* the indices, costliest first */
    size_t n, next, done, cached, ran;
    struct ms_result *out;
    const struct runpool_opts *o;
    pthread_mutex_t mu;
    int failed;      /* the first failure stops the rest (under mu) */
    atomic_int stop; /* the same, for the runs going (cancel_cb) */
    size_t fail_index;
    char fail_msg[256];
    int tty;
};

static int cancel_cb(void *ctx, double fraction)
{
    struct pool *p = ctx;
    (void)fraction;
    return atomic_load(&p->stop) || interrupted;
}

static void progress(struct pool *p)
{
    if (p->tty)
        fprintf(stderr, "\r%s: DEM runs %zu/%zu done (%zu from the cache)",
                p->o->what, p->done, p->n, p->cached);
}

static void *worker(void *arg)
{
    struct pool *p = arg;

    for (;;) {
        size_t i;
        pthread_mutex_lock(&p->mu);
        if (p->failed || interrupted || p->next == p->n) {
            pthread_mutex_unlock(&p->mu);
            return NULL;
        }
        i = p->order[p->next++];
        pthread_mutex_unlock(&p->mu);

        struct ms_result r;
        char msg[256] = "";
        int hit =
            p->o->cache_dir && runcache_get(p->o->cache_dir, p->specs[i], &r);
        ms_err err = MS_OK;
        if (!hit) {
            struct ms_run_opts ro = {.threads = p->o->threads,
                                     .progress = cancel_cb,
                                     .progress_ctx = p,
                                     .progress_interval_s = 0.2};
            err = ms_run_spec(p->specs[i], &ro, &r, msg, sizeof msg);
            if (err == MS_OK && p->o->cache_dir && p->o->threads == 1 &&
                runcache_put(p->o->cache_dir, p->specs[i], &r) != 0)
                fprintf(stderr, "millsim: warning: run %zu not cached\n", i);
        }
        pthread_mutex_lock(&p->mu);
        if (err == MS_OK) {
            p->out[i] = r;
            p->done++;
            p->cached += (size_t)hit;
            p->ran += (size_t)!hit;
            progress(p);
        } else if (!p->failed && err != MS_ECANCELLED) {
            p->failed = 1;
            atomic_store(&p->stop, 1);
            p->fail_index = i;
            snprintf(p->fail_msg, sizeof p->fail_msg, "%s", msg);
        }
        pthread_mutex_unlock(&p->mu);
    }
}

/* The run order: costliest first, ties (and unknown costs) by index. */
struct pool_cost {
    double cost;
    size_t i;
};

static int pool_cost_cmp(const void *a, const void *b)
{
    const struct pool_cost *x = a, *y = b;

    if (x->cost != y->cost)
        return x->cost > y->cost ? -1 : 1;
    return x->i < y->i ? -1 : x->i > y->i;
}

static size_t *pool_order(const struct ms_spec *const *specs, size_t n)
{
    struct pool_cost *c = calloc(n + 1, sizeof *c);
    size_t *order = calloc(n + 1, sizeof *order);

    if (c == NULL || order == NULL) {
        free(c);
        free(order);
        return NULL;
    }
    for (size_t i = 0; i < n; i++) {
        double k = ms_spec_particle_steps(specs[i]);
        c[i] = (struct pool_cost){k >= 0.0 ? k : 0.0, i};
    }
    qsort(c, n, sizeof *c, pool_cost_cmp);
    for (size_t i = 0; i < n; i++)
        order[i] = c[i].i;
    free(c);
    return order;
}

int runpool_run(const struct ms_spec *const *specs, size_t n,
                struct ms_result *out, const struct runpool_opts *o,
                struct runpool_stats *stats)
{
    struct pool p = {
        .specs = specs, .n = n, .out = out, .o = o, .tty = isatty(2)};
    int jobs = o->jobs < 1 ? 1 : o->jobs;
    pthread_t *th = calloc((size_t)jobs, sizeof *th);
    struct sigaction sa, old;
    double t0 = ms_mono_s();
    int started = 0;

    if (th == NULL || (p.order = pool_order(specs, n)) == NULL) {
        free(th);
        return cli_fail("out of memory");
    }
    pthread_mutex_init(&p.mu, NULL);
    atomic_init(&p.stop, 0);
    interrupted = 0;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old);
    if ((size_t)jobs > n)
        jobs = n > 0 ? (int)n : 1;
    for (int t = 0; t < jobs; t++)
        if (pthread_create(&th[t], NULL, worker, &p) == 0)
            started++;
    if (started == 0)
        worker(&p); /* no thread could start: run them here */
    for (int t = 0; t < started; t++)
        pthread_join(th[t], NULL);
    sigaction(SIGINT, &old, NULL);
    pthread_mutex_destroy(&p.mu);
    free(th);
    free(p.order);
    if (p.tty && n > 0)
        fputc('\n', stderr);
    if (stats)
        *stats = (struct runpool_stats){p.ran, p.cached, ms_mono_s() - t0};
    if (interrupted) {
        cli_fail("%s: interrupted (%zu of %zu runs done, those cached)",
                 o->what, p.done, n);
        return CLI_EXIT_INTERRUPTED;
    }
    if (p.failed) {
        cli_fail("DEM run %zu: %s", p.fail_index, p.fail_msg);
        return -1;
    }
    return 0;
}
