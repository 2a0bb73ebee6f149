/*
 * test_conn_limit.c — the per-address connection cap (server/http/
 * conn_limit.h): cap = min(per_address, total - reserve); an address at
 * cap is refused while others are not; and the cap stays exact when many
 * threads open connections of one address at the same instant, as MHD's
 * thread pool does (the race that let 482 through a cap of 480 under TSan).
 */
#include <netinet/in.h>
#include <pthread.h>
#include <string.h>
#include <sys/un.h>

#include "check.h"
#include "conn_limit.h"

static struct sockaddr_in v4(unsigned char last)
{
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(0x7f000000u | last); /* 127.0.0.last */
    return a;
}

static void test_cap(void)
{
    struct conn_limit *cl;
    CHECK(conn_limit_new(0, 512, 32, &cl) == 0);
    CHECK(conn_limit_cap(cl) == 480); /* no own limit: total - reserve */
    conn_limit_free(cl);
    CHECK(conn_limit_new(8, 512, 32, &cl) == 0);
    CHECK(conn_limit_cap(cl) == 8); /* the smaller of the two */
    conn_limit_free(cl);
    CHECK(conn_limit_new(0, 4, 8, &cl) == 0);
    CHECK(conn_limit_cap(cl) == 1); /* never below one */
    conn_limit_free(cl);
}

static void test_per_address(void)
{
    struct conn_limit *cl;
    struct sockaddr_in a = v4(1), b = v4(2);
    const struct sockaddr *sa = (const struct sockaddr *)&a;
    const struct sockaddr *sb = (const struct sockaddr *)&b;
    struct sockaddr_in6 c;
    struct sockaddr_un u;

    CHECK(conn_limit_new(3, 100, 0, &cl) == 0);
    for (int i = 0; i < 3; i++) {
        CHECK(conn_limit_admit(cl, sa, sizeof a) == 1);
        CHECK(conn_limit_opened(cl, sa) == 1);
    }
    CHECK(conn_limit_admit(cl, sa, sizeof a) == 0); /* at cap */
    CHECK(conn_limit_opened(cl, sa) == 0);          /* and not counted */
    CHECK(conn_limit_admit(cl, sb, sizeof b) == 1); /* another address */
    conn_limit_closed(cl, sa);
    CHECK(conn_limit_admit(cl, sa, sizeof a) == 1); /* one slot free */
    CHECK(conn_limit_opened(cl, sa) == 1);
    CHECK(conn_limit_opened(cl, sa) == 0);
    /* IPv6 is counted under its own 16 bytes, apart from any IPv4. */
    memset(&c, 0, sizeof c);
    c.sin6_family = AF_INET6;
    c.sin6_addr.s6_addr[15] = 1;
    for (int i = 0; i < 3; i++)
        CHECK(conn_limit_opened(cl, (const struct sockaddr *)&c) == 1);
    CHECK(conn_limit_opened(cl, (const struct sockaddr *)&c) == 0);
    /* A family without an address has nothing to count it under. */
    memset(&u, 0, sizeof u);
    u.sun_family = AF_UNIX;
    for (int i = 0; i < 5; i++)
        CHECK(conn_limit_opened(cl, (const struct sockaddr *)&u) == 1);
    CHECK(conn_limit_admit(cl, NULL, 0) == 1);
    conn_limit_free(cl);
}

#define RACE_THREADS 8
#define RACE_TRIES   200
#define RACE_CAP     480

struct race {
    struct conn_limit *cl;
    pthread_barrier_t *go;
    int counted;
};

/* One HTTP thread: admit, then open, as http.c does for each accept. */
static void *race_thread(void *arg)
{
    struct race *r = arg;
    struct sockaddr_in a = v4(1);
    const struct sockaddr *sa = (const struct sockaddr *)&a;

    pthread_barrier_wait(r->go);
    for (int i = 0; i < RACE_TRIES; i++)
        if (conn_limit_admit(r->cl, sa, sizeof a) &&
            conn_limit_opened(r->cl, sa))
            r->counted++;
    return NULL;
}

static void test_exact_under_threads(void)
{
    struct conn_limit *cl;
    pthread_t t[RACE_THREADS];
    struct race r[RACE_THREADS];
    pthread_barrier_t go;
    int total = 0;
    struct sockaddr_in a = v4(1);

    CHECK(conn_limit_new(0, RACE_CAP + 32, 32, &cl) == 0);
    pthread_barrier_init(&go, NULL, RACE_THREADS);
    for (int i = 0; i < RACE_THREADS; i++) {
        r[i] = (struct race){cl, &go, 0};
        CHECK(pthread_create(&t[i], NULL, race_thread, &r[i]) == 0);
    }
    for (int i = 0; i < RACE_THREADS; i++) {
        pthread_join(t[i], NULL);
        total += r[i].counted;
    }
    pthread_barrier_destroy(&go);
    /* 1,600 tries at a cap of 480: exactly 480 counted, none over. */
    CHECK(total == RACE_CAP);
    CHECK(conn_limit_opened(cl, (const struct sockaddr *)&a) == 0);
    for (int i = 0; i < total; i++)
        conn_limit_closed(cl, (const struct sockaddr *)&a);
    CHECK(conn_limit_opened(cl, (const struct sockaddr *)&a) == 1);
    conn_limit_free(cl);
}

int main(void)
{
    RUN(test_cap);
    RUN(test_per_address);
    RUN(test_exact_under_threads);
    return check_report();
}
