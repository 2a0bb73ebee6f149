/*
 * bench_mesh.h — a finely and evenly tessellated cylinder for `millsim
 * bench` (cli/bench_mesh.c; docs/meshes.md#speed).
 */
#ifndef MILLSIM_CLI_BENCH_MESH_H
#define MILLSIM_CLI_BENCH_MESH_H

/*
 * The closed cylinder of diameter_m and length_m (metres, axis z, centre
 * at the origin) with k_rings lid rings: 36 k_rings^2 triangles of about
 * one size (k_rings 74: 197,136, under the 200,000 a mesh may have), as a soup
 * *soup_out[9 *nt_out] for ms_mesh_build (the caller frees it). 0, or -1 on a
 * bad argument or out of memory.
 */
int bench_mesh_cylinder(double diameter_m, double length_m, int k_rings,
                        double **soup_out, int *nt_out);

#endif /* MILLSIM_CLI_BENCH_MESH_H */
