/*
 * dem_events.c — the pool of open collision records and the buffers of
 * finished ones (dem_events.h), and the engine's dem_events_* calls
 * (dem.h). No physics here: what a record holds is computed by the force
 * loop in dem.c.
 */
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "dem_events.h"
#include "dem_int.h"
#include "vec.h"

struct ev_log *ev_log_new(int blocks)
{
    struct ev_log *l = calloc(1, sizeof *l);
    if (!l)
        return NULL;
    l->chunk = calloc(EV_CHUNKS_MAX, sizeof *l->chunk);
    l->buf = calloc((size_t)blocks, sizeof *l->buf);
    if (!l->chunk || !l->buf) {
        ev_log_free(l, blocks);
        return NULL;
    }
    return l;
}

void ev_log_free(struct ev_log *l, int blocks)
{
    if (!l)
        return;
    if (l->chunk)
        for (int c = 0; c < l->nchunk; c++)
            free(l->chunk[c]);
    if (l->buf)
        for (int b = 0; b < blocks; b++)
            free(l->buf[b].ev);
    free(l->chunk);
    free(l->buf);
    free(l->freel);
    free(l);
}

/* The free list is shared by the workers of a step (dem_team.c). */
static pthread_mutex_t ev_mu = PTHREAD_MUTEX_INITIALIZER;

/* A free record index, or -1 (OOM). Caller holds ev_mu. */
static long ev_take(struct ev_log *l)
{
    if (l->nfree > 0)
        return l->freel[--l->nfree];
    if (l->next == (long)l->nchunk * EV_CHUNK) {
        if (l->nchunk == EV_CHUNKS_MAX)
            return -1;
        struct ms_collision *c = malloc(EV_CHUNK * sizeof *c);
        if (!c)
            return -1;
        l->chunk[l->nchunk++] = c;
    }
    return l->next++;
}

/* Give record r back. Caller holds ev_mu. */
static void ev_give(struct ev_log *l, long r)
{
    if (l->nfree == l->capfree) {
        long cap = l->capfree ? 2 * l->capfree : 1024;
        int *p = realloc(l->freel, (size_t)cap * sizeof *p);
        if (!p) {
            l->oom = 1; /* the record is leaked; the run fails anyway */
            return;
        }
        l->freel = p;
        l->capfree = cap;
    }
    l->freel[l->nfree++] = (int)r;
}

int ev_open(struct ev_log *l, const struct ms_collision *first)
{
    long r;
    pthread_mutex_lock(&ev_mu);
    r = ev_take(l);
    pthread_mutex_unlock(&ev_mu);
    if (r < 0) {
        l->oom = 1;
        return 1;
    }
    int active = (int)r + 2;
    *ev_rec(l, active) = *first;
    return active;
}

void ev_close(struct ev_log *l, struct ev_buf *b, int active, double t_end,
              double se_total, int ended)
{
    if (b->n == b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 256;
        struct ms_collision *p = realloc(b->ev, cap * sizeof *p);
        if (!p) {
            l->oom = 1;
            return;
        }
        b->ev = p;
        b->cap = cap;
    }
    struct ms_collision *e = &b->ev[b->n++];
    *e = *ev_rec(l, active);
    e->t_end_s = t_end;
    e->se_total_j = se_total;
    e->ended = ended;
    pthread_mutex_lock(&ev_mu);
    ev_give(l, active - 2);
    pthread_mutex_unlock(&ev_mu);
}

/* The collision log's record of a contact counted just now (log on and
 * measuring): the `active` value its history keeps. Partner j < 0: the
 * wall of slot -1 - j. n: normal from i; ve: relative velocity. */
int ev_open_contact(const struct dem *d, int i, int j, double se,
                    const double n[3], const double ve[3], const double cp[3],
                    double fn)
{
    double vn = vdot(ve, n), vt[3];
    for (int k = 0; k < 3; k++)
        vt[k] = ve[k] - vn * n[k];
    struct ms_collision c = {
        .t_start_s = d->t,
        .i = d->id[i],
        .j = j >= 0 ? d->id[j] : -1,
        .wall = j >= 0 ? MS_WALL_NONE : (enum ms_wall)(-j),
        .se_normal_j = se,
        .v_normal_m_s = vn,
        .v_tangential_m_s = sqrt(vdot(vt, vt)),
        .f_normal_peak_n = fn,
        .contact_m = {cp[0], cp[1], cp[2]},
    };
    return ev_open(d->ev, &c);
}

ms_err dem_events_drain(struct dem *d, const struct ms_sink *sinks,
                        size_t n_sinks)
{
    struct ev_log *l = d->ev;
    if (!l)
        return MS_OK;
    if (l->oom)
        return MS_ENOMEM;
    int stop = 0;
    for (int b = 0; b < d->threads; b++) {
        for (size_t k = 0; k < n_sinks && l->buf[b].n > 0 && !stop; k++)
            if (sinks[k].events)
                stop = sinks[k].events(sinks[k].ctx, l->buf[b].ev,
                                       l->buf[b].n) != 0;
        l->buf[b].n = 0;
    }
    return stop ? MS_ECANCELLED : MS_OK;
}

void dem_events_close_open(struct dem *d)
{
    struct ev_log *l = d->ev;
    if (!l)
        return;
    /* Each open record once, in list order then wall-slot order (the
     * analytic walls', then a mesh's): what the
     * contact has dissipated so far is its se_total. */
    for (long e = 0; e < d->npairs; e++) {
        struct pair *q = &d->pairs[e];
        if (q->active >= 2) {
            ev_close(l, &l->buf[0], q->active, d->t, q->diss, 0);
            q->active = 1;
        }
    }
    for (long s = 0; s < (long)NSLOT * d->n; s++) {
        struct wslot *w = &d->ws[s];
        if (w->active >= 2) {
            ev_close(l, &l->buf[0], w->active, d->t, w->diss, 0);
            w->active = 1;
        }
    }
    for (long s = 0; d->msl != NULL && s < (long)MSLOT * d->n; s++) {
        struct wslot *w = &d->msl[s].w; /* a mesh chamber's slots */
        if (w->active >= 2) {
            ev_close(l, &l->buf[0], w->active, d->t, w->diss, 0);
            w->active = 1;
        }
    }
}
