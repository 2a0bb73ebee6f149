/*
 * vlab_size.h — the size options of `millsim virtual-lab` (vlab_size.c;
 * docs/gap.md#virtual-lab).
 */
#ifndef MILLSIM_CLI_VLAB_SIZE_H
#define MILLSIM_CLI_VLAB_SIZE_H

#include <jansson.h>

#include "cli.h"
#include "millsim/gap/gap.h"

/* The size options: the strings as given, then what vlab_size_check()
 * makes of them. */
struct vlab_size {
    const char *powder_path, *times_arg, *sizes_arg, *material_arg,
        *passing_arg, *x50_arg, *conditions_arg;
    struct grind_powder powder; /* the reality's material */
    double times[16], sizes[GAP_PSD_MAX];
    int ntimes, nsizes;
    double passing_rel, passing_abs, x50_rel;
    int fitted;     /* --material fitted */
    int conditions; /* --conditions N; 0: the whole design */
};

/*
 * One argument of `millsim virtual-lab` if it is a size option: *handled
 * 1 and 0 (or the usage exit code for a missing value); *handled 0 when
 * it is not one.
 */
int vlab_size_flag(struct cli_args *a, struct vlab_size *s, int *handled);

/*
 * After parsing: the values checked against the observables mask (a size
 * option without psd or x50_um in it is refused, the powder is read when
 * it is there); with_next 1 when the design is a report's next
 * experiments (no size options then). 0, or the usage exit code after an
 * error naming the option.
 */
int vlab_size_check(struct vlab_size *s, unsigned mask, int with_next);

/*
 * The design of a mill with the size measurements of mask: the mill's
 * grid for mask's other observables (power alone if none, then replaced),
 * cut to the first --conditions conditions, then one psd and/or x50_um per
 * time and condition. 0, or the usage exit code after an error.
 */
int vlab_size_design(const struct vlab_size *s, const char *mill, unsigned mask,
                     const struct ms_time *time, struct gap_set *set);

/* The noise of the size readings onto *nz. */
void vlab_size_noise(const struct vlab_size *s, struct gap_vlab_noise *nz);

/* After the fill: --material fitted strips the set's material. */
void vlab_size_finish(const struct vlab_size *s, struct gap_set *set);

/* truth.json's "material" ({"source": given|fitted, "powder": the
 * reality's}) for a set with size data, else NULL. New reference. */
json_t *vlab_size_truth(const struct vlab_size *s, unsigned mask);

#endif /* MILLSIM_CLI_VLAB_SIZE_H */
