/*
 * dem_stream.h — the streaming loops of a step over a block's media
 * (dem_stream.c), private to dem.c: the integrator's half kicks and drift,
 * the jar frame and the skin check, each in a baseline and an AVX2 copy
 * that give the same result bit for bit; an engine on the AVX2 path of
 * the pair law (dem_simd.h) runs the AVX2 copies.
 */
#ifndef MILLSIM_DEM_STREAM_H
#define MILLSIM_DEM_STREAM_H

#include "dem_int.h"

/* Media i0..i1-1: first half kick, drift and full-step velocity estimate
 * from the forces f and tq of the last step, which are then zeroed for
 * the force stage. */
void dem_stream_kick_drift(struct dem *d, int i0, int i1);

/* Media i0..i1-1: the second half kick from the forces f and tq. */
void dem_stream_kick(struct dem *d, int i0, int i1);

/* Media i0..i1-1: their jar-frame positions xj at pose; 1 if one of them
 * has moved more than half the skin from xb (its place at the last list
 * build; NaN counts as moved) or there is no list yet, else 0. */
int dem_stream_jar_frame(struct dem *d, int i0, int i1,
                         const struct ms_pose *pose);

#endif /* MILLSIM_DEM_STREAM_H */
