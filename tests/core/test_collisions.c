/*
 * test_collisions.c — the collision log of ms_run_spec() (docs/collisions.md).
 *
 * - Logging never changes the result: the same job with and without the
 *   log gives the same result struct bit for bit (performance apart; one
 *   thread).
 * - The log is the result's events one by one, so it adds up to it:
 *     count / measured_s            == collision_frequency_hz   (exactly)
 *     count of a class / measured_s == by_contact's frequency   (exactly)
 *     counts per spectrum bin       == collisions_per_s * T     (exactly,
 *                                      per class and in total)
 *     sum SE_n / measured_s         ~  power_normal_w (Eq. 5)
 *     sum SE_n / count              ~  se_normal_mean_j
 *   The last two differ only by the order of the additions (the core sums
 *   per worker block and batch, the test in log order): for n positive
 *   terms each recursive sum is within (n - 1) u sum of the exact sum
 *   (Higham, Accuracy and Stability of Numerical Algorithms, §4.2), so the
 *   two agree within 2 n u sum, u = DBL_EPSILON / 2 — a few thousand ulps
 *   for thousands of events, not a percentage.
 * - Every record is a collision: it begins in the window, ends after it
 *   begins (or is open at the run's end), names two distinct media or a
 *   medium and a wall, and its SE_n is Eq. 4 of its normal velocity.
 * - One and two threads both add up; a callback returning nonzero stops
 *   the run with MS_ECANCELLED.
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "result_cmp.h"
#include "dem.h"
#include "millsim/dem/millsim.h"
#include "vec.h"

static struct ms_spec job(void)
{
    struct ms_spec s;
    char msg[256];
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 10;
    s.filling_ratio = 0.3;
    s.time.settle_s = 0.03;
    s.time.warmup_s = 0.02;
    s.time.measure_s = 0.05;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    return s;
}

struct log {
    struct ms_collision *ev;
    size_t n, cap;
    long calls, stop_after; /* stop_after < 0: never */
};

static int on_events(void *ctx, const struct ms_collision *ev, size_t n)
{
    struct log *l = ctx;
    if (l->n + n > l->cap) {
        l->cap = 2 * (l->n + n);
        l->ev = realloc(l->ev, l->cap * sizeof *l->ev);
        CHECK(l->ev != NULL);
    }
    memcpy(&l->ev[l->n], ev, n * sizeof *ev);
    l->n += n;
    l->calls++;
    return l->stop_after >= 0 && l->calls >= l->stop_after;
}

static ms_err run(const struct ms_spec *s, int threads, struct log *l,
                  struct ms_result *r)
{
    char msg[256];
    const struct ms_sink sink = {.events = on_events, .ctx = l};
    struct ms_run_opts o = {
        .threads = threads, .sinks = &sink, .n_sinks = l ? 1 : 0};
    return ms_run_spec(s, &o, r, msg, sizeof msg);
}

static int same_result(struct ms_result a, struct ms_result b)
{
    return result_cmp_same(a, b);
}

