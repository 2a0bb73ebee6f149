/*
 * dem_wall.h — contact events and the wall contact of the DEM engine
 * (private to dem.c and dem_mesh_walls.c; a header so that both inline it).
 *
 * One wall contact law for every chamber: the analytic walls (three slots
 * per medium, dem.c) and the triangles of a mesh (dem_mesh_walls.c) both call
 * wall_contact() with a slot that owns the contact's history, a gap and an
 * outward jar-frame normal, so a mesh wall has the same Hertz–Mindlin law,
 * event counting, dissipation and drive-work bookkeeping as the analytic
 * walls (docs/physics.md#contact-model).
 */
#ifndef MILLSIM_DEM_WALL_H
#define MILLSIM_DEM_WALL_H

#include "dem_contact.h"
#include "dem_events.h"
#include "dem_int.h"
#include "vec.h"

/* ------------------------------------------ contact events and walls */

static inline void add3(double *a, const double b[3])
{
    a[0] += b[0];
    a[1] += b[1];
    a[2] += b[2];
}

/* A contact begins: counted while measuring; returns its SE_normal. */
static inline double event_begin(const struct dem *d, struct dem_tally *ta,
                                 int type, double vn)
{
    if (!d->measuring)
        return 0.0;
    double v = vn > 0.0 ? vn : 0.0;
    double se = d->se_factor[type] * v * v; /* Eq. 4 */
    ta->events[type]++;
    ta->se_sum[type] += se;
    ta->hist[type][dem_spectrum_bin(se)]++;
    return se;
}

/* A contact ends: whatever its tangential spring still holds is lost to
 * the system (dissipated), then the history is cleared; a logged contact
 * goes to the log's buffer eb (NULL: no log). */
static inline void event_end(const struct dem *d, struct dem_tally *ta,
                             struct ev_buf *eb, int *active, double xi[3],
                             double *ut, double *diss)
{
    *diss += *ut;
    if (eb && *active >= 2)
        ev_close(d->ev, eb, *active, d->t, *diss, 1);
    if (d->measuring) {
        ta->dissipated_j += *ut;
        ta->completed++;
        ta->completed_diss_j += *diss;
    }
    *active = 0;
    xi[0] = xi[1] = xi[2] = 0.0;
    *ut = 0.0;
    *diss = 0.0;
}

/* Wall contact of medium i in slot w, with the gap along the outward jar
 * normal nj and wall curvature radius rw (0 = flat); `wall` names the wall
 * in the collision log (eb: the block's log buffer, or NULL). */
static inline __attribute__((always_inline)) void
wall_contact(const struct dem *d, int i, struct wslot *w, enum ms_wall wall,
             double gap, const double nj[3], double rw, double *f, double *tq,
             struct dem_tally *ta, struct ev_buf *eb, double *uel)
{
    double delta = d->r - gap;
    if (delta <= 0.0) {
        if (w->active)
            event_end(d, ta, eb, &w->active, w->xi, &w->ut, &w->diss);
        return;
    }
    double n[3];
    vrot(d->pose.rot, nj, n);
    /* 1/R* = 1/r - 1/R_wall for a concave wall
     * (docs/physics.md#effective-properties), i.e.
     * R* = r R_wall / (R_wall - r); a flat wall gives R* = r. The wall's
     * mass is infinite here: m* = m. */
    double rstar = rw > 0.0 ? d->r * rw / (rw - d->r) : d->r;
    double rc = d->r - delta;
    const double *x = &d->x[3 * i];
    double cp[3], rel[3], wv[3], vw[3];
    for (int k = 0; k < 3; k++) {
        cp[k] = x[k] + rc * n[k];
        rel[k] = cp[k] - d->pose.c[k];
    }
    vcross(d->pose.w, rel, wv);
    for (int k = 0; k < 3; k++)
        vw[k] = d->pose.v[k] + wv[k]; /* v_wall = v + w x (c - x_c) */
    double arm[3] = {rc * n[0], rc * n[1], rc * n[2]};
    double a1[3], a2[3], vh[3], ve[3], wr[3];
    vcross(&d->w[3 * i], arm, a1);
    vcross(&d->we[3 * i], arm, a2);
    for (int k = 0; k < 3; k++) {
        vh[k] = d->v[3 * i + k] + a1[k] - vw[k];
        ve[k] = d->ve[3 * i + k] + a2[k] - vw[k];
        wr[k] = d->we[3 * i + k] - d->pose.w[k];
    }
    struct contact_out o;
    contact_force(d, n, delta, rstar, d->m, rc, vh, ve, wr, 1.0 / d->inertia,
                  w->xi, &w->ut, &o);
    if (!w->active) {
        w->active = 1;
        double se = event_begin(d, ta, DEM_MEDIA_WALL, vdot(ve, n));
        if (eb && d->measuring)
            w->active = ev_open_contact(d, i, -(int)wall, se, n, ve, cp, o.fn);
    } else if (eb && w->active >= 2) {
        ev_peak(d->ev, w->active, o.fn);
    }
    w->diss += o.diss;
    add3(&f[3 * i], o.f);
    double ft[3] = {o.f[0] + o.fn * n[0], o.f[1] + o.fn * n[1],
                    o.f[2] + o.fn * n[2]};
    double tc[3];
    vcross(arm, ft, tc);
    add3(&tq[3 * i], tc);
    add3(&tq[3 * i], o.troll);
    if (d->measuring) {
        ta->dissipated_j += o.diss;
        /* Power of the wall: F . v_wall(c) + tau_roll . w_wall. */
        ta->drive_j += (vdot(o.f, vw) + vdot(o.troll, d->pose.w)) * d->p.dt;
    }
    *uel += o.uel;
}

#endif /* MILLSIM_DEM_WALL_H */
