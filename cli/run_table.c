/*
 * run_table.c — the table `millsim run` prints without --json: the job,
 * its chamber and times, the measured values with their standard errors,
 * each contact class on its own line, the energy balance, performance and
 * warnings. Formatting only: every number is the result's as computed.
 */
#include "run_table.h"

#include <math.h>
#include <stdio.h>

#include "millsim/dem/mesh.h"

void run_table_print(const struct ms_spec *s, const struct ms_result *r,
                     int threads)
{
    const struct ms_chamber *c = &s->chamber;

    printf("millsim %s: mill %s, %g rpm, %d media of %g mm", MS_VERSION,
           s->mill, s->speed_rpm, r->media_count, s->media_diameter_mm);
    if (isfinite(s->filling_ratio))
        printf(" (filling %.3g)", s->filling_ratio);
    printf("\n");
    if (c->shape == MS_SHAPE_MESH)
        printf("  chamber  mesh %.4g mL: %d triangles, %s contacts, sha256 "
               "%.12s...\n",
               c->volume_ml, c->mesh ? c->mesh->nt : 0,
               c->mesh_contacts == MS_MESH_PER_TRIANGLE ? "per-triangle"
                                                        : "merged",
               c->mesh_sha256);
    else if (c->shape == MS_SHAPE_OVAL)
        printf("  chamber  oval %.4g mL: %.4g x %.4g mm section, %.4g mm "
               "deep\n",
               c->volume_ml, c->length_mm, c->width_mm, c->depth_mm);
    else
        printf("  chamber  cylinder %.4g mL: %.4g mm diameter, %.4g mm "
               "long\n",
               c->volume_ml, c->diameter_mm, c->length_mm);
    printf("  time     settle %g s, warm-up %g s, measured %g s in %d "
           "batches; dt %.3g s\n",
           s->time.settle_s, s->time.warmup_s, r->measured_s, r->batches,
           r->timestep_s);
    printf("  contact  e %g, mu_s %g, mu_r %g; seed %llu, %d thread%s\n\n",
           s->contact.restitution, s->contact.static_friction,
           s->contact.rolling_friction, (unsigned long long)s->seed, threads,
           threads == 1 ? "" : "s");

    printf("  %-28s %12s %12s\n", "", "value", "std. error");
    printf("  %-28s %12.4g %12.2g\n", "collision frequency (1/s)",
           r->collision_frequency_hz, r->stderr_.collision_frequency_hz);
    printf("  %-28s %12.4g %12.2g\n", "SE normal, mean (J)",
           r->se_normal_mean_j, r->stderr_.normal_mean);
    printf("  %-28s %12.4g\n", "SE total, mean (J)", r->se_total_mean_j);
    printf("  %-28s %12.4g\n", "dissipated per event (J)",
           r->event_dissipated_mean_j);
    printf("  %-28s %12.4g %12.2g\n", "power normal (W)", r->power_normal_w,
           r->stderr_.power_normal);
    printf("  %-28s %12.4g %12.2g\n", "power total (W)", r->power_total_w,
           r->stderr_.power_total);
    printf("  %-28s %12.4g %12.2g\n\n", "power drive (W)", r->power_drive_w,
           r->stderr_.power_drive);

    printf("  %-14s %14s %14s %14s\n", "by contact", "CF (1/s)",
           "SE_n mean (J)", "P_normal (W)");
    printf("  %-14s %14.4g %14.4g %14.4g\n", "media-media",
           r->media_media.collision_frequency_hz, r->media_media.normal_mean_j,
           r->media_media.power_normal_w);
    printf("  %-14s %14.4g %14.4g %14.4g\n\n", "media-wall",
           r->media_wall.collision_frequency_hz, r->media_wall.normal_mean_j,
           r->media_wall.power_normal_w);

    printf("  energy balance (J): drive %.4g = dissipated %.4g + dKE %.3g "
           "+ dPE %.3g + dElastic %.3g; residual %.2g %%\n",
           r->energy_balance.drive_j, r->energy_balance.dissipated_j,
           r->energy_balance.kinetic_change_j,
           r->energy_balance.potential_change_j,
           r->energy_balance.elastic_change_j,
           100.0 * r->energy_balance.residual_rel);
    printf("  performance: %.3g s wall, %llu steps, %.3g particle-steps/s, "
           "%d thread%s\n",
           r->performance.wall_s, (unsigned long long)r->performance.steps,
           r->performance.particle_steps_per_s, r->performance.threads,
           r->performance.threads == 1 ? "" : "s");
    if (r->n_warnings > 0)
        printf("\n  WARNINGS (docs/job-spec.md#warnings):\n");
    for (int i = 0; i < r->n_warnings; i++)
        printf("  ! %s: %s\n", r->warnings[i].code, r->warnings[i].detail);
}
