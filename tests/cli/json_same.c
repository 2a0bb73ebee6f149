/*
 * json_same.c — test helper: exit 0 when two JSON result files are equal
 * apart from their "performance" block (wall time and throughput differ
 * from run to run by nature). Reals are compared exactly: determinism
 * means bit for bit.
 */
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>

static json_t *load(const char *path)
{
    json_error_t jerr;
    json_t *o = json_load_file(path, JSON_REJECT_DUPLICATES, &jerr);

    if (o == NULL)
        fprintf(stderr, "json_same: %s: %s\n", path, jerr.text);
    else if (!json_is_object(o))
        fprintf(stderr, "json_same: %s: not an object\n", path);
    else
        json_object_del(o, "performance");
    return o;
}

int main(int argc, char **argv)
{
    int rc = 2;
    json_t *a = NULL, *b = NULL;
    char *ta = NULL, *tb = NULL;

    if (argc != 3) {
        fprintf(stderr, "usage: json_same A.json B.json\n");
        return 2;
    }
    a = load(argv[1]);
    b = load(argv[2]);
    if (a == NULL || b == NULL || !json_is_object(a) || !json_is_object(b))
        goto out;
    if (json_equal(a, b)) {
        rc = 0;
        goto out;
    }
    ta = json_dumps(a, JSON_SORT_KEYS | JSON_REAL_PRECISION(17));
    tb = json_dumps(b, JSON_SORT_KEYS | JSON_REAL_PRECISION(17));
    fprintf(stderr, "json_same: results differ\n--- %s\n%s\n--- %s\n%s\n",
            argv[1], ta ? ta : "?", argv[2], tb ? tb : "?");
    rc = 1;
out:
    free(ta);
    free(tb);
    json_decref(a);
    json_decref(b);
    return rc;
}
