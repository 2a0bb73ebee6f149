/*
 * check.h — the project's test harness: plain asserts that report and count,
 * one executable per module, exit status 1 when any check failed or when
 * a test function run by RUN() made no check at all.
 *
 *   static void test_foo(void) { CHECK(x == 1); CHECK_NEAR(a, b, 1e-9); }
 *   int main(void) { RUN(test_foo); return check_report(); }
 */
#ifndef MS_CHECK_H
#define MS_CHECK_H

#include <math.h>
#include <stdio.h>
#include <string.h>

static int check_failures;
static int check_count;

#define CHECK(cond)                                                            \
    do {                                                                       \
        check_count++;                                                         \
        if (!(cond)) {                                                         \
            check_failures++;                                                  \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__,   \
                    #cond);                                                    \
        }                                                                      \
    } while (0)

/* |a - b| <= tol, printing both values on failure. */
#define CHECK_NEAR(a, b, tol)                                                  \
    do {                                                                       \
        double check_a_ = (a), check_b_ = (b), check_t_ = (tol);               \
        check_count++;                                                         \
        if (!(fabs(check_a_ - check_b_) <= check_t_)) {                        \
            check_failures++;                                                  \
            fprintf(stderr,                                                    \
                    "%s:%d: CHECK_NEAR failed: %s = %.10g, %s = %.10g"         \
                    " (tol %.3g)\n",                                           \
                    __FILE__, __LINE__, #a, check_a_, #b, check_b_, check_t_); \
        }                                                                      \
    } while (0)

/* |a/b - 1| <= rel */
#define CHECK_REL(a, b, rel) CHECK_NEAR((a) / (b), 1.0, (rel))

#define CHECK_STREQ(a, b) CHECK(strcmp((a), (b)) == 0)

/* Runs one test function. A function that made no check fails: a test
 * that asserts nothing has tested nothing, whatever it printed. */
#define RUN(fn)                                                                \
    do {                                                                       \
        int check_before_ = check_failures;                                    \
        int check_count_before_ = check_count;                                 \
        fn();                                                                  \
        if (check_count == check_count_before_) {                              \
            check_failures++;                                                  \
            fprintf(stderr, "%s:%d: %s made no check\n", __FILE__, __LINE__,   \
                    #fn);                                                      \
        }                                                                      \
        fprintf(stderr, "%s %s\n",                                             \
                check_failures == check_before_ ? "ok  " : "FAIL", #fn);       \
    } while (0)

/* Prints the totals; 1 when a check failed or no check ran at all. */
static inline int check_report(void)
{
    if (check_count == 0) {
        fprintf(stderr, "no checks ran\n");
        return 1;
    }
    fprintf(stderr, "%d checks, %d failed\n", check_count, check_failures);
    return check_failures ? 1 : 0;
}

#endif /* MS_CHECK_H */
