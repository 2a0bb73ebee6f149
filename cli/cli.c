/*
 * cli.c — shared helpers of the `millsim` subcommands (see cli.h).
 */
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void vline(const char *fmt, va_list ap)
    __attribute__((format(printf, 1, 0)));

static void vline(const char *fmt, va_list ap)
{
    char buf[512];

    vsnprintf(buf, sizeof buf, fmt, ap);
    /* The contract is one line: scripts read stderr line by line. */
    for (char *p = buf; *p != '\0'; p++)
        if (*p == '\n' || *p == '\r')
            *p = ' ';
    fprintf(stderr, "millsim: %s\n", buf);
}

int cli_usage(const char *fmt, ...)
{
    va_list ap;

    va_start(ap, fmt);
    vline(fmt, ap);
    va_end(ap);
    return CLI_EXIT_USAGE;
}

int cli_fail(const char *fmt, ...)
{
    va_list ap;

    va_start(ap, fmt);
    vline(fmt, ap);
    va_end(ap);
    return CLI_EXIT_FAIL;
}

void cli_args_init(struct cli_args *a, int argc, char **argv)
{
    memset(a, 0, sizeof *a);
    a->argc = argc;
    a->argv = argv;
    a->i = 0;
}

int cli_args_next(struct cli_args *a)
{
    if (++a->i >= a->argc)
        return 0;
    const char *s = a->argv[a->i];
    const char *eq = strncmp(s, "--", 2) == 0 ? strchr(s, '=') : NULL;

    a->inline_value = NULL;
    a->arg = s;
    if (eq != NULL && (size_t)(eq - s) < sizeof a->name) {
        memcpy(a->name, s, (size_t)(eq - s));
        a->name[eq - s] = '\0';
        a->arg = a->name;
        a->inline_value = eq + 1;
    }
    return 1;
}

int cli_args_is_flag(const struct cli_args *a)
{
    double d;

    if (a->arg[0] != '-' || a->arg[1] == '\0')
        return 0;
    return cli_parse_double(a->arg, &d) != 0;
}

const char *cli_args_value(struct cli_args *a)
{
    if (a->inline_value != NULL)
        return a->inline_value;
    if (a->i + 1 >= a->argc || strncmp(a->argv[a->i + 1], "--", 2) == 0) {
        cli_usage("%s: missing value", a->arg);
        return NULL;
    }
    return a->argv[++a->i];
}

int cli_args_no_value(const struct cli_args *a)
{
    return cli_usage("%s: takes no value", a->arg);
}

int cli_parse_double(const char *s, double *out)
{
    char *end = NULL;

    if (s == NULL || *s == '\0')
        return -1;
    errno = 0;
    double d = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !isfinite(d))
        return -1;
    *out = d;
    return 0;
}

int cli_parse_ll(const char *s, long long *out)
{
    char *end = NULL;

    if (s == NULL || *s == '\0')
        return -1;
    errno = 0;
    long long x = strtoll(s, &end, 10);
    if (end == s || *end != '\0' || errno == ERANGE)
        return -1;
    *out = x;
    return 0;
}

int cli_nprocs(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);

    return n >= 1 && n <= 4096 ? (int)n : 1;
}
