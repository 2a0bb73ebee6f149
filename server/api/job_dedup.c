/*
 * job_dedup.c — see job_dedup.h.
 */
#include "job_dedup.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "millsim/util/sha256.h"

struct job_dedup_slot {
    char key[65];
    char hash[65];
    unsigned long long used; /* 0: empty */
};

static pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
static struct job_dedup_slot g_slots[JOB_DEDUP_SLOTS];
static unsigned long long g_clock;

int job_dedup_key(const json_t *body, char key[65])
{
    const json_t *ch = json_object_get(body, "chamber");
    const char *shape = json_string_value(json_object_get(ch, "shape"));

    if (shape == NULL || strcmp(shape, "mesh") != 0)
        return -1;
    char *text = json_dumps(body, JSON_COMPACT | JSON_SORT_KEYS);
    if (text == NULL)
        return -1;
    int rc = sha256_hex(text, strlen(text), key);
    free(text);
    return rc == 0 ? 0 : -1;
}

int job_dedup_get(const char *key, char hash[65])
{
    int hit = 0;

    pthread_mutex_lock(&g_lock);
    for (size_t i = 0; i < JOB_DEDUP_SLOTS; i++)
        if (g_slots[i].used && strcmp(g_slots[i].key, key) == 0) {
            memcpy(hash, g_slots[i].hash, 65);
            g_slots[i].used = ++g_clock;
            hit = 1;
            break;
        }
    pthread_mutex_unlock(&g_lock);
    return hit;
}

void job_dedup_put(const char *key, const char *hash)
{
    size_t v = 0;

    pthread_mutex_lock(&g_lock);
    for (size_t i = 0; i < JOB_DEDUP_SLOTS; i++) {
        if (g_slots[i].used && strcmp(g_slots[i].key, key) == 0) {
            v = i;
            break;
        }
        if (g_slots[i].used < g_slots[v].used)
            v = i;
    }
    memcpy(g_slots[v].key, key, 65);
    memcpy(g_slots[v].hash, hash, 65);
    g_slots[v].used = ++g_clock;
    pthread_mutex_unlock(&g_lock);
}
