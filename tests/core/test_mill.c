/*
 * test_mill.c — mill kinematics and run-level properties.
 *
 * - Emax (Eq. 1): the jar centre moves on a 17 mm circle at w R, a quarter
 *   turn takes 15/n s, the jar does not spin;
 * - planetary: the jar centre turns with the sun disc at R_sun, the jar
 *   spins at (1 + k) W in the lab; the pose's velocity field matches the
 *   time derivative of the pose (finite differences);
 * - the same spec and seed give the same result bit for bit with one
 *   thread (performance apart), and with two threads for two threads.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "result_cmp.h"
#include "mill.h"
#include "millsim/dem/millsim.h"

#define PI 3.14159265358979323846

static struct ms_spec resolved(const char *mill, double rpm)
{
    struct ms_spec s;
    char msg[256];
    CHECK(ms_spec_defaults(&s, mill, msg, sizeof msg) == MS_OK);
    s.speed_rpm = rpm;
    s.media_diameter_mm = 10;
    s.filling_ratio = 0.3;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    return s;
}

/* The mill's pose at t, through its motion constants (ms_prepare's). */
static void pose_at(const struct mill *m, const struct ms_spec *s, double t,
                    struct ms_pose *p)
{
    struct mill_motion mo;
    m->motion(s, &mo);
    m->pose(&mo, t, p);
}

/* v and w of the pose against central differences of c and rot. */
static void check_velocity_field(const struct mill *m, const struct ms_spec *s,
                                 double t)
{
    struct ms_pose a, b, p;
    double h = 1e-7;
    pose_at(m, s, t - h, &a);
    pose_at(m, s, t + h, &b);
    pose_at(m, s, t, &p);
    for (int k = 0; k < 3; k++)
        CHECK_NEAR(p.v[k], (b.c[k] - a.c[k]) / (2 * h), 1e-5);
    /* dQ/dt Q^T = [w]x ; check the (1,0) entry = w_z */
    double dq10 = (b.rot[3] - a.rot[3]) / (2 * h);
    double dq11 = (b.rot[4] - a.rot[4]) / (2 * h);
    double wz = dq10 * p.rot[0] + dq11 * p.rot[1];
    CHECK_NEAR(p.w[2], wz, 1e-4);
}

static void test_emax_kinematics(void)
{
    const struct mill *m = mill_find("emax");
    CHECK(m != NULL);
    struct ms_spec s = resolved("emax", 1200);
    double w = 2 * PI * 1200 / 60.0, R = 0.017;
    struct ms_pose p0, p;
    pose_at(m, &s, 1e-9, &p0);
    for (int i = 1; i < 50; i++) {
        double t = i * 1.3e-3;
        pose_at(m, &s, t, &p);
        /* on a circle of radius R about (-R, 0) */
        CHECK_NEAR(hypot(p.c[0] + R, p.c[1]), R, 1e-12);
        CHECK_NEAR(hypot(p.v[0], p.v[1]), w * R, 1e-9);
        CHECK_NEAR(p.rot[0], 1.0, 0);
        CHECK_NEAR(p.w[2], 0.0, 0);
        check_velocity_field(m, &s, t);
    }
    /* A quarter turn lasts 15/n s (Eq. 1 corrected): the velocity turns
     * by 90 degrees. */
    struct ms_pose q;
    pose_at(m, &s, 1e-3, &p);
    pose_at(m, &s, 1e-3 + 15.0 / 1200, &q);
    CHECK_NEAR(p.v[0] * q.v[0] + p.v[1] * q.v[1], 0.0, 1e-9);
    /* At rest before the mill starts. */
    pose_at(m, &s, -1.0, &p);
    CHECK_NEAR(hypot(p.v[0], p.v[1]), 0.0, 0);
}

static void test_planetary_kinematics(void)
{
    const struct mill *m = mill_find("planetary");
    CHECK(m != NULL);
    struct ms_spec s = resolved("planetary", 800);
    double W = 2 * PI * 800 / 60.0;
    struct ms_pose p;
    for (int i = 1; i < 50; i++) {
        double t = i * 0.7e-3;
        pose_at(m, &s, t, &p);
        CHECK_NEAR(hypot(p.c[0], p.c[1]), 0.070, 1e-12);
        CHECK_NEAR(p.w[2], (1.0 + s.speed_ratio) * W, 1e-9); /* = -W */
        check_velocity_field(m, &s, t);
    }
}

static void run(const struct ms_spec *s, int threads, struct ms_result *r)
{
    char msg[256];
    struct ms_run_opts o = {.threads = threads};
    CHECK(ms_run_spec(s, &o, r, msg, sizeof msg) == MS_OK);
    result_cmp_strip(r); /* performance and machine-state warnings */
}

static void test_determinism(void)
{
    struct ms_spec s = resolved("emax", 800);
    s.time.settle_s = 0.01;
    s.time.warmup_s = 0.02;
    s.time.measure_s = 0.02;
    s.seed = 12345;
    struct ms_result a, b;
    run(&s, 1, &a);
    run(&s, 1, &b);
    CHECK(memcmp(&a, &b, sizeof a) == 0);
    struct ms_result c, e;
    run(&s, 2, &c);
    run(&s, 2, &e);
    CHECK(memcmp(&c, &e, sizeof c) == 0);
    /* A different seed is a different run. */
    s.seed = 12346;
    run(&s, 1, &b);
    CHECK(memcmp(&a, &b, sizeof a) != 0);
}

static int cancel_after(void *ctx, double frac)
{
    (void)ctx;
    return frac > 0.2;
}

static void test_cancel(void)
{
    struct ms_spec s = resolved("emax", 800);
    char msg[256];
    struct ms_result r;
    struct ms_run_opts o = {
        .threads = 1, .progress = cancel_after, .progress_interval_s = 1e-4};
    CHECK(ms_run_spec(&s, &o, &r, msg, sizeof msg) == MS_ECANCELLED);
}

int main(void)
{
    RUN(test_emax_kinematics);
    RUN(test_planetary_kinematics);
    RUN(test_determinism);
    RUN(test_cancel);
    return check_report();
}
