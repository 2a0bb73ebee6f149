/*
 * mesh_read.c — STL (binary and ASCII) and OBJ readers for chamber meshes
 * (include/millsim/io/mesh_read.h). Each reader makes a triangle soup (nine
 * numbers per triangle, file units) and hands it to ms_mesh_build() in the
 * core, which welds, checks and orients it; nothing here judges geometry.
 *
 * Bounds: the input is at most MS_MESH_MAX_BYTES and the soup at most
 * MS_MESH_MAX_TRIANGLES triangles (checked as it grows), so a hostile
 * file costs bounded memory and time.
 */
#include "millsim/io/mesh_read.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* A growing soup with the triangle limit built in. */
struct soup {
    double *v;
    long nt, cap;
};

static int soup_add(struct soup *s, const double p[9])
{
    if (s->nt >= MS_MESH_MAX_TRIANGLES)
        return -1;
    if (s->nt == s->cap) {
        long cap = s->cap ? 2 * s->cap : 256;
        double *nv = realloc(s->v, (size_t)cap * 9 * sizeof *nv);
        if (!nv)
            return -2;
        s->v = nv;
        s->cap = cap;
    }
    memcpy(&s->v[9 * s->nt], p, 9 * sizeof *p);
    s->nt++;
    return 0;
}

/* soup_add's failure as a message; returns the error. */
static ms_err soup_fail(int rc, char *msg, size_t msglen)
{
    if (rc == -2) {
        snprintf(msg, msglen, "out of memory");
        return MS_ENOMEM;
    }
    snprintf(msg, msglen, "mesh: more than %d triangles (the limit)",
             MS_MESH_MAX_TRIANGLES);
    return MS_EINVAL;
}

static int is_binary_stl(const unsigned char *b, size_t len)
{
    if (len < 84)
        return 0;
    uint32_t n = (uint32_t)b[80] | (uint32_t)b[81] << 8 |
                 (uint32_t)b[82] << 16 | (uint32_t)b[83] << 24;
    return (uint64_t)len == 84 + 50 * (uint64_t)n;
}

static int starts_with_solid(const unsigned char *b, size_t len)
{
    size_t i = 0;
    while (i < len &&
           (b[i] == ' ' || b[i] == '\t' || b[i] == '\r' || b[i] == '\n'))
        i++;
    return len - i >= 5 && memcmp(b + i, "solid", 5) == 0;
}

const char *ms_mesh_format(const unsigned char *buf, size_t len)
{
    if (is_binary_stl(buf, len))
        return "stl-binary";
    return starts_with_solid(buf, len) ? "stl-ascii" : "obj";
}

/* Little-endian IEEE 754 single (STL's number). */
static double le_float(const unsigned char *p)
{
    uint32_t u = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
                 (uint32_t)p[3] << 24;
    float f;
    memcpy(&f, &u, sizeof f);
    return (double)f;
}

/* Binary STL: 80-byte header, uint32 count, then per triangle a normal
 * (ignored: the winding decides), three vertices and a 2-byte attribute. */
static ms_err read_stl_binary(const unsigned char *b, size_t len,
                              struct soup *s, char *msg, size_t msglen)
{
    long n = (long)((len - 84) / 50);
    for (long t = 0; t < n; t++) {
        const unsigned char *r = b + 84 + 50 * t + 12;
        double p[9];
        for (int k = 0; k < 9; k++)
            p[k] = le_float(r + 4 * k);
        int rc = soup_add(s, p);
        if (rc != 0)
            return soup_fail(rc, msg, msglen);
    }
    return MS_OK;
}

/* The current line of a text reader: a NUL-terminated copy of one line
 * in a buffer that grows to the longest line read, so the caller's text
 * (a 64 MiB upload in the daemon) is read where it is, never copied
 * whole. oom: the buffer could not grow. */
struct line_buf {
    char *p;
    size_t cap;
    int oom;
};

/* Next line of text: [*pos, end of line) without its "\n" or "\r\n",
 * copied into lb. NULL at the end (or lb->oom set). */
static char *next_line(const char *text, size_t len, size_t *pos,
                       struct line_buf *lb)
{
    if (*pos >= len)
        return NULL;
    const char *line = text + *pos;
    const char *nl = memchr(line, '\n', len - *pos);
    size_t l = nl ? (size_t)(nl - line) : len - *pos;
    *pos = nl ? (size_t)(nl - text) + 1 : len;
    if (l + 1 > lb->cap) {
        size_t cap = lb->cap ? lb->cap : 256;
        while (cap < l + 1)
            cap *= 2;
        char *np = realloc(lb->p, cap);
        if (np == NULL) {
            lb->oom = 1;
            return NULL;
        }
        lb->p = np;
        lb->cap = cap;
    }
    memcpy(lb->p, line, l);
    lb->p[l] = '\0';
    l = strlen(lb->p); /* a NUL inside cannot be: the caller refused it */
    if (l > 0 && lb->p[l - 1] == '\r')
        lb->p[l - 1] = '\0';
    return lb->p;
}

static const char *skip_ws(const char *p)
{
    while (*p == ' ' || *p == '\t')
        p++;
    return p;
}

