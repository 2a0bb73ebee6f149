/*
 * run_table.h — the human-readable result table of `millsim run`.
 */
#ifndef MILLSIM_CLI_RUN_TABLE_H
#define MILLSIM_CLI_RUN_TABLE_H

#include "millsim/dem/millsim.h"

/* Print spec s and result r (run on `threads` threads) as a table on
 * stdout. */
void run_table_print(const struct ms_spec *s, const struct ms_result *r,
                     int threads);

#endif /* MILLSIM_CLI_RUN_TABLE_H */
