/*
 * conn_limit.c — see conn_limit.h. A chained hash table of addresses with
 * open connections: an entry lives while its count is above zero, so the
 * table never holds more entries than there are connections.
 */
#include "conn_limit.h"

#include <netinet/in.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define CONN_LIMIT_BUCKETS 1024

struct conn_addr {
    struct conn_addr *next;
    unsigned char key[17]; /* family tag + 16 address bytes */
    int count;
};

struct conn_limit {
    pthread_mutex_t mu;
    int cap;
    struct conn_addr *buckets[CONN_LIMIT_BUCKETS];
};

int conn_limit_new(int per_address, int total, int reserve,
                   struct conn_limit **out)
{
    struct conn_limit *cl = calloc(1, sizeof *cl);
    int cap = total - reserve;

    if (cl == NULL)
        return -1;
    pthread_mutex_init(&cl->mu, NULL);
    if (per_address > 0 && per_address < cap)
        cap = per_address;
    cl->cap = cap > 0 ? cap : 1;
    *out = cl;
    return 0;
}

void conn_limit_free(struct conn_limit *cl)
{
    if (cl == NULL)
        return;
    for (size_t i = 0; i < CONN_LIMIT_BUCKETS; i++) {
        struct conn_addr *a = cl->buckets[i];
        while (a != NULL) {
            struct conn_addr *next = a->next;
            free(a);
            a = next;
        }
    }
    pthread_mutex_destroy(&cl->mu);
    free(cl);
}

int conn_limit_cap(const struct conn_limit *cl)
{
    return cl->cap;
}

/* The address of sa as a key; 0, or -1 for a family without one. */
static int conn_key(const struct sockaddr *sa, unsigned char key[17])
{
    memset(key, 0, 17);
    if (sa == NULL)
        return -1;
    if (sa->sa_family == AF_INET) {
        key[0] = 4;
        memcpy(key + 1,
               &((const struct sockaddr_in *)(const void *)sa)->sin_addr, 4);
        return 0;
    }
    if (sa->sa_family == AF_INET6) {
        key[0] = 6;
        memcpy(key + 1,
               &((const struct sockaddr_in6 *)(const void *)sa)->sin6_addr, 16);
        return 0;
    }
    return -1;
}

/* FNV-1a over the key. */
static size_t conn_hash(const unsigned char key[17])
{
    uint32_t h = 2166136261u;

    for (int i = 0; i < 17; i++)
        h = (h ^ key[i]) * 16777619u;
    return h % CONN_LIMIT_BUCKETS;
}

/* The entry of key (caller holds mu); NULL when absent. *link gets the
 * pointer that points at it (or at the end of the chain). */
static struct conn_addr *conn_find(struct conn_limit *cl,
                                   const unsigned char key[17],
                                   struct conn_addr ***link)
{
    struct conn_addr **p = &cl->buckets[conn_hash(key)];

    while (*p != NULL && memcmp((*p)->key, key, 17) != 0)
        p = &(*p)->next;
    *link = p;
    return *p;
}

int conn_limit_admit(struct conn_limit *cl, const struct sockaddr *sa,
                     socklen_t len)
{
    unsigned char key[17];
    struct conn_addr **link, *a;
    int ok;

    (void)len;
    if (conn_key(sa, key) != 0)
        return 1; /* not an IP address: nothing to count it under */
    pthread_mutex_lock(&cl->mu);
    a = conn_find(cl, key, &link);
    ok = a == NULL || a->count < cl->cap;
    pthread_mutex_unlock(&cl->mu);
    return ok;
}

int conn_limit_opened(struct conn_limit *cl, const struct sockaddr *sa)
{
    unsigned char key[17];
    struct conn_addr **link, *a;
    int ok = 1;

    if (conn_key(sa, key) != 0)
        return 1; /* not an IP address: nothing to count it under */
    pthread_mutex_lock(&cl->mu);
    a = conn_find(cl, key, &link);
    if (a != NULL && a->count >= cl->cap) {
        ok = 0;
    } else {
        if (a == NULL && (a = calloc(1, sizeof *a)) != NULL) {
            memcpy(a->key, key, 17);
            *link = a;
        }
        if (a != NULL)
            a->count++;
    }
    pthread_mutex_unlock(&cl->mu);
    return ok;
}

void conn_limit_closed(struct conn_limit *cl, const struct sockaddr *sa)
{
    unsigned char key[17];
    struct conn_addr **link, *a;

    if (conn_key(sa, key) != 0)
        return;
    pthread_mutex_lock(&cl->mu);
    a = conn_find(cl, key, &link);
    if (a != NULL && --a->count <= 0) {
        *link = a->next;
        free(a);
    }
    pthread_mutex_unlock(&cl->mu);
}
