/*
 * conn_limit.h — connections per client address, counted by the daemon
 * itself so that a refusal can be counted in /metrics and one address can
 * be kept from taking every connection (issue 10).
 *
 * libmicrohttpd's own per-IP limit refuses a connection before the
 * application hears of it, so it could be neither counted nor combined
 * with a reserve. Instead http.c asks conn_limit_admit() from MHD's
 * accept policy callback and reports each connection's start and end
 * (MHD_OPTION_NOTIFY_CONNECTION) with conn_limit_opened()/_closed(). An
 * address may hold at most
 *
 *     cap = min(per_address, total - reserve)     (per_address 0: no own
 *                                                  limit, only the reserve)
 *
 * connections, so with a reserve > 0 the last `reserve` of the daemon's
 * `total` connections are always left to other addresses: 2,000 idle
 * connections from one address cannot starve another's GET.
 *
 * The cap is exact. conn_limit_admit() is only the cheap first look: with
 * a thread pool, several HTTP threads may admit connections of one
 * address at the same instant. conn_limit_opened() checks and counts
 * under one lock, so of those only the ones within cap are counted; http.c
 * shuts the others down before they are read and counts them as refused.
 *
 * Thread-safety: every function may be called from any thread (one mutex).
 */
#ifndef MS_CONN_LIMIT_H
#define MS_CONN_LIMIT_H

#include <stdint.h>
#include <sys/socket.h>

struct conn_limit;

/* 0, or -1 when out of memory. */
int conn_limit_new(int per_address, int total, int reserve,
                   struct conn_limit **out);
void conn_limit_free(struct conn_limit *cl); /* NULL-safe */

/* The cap of one address (see above). */
int conn_limit_cap(const struct conn_limit *cl);

/* 1: a new connection from sa may be accepted; 0: refused. */
int conn_limit_admit(struct conn_limit *cl, const struct sockaddr *sa,
                     socklen_t len);
/* A connection from sa started: 1 when it is within cap and counted, 0
 * when its address already holds cap (not counted: refuse it). */
int conn_limit_opened(struct conn_limit *cl, const struct sockaddr *sa);
/* A counted connection from sa ended. */
void conn_limit_closed(struct conn_limit *cl, const struct sockaddr *sa);

#endif /* MS_CONN_LIMIT_H */