/* The sums of the file-top comment. */
static void check_sums(const struct ms_spec *s, const struct log *l,
                       const struct ms_result *r)
{
    const double T = r->measured_s, u = DBL_EPSILON / 2;
    const struct ms_by_contact *bc[2] = {&r->media_media, &r->media_wall};
    long cnt[2] = {0, 0}, hist[2][MS_SPECTRUM_BINS];
    double se[2] = {0, 0};
    memset(hist, 0, sizeof hist);
    /* the window: its last measured_s of simulated time */
    double t_end = (double)r->performance.steps * r->timestep_s;
    double t_win = t_end - T;
    double m = s->material.density_kg_m3 * MS_PI / 6.0 *
               pow(1e-3 * s->media_diameter_mm, 3);
    double e = s->contact.restitution;
    double mw = s->chamber.mass_kg > 0.0
                    ? m * s->chamber.mass_kg / (m + s->chamber.mass_kg)
                    : m;
    double factor[2] = {0.25 * m * (1 - e * e), 0.5 * mw * (1 - e * e)};
    int bad_rec = 0, open = 0;
    for (size_t k = 0; k < l->n; k++) {
        const struct ms_collision *c = &l->ev[k];
        int type = c->j < 0;
        cnt[type]++;
        se[type] += c->se_normal_j;
        hist[type][dem_spectrum_bin(c->se_normal_j)]++;
        open += !c->ended;
        double v = c->v_normal_m_s > 0 ? c->v_normal_m_s : 0;
        bad_rec +=
            !(c->t_start_s > t_win - 1e-9 && c->t_start_s <= t_end + 1e-9);
        bad_rec += c->ended ? !(c->t_end_s > c->t_start_s)
                            : !(fabs(c->t_end_s - t_end) < 1e-9);
        bad_rec += !(c->i >= 0 && c->i < r->media_count && c->j != c->i &&
                     c->j < r->media_count);
        bad_rec += (c->wall == MS_WALL_NONE) != (c->j >= 0);
        bad_rec += !(fabs(c->se_normal_j - factor[type] * v * v) <=
                     1e-12 * c->se_normal_j);
        bad_rec += !(c->f_normal_peak_n >= 0 && c->se_total_j >= 0 &&
                     c->v_tangential_m_s >= 0 && isfinite(c->contact_m[0]) &&
                     isfinite(c->contact_m[1]) && isfinite(c->contact_m[2]));
    }
    CHECK(bad_rec == 0);
    CHECK(l->n > 1000); /* a real sample */
    CHECK(open < 50);   /* the few contacts of the last instant */
    long n = cnt[0] + cnt[1];
    CHECK((double)n / T == r->collision_frequency_hz);
    double sum = se[0] + se[1];
    CHECK_NEAR(sum / T, r->power_normal_w, 2.0 * n * u * sum / T);
    CHECK_NEAR(sum / n, r->se_normal_mean_j, 2.0 * n * u * sum / n);
    int bins_ok = 1;
    for (int t = 0; t < 2; t++) {
        CHECK((double)cnt[t] / T == bc[t]->collision_frequency_hz);
        CHECK_NEAR(se[t] / T, bc[t]->power_normal_w,
                   2.0 * cnt[t] * u * se[t] / T);
        for (int k = 0; k < MS_SPECTRUM_BINS; k++)
            bins_ok &= (double)hist[t][k] / T == bc[t]->collisions_per_s[k];
    }
    for (int k = 0; k < MS_SPECTRUM_BINS; k++)
        bins_ok &=
            (double)(hist[0][k] + hist[1][k]) / T == r->collisions_per_s[k];
    CHECK(bins_ok);
    CHECK(cnt[0] > 0 && cnt[1] > 0);
}

static void test_log_adds_up(void)
{
    struct ms_spec s = job();
    struct ms_result plain, logged;
    struct log l = {.stop_after = -1};
    CHECK(run(&s, 1, NULL, &plain) == MS_OK);
    CHECK(run(&s, 1, &l, &logged) == MS_OK);
    CHECK(same_result(plain, logged));
    check_sums(&s, &l, &logged);
    free(l.ev);
}

/* Two workers: events end in both blocks' buffers and records move
 * between blocks with the renumbering; the log still adds up. One run
 * only (no unlogged twin): on a shared machine every barrier is slow. */
static void test_two_threads(void)
{
    struct ms_spec s = job();
    struct ms_result logged;
    struct log l = {.stop_after = -1};
    CHECK(run(&s, 2, &l, &logged) == MS_OK);
    check_sums(&s, &l, &logged);
    free(l.ev);
}

static void test_stop(void)
{
    struct ms_spec s = job();
    struct ms_result r;
    struct log l = {.stop_after = 2};
    CHECK(run(&s, 1, &l, &r) == MS_ECANCELLED);
    CHECK(l.calls == 2);
    free(l.ev);
}

int main(void)
{
    RUN(test_log_adds_up);
    RUN(test_two_threads);
    RUN(test_stop);
    return check_report();
}