/* Three numbers after a keyword, then up to `more` further numbers (an
 * OBJ vertex may carry a weight or a colour) and nothing else but blanks
 * ("vertex 1 2 3 garbage" is malformed: issue 19, defect 11); 0 ok, -1
 * malformed. */
static int three_numbers(const char *p, double out[3], int more)
{
    for (int k = 0; k < 3 + more; k++) {
        char *end;
        double x;
        if (k >= 3 && *skip_ws(p) == '\0')
            break;
        errno = 0;
        x = strtod(p, &end);
        if (end == p || errno == ERANGE ||
            (*end != '\0' && *end != ' ' && *end != '\t'))
            return -1;
        if (k < 3)
            out[k] = x;
        p = end;
    }
    return *skip_ws(p) == '\0' ? 0 : -1;
}

static int keyword(const char *p, const char *kw, const char **rest)
{
    size_t n = strlen(kw);
    if (strncmp(p, kw, n) != 0 || (p[n] != ' ' && p[n] != '\t' && p[n] != 0))
        return 0;
    *rest = p + n;
    return 1;
}

/* ASCII STL: "vertex x y z" lines, three per "facet ... endfacet". */
static ms_err read_stl_ascii(const char *text, size_t len, struct soup *s,
                             struct line_buf *lb, char *msg, size_t msglen)
{
    size_t pos = 0;
    long line_no = 0;
    int nvert = -1; /* vertices in the open facet; -1 none open */
    double p[9];
    char *line;
    while ((line = next_line(text, len, &pos, lb)) != NULL) {
        line_no++;
        const char *q = skip_ws(line), *rest;
        if (keyword(q, "facet", &rest)) {
            if (nvert >= 0)
                goto bad_facet;
            nvert = 0;
        } else if (keyword(q, "vertex", &rest)) {
            if (nvert < 0 || nvert >= 3) {
                snprintf(msg, msglen,
                         "mesh: line %ld: 'vertex' outside a facet or a "
                         "fourth vertex in one (STL facets are triangles)",
                         line_no);
                return MS_EINVAL;
            }
            if (three_numbers(rest, &p[3 * nvert], 0) != 0) {
                snprintf(msg, msglen,
                         "mesh: line %ld: expected three numbers after "
                         "'vertex' and nothing else",
                         line_no);
                return MS_EINVAL;
            }
            nvert++;
        } else if (keyword(q, "endfacet", &rest)) {
            if (nvert != 3)
                goto bad_facet;
            int rc = soup_add(s, p);
            if (rc != 0)
                return soup_fail(rc, msg, msglen);
            nvert = -1;
        }
        /* solid, outer loop, endloop, endsolid, blank: nothing to read */
    }
    if (nvert < 0)
        return MS_OK;
bad_facet:
    snprintf(msg, msglen,
             "mesh: line %ld: a facet that does not have exactly three "
             "vertices between 'facet' and 'endfacet'",
             line_no);
    return MS_EINVAL;
}

struct verts {
    double *v;
    long n, cap;
};

static int verts_add(struct verts *vs, const double p[3])
{
    if (vs->n >= 3L * MS_MESH_MAX_TRIANGLES)
        return -1;
    if (vs->n == vs->cap) {
        long cap = vs->cap ? 2 * vs->cap : 256;
        double *nv = realloc(vs->v, (size_t)cap * 3 * sizeof *nv);
        if (!nv)
            return -2;
        vs->v = nv;
        vs->cap = cap;
    }
    memcpy(&vs->v[3 * vs->n], p, 3 * sizeof *p);
    vs->n++;
    return 0;
}

/* One OBJ face line (after "f"): fan triangles into the soup. */
static ms_err obj_face(const char *p, const struct verts *vs, struct soup *s,
                       long line_no, char *msg, size_t msglen)
{
    long idx[3], k = 0;
    for (;;) {
        p = skip_ws(p);
        if (*p == '\0')
            break;
        char *end;
        errno = 0;
        long i = strtol(p, &end, 10);
        if (end == p || errno == ERANGE || i == 0) {
            snprintf(msg, msglen,
                     "mesh: line %ld: a face corner must start with a "
                     "vertex number (1-based, or negative from the end)",
                     line_no);
            return MS_EINVAL;
        }
        long v = i > 0 ? i - 1 : vs->n + i;
        if (v < 0 || v >= vs->n) {
            snprintf(msg, msglen,
                     "mesh: line %ld: vertex %ld does not exist (%ld "
                     "vertices so far)",
                     line_no, i, vs->n);
            return MS_EINVAL;
        }
        p = end;
        if (*p == '/') /* "i/vt", "i//vn", "i/vt/vn" */
            p += strspn(p, "/0123456789-");
        if (*p != '\0' && *p != ' ' && *p != '\t') {
            snprintf(msg, msglen,
                     "mesh: line %ld: a face corner must be a vertex number, "
                     "optionally with /texture/normal numbers (i, i/t, i//n "
                     "or i/t/n), not followed by '%.8s'",
                     line_no, p);
            return MS_EINVAL;
        }
        if (k < 2) {
            idx[k++] = v;
            continue;
        }
        idx[2] = v;
        double t[9];
        for (int c = 0; c < 3; c++)
            memcpy(&t[3 * c], &vs->v[3 * idx[c]], 3 * sizeof(double));
        int rc = soup_add(s, t);
        if (rc != 0)
            return soup_fail(rc, msg, msglen);
        idx[1] = v;
        k = 3;
    }
    if (k < 3) {
        snprintf(msg, msglen,
                 "mesh: line %ld: a face needs at least three "
                 "vertices",
                 line_no);
        return MS_EINVAL;
    }
    return MS_OK;
}

