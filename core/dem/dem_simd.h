/*
 * dem_simd.h — the paths of the media–media pair law (private to dem.c and
 * dem_list.c): the scalar law of dem.c, or the same law four contacts at
 * a time with AVX2 (dem_simd.c), chosen once per engine at run time.
 *
 * Invariant: both paths give the same result bit for bit (dem_simd.c says
 * why), so the choice changes the speed only.
 */
#ifndef MILLSIM_DEM_SIMD_H
#define MILLSIM_DEM_SIMD_H

#include <stddef.h>

#include "dem_int.h"

enum {
    DEM_SIMD_AUTO = MS_SIMD_AUTO,
    DEM_SIMD_SCALAR = MS_SIMD_SCALAR,
    DEM_SIMD_AVX2 = MS_SIMD_AVX2
};

/* The path named name ("auto", "scalar", "avx2"): DEM_SIMD_AUTO,
 * DEM_SIMD_SCALAR or DEM_SIMD_AVX2, or -1 for any other name. */
int dem_simd_from_name(const char *name);

/* The path an engine asked for `requested` uses, in *path: DEM_SIMD_SCALAR
 * or DEM_SIMD_AVX2. DEM_SIMD_AUTO takes the environment's MILLSIM_SIMD
 * (a name of dem_simd_from_name; unset, empty or "auto": AVX2, the faster
 * path, docs/validation.md). AVX2 is used only
 * where the CPU has it (and the build targets x86-64), else scalar: the
 * result is the same. 0; -1 with "field: problem" in msg when requested
 * is no path or MILLSIM_SIMD names none. */
int dem_simd_resolve(int requested, int *path, char *msg, size_t msglen);

/* Room for a contact per list entry in d->pcand, d->prow and d->pend, and for
 * each worker block's contacts in d->pres (block b's start at
 * pres[nstart[i0] / 4 + b]: npairs / 4 + threads + 1 in all); and each
 * entry's partner and row in d->pej and d->per, filled from the list.
 * Called after a rebuild, by one worker. 0, or -1 on OOM. */
int dem_simd_reserve(struct dem *d);

/*
 * The AVX2 path's first half of FORCES for rows i0 .. i1-1: every entry
 * in contact (centre distance below 2r), in list order, at pcand[off + c]
 * (entry), prow[off + c] (row) and lane c % 4 of res[c / 4] (its law),
 * c = 0, 1, ...; each one's spring is updated as the scalar pair_law
 * would; and every entry out of contact whose contact was active (it ends
 * now), in list order, at pend[off + x], x = 0 .. *nended - 1. off is
 * nstart[i0]; the collision log's fields of res are filled only when the
 * engine keeps a log. Returns the number of contacts. Only on an AVX2
 * engine.
 */
long dem_pairs_avx2(struct dem *d, const struct pair_k *pk, int i0, int i1,
                    long off, struct pair_res4 *res, long *nended);

#endif /* MILLSIM_DEM_SIMD_H */