static ms_err read_obj(const char *text, size_t len, struct soup *s,
                       struct line_buf *lb, char *msg, size_t msglen)
{
    struct verts vs = {0};
    size_t pos = 0;
    long line_no = 0, nface = 0;
    ms_err err = MS_OK;
    char *line;
    while (err == MS_OK && (line = next_line(text, len, &pos, lb)) != NULL) {
        line_no++;
        const char *q = skip_ws(line), *rest;
        if (keyword(q, "v", &rest)) {
            double p[3];
            if (three_numbers(rest, p, 4) != 0) {
                snprintf(msg, msglen,
                         "mesh: line %ld: expected three numbers after 'v' "
                         "(and at most a weight or a colour)",
                         line_no);
                err = MS_EINVAL;
            } else {
                int rc = verts_add(&vs, p);
                if (rc != 0)
                    err = soup_fail(rc, msg, msglen);
            }
        } else if (keyword(q, "f", &rest)) {
            nface++;
            err = obj_face(rest, &vs, s, line_no, msg, msglen);
        }
    }
    if (err == MS_OK && nface == 0) {
        snprintf(msg, msglen,
                 "mesh: not a binary STL (84 + 50 n bytes), an ASCII STL "
                 "(text starting with 'solid') or an OBJ with 'f' lines");
        err = MS_EINVAL;
    }
    free(vs.v);
    return err;
}

ms_err ms_mesh_parse(const unsigned char *buf, size_t len, struct ms_mesh *out,
                     char *msg, size_t msglen)
{
    struct soup s = {0};
    ms_err err;
    if (len > (size_t)MS_MESH_MAX_BYTES) {
        snprintf(msg, msglen, "mesh: %zu bytes, more than the limit %ld", len,
                 (long)MS_MESH_MAX_BYTES);
        return MS_EINVAL;
    }
    if (is_binary_stl(buf, len)) {
        err = read_stl_binary(buf, len, &s, msg, msglen);
    } else {
        /* read in place, a line at a time (struct line_buf) */
        const char *text = (const char *)buf;
        struct line_buf lb = {0};
        if (memchr(buf, '\0', len) != NULL) {
            snprintf(msg, msglen,
                     "mesh: binary data that is not a binary STL (its size "
                     "must be 84 + 50 n bytes, n in bytes 80..83)");
            err = MS_EINVAL;
        } else if (starts_with_solid(buf, len)) {
            err = read_stl_ascii(text, len, &s, &lb, msg, msglen);
        } else {
            err = read_obj(text, len, &s, &lb, msg, msglen);
        }
        if (lb.oom) {
            snprintf(msg, msglen, "out of memory");
            err = MS_ENOMEM;
        }
        free(lb.p);
    }
    if (err == MS_OK)
        err = ms_mesh_build(s.v, (int)s.nt, out, msg, msglen);
    free(s.v);
    return err;
}

ms_err ms_mesh_file_bytes(const char *path, unsigned char **buf, size_t *len,
                          char *msg, size_t msglen)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(msg, msglen, "%s: cannot open: %s", path, strerror(errno));
        return MS_EINVAL;
    }
    size_t cap = 1 << 16, n = 0;
    unsigned char *b = malloc(cap);
    ms_err err = b ? MS_OK : MS_ENOMEM;
    while (err == MS_OK) {
        if (n == cap) {
            if (cap > (size_t)MS_MESH_MAX_BYTES) {
                snprintf(msg, msglen, "%s: larger than the limit of %ld bytes",
                         path, (long)MS_MESH_MAX_BYTES);
                err = MS_EINVAL;
                break;
            }
            unsigned char *nb = realloc(b, 2 * cap);
            if (!nb) {
                err = MS_ENOMEM;
                break;
            }
            b = nb;
            cap *= 2;
        }
        size_t got = fread(b + n, 1, cap - n, f);
        n += got;
        if (got == 0) {
            if (ferror(f)) {
                snprintf(msg, msglen, "%s: read error", path);
                err = MS_EINVAL;
            }
            break;
        }
    }
    fclose(f);
    if (err == MS_OK && n > (size_t)MS_MESH_MAX_BYTES) {
        snprintf(msg, msglen, "%s: larger than the limit of %ld bytes", path,
                 (long)MS_MESH_MAX_BYTES);
        err = MS_EINVAL;
    }
    if (err != MS_OK) {
        if (err == MS_ENOMEM)
            snprintf(msg, msglen, "out of memory");
        free(b);
        return err;
    }
    *buf = b;
    *len = n;
    return MS_OK;
}
